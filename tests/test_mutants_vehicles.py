"""The generic vehicle (vehicles/base) refuses masses that are not numbers, naming the field.

A one-unit sprung mass on one wheel, DOFs ``[y_s, z]``: body 2 t on 1 MN/m, wheel 0.5 t.
"""
from __future__ import annotations

import numpy as np
import pytest

from trainbridge.models.vehicles.base import Vehicle

G = 9.81


def _unit(**over):
    k, m, mw = 1.0e6, 2000.0, 500.0
    fields = dict(name="unit", model="test", M_uu=[[m]], m_w=[mw], C=[[0.0, 0.0], [0.0, 0.0]],
                  K=[[k, -k], [-k, k]], axle_offsets=[1.0], static_loads=[(m + mw) * G], length=2.0)
    fields.update(over)
    return fields


@pytest.mark.parametrize("over, message", [
    ({"M_uu": "heavy"}, "M_uu: expected a real array, got 'heavy'"),
    ({"M_uu": [["2 t"]]}, "M_uu: expected a real array, got [['2 t']]"),
    ({"m_w": "light"}, "m_w: expected a real array, got 'light'"),
    ({"m_w": [500.0, "x"]}, "m_w: expected a real array, got [500.0, 'x']"),
])
def test_masses_that_are_not_numbers_are_refused_by_name(over, message):
    with pytest.raises(ValueError) as err:
        Vehicle(**_unit(**over))
    assert str(err.value) == message


def test_whole_numbers_are_masses_too():
    """Integers are read as the float masses they stand for (kg)."""
    v = Vehicle(**_unit(M_uu=[[2000]], m_w=500))
    assert v.M_uu.dtype == float and v.m_w.dtype == float
    assert v.M_uu.tolist() == [[2000.0]] and v.m_w.tolist() == [500.0]
    np.testing.assert_array_equal(v.mass_matrix(), np.diag([2000.0, 500.0]))
