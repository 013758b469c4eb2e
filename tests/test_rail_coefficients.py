"""Eq. (19)'s factors on the deck terms (models/contact/rail.py), from which the steps build the
rail's acceleration per unit contact force: each factor is a product of scalars, formed once, so a
compliance row is three products of the compliance and rounds the same in every step."""
from __future__ import annotations

import numpy as np
import pytest

from trainbridge.models.contact.rail import rail_acceleration, rail_acceleration_coefficients
from trainbridge.models.jit import available

H = 0.0025  # s
CASES = [(4.0 / H**2, 2.0 / H, 115.0 / 3.6), (1.6e5, 800.0, 55.5), (3.0, -0.7, 0.0)]  # ca, cv, v


@pytest.mark.parametrize("ca, cv, v", CASES)
def test_the_factors_are_ca_then_2_v_cv_then_v_squared(ca, cv, v):
    assert rail_acceleration_coefficients(ca, cv, v) == (ca, 2.0 * v * cv, v * v)


@pytest.mark.parametrize("ca, cv, v", CASES)
def test_a_compliance_row_from_the_factors_is_eq_19_without_history_or_irregularity(ca, cv, v):
    Q = np.random.default_rng(19).normal(size=(3, 4, 4)) * np.array([1e-9, 1e-10, 1e-11])[:, None, None]
    c0, c1, c2 = rail_acceleration_coefficients(ca, cv, v)
    row = c0 * Q[0] + c1 * Q[1] + c2 * Q[2]
    scale = np.abs(c0 * Q[0]) + np.abs(c1 * Q[1]) + np.abs(c2 * Q[2])  # the rounding is relative to the terms
    np.testing.assert_array_less(np.abs(row - rail_acceleration(ca, cv, Q[0], Q[1], Q[2], 0.0, 0.0, v, 0.0)),
                                 1e-15 * scale + 1e-300)


@pytest.mark.skipif(not available(), reason="numba is not installed")
@pytest.mark.parametrize("ca, cv, v", CASES)
def test_compiled_callers_get_the_same_factors(ca, cv, v):
    from numba import njit

    @njit
    def factors(ca, cv, v):
        return rail_acceleration_coefficients(ca, cv, v)

    assert factors(ca, cv, v) == rail_acceleration_coefficients(ca, cv, v)
