"""Write ``fan_100_250_100.json``: a three-span fan cable-stayed railway bridge as a bridge file.

The bridge (schema version 1 of the trainbridge bridge file; SI units throughout):

- Deck 100 + 250 + 100 m, a steel-concrete composite box given as a steel-equivalent section
  (E = 210 GPa, A = 1.1 m^2, I = 4.0 m^4, 21 t/m including ballast, track and finishes).
  Side spans in 25 elements of 4 m, the main span in 50 elements of 5 m.
- Two concrete towers at x = 100 m (C) and x = 350 m (D), E = 36 GPa, fixed at their bases
  30 m below the deck and rising 60 m above it. Below the deck A = 20 m^2, I = 80 m^4,
  50 t/m; above it A = 14 m^2, I = 40 m^4, 35 t/m.
- 12 stays per tower side in a fan: tower anchors 2 m apart from 38 m to 60 m above the deck,
  deck anchors every 8 m in the side spans (x = 100 - 8 k) and every 10 m in the main span
  (x = 100 + 10 k), k = 1 (next to the tower, lowest anchor) .. 12 (outermost, top anchor).
  Cables 1..12 are tower C's side span from the left, 13..24 its main span from the tower,
  25..36 tower D's main span from midspan, 37..48 its side span towards the right end.
  E = 195 GPa, mass 9000 kg/m^3 of steel area (strand plus sheathing); every pretension
  ``"find"`` (the dead-load fit chooses it).
- Cable areas are sized for about 450 MPa under dead load: a main-span stay lifts the deck
  weight of its 10 m tributary length, ``T = w b / sin(theta)``; its side-span partner at the same
  anchor balances the horizontal component (``T cos(theta)`` equal on both sides, which keeps the
  tower plumb) and at least lifts its own 8 m tributary length. trainbridge's dead-load fit then
  gives 415 to 550 MPa in the main-span stays but 137 to 1041 MPa in the side spans: the stays
  next to the abutments (cables 2, 3, 46, 47) take most of the tower-top balance.
- Supports: vertical bearings at both abutments; the deck is hinged to tower C (both
  translations tied) and slides on tower D (vertical translation tied).
- Sections: ``M`` mid main span, ``S1`` mid left side span, ``T`` base of tower C.

Node ids are deck 1..126, tower C 1001.., tower D 2001..; element ids deck 1..125, tower C
1001.., tower D 2001.., cables 5001..5048: ids need not be contiguous in a bridge file.

Run: ``python examples/bridges/make_fan_bridge.py [--out PATH]`` (numpy and json only).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

G = 9.81  # m/s^2, only for sizing the cable areas

# --- geometry, m
SIDE, MAIN = 100.0, 250.0
N_SIDE, N_MAIN = 25, 50  # deck elements per side span (4 m) and in the main span (5 m)
TOWER_BELOW, TOWER_ABOVE = 30.0, 60.0
N_BELOW, N_FREE = 6, 8  # tower elements below the deck and between the deck and the lowest anchor
N_STAYS = 12  # per tower side
ANCHOR_PITCH = 2.0  # m between tower anchors
SIDE_PITCH, MAIN_PITCH = 8.0, 10.0  # m between deck anchors

# --- sections: (E Pa, A m^2, I m^4, mass kg/m)
DECK = (210e9, 1.1, 4.0, 21000.0)
TOWER_LOW = (36e9, 20.0, 80.0, 50000.0)
TOWER_HIGH = (36e9, 14.0, 40.0, 35000.0)
CABLE_E = 195e9  # Pa
CABLE_DENSITY = 9000.0  # kg per m^3 of steel area
CABLE_STRESS = 450e6  # Pa, target dead-load stress for sizing


def deck_x() -> np.ndarray:
    """Deck node abscissae, m, left abutment at 0."""
    return np.concatenate([
        np.linspace(0.0, SIDE, N_SIDE + 1),
        np.linspace(SIDE, SIDE + MAIN, N_MAIN + 1)[1:],
        np.linspace(SIDE + MAIN, 2 * SIDE + MAIN, N_SIDE + 1)[1:],
    ])


def tower_y() -> np.ndarray:
    """Tower node heights relative to the deck, m, base to top."""
    y_anchor = TOWER_ABOVE - ANCHOR_PITCH * (N_STAYS - 1)
    return np.concatenate([
        np.linspace(-TOWER_BELOW, 0.0, N_BELOW + 1),
        np.linspace(0.0, y_anchor, N_FREE + 1)[1:],
        np.linspace(y_anchor, TOWER_ABOVE, N_STAYS)[1:],
    ])


def stay_area(dx_main: float, dx_side: float, dy: float) -> tuple[float, float]:
    """Areas (m^2) of a main-span stay and its side-span partner at one anchor.

    Parameters
    ----------
    dx_main, dx_side : float
        Horizontal distances from the tower to the deck anchors, m.
    dy : float
        Height of the tower anchor above the deck, m.
    """
    w = DECK[3] * G  # N/m
    l_main, l_side = np.hypot(dx_main, dy), np.hypot(dx_side, dy)
    t_main = w * MAIN_PITCH * l_main / dy
    t_side = max(t_main * (dx_main / l_main) / (dx_side / l_side), w * SIDE_PITCH * l_side / dy)
    return round(t_main / CABLE_STRESS, 4), round(t_side / CABLE_STRESS, 4)


def build() -> dict:
    """The bridge as a schema-1 mapping."""
    xs, ys = deck_x(), tower_y()
    nodes, elements = [], []
    deck_id = {round(float(x), 6): 1 + k for k, x in enumerate(xs)}
    nodes += [{"id": 1 + k, "x": float(x), "y": 0.0} for k, x in enumerate(xs)]
    for k in range(len(xs) - 1):
        E, A, I, m = DECK
        elements.append({"id": 1 + k, "kind": "beam", "nodes": [1 + k, 2 + k], "E": E, "A": A, "I": I,
                         "mass_per_length": m, "group": "deck"})
    towers = {"C": (SIDE, 1000), "D": (SIDE + MAIN, 2000)}
    tower_nodes = {}
    for label, (xt, base) in towers.items():
        ids = [base + 1 + k for k in range(len(ys))]
        tower_nodes[label] = ids
        nodes += [{"id": n, "x": xt, "y": float(y)} for n, y in zip(ids, ys)]
        for k in range(len(ids) - 1):
            E, A, I, m = TOWER_LOW if k < N_BELOW else TOWER_HIGH
            elements.append({"id": base + 1 + k, "kind": "beam", "nodes": [ids[k], ids[k + 1]], "E": E, "A": A,
                             "I": I, "mass_per_length": m, "group": f"tower_{label}"})
    first_anchor = N_BELOW + N_FREE  # index in ys of the lowest anchor
    cables = {}  # cable number -> (deck node, tower node, area)
    for k in range(1, N_STAYS + 1):
        dy = float(ys[first_anchor + k - 1])
        a_main, a_side = stay_area(MAIN_PITCH * k, SIDE_PITCH * k, dy)
        for label, (xt, _) in towers.items():
            anchor = tower_nodes[label][first_anchor + k - 1]
            if label == "C":
                side_no, main_no, x_side, x_main = N_STAYS + 1 - k, N_STAYS + k, xt - SIDE_PITCH * k, xt + MAIN_PITCH * k
            else:
                side_no, main_no, x_side, x_main = 3 * N_STAYS + k, 3 * N_STAYS + 1 - k, xt + SIDE_PITCH * k, xt - MAIN_PITCH * k
            cables[side_no] = (deck_id[round(x_side, 6)], anchor, a_side)
            cables[main_no] = (deck_id[round(x_main, 6)], anchor, a_main)
    for no in sorted(cables):
        dnode, tnode, A = cables[no]
        elements.append({"id": 5000 + no, "kind": "cable", "nodes": [dnode, tnode], "E": CABLE_E, "A": A,
                         "mass_per_length": round(CABLE_DENSITY * A, 3), "group": "cable", "cable_no": no,
                         "pretension": "find"})
    n_last = len(xs)
    supports = [
        {"node": tower_nodes["C"][0], "fixed": ["ux", "uy", "rz"]},
        {"node": tower_nodes["D"][0], "fixed": ["ux", "uy", "rz"]},
        {"node": 1, "fixed": ["uy"]},
        {"node": n_last, "fixed": ["uy"]},
    ]
    ties = [
        {"nodes": [tower_nodes["C"][N_BELOW], deck_id[SIDE]], "dofs": ["ux", "uy"]},
        {"nodes": [tower_nodes["D"][N_BELOW], deck_id[SIDE + MAIN]], "dofs": ["uy"]},
    ]
    mid_main = N_SIDE + N_MAIN // 2  # deck element (1-based id) ending at midspan
    sections = [
        {"name": "M", "element": mid_main, "xi": 1.0},
        {"name": "S1", "element": N_SIDE // 2 + 1, "xi": 0.5},
        {"name": "T", "element": 1001, "xi": 0.0},
    ]
    return {
        "schema": "trainbridge.bridge",
        "version": 1,
        "name": "fan_100_250_100",
        "units": {"length": "m", "force": "N", "mass": "kg", "time": "s"},
        "nodes": nodes,
        "elements": elements,
        "supports": supports,
        "ties": ties,
        "deck": list(range(1, len(xs))),
        "sections": sections,
        "damping": {"damping_ratios": [0.01, 0.01]},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description="Write the fan cable-stayed bridge file.")
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("fan_100_250_100.json"))
    args = ap.parse_args()
    data = build()
    args.out.write_text(json.dumps(data, indent=1) + "\n")
    n_cab = sum(e["kind"] == "cable" for e in data["elements"])
    print(f"wrote {args.out}: {len(data['nodes'])} nodes, {len(data['elements'])} elements ({n_cab} cables)")


if __name__ == "__main__":
    main()
