"""The bridge presets (presets/cable_stayed, presets/cable_stayed_geometry, presets/paper) without
a dead-load solve: a small two-tower bridge whose anchors, nodes, members, supports and sections
are worked out here from the module docstring, the paper's bridge built by both builders, the
paper's tables by their stated rules, and each refusal in full.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest

from trainbridge.models.checks import ModelInputError
from trainbridge.models.presets import paper
from trainbridge.models.presets.cable_stayed import (
    PAPER_CABLE_STAYED,
    CableStayed,
    Section,
    cable_properties,
    cable_stayed_bridge,
)
from trainbridge.models.presets.cable_stayed_geometry import support_labels, support_x

DECK = Section(35e9, 8.0, 6.0, 20000.0)  # Pa, m^2, m^4, kg/m
MAIN = Section(200e9, 1.0, 2.0, 9000.0)
BELOW, FREE, ANCHOR = Section(35e9, 12.0, 30.0, 3e4), Section(35e9, 10.0, 20.0, 2.5e4), Section(35e9, 9.0, 15.0, 2e4)
AREAS = (0.011, 0.012, 0.013, 0.014, 0.015, 0.016)
#: Two towers at 60 and 210 m, three stays a side, piers 30 m from each deck end.
SMALL = CableStayed(spans=(60.0, 150.0, 60.0), tower_height_above=35.0, tower_height_below=15.0, stays_per_side=3,
                    deck_anchor_spacing=(6.0, 8.0), deck_anchor_offset=(10.0, 10.0), deck_side=DECK, deck_main=MAIN,
                    tower_anchorage=ANCHOR, tower_free=FREE, tower_below=BELOW, cable_modulus=195e9,
                    cable_areas=AREAS, side_piers=(30.0,), deck_element_length=4.0, tower_elements_below=2,
                    tower_elements_free=2, tower_anchor_pitch=2.0, name="small")
#: Deck anchors (m) by cable number, and each one's anchor level (0 lowest) and tower.
ANCHORS_X = [38.0, 44.0, 50.0, 70.0, 78.0, 86.0, 184.0, 192.0, 200.0, 220.0, 226.0, 232.0]
LEVEL = [2, 1, 0, 0, 1, 2, 2, 1, 0, 0, 1, 2]
TOWER = [0] * 6 + [1] * 6


def deck_nodes() -> np.ndarray:
    """Key points (ends, piers, towers, midspan, anchors), each interval cut into equal elements
    of at most 4 m."""
    keys = sorted({0.0, 270.0, 30.0, 240.0, 60.0, 210.0, 135.0, *ANCHORS_X})
    xs = [0.0]
    for a, b in itertools.pairwise(keys):
        n = math.ceil((b - a) / 4.0 - 1e-9)
        xs += list(np.linspace(a, b, n + 1)[1:])
    return np.array(xs)


@pytest.fixture(scope="module")
def small():
    return cable_stayed_bridge(SMALL)


def test_the_deck_is_meshed_between_its_key_points(small):
    xs = deck_nodes()
    nd = len(xs)
    np.testing.assert_allclose(small.coords[:nd, 0], xs, atol=1e-9)
    assert not small.coords[:nd, 1].any() and small.deck_x == (0.0, 270.0)
    assert small.deck_elements.tolist() == list(range(nd - 1))
    groups = small.group[:nd - 1]
    left = xs[:-1]
    assert all(g == ("deck_main" if 60.0 - 1e-9 <= x < 210.0 - 1e-9 else "deck_side") for g, x in zip(groups, left))
    assert small.E[0] == DECK.E and small.E[nd // 2] == MAIN.E and small.I[nd // 2] == MAIN.I
    assert small.A[nd // 2] == MAIN.A and small.mass_per_length[nd // 2] == MAIN.mass_per_length
    assert support_x(SMALL) == (0.0, 30.0, 60.0, 210.0, 240.0, 270.0)
    assert support_labels(SMALL) == ("A", "B", "C", "D", "E", "F")


def test_the_towers_stand_on_fixed_bases_with_their_three_zones(small):
    nd = len(deck_nodes())
    ys = [-15.0, -7.5, 0.0, 15.5, 31.0, 33.0, 35.0]  # under the deck, free to the lowest level, the levels
    for t, (x, label) in enumerate(((60.0, "C"), (210.0, "D"))):
        ids = np.arange(nd + 7 * t, nd + 7 * (t + 1))
        np.testing.assert_allclose(small.coords[ids], np.column_stack([np.full(7, x), ys]), atol=1e-12)
        e0 = nd - 1 + 6 * t
        assert small.conn[e0:e0 + 6].tolist() == [[int(a), int(b)] for a, b in itertools.pairwise(ids)]
        assert small.group[e0:e0 + 6] == (f"tower_below_deck_{label}",) * 2 + (f"tower_below_anchors_{label}",) * 2 \
            + (f"tower_anchorage_{label}",) * 2
        assert small.I[e0:e0 + 6].tolist() == [BELOW.I] * 2 + [FREE.I] * 2 + [ANCHOR.I] * 2
        assert small.mass_per_length[e0 + 5] == ANCHOR.mass_per_length and small.A[e0 + 2] == FREE.A


def test_the_stays_are_numbered_from_the_left_and_mirrored_at_the_right_tower(small):
    nd = len(deck_nodes())
    e = small.cable_elements
    assert small.cable_no[e].tolist() == list(range(1, 13)) and e.tolist() == list(range(nd - 1 + 12, nd - 1 + 24))
    np.testing.assert_allclose(small.coords[small.conn[e, 0]], np.column_stack([ANCHORS_X, np.zeros(12)]), atol=1e-9)
    levels = np.array([31.0, 33.0, 35.0])  # a semi-fan: 2 m apart, the highest at the top
    tops = small.coords[small.conn[e, 1]]
    np.testing.assert_allclose(tops[:, 1], levels[LEVEL], atol=1e-12)
    np.testing.assert_allclose(tops[:, 0], np.where(np.array(TOWER) == 0, 60.0, 210.0))
    np.testing.assert_allclose(small.A[e], list(AREAS) + list(AREAS[::-1]), rtol=0)
    np.testing.assert_allclose(small.mass_per_length[e], 7850.0 * small.A[e], rtol=1e-15)
    assert np.all(small.E[e] == 195e9) and not small.I[e].any() and {small.group[k] for k in e} == {"cable"}
    assert all(small.kind[k] == "cable" for k in e) and small.kind[0] == "beam"


def test_the_deck_rests_on_bearings_and_is_tied_to_the_towers(small):
    xs = deck_nodes()
    nd = len(xs)
    node = {x: int(np.argmin(np.abs(xs - x))) for x in (0.0, 30.0, 60.0, 210.0, 240.0, 270.0)}
    assert small.supports[:2] == (type(small.supports[0])(nd, (True, True, True)),
                                  type(small.supports[0])(nd + 7, (True, True, True)))
    assert [(p.node, p.fixed) for p in small.supports[2:]] == [(node[x], (False, True, False))
                                                             for x in (0.0, 30.0, 240.0, 270.0)]
    assert [(t.master, t.slave, t.dofs) for t in small.ties] == [(nd + 2, node[60.0], (0, 1)),
                                                                 (nd + 9, node[210.0], (1,))]
    fixed = cable_stayed_bridge(replace(SMALL, connections=("fixed", "hinge")))
    assert [t.dofs for t in fixed.ties] == [(0, 1, 2), (0, 1)]


def test_the_monitored_sections_and_their_new_names(small):
    xs = deck_nodes()
    nd = len(xs)

    def at(x):
        k = int(np.searchsorted(xs, x - 1e-6))
        if abs(xs[k] - x) <= 1e-6:
            return k - 1, 1.0
        return k - 1, (x - xs[k - 1]) / (xs[k] - xs[k - 1])

    want = [("side_mid_1", *at(15.0)), ("pier_1", *at(30.0)), ("side_mid_2", *at(45.0)), ("tower_deck", *at(60.0)),
            ("M", *at(135.0)), ("tower_base", nd - 1, 0.0), ("tower_below_deck", nd, 1.0)]
    got = [(m.name, m.element, m.xi) for m in small.sections]
    assert [g[:2] for g in got] == [w[:2] for w in want]
    np.testing.assert_allclose([g[2] for g in got], [w[2] for w in want], atol=1e-12)
    renamed = cable_stayed_bridge(replace(SMALL, section_names=(("M", "mid"), ("pier_1", "H"))))
    assert [m.name for m in renamed.sections] == ["side_mid_1", "H", "side_mid_2", "tower_deck", "mid",
                                                  "tower_base", "tower_below_deck"]
    assert renamed.name == "small"


def test_fan_and_harp_anchor_the_stays_at_the_top_or_in_parallel():
    fan = cable_stayed_bridge(replace(SMALL, layout="fan"))
    e = fan.cable_elements
    np.testing.assert_allclose(fan.coords[fan.conn[e, 1], 1], 35.0)
    harp = cable_stayed_bridge(replace(SMALL, layout="harp"))
    e = harp.cable_elements
    d = harp.coords[harp.conn[e, 1]] - harp.coords[harp.conn[e, 0]]
    np.testing.assert_allclose(d[3:6, 1] / d[3:6, 0], -35.0 / 26.0, rtol=1e-12)  # towards the tower, the outermost at the top
    one = cable_stayed_bridge(replace(SMALL, spans=(60.0, 90.0), connections=("fixed",)))
    assert one.deck_x == (0.0, 150.0) and int((one.cable_no > 0).sum()) == 6
    assert [m.name for m in one.sections][-3:] == ["M", "tower_base", "tower_below_deck"]


def test_stays_given_their_masses_or_sized_by_stress():
    masses = (80.0, 81.0, 82.0, 83.0, 84.0, 85.0)
    A, m = cable_properties(replace(SMALL, cable_masses=masses))
    assert A.tolist() == list(AREAS) and m.tolist() == list(masses)
    sized = replace(SMALL, cable_areas=None, cable_stress=4.5e8)
    A, m = cable_properties(sized)
    s = cable_stayed_bridge(sized)
    e = s.cable_elements[3:6]  # main-span stays of the left tower: each carries one 8 m spacing
    d = np.abs(s.coords[s.conn[e, 1]] - s.coords[s.conn[e, 0]])
    V = s.A[e] * 4.5e8 * d[:, 1] / s.lengths[e]
    np.testing.assert_allclose(V, MAIN.mass_per_length * 9.81 * 8.0, rtol=1e-12)
    np.testing.assert_allclose(m, 7850.0 * A, rtol=1e-15)
    # a side anchor that would sit on the pier (30 m from the tower) is skipped: 18, 24, 36 m;
    # each side stay still pulls back its main-span partner at the tower
    skip = replace(sized, deck_anchor_offset=(18.0, 10.0))
    s = cable_stayed_bridge(skip)
    e = s.cable_elements[:6]
    d = np.abs(s.coords[s.conn[e, 1]] - s.coords[s.conn[e, 0]])
    np.testing.assert_allclose(d[:3, 0], [36.0, 24.0, 18.0])
    H = s.A[e] * 4.5e8 * d[:, 0] / s.lengths[e]
    np.testing.assert_allclose(H[:3][::-1], H[3:], rtol=1e-12)


def refusal(**change) -> tuple[str, str]:
    with pytest.raises(ModelInputError) as err:
        replace(SMALL, **change)
    return err.value.parameter, str(err.value)


@pytest.mark.parametrize("change, parameter, text", [
    ({"spans": (60.0,)}, "spans", "spans = (60.0,): expected (side, main) or (side, main, side), m"),
    ({"spans": "60"}, "spans", "spans = '60': expected (side, main) or (side, main, side), m"),
    ({"spans": (60.0, -1.0, 60.0)}, "spans[1]", "spans[1] = -1.0: expected a finite number > 0"),
    ({"tower_height_above": True}, "tower_height_above", "tower_height_above = True: expected a finite number > 0"),
    ({"cable_density": math.inf}, "cable_density", "cable_density = inf: expected a finite number > 0"),
    ({"stays_per_side": 0}, "stays_per_side", "stays_per_side = 0: expected an integer >= 1"),
    ({"stays_per_side": 2.0}, "stays_per_side", "stays_per_side = 2.0: expected an integer >= 1"),
    ({"tower_elements_free": False}, "tower_elements_free", "tower_elements_free = False: expected an integer >= 1"),
    ({"tower_elements_below": 0}, "tower_elements_below", "tower_elements_below = 0: expected an integer >= 1"),
    ({"deck_anchor_spacing": (6.0,)}, "deck_anchor_spacing",
     "deck_anchor_spacing = (6.0,): expected a sequence of 2 numbers"),
    ({"deck_anchor_offset": (10.0, 0.0)}, "deck_anchor_offset[1]",
     "deck_anchor_offset[1] = 0.0: expected a finite number > 0"),
    ({"layout": "spiral"}, "layout", "layout = 'spiral': expected one of ['fan', 'semi-fan', 'harp']"),
    ({"tower_free": (1, 2, 3, 4)}, "tower_free",
     "tower_free = (1, 2, 3, 4): expected a Section (E Pa, A m^2, I m^4, mass_per_length kg/m)"),
    ({"deck_side": Section(1.0, 1.0, 0.0, 1.0)}, "deck_side.I", "deck_side.I = 0.0: expected a finite number > 0"),
    ({"cable_stress": 4e8}, "cable_areas",
     f"cable_areas = {AREAS!r}: expected either cable_areas or cable_stress (not both, not neither)"),
    ({"cable_areas": None}, "cable_areas",
     "cable_areas = None: expected either cable_areas or cable_stress (not both, not neither)"),
    ({"cable_areas": (0.01,) * 5}, "cable_areas", f"cable_areas = {(0.01,) * 5!r}: expected a sequence of 6 numbers"),
    ({"cable_areas": None, "cable_stress": -1.0}, "cable_stress", "cable_stress = -1.0: expected a finite number > 0"),
    ({"cable_areas": None, "cable_stress": 4e8, "cable_masses": (1.0,) * 6}, "cable_masses",
     f"cable_masses = {(1.0,) * 6!r}: expected cable masses only with cable_areas"),
    ({"cable_masses": (1.0,) * 4}, "cable_masses", f"cable_masses = {(1.0,) * 4!r}: expected a sequence of 6 numbers"),
    ({"side_piers": (30.0, 20.0)}, "side_piers",
     "side_piers = (30.0, 20.0): expected distances from the deck end ascending within (0, 60) m"),
    ({"side_piers": (60.0,)}, "side_piers", ("side_piers = (60.0,): expected distances from the deck end ascending "
                                            "within (0, 60) m")),
    ({"connections": ("hinge",)}, "connections", "connections = ('hinge',): expected one connection per tower (2)"),
    ({"connections": ("hinge", "glued")}, "connections[1]",
     "connections[1] = 'glued': expected one of ['hinge', 'sliding', 'fixed']"),
    ({"connections": ("sliding", "sliding")}, "connections", ("connections = ('sliding', 'sliding'): expected at least "
                                                             "one 'hinge' or 'fixed' (the deck needs a longitudinal restraint)")),
    ({"tower_anchor_pitch": 17.5}, "tower_anchor_pitch", ("tower_anchor_pitch = 17.5: expected an anchor zone "
                                                         "(2 pitches) shorter than the tower over the deck (tower_height_above = 35 m)")),
    ({"deck_anchor_offset": (60.0, 10.0)}, "deck_anchor_offset[0]", ("deck_anchor_offset[0] = 60.0: expected a first "
                                                                    "side-span anchor within a side span (60 m from the tower)")),
    ({"deck_anchor_offset": (10.0, 75.0)}, "deck_anchor_offset[1]", ("deck_anchor_offset[1] = 75.0: expected a first "
                                                                    "main-span anchor within half the main span (75 m from the tower)")),
    ({"stays_per_side": 10, "cable_areas": (0.01,) * 20}, "stays_per_side",
     ("stays_per_side = 10: expected stays whose side-span anchors (offset 10 m, spacing 6 m) fit within a side span "
     "(60 m from the tower)")),
    ({"section_names": (("Q", "x"),)}, "section_names", ("section_names = 'Q': expected a monitored section of this "
                                                        "bridge (['side_mid_1', 'pier_1', 'side_mid_2', 'tower_deck', "
                                                        "'M', 'tower_base', 'tower_below_deck'])")),
    ({"section_names": (("M", ""),)}, "section_names.M", "section_names.M = '': expected a non-empty name"),
    ({"deck_anchor_offset": (10.0,)}, "deck_anchor_offset", "deck_anchor_offset = (10.0,): expected a sequence of 2 numbers"),
    ({"side_piers": "30"}, "side_piers", "side_piers = '30': expected a sequence of numbers"),
    ({"spans": (60.0, 150.0, 40.0), "side_piers": (45.0,)}, "side_piers",
     "side_piers = (45.0,): expected distances from the deck end ascending within (0, 40) m"),  # the shorter side
    ({"spans": (50.0, 150.0, 60.0), "deck_anchor_offset": (55.0, 10.0)}, "deck_anchor_offset[0]",
     "deck_anchor_offset[0] = 55.0: expected a first side-span anchor within a side span (50 m from the tower)"),
    ({"spans": (60.0, 90.0), "connections": ("hinge",), "deck_anchor_offset": (10.0, 95.0)}, "deck_anchor_offset[1]",
     "deck_anchor_offset[1] = 95.0: expected a first main-span anchor within the main span (90 m from the tower)"),
])
def test_bad_parameters_are_refused_in_full(change, parameter, text):
    assert refusal(**change) == (parameter, text)


def test_the_smallest_counts_and_the_longest_pitch_that_fit_are_taken():
    s = cable_stayed_bridge(replace(SMALL, tower_elements_below=1, tower_elements_free=1, tower_anchor_pitch=10.0))
    tops = s.coords[s.conn[s.cable_elements, 1], 1]
    np.testing.assert_allclose(np.unique(tops), [15.0, 25.0, 35.0])  # two pitches of 10 m under 35 m
    nd = len(deck_nodes())
    np.testing.assert_allclose(s.coords[nd:nd + 5, 1], [-15.0, 0.0, 15.0, 25.0, 35.0])


def test_one_tower_reaches_to_the_deck_end_and_skips_anchors_on_a_pier():
    # one tower: the main span is all its reach; a main anchor at 88 m of a 90 m span fits
    one = replace(SMALL, spans=(60.0, 90.0), connections=("hinge",), deck_anchor_offset=(10.0, 72.0))
    assert int((cable_stayed_bridge(one).cable_no > 0).sum()) == 6
    assert refusal(spans=(60.0, 90.0), connections=("hinge",), deck_anchor_offset=(10.0, 90.0))[0] == (
        "deck_anchor_offset[1]")
    # a side anchor 30 m from the tower would sit on the pier: skipped, the next one taken
    onpier = cable_stayed_bridge(replace(SMALL, deck_anchor_offset=(18.0, 10.0)))
    xs = onpier.coords[onpier.conn[onpier.cable_elements[:3], 0], 0]
    np.testing.assert_allclose(xs, [24.0, 36.0, 42.0])


def test_the_paper_bridge_is_the_parametric_bridge_of_its_numbers():
    a, b = paper_bridge_pair()
    np.testing.assert_allclose(b.coords, a.coords, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(b.conn, a.conn)
    for key in ("E", "A", "I", "mass_per_length", "cable_no", "deck_elements"):
        np.testing.assert_array_equal(getattr(b, key), getattr(a, key), err_msg=key)
    assert (b.kind, b.group, b.supports, b.ties, b.sections) == (a.kind, a.group, a.supports, a.ties, a.sections)
    assert a.name == b.name == "paper" and a.cable_no.dtype.kind == "i"
    assert [m.name for m in a.sections] == ["G", "H", "B", "S", "M", "R", "S_tower"]


def paper_bridge_pair():
    return paper.paper_bridge(), cable_stayed_bridge(PAPER_CABLE_STAYED)


def test_the_paper_tables_by_their_rules():
    for j in (1, 7, 22, 23, 44):
        assert paper.cable_section(j) == paper.cable_section(89 - j)  # cable j mirrors 89 - j
    A, m = paper.cable_section(1)
    first = next(g for g in paper.CABLE_GROUPS if g[0] <= 1 <= g[1])
    assert (A, m) == (first[2], first[3] * 1000.0)  # t/m to kg/m
    for bad in (0, 89):
        with pytest.raises(ValueError) as err:
            paper.cable_section(bad)
        assert str(err.value) == f"cable number must be in 1..88, got {bad!r}"
    a1, b1 = paper.table3_rayleigh("carriage", 1)
    assert (a1, b1) == paper.TABLE3_VEHICLE_RAYLEIGH["carriage"]
    assert paper.table3_rayleigh("carriage", 2) == (0.5 * a1, 0.5 * b1)
    assert paper.table3_rayleigh("locomotive", 3) == (0.0, 0.0)
    with pytest.raises(ValueError) as err:
        paper.table3_rayleigh("tender")
    assert str(err.value) == "kind = 'tender': expected one of ['carriage', 'locomotive']"
    for bad in (4, True):
        with pytest.raises(ValueError) as err:
            paper.table3_rayleigh("carriage", bad)
        assert str(err.value) == f"damping_case = {bad!r}: expected 1 (Table 3), 2 (half) or 3 (zero)"
    loco = paper.locomotive(2, g=9.5)
    assert loco["name"] == "locomotive" and loco["g"] == 9.5
    assert (loco["rayleigh_alpha"], loco["rayleigh_beta"]) == paper.table3_rayleigh("locomotive", 2)
    assert {k: loco[k] for k in paper.TABLE2_LOCOMOTIVE} == dict(paper.TABLE2_LOCOMOTIVE)
    car = paper.carriage()
    assert car["name"] == "carriage" and car["g"] == 9.81 and car["rayleigh_beta"] == b1
    assert paper.paper_damping(2).rayleigh == (0.0020, 0.0100)
    assert paper.paper_damping(3).rayleigh == (0.0, 0.0)
    with pytest.raises(ValueError) as err:
        paper.paper_damping(0)
    assert str(err.value) == "damping_case must be 1, 2 or 3, got 0"
    with pytest.raises(ModelInputError) as err:
        paper.carriage(g=0.0)
    assert str(err.value) == "g = 0.0: expected a number > 0"
    assert paper.table3_rayleigh("carriage") == (a1, b1)  # case 1 unless asked
    assert paper.locomotive() == paper.locomotive(1) and paper.carriage() == paper.carriage(1, 9.81)
