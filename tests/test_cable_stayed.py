"""The parametric cable-stayed bridge (preset ``cable_stayed``): the paper's numbers rebuild the
paper's bridge, a harp and a fan variant of one small bridge, bad parameters refused by name."""
from __future__ import annotations

import re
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


# ----------------------------------------------------------------------------- a small bridge, three layouts
CONCRETE = Section(35e9, 8.0, 6.0, 20000.0)  # Pa, m^2, m^4, kg/m
TOWER = Section(35e9, 10.0, 20.0, 25000.0)
SMALL = CableStayed(spans=(60.0, 150.0, 60.0), tower_height_above=35.0, tower_height_below=15.0, stays_per_side=8,
                    deck_anchor_spacing=(6.0, 8.0), deck_anchor_offset=(10.0, 10.0), deck_side=CONCRETE,
                    deck_main=CONCRETE, tower_anchorage=TOWER, tower_free=TOWER, tower_below=TOWER,
                    cable_modulus=195e9, cable_stress=450e6, side_piers=(30.0,), deck_element_length=4.0,
                    tower_elements_below=2, tower_elements_free=4, tower_anchor_pitch=2.0)


def midspan_flexibility(bridge, x: float) -> float:
    """Deflection of the deck at ``x`` (m) under a unit vertical load there, about the dead load, m/N."""
    import scipy.sparse.linalg as spla

    p = bridge.deck_interpolation(np.array([x]))
    f = np.zeros(bridge.n + 1)  # one padding entry for restrained DOFs
    np.add.at(f, p.index[0], p.N[0])
    u = np.append(spla.spsolve(bridge.K, f[:-1]), 0.0)
    return float(p.N[0] @ u[p.index[0]])


@pytest.fixture(scope="module")
def layouts():
    """``{layout: (structure, bridge, state)}`` of the small bridge as a harp, a semi-fan and a fan."""
    out = {}
    for layout in ("harp", "semi-fan", "fan"):
        s = cable_stayed_bridge(replace(SMALL, layout=layout))
        b, state = build_bridge(s, n_modes=8)
        out[layout] = (s, b, state)
    return out


def test_harp_semi_fan_and_fan_stand_in_tension_with_their_stays_where_the_layout_puts_them(layouts):
    for layout, (s, b, state) in layouts.items():
        assert int((s.cable_no > 0).sum()) == 32 and sorted(s.cable_no[s.cable_no > 0]) == list(range(1, 33))
        assert state.residual <= 1e-7
        tension = np.array(list(state.cable_tension(s).values()))
        assert tension.min() > 0, layout
        # the deck hangs level within a few mm of 150 m (the pretension fit's target)
        deck = np.unique(s.conn[s.deck_elements].ravel())
        assert np.abs(state.displacement[3 * deck + 1]).max() < 0.01
        f = b.frequencies_hz
        assert np.all(f > 0.1) and np.all(np.diff(f) >= 0) and f[0] < 2.0, layout
        tops = s.coords[s.conn[s.cable_elements, 1], 1]  # tower anchor heights over the deck, m
        if layout == "fan":
            np.testing.assert_allclose(tops, 35.0)
        elif layout == "semi-fan":
            np.testing.assert_allclose(np.unique(tops), 35.0 - 2.0 * np.arange(8)[::-1])
    # a harp's main-span stays are parallel: one slope for the eight of each tower
    s = layouts["harp"][0]
    e = s.cable_elements[8:16]
    d = s.coords[s.conn[e, 1]] - s.coords[s.conn[e, 0]]
    np.testing.assert_allclose(d[:, 1] / d[:, 0], d[0, 1] / d[0, 0], rtol=1e-12)


def test_the_harp_is_the_most_flexible_and_the_fan_the_stiffest_at_midspan(layouts):
    flex = {k: midspan_flexibility(b, 135.0) for k, (_, b, _) in layouts.items()}
    assert flex["harp"] > flex["semi-fan"] > flex["fan"] > 0


def test_stays_sized_by_stress_carry_the_deck_and_balance_the_tower():
    s = cable_stayed_bridge(replace(SMALL, layout="harp"))
    e = s.cable_elements[:16]  # the left tower: side stays 1..8 from the end, main stays 9..16 from the tower
    d = np.abs(s.coords[s.conn[e, 1]] - s.coords[s.conn[e, 0]])
    T = s.A[e] * SMALL.cable_stress  # N, at the target stress
    H, V = T * d[:, 0] / s.lengths[e], T * d[:, 1] / s.lengths[e]
    np.testing.assert_allclose(V[8:], CONCRETE.mass_per_length * 9.81 * 8.0, rtol=1e-12)  # one 8 m spacing each
    np.testing.assert_allclose(H[:8][::-1], H[8:], rtol=1e-12)  # side stay k pulls back main stay k
    np.testing.assert_allclose(s.mass_per_length[e], 7850.0 * s.A[e], rtol=1e-12)


def test_one_tower_bridge_stands_with_its_deck_fixed_to_the_tower():
    s = cable_stayed_bridge(replace(SMALL, spans=(60.0, 90.0), connections=("fixed",), layout="fan",
                                    deck_anchor_spacing=(6.0, 7.0)))
    assert s.deck_x == (0.0, 150.0) and len(s.ties) == 1 and s.ties[0].dofs == (0, 1, 2)
    m = s.section("M")  # mid main span, at the end of its element
    assert m.xi == 1.0 and s.coords[s.conn[m.element, 1], 0] == pytest.approx(105.0)
    b, state = build_bridge(s, n_modes=4)
    assert min(state.cable_tension(s).values()) > 0 and b.frequencies_hz[0] > 0.1


# ----------------------------------------------------------------------------- bad parameters
@pytest.mark.parametrize("change, parameter, expected", [
    ({"stays_per_side": 12}, "stays_per_side", "fit within a side span"),  # more stays than anchor positions
    ({"deck_anchor_offset": (10.0, 80.0)}, "deck_anchor_offset[1]", "within half the main span"),  # off the deck
    ({"tower_anchor_pitch": 5.0}, "tower_anchor_pitch", "shorter than the tower"),  # 7 pitches of 5 m > 35 m
    ({"connections": ("sliding", "sliding")}, "connections", "longitudinal restraint"),
    ({"cable_areas": (0.01,) * 16}, "cable_areas", "not both"),
    ({"side_piers": (60.0,)}, "side_piers", "within (0, 60) m"),
    ({"layout": "spiral"}, "layout", "one of"),
    ({"deck_main": Section(35e9, -8.0, 6.0, 2e4)}, "deck_main.A", "> 0"),
])
def test_bad_parameters_are_one_clear_error_naming_the_parameter(change, parameter, expected):
    with pytest.raises(ModelInputError, match=re.escape(expected)) as err:
        replace(SMALL, **change)
    assert err.value.parameter == parameter
    assert str(err.value).startswith(f"{parameter} = ")


# ----------------------------------------------------------------------------- scenario keys
def _table(keys: dict):
    from trainbridge.orchestrator.cable_stayed_schema import cable_stayed_table
    from trainbridge.orchestrator.schema import Table

    t = Table(keys, "bridge")
    out = cable_stayed_table(t)
    t.done()  # every key given was read
    return out


def test_the_keys_default_to_the_paper_bridge():
    from trainbridge.orchestrator.cable_stayed_schema import cable_stayed_spans, cable_stayed_structure

    d = _table({})
    assert d["spans"] == [160.0, 430.0, 160.0] and d["stays_per_side"] == 22 and d["layout"] == "semi-fan"
    assert d["deck_main"] == {"E": 200e9, "A": 19.56, "I": 173.876, "mass_per_length": 60000.0}
    s, a = cable_stayed_structure(d), paper_bridge()
    assert s.name == "cable_stayed"
    np.testing.assert_allclose(s.coords, a.coords, rtol=0, atol=1e-9)
    for key in ("conn", "E", "A", "I", "mass_per_length", "cable_no"):
        np.testing.assert_array_equal(getattr(s, key), getattr(a, key), err_msg=key)
    assert (s.group, s.supports, s.ties, s.sections) == (a.group, a.supports, a.ties, a.sections)
    assert cable_stayed_spans(d) == pytest.approx([80.0, 80.0, 430.0, 80.0, 80.0])


#: The small harp in scenario keys (the bridge of ``data/cable_stayed_study.toml``).
HARP_KEYS = {
    "spans": [60.0, 150.0, 60.0], "tower_height_above": 35.0, "tower_height_below": 15.0, "stays_per_side": 8,
    "layout": "harp", "deck_anchor_spacing": [6.0, 8.0], "deck_anchor_offset": [10.0, 10.0],
    "cable_modulus": 1.95e11, "cable_stress": 4.5e8, "side_piers": [30.0], "connections": ["hinge", "sliding"],
    "deck_element_length": 8.0, "tower_elements_below": 2, "tower_elements_free": 2,
    "deck_side": {"E": 3.5e10, "A": 8.0, "I": 6.0, "mass_per_length": 20000.0},
    "deck_main": {"E": 3.5e10, "A": 8.0, "I": 6.0, "mass_per_length": 20000.0},
    "tower_anchorage": {"E": 3.5e10, "A": 10.0, "I": 20.0, "mass_per_length": 25000.0},
    "tower_free": {"E": 3.5e10, "A": 10.0, "I": 20.0, "mass_per_length": 25000.0},
    "tower_below": {"E": 3.5e10, "A": 12.0, "I": 30.0, "mass_per_length": 30000.0},
}


def test_the_keys_of_a_harp_build_it():
    from trainbridge.orchestrator.cable_stayed_schema import cable_stayed_structure

    s = cable_stayed_structure(_table(HARP_KEYS))
    assert int((s.cable_no > 0).sum()) == 32 and s.deck_x == (0.0, 270.0)
    # the paper's names label the sections this layout has
    assert [m.name for m in s.sections] == ["G", "H", "B", "S", "M", "R", "S_tower"]


@pytest.mark.parametrize("keys, path", [
    ({"layout": "harp", "tower_anchor_pitch": 3.0}, "bridge.tower_anchor_pitch"),  # a semi-fan's key only
    ({"stays_per_side": 10}, "bridge.cable_areas"),  # the paper's 44 areas do not fit 20 stays
    ({"deck_main": {"E": "steel"}}, "bridge.deck_main.E"),
    ({"deck_main": {"G": 8e10}}, "bridge.deck_main.G"),  # no such key
    ({"connections": ["hinge"]}, "bridge.connections"),  # two towers, two connections
    ({"connections": [["hinge"], "sliding"]}, "bridge.connections[0]"),
    ({"tower_anchor_pitch": 5.0}, "bridge.tower_anchor_pitch"),  # the model's check, by key: 21 x 5 m > 100 m
    ({"spans": [160.0, 430.0], "connections": ["sliding"]}, "bridge.connections"),
    ({"cable_stress": 4e8, "cable_areas": [0.02] * 44}, "bridge.cable_areas"),
])
def test_bad_keys_are_one_scenario_error_naming_the_key(keys, path):
    from trainbridge.orchestrator.errors import ScenarioError

    with pytest.raises(ScenarioError) as err:
        _table(keys)
    assert err.value.path == path


# ----------------------------------------------------------------------------- the preset in scenarios
def test_preset_cable_stayed_alone_is_the_paper_bridge_and_round_trips():
    from trainbridge.orchestrator import factory
    from trainbridge.orchestrator.scenario import validate
    from trainbridge.orchestrator.spec import Scenario

    d = validate({"bridge": {"preset": "cable_stayed"}})
    s = Scenario.of(d)
    assert s.as_dict() == d and list(s.as_dict()["bridge"]) == list(d["bridge"])
    built, a = factory.make_structure(s.bridge), paper_bridge()
    np.testing.assert_allclose(built.coords, a.coords, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(built.A, a.A)
    assert (built.group, built.supports, built.ties, built.sections) == (a.group, a.supports, a.ties, a.sections)
    assert factory.bridge_spans(s.bridge) == pytest.approx([80.0, 80.0, 430.0, 80.0, 80.0])


def test_a_beam_key_is_refused_with_preset_cable_stayed():
    from trainbridge.orchestrator.errors import ScenarioError
    from trainbridge.orchestrator.scenario import validate

    with pytest.raises(ScenarioError) as err:
        validate({"bridge": {"preset": "cable_stayed", "elements": 20}})
    assert err.value.path == "bridge.elements"


@pytest.mark.parametrize("layout", ["harp", "fan"])
def test_quick_study_of_a_harp_and_a_fan_end_to_end(layout, tmp_path):
    """One bridge, its stays as a harp and as a fan: the quick study runs end to end for both."""
    import csv
    from pathlib import Path

    from trainbridge.orchestrator.cli import main

    text = (Path(__file__).parent / "data" / "cable_stayed_study.toml").read_text()
    scenario = tmp_path / f"{layout}.toml"
    scenario.write_text(text.replace('layout = "harp"', f'layout = "{layout}"'))
    out = tmp_path / "study"
    assert main(["study", str(scenario), "--quick", "--out", str(out)]) == 0
    with open(out / "impact_factors.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {float(r["speed_kmh"]) for r in rows} == {80.0, 160.0}
    by = {(float(r["speed_kmh"]), r["response"]): r for r in rows}
    for v in (80.0, 160.0):
        assert float(by[(v, "deflection:M")]["R_s"]) > 0.0  # the train deflects mid main span
        assert np.isfinite(float(by[(v, "tension:cable1")]["I"]))
    assert (out / "report.html").is_file()
