"""The cable-stayed bridge of Au, Wang & Cheung (2001), section 5 and Table 1 (preset ``paper``).

The paper's dimension figure (Figure 4) is not in the text. The geometry is reconstructed from the
bridge it describes (Kap Shui Mun Bridge, Hong Kong: spans 80 + 80 + 430 + 80 + 80 m, semi-fan
stays, deck hinged at one tower and sliding at the other) and from the paper's own element counts.
Every dimension that had to be chosen is a module constant below, with the reason.
Section properties, masses and moduli are Table 1 and section 5 exactly. The train (Table 2), the
Rayleigh constants (Table 3) and the published results (Tables 4 and 5) are here too.
"""
from __future__ import annotations

from types import MappingProxyType
from typing import Any

import numpy as np

from ..bridge.linear import Damping
from ..bridge.structure import MonitorPoint, Structure, Support, Tie
from ..checks import positive
from ..constants import G_DEFAULT

# --- piers and towers along the deck (m), public span arrangement of Kap Shui Mun Bridge
X_PIER_A, X_PIER_B, X_TOWER_C, X_TOWER_D, X_PIER_E, X_PIER_F = 0.0, 80.0, 160.0, 590.0, 670.0, 750.0
#: Deck elements per part (Table 1).
N_SIDE, N_MAIN = 24, 46
#: Tower height below the deck, m: navigation clearance 47 m plus deck depth puts the deck about
#: 50 m above the tower base.
TOWER_BELOW_DECK = 50.0
#: Tower height above the deck, m: the towers are about 150 m tall overall.
TOWER_ABOVE_DECK = 100.0
#: Vertical pitch of the 22 anchor levels, m (21 elements in the anchorage zone, Table 1): a
#: semi-fan keeps the anchorages close together near the tower top.
ANCHOR_PITCH = 2.5
N_ANCHOR_LEVELS = 22
#: Elements of each tower: below the deck, above the deck below the anchorages, anchorage zone.
N_TOWER_BELOW, N_TOWER_FREE, N_TOWER_ANCHOR = 3, 2, 21

E_STEEL = 200e9  # main-span deck and all cables, Pa
E_CONCRETE = 35e9  # side-span deck and towers, Pa

# Table 1: (A m^2, I m^4, mass t/m)
DECK_SIDE = (48.49, 613.138, 220.0)
DECK_MAIN = (19.56, 173.876, 60.0)
TOWER_ANCHOR = (41.90, 197.757, 111.035)
TOWER_FREE = (45.40, 288.675, 120.311)
TOWER_BELOW = (88.62, 1717.345, 234.843)
#: Table 1 cable groups: (first, last cable of the left half, A m^2, mass t/m); the right half mirrors.
CABLE_GROUPS = (
    (1, 5, 0.03195, 0.250),
    (6, 11, 0.02825, 0.222),
    (12, 14, 0.02456, 0.193),
    (15, 17, 0.02225, 0.175),
    (18, 21, 0.01763, 0.138),
    (22, 23, 0.02502, 0.196),
    (24, 27, 0.01670, 0.131),
    (28, 30, 0.01901, 0.149),
    (31, 33, 0.02363, 0.185),
    (34, 39, 0.02687, 0.211),
    (40, 44, 0.03010, 0.236),
)
#: Cables monitored in the paper (section 5).
MONITORED_CABLES = (1, 7, 22, 23, 33, 44)


def cable_section(number: int) -> tuple[float, float]:
    """Area (m^2) and mass (kg/m) of cable ``number`` (1..88) from Table 1; cable j mirrors 89 - j."""
    if not 1 <= number <= 88:
        raise ValueError(f"cable number must be in 1..88, got {number!r}")
    k = number if number <= 44 else 89 - number
    for first, last, A, m in CABLE_GROUPS:
        if first <= k <= last:
            return A, m * 1000.0
    raise AssertionError("unreachable: Table 1 covers cables 1..44")


#: One element row: (node i, node j, kind, E Pa, A m^2, I m^4, mass kg/m, group, cable number).
_Row = tuple


def _deck(xs: np.ndarray) -> list[_Row]:
    """The 94 deck beams, left to right: concrete side spans, steel main span (Table 1)."""
    rows = []
    for k in range(len(xs) - 1):
        side = xs[k] < X_TOWER_C - 1e-9 or xs[k] >= X_TOWER_D - 1e-9
        a, inertia, mass = DECK_SIDE if side else DECK_MAIN
        rows.append((k, k + 1, "beam", E_CONCRETE if side else E_STEEL, a, inertia, mass * 1000.0,
                     "deck_side" if side else "deck_main", 0))
    return rows


def _tower(ids: np.ndarray, label: str) -> list[_Row]:
    """The 26 beams of one tower, base to top: below the deck, free, anchorage zone (Table 1)."""
    rows = []
    for k in range(len(ids) - 1):
        if k < N_TOWER_BELOW:
            props, g = TOWER_BELOW, "tower_below_deck"
        elif k < N_TOWER_BELOW + N_TOWER_FREE:
            props, g = TOWER_FREE, "tower_below_anchors"
        else:
            props, g = TOWER_ANCHOR, "tower_anchorage"
        rows.append((ids[k], ids[k + 1], "beam", E_CONCRETE, props[0], props[1], props[2] * 1000.0, f"{g}_{label}", 0))
    return rows


def _cable_ends(n_deck: int, tower_nodes: dict[str, np.ndarray]) -> dict[int, tuple[int, int]]:
    """Deck node and tower anchor node of cables 1..88 (semi-fan, numbered from the left)."""
    # anchor level L (1 = lowest) of a tower is its node at index N_TOWER_BELOW + N_TOWER_FREE + L - 1
    first_anchor = N_TOWER_BELOW + N_TOWER_FREE

    def anchor(label, level):
        return int(tower_nodes[label][first_anchor + level - 1])

    iB = N_SIDE // 2
    side_nodes = [k for k in range(1, N_SIDE) if k != iB]  # 22 interior side-span nodes but pier B
    mid = N_SIDE + N_MAIN // 2
    main_nodes = [k for k in range(N_SIDE + 1, mid)]  # 22 nodes between tower C and midspan
    assert len(side_nodes) == N_ANCHOR_LEVELS and len(main_nodes) == N_ANCHOR_LEVELS
    ends = {}
    for j in range(1, 23):  # side span of C: cable 1 at the far left, top anchor
        ends[j] = (side_nodes[j - 1], anchor("C", N_ANCHOR_LEVELS + 1 - j))
    for j in range(23, 45):  # main span of C: 23 next to the tower, lowest anchor
        ends[j] = (main_nodes[j - 23], anchor("C", j - 22))
    for j in range(45, 89):  # mirror images on tower D
        dk, _ = ends[89 - j]
        level = N_ANCHOR_LEVELS + 1 - (j - 44) if j <= 66 else j - 66
        ends[j] = (n_deck - 1 - dk, anchor("D", level))
    return ends


def _supports_and_ties(n_deck: int, tower_nodes: dict[str, np.ndarray]) -> tuple[list[Support], tuple[Tie, ...]]:
    """Fixed tower bases, vertical bearings at piers A, B, E, F, the deck hinged to C, sliding at D."""
    iB = N_SIDE // 2
    deck_C, deck_D = N_SIDE, N_SIDE + N_MAIN
    tower_deck = N_TOWER_BELOW  # index of the deck-level node in each tower
    supports = [
        Support(int(tower_nodes["C"][0]), (True, True, True)),
        Support(int(tower_nodes["D"][0]), (True, True, True)),
    ]
    for k in (0, iB, n_deck - 1 - iB, n_deck - 1):  # piers A, B, E, F: vertical bearing
        supports.append(Support(k, (False, True, False)))
    ties = (
        Tie(int(tower_nodes["C"][tower_deck]), deck_C, (0, 1)),  # hinge: translations tied
        Tie(int(tower_nodes["D"][tower_deck]), deck_D, (1,)),  # sliding bearing: vertical only
    )
    return supports, ties


def _sections(xs: np.ndarray, n_deck: int) -> tuple[MonitorPoint, ...]:
    """The monitored sections G, H, B, S, M of the deck and R, S of tower C (section 5)."""
    iB, iC, mid = N_SIDE // 2, N_SIDE, N_SIDE + N_MAIN // 2
    tower_C_first = n_deck - 1
    return (
        MonitorPoint("G", int(np.argmin(np.abs(xs - 40.0))) - 1, 1.0),
        MonitorPoint("H", iB - 1, 1.0),
        MonitorPoint("B", int(np.argmin(np.abs(xs - 120.0))) - 1, 1.0),
        MonitorPoint("S", iC - 1, 1.0),
        MonitorPoint("M", mid - 1, 1.0),
        MonitorPoint("R", tower_C_first, 0.0),
        MonitorPoint("S_tower", tower_C_first + N_TOWER_BELOW - 1, 1.0),
    )


def paper_bridge() -> Structure:
    """The reconstructed Kap Shui Mun cable-stayed bridge as a planar model.

    Node layout: the 95 deck nodes first (x ascending, y = 0), then tower C (base to top), then
    tower D. Elements: 94 deck beams, 26 beams per tower, then cables 1..88 in number order.
    """
    xs = np.concatenate([
        np.linspace(X_PIER_A, X_TOWER_C, N_SIDE + 1),
        np.linspace(X_TOWER_C, X_TOWER_D, N_MAIN + 1)[1:],
        np.linspace(X_TOWER_D, X_PIER_F, N_SIDE + 1)[1:],
    ])
    n_deck = len(xs)
    y_anchor0 = TOWER_ABOVE_DECK - ANCHOR_PITCH * (N_ANCHOR_LEVELS - 1)
    ys = np.concatenate([
        np.linspace(-TOWER_BELOW_DECK, 0.0, N_TOWER_BELOW + 1),
        np.linspace(0.0, y_anchor0, N_TOWER_FREE + 1)[1:],
        np.linspace(y_anchor0, TOWER_ABOVE_DECK, N_TOWER_ANCHOR + 1)[1:],
    ])
    coords = [np.column_stack([xs, np.zeros_like(xs)])]
    rows = _deck(xs)
    tower_nodes = {}
    for k, (label, xt) in enumerate((("C", X_TOWER_C), ("D", X_TOWER_D))):
        tower_nodes[label] = np.arange(n_deck + k * len(ys), n_deck + (k + 1) * len(ys))
        coords.append(np.column_stack([np.full(len(ys), xt), ys]))
        rows += _tower(tower_nodes[label], label)
    ends = _cable_ends(n_deck, tower_nodes)
    for j in range(1, 89):
        a, mass = cable_section(j)
        rows.append((ends[j][0], ends[j][1], "cable", E_STEEL, a, 0.0, mass, "cable", j))
    supports, ties = _supports_and_ties(n_deck, tower_nodes)
    node_i, node_j, kind, E, A, I, m, group, cno = zip(*rows)
    return Structure(
        name="paper",
        coords=np.vstack(coords),
        conn=np.array(list(zip(node_i, node_j)), dtype=int),
        kind=tuple(kind),
        E=np.array(E), A=np.array(A), I=np.array(I),
        mass_per_length=np.array(m),
        group=tuple(group),
        cable_no=np.array(cno, dtype=int),
        supports=tuple(supports),
        ties=ties,
        deck_elements=np.arange(n_deck - 1),
        sections=_sections(xs, n_deck),
    )


# --- the train and the damping: Tables 2 and 3

#: Table 2, the locomotive in SI: t -> kg, t m^2 -> kg m^2, kN/m -> N/m (x 1000). The paper gives
#: no suspension damping coefficients (``c_1 = c_2 = 0``): the cars have Rayleigh damping (Table 3).
TABLE2_LOCOMOTIVE = MappingProxyType({
    "m_v": 90.958e3, "I_v": 2880.0e3, "m_f": 10.175e3, "I_f": 226.3e3, "m_w": 4.522e3,
    "k_1": 55000.0e3, "c_1": 0.0, "k_2": 10710.0e3, "c_2": 0.0,
    "l_1": 12.0, "l_2": 3.6, "l_3": 23.1,
})
#: Table 2, the carriage in SI (units as :data:`TABLE2_LOCOMOTIVE`).
TABLE2_CARRIAGE = MappingProxyType({
    "m_v": 34.0e3, "I_v": 2086.0e3, "m_f": 3.0e3, "I_f": 3.47e3, "m_w": 1.4e3,
    "k_1": 550.0e3, "c_1": 0.0, "k_2": 1000.0e3, "c_2": 0.0,
    "l_1": 9.0, "l_2": 2.4, "l_3": 26.575,
})
#: Table 3: Rayleigh constants (alpha 1/s, beta s) of the train vehicles, damping case 1.
TABLE3_VEHICLE_RAYLEIGH = MappingProxyType({"locomotive": (0.0005, 0.0025), "carriage": (0.0015, 0.0075)})
#: Table 3: Rayleigh constants (alpha 1/s, beta s) of the cable-stayed bridge, damping case 1.
TABLE3_BRIDGE_RAYLEIGH = (0.0040, 0.0200)
#: Damping cases of section 5.1, the factor on the Table 3 constants: 1 as printed, 2 half, 3 none.
DAMPING_FACTOR = MappingProxyType({1: 1.0, 2: 0.5, 3: 0.0})
_TABLE2 = {"locomotive": TABLE2_LOCOMOTIVE, "carriage": TABLE2_CARRIAGE}


def table3_rayleigh(kind: str, damping_case: int = 1) -> tuple[float, float]:
    """Rayleigh constants ``(alpha, beta)`` of a train vehicle (Table 3 of the paper).

    Parameters
    ----------
    kind : {"locomotive", "carriage"}
    damping_case : {1, 2, 3}
        1: the Table 3 values; 2: half of them; 3: zero (no damping).

    Returns
    -------
    (float, float)
        ``alpha`` (1/s) and ``beta`` (s).
    """
    if kind not in TABLE3_VEHICLE_RAYLEIGH:
        raise ValueError(f"kind = {kind!r}: expected one of {sorted(TABLE3_VEHICLE_RAYLEIGH)}")
    if damping_case not in DAMPING_FACTOR or isinstance(damping_case, bool):
        raise ValueError(f"damping_case = {damping_case!r}: expected 1 (Table 3), 2 (half) or 3 (zero)")
    factor = DAMPING_FACTOR[damping_case]
    alpha, beta = TABLE3_VEHICLE_RAYLEIGH[kind]
    return (alpha * factor, beta * factor)


def _paper_car(kind: str, damping_case: int, g: float) -> dict[str, Any]:
    alpha, beta = table3_rayleigh(kind, damping_case)
    return {**_TABLE2[kind], "rayleigh_alpha": alpha, "rayleigh_beta": beta, "g": positive("g", g), "name": kind}


def locomotive(damping_case: int = 1, g: float = G_DEFAULT) -> dict[str, Any]:
    """Parameters of the paper's locomotive (Table 2) in SI, with Table 3 Rayleigh damping.

    Parameters
    ----------
    damping_case : {1, 2, 3}
        Scales the Rayleigh constants (see :func:`table3_rayleigh`).
    g : float, default 9.81
        Gravitational acceleration, m/s^2.

    Returns
    -------
    dict
        Keyword arguments of :func:`~trainbridge.models.vehicles.registry.car_10dof` (also accepted by the
        simplified models).
    """
    return _paper_car("locomotive", damping_case, g)


def carriage(damping_case: int = 1, g: float = G_DEFAULT) -> dict[str, Any]:
    """Parameters of the paper's carriage (Table 2) in SI, with Table 3 Rayleigh damping.

    See :func:`locomotive`.
    """
    return _paper_car("carriage", damping_case, g)


# --- published results: the paper's Tables 4 and 5, as printed
# Keys are response keys ``quantity:location`` of the monitored sections and cables above
# (``S_tower`` is the paper's Section S of Tower C). Each value is (impact factor as printed, speed
# in km/h of that maximum); the factor stays text because the paper prints some as "< 0.01".

#: Table 4, effect of damping (locomotive + 7 carriages): maximum impact factor and its speed for
#: damping cases 1 (full), 2 (half) and 3 (none), in that order.
TABLE4_MAX_IMPACT: dict[str, tuple[tuple[str, float], ...]] = {
    "moment:B": (("0.39", 100), ("0.55", 100), ("0.72", 100)),
    "moment:G": (("0.67", 100), ("0.93", 100), ("1.40", 100)),
    "moment:H": (("0.83", 100), ("1.10", 100), ("1.26", 100)),
    "moment:M": (("0.06", 100), ("0.09", 100), ("0.12", 100)),
    "moment:S": (("0.03", 100), ("0.05", 100), ("0.13", 100)),
    "moment:R": (("0.08", 100), ("0.12", 100), ("0.32", 90)),
    "moment:S_tower": (("0.04", 100), ("0.06", 100), ("0.18", 90)),
    "tension:cable1": (("< 0.01", 75), ("0.01", 100), ("0.06", 90)),
    "tension:cable7": (("< 0.01", 90), ("0.04", 100), ("0.07", 100)),
    "tension:cable22": (("0.09", 100), ("0.22", 100), ("0.64", 100)),
    "tension:cable23": (("0.05", 100), ("0.09", 100), ("0.21", 100)),
    "tension:cable33": (("0.01", 100), ("0.03", 100), ("0.07", 90)),
    "tension:cable44": (("0.02", 90), ("0.02", 90), ("0.07", 90)),
}

#: Table 5, effect of length of train (damping case 2): maximum impact factor and its speed for
#: the locomotive + 7 carriages, then for the solitary locomotive.
TABLE5_MAX_IMPACT: dict[str, tuple[tuple[str, float], ...]] = {
    "moment:H": (("1.10", 100), ("1.03", 100)),
    "moment:M": (("0.09", 100), ("1.15", 100)),
    "moment:S": (("0.05", 100), ("0.25", 100)),
    "moment:R": (("0.12", 100), ("0.69", 100)),
    "tension:cable23": (("0.09", 100), ("0.52", 100)),
    "tension:cable33": (("0.03", 100), ("0.22", 100)),
    "tension:cable44": (("0.02", 90), ("0.08", 90)),
}


def paper_damping(case: int) -> Damping:
    """Bridge damping of section 5.1's damping case: 1 = Table 3, 2 = half of it, 3 = none."""
    if case not in DAMPING_FACTOR:
        raise ValueError(f"damping_case must be 1, 2 or 3, got {case!r}")
    a, b = TABLE3_BRIDGE_RAYLEIGH
    return Damping(rayleigh=(a * DAMPING_FACTOR[case], b * DAMPING_FACTOR[case]))
