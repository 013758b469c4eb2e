"""The parametric cable-stayed bridge (preset ``cable_stayed``): the paper's numbers rebuild the
paper's bridge, a harp and a fan variant of one small bridge, bad parameters refused by name."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from trainbridge.models.bridge.linear import build_bridge
from trainbridge.models.checks import ModelInputError
from trainbridge.models.presets.cable_stayed import (
    PAPER_CABLE_STAYED,
    CableStayed,
    Section,
    cable_stayed_bridge,
)
from trainbridge.models.presets.paper import paper_bridge, paper_damping

N_MODES = 20


@pytest.fixture(scope="module")
def paper_pair():
    """``(structure, bridge, state)`` of ``paper_bridge()`` and of ``cable_stayed_bridge(PAPER_CABLE_STAYED)``."""
    out = []
    for s in (paper_bridge(), cable_stayed_bridge(PAPER_CABLE_STAYED)):
        b, state = build_bridge(s, paper_damping(1), n_modes=N_MODES)
        out.append((s, b, state))
    return out


def test_the_paper_numbers_build_the_paper_structure_member_by_member(paper_pair):
    (a, _, _), (b, _, _) = paper_pair
    assert b.name == a.name == "paper"
    np.testing.assert_allclose(b.coords, a.coords, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(b.conn, a.conn)
    for key in ("E", "A", "I", "mass_per_length", "cable_no", "deck_elements"):
        np.testing.assert_array_equal(getattr(b, key), getattr(a, key), err_msg=key)
    assert b.kind == a.kind and b.group == a.group
    assert b.supports == a.supports and b.ties == a.ties
    assert b.sections == a.sections
    assert [m.name for m in b.sections] == ["G", "H", "B", "S", "M", "R", "S_tower"]


def test_the_paper_numbers_give_the_paper_frequencies_and_tensions(paper_pair):
    (sa, ba, da), (sb, bb, db) = paper_pair
    assert len(ba.frequencies_hz) == len(bb.frequencies_hz) == N_MODES
    np.testing.assert_allclose(bb.frequencies_hz, ba.frequencies_hz, rtol=1e-6)
    ta, tb = da.cable_tension(sa), db.cable_tension(sb)
    assert list(ta) == list(tb) == list(range(1, 89))
    np.testing.assert_allclose(list(tb.values()), list(ta.values()), rtol=1e-6)
