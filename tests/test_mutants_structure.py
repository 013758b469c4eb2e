"""The model data of a planar bridge (bridge/structure): each refusal of inconsistent data in
full, and the derived geometry (lengths, cables by number, the deck's extent, positions on the
deck, sections) on a frame small enough to work out by hand.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from trainbridge.models.bridge.structure import MonitorPoint, Structure, Support


def frame(**changes) -> Structure:
    """A deck of three beams 0-4-10-12 m (nodes 0..3), a post at node 4 (4, 5) m above node 1,
    and two stays: number 2 from node 4 to node 3, number 1 from node 4 to node 0."""
    coords = np.array([[0.0, 0.0], [4.0, 0.0], [10.0, 0.0], [12.0, 0.0], [4.0, 5.0]])
    conn = np.array([[0, 1], [1, 2], [2, 3], [1, 4], [4, 3], [4, 0]])
    data = {
        "name": "frame", "coords": coords, "conn": conn, "kind": ("beam",) * 4 + ("cable",) * 2,
        "E": np.full(6, 2e11), "A": np.full(6, 0.01), "I": np.array([1e-4] * 4 + [0.0, 0.0]),
        "mass_per_length": np.full(6, 100.0), "group": ("deck",) * 3 + ("tower", "cable", "cable"),
        "cable_no": np.array([0, 0, 0, 0, 2, 1]), "supports": (Support(0, (True, True, True)),),
        "deck_elements": np.arange(3),
        "sections": (MonitorPoint("mid", 1, 0.5), MonitorPoint("end", 2, 1.0)),
    }
    return Structure(**{**data, **changes})


def refusal(**changes) -> str:
    with pytest.raises(ValueError) as err:
        frame(**changes)
    return str(err.value)


def test_arrays_of_the_wrong_length_are_refused_by_name():
    for name in ("E", "A", "I", "mass_per_length", "cable_no"):
        assert refusal(**{name: np.ones(5)}) == f"Structure.{name} has 5 entries, expected one per element (6)"
    assert refusal(kind=("beam",) * 5) == "Structure.kind and Structure.group need one entry per element"
    assert refusal(group=("deck",) * 7) == "Structure.kind and Structure.group need one entry per element"


def test_unknown_kinds_missing_nodes_and_zero_lengths_are_refused():
    assert refusal(kind=("beam",) * 4 + ("rope", "cable")) == "unknown element kind 'rope', expected 'beam' or 'cable'"
    bad = np.array([[0, 1], [1, 2], [2, 3], [1, 4], [4, 3], [4, 5]])
    assert refusal(conn=bad) == "element connectivity refers to a node that does not exist"
    assert refusal(conn=np.where(bad == 5, -1, bad)) == "element connectivity refers to a node that does not exist"
    same = np.array([[0, 1], [1, 2], [2, 3], [1, 4], [4, 3], [3, 3]])
    assert refusal(conn=same) == "element 5 has zero length (nodes [3, 3])"


@pytest.mark.parametrize("name", ["E", "A", "mass_per_length"])
def test_moduli_areas_and_masses_must_be_finite_and_positive(name):
    values = np.full(6, 5.0)
    values[2] = -1.0
    assert refusal(**{name: values}) == f"Structure.{name} must be finite and positive, got -1.0"
    values[2] = np.inf
    assert refusal(**{name: values}).startswith(f"Structure.{name} must be finite and positive")
    values[2] = 0.0
    if name == "mass_per_length":  # a massless member is allowed
        assert frame(**{name: values}).mass_per_length[2] == 0.0
    else:
        assert refusal(**{name: values}) == f"Structure.{name} must be finite and positive, got 0.0"


def test_every_beam_needs_a_second_moment_but_a_cable_none():
    assert refusal(I=np.array([1e-4, 0.0, 1e-4, 1e-4, 0.0, 0.0])) == "every beam needs a positive second moment of area I"
    assert frame().I[4] == 0.0


def test_the_derived_geometry_of_the_frame():
    s = frame()
    assert (s.n_nodes, s.n_dofs, s.n_elements) == (5, 15, 6)
    np.testing.assert_allclose(s.lengths, [4.0, 6.0, 2.0, 5.0, np.hypot(8.0, 5.0), np.hypot(4.0, 5.0)], rtol=1e-15)
    assert s.is_cable.tolist() == [False] * 4 + [True] * 2
    assert s.cable_elements.tolist() == [5, 4]  # by number: 1, then 2
    assert s.deck_x == (0.0, 12.0)
    assert s.element_dofs(4).tolist() == [12, 13, 14, 9, 10, 11]
    assert s.cable_element(2) == 4 and s.cable_element(1) == 5
    with pytest.raises(ValueError) as err:
        s.cable_element(3)
    assert str(err.value) == "cable 3 does not exist, expected 1..2"
    assert s.section("end") == MonitorPoint("end", 2, 1.0)
    with pytest.raises(KeyError) as err:
        s.section("G")
    assert err.value.args[0] == "no section named 'G'; known: ['mid', 'end']"


@pytest.mark.parametrize("x, element, xi", [(0.0, 0, 0.0), (2.0, 0, 0.5), (4.0, 0, 1.0), (4.0 + 1e-12, 0, 1.0),
                                            (4.5, 1, 0.5 / 6.0), (7.0, 1, 0.5), (10.0, 1, 1.0), (11.5, 2, 0.75), (12.0, 2, 1.0),
                                            (12.0 + 5e-10, 2, 1.0), (-5e-10, 0, 0.0)])
def test_a_position_on_the_deck_is_an_element_and_a_fraction_of_it(x, element, xi):
    e, f = frame().locate_on_deck(x)
    assert e == element and f == pytest.approx(xi, abs=1e-9)
    if xi in (0.0, 1.0):  # clamped to the element, exactly
        assert f == xi


@pytest.mark.parametrize("x", [-2e-9, 12.0 + 2e-9, 30.0])
def test_a_position_off_the_deck_is_refused(x):
    with pytest.raises(ValueError) as err:
        frame().locate_on_deck(x)
    assert str(err.value) == f"x = {x!r} m is off the deck, expected 0.0 <= x <= 12.0"


def test_a_structure_without_a_deck_says_so():
    s = replace(frame(), deck_elements=np.zeros(0, dtype=int))
    with pytest.raises(ValueError) as err:
        _ = s.deck_x
    assert str(err.value) == "structure 'frame' has no deck"
    assert Structure(name="x", coords=frame().coords, conn=frame().conn[:1], kind=("beam",), E=np.ones(1),
                     A=np.ones(1), I=np.ones(1), mass_per_length=np.ones(1), group=("deck",),
                     cable_no=np.zeros(1, dtype=int), supports=()).deck_elements.size == 0
