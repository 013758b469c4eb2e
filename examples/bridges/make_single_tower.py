"""Write ``single_tower.json``: a single-tower cable-stayed rail bridge in the trainbridge bridge schema.

Two 60 m spans over a 40 m steel tower (10 m of it below the deck, fixed at its base), a box deck
of steel hinged to the tower at deck level and on vertical bearings at both abutments, and five
stays per side in a fan from the tower's top 8 m, anchored every 10 m along the deck. Every
cable's pretension is ``"find"``: the dead-load fit chooses them (keeping the tower top in
place). Units: m, N, kg, s.

    python make_single_tower.py      # writes single_tower.json next to this script
"""
import json
from pathlib import Path

SPAN = 60.0  # m, each of the two spans
DX = 5.0  # m, deck element length
TOWER_ABOVE, TOWER_BELOW = 30.0, 10.0  # m
STAYS = 5  # per side
ANCHOR_PITCH = 2.0  # m on the tower
DECK = {"E": 2.1e11, "A": 0.45, "I": 0.65, "mass_per_length": 9000.0}  # steel box with ballasted track
TOWER = {"E": 2.1e11, "A": 0.60, "I": 1.20, "mass_per_length": 6000.0}
CABLE = {"E": 1.95e11, "A": 0.0040, "mass_per_length": 36.0}  # about 40 strands of 15.7 mm


def main() -> dict:
    nodes, elements = [], []

    def node(x, y):
        nodes.append({"id": len(nodes), "x": x, "y": y})
        return len(nodes) - 1

    def element(kind, i, j, section, group, **extra):
        elements.append({"id": len(elements), "kind": kind, "nodes": [i, j], **section, "group": group, **extra})
        return len(elements) - 1

    n_deck = int(round(2 * SPAN / DX))
    deck_nodes = [node(k * DX, 0.0) for k in range(n_deck + 1)]
    deck = [element("beam", a, b, DECK, "deck") for a, b in zip(deck_nodes, deck_nodes[1:])]
    ys = [-TOWER_BELOW + k * ANCHOR_PITCH for k in range(int(round((TOWER_ABOVE + TOWER_BELOW) / ANCHOR_PITCH)) + 1)]
    tower_nodes = [node(SPAN, y) for y in ys]
    for a, b in zip(tower_nodes, tower_nodes[1:]):
        element("beam", a, b, TOWER, "tower")
    at = {round(y, 6): n for y, n in zip(ys, tower_nodes)}
    for side in (-1, 1):
        for k in range(STAYS):
            x = SPAN + side * (SPAN - 10.0 - 10.0 * (STAYS - 1 - k))  # deck anchors every 10 m, outermost 10 m from the end
            y = TOWER_ABOVE - ANCHOR_PITCH * k  # the outermost stay at the top
            element("cable", deck_nodes[int(round(x / DX))], at[round(y, 6)], CABLE, "cable", pretension="find")
    mid = int(round(SPAN / DX))
    return {
        "schema": "trainbridge.bridge", "version": 1, "name": "single_tower",
        "units": {"length": "m", "force": "N", "mass": "kg", "time": "s"},
        "nodes": nodes, "elements": elements,
        "supports": [{"node": tower_nodes[0], "fixed": ["ux", "uy", "rz"]},
                     {"node": deck_nodes[0], "fixed": ["uy"]}, {"node": deck_nodes[-1], "fixed": ["uy"]}],
        # the deck hinged to the tower at deck level (translations tied)
        "ties": [{"nodes": [at[0.0], deck_nodes[mid]], "dofs": ["ux", "uy"]}],
        "deck": deck,
        "sections": [{"name": "M1", "element": deck[mid // 2 - 1], "xi": 1.0},
                     {"name": "T", "element": deck[mid - 1], "xi": 1.0},
                     {"name": "M2", "element": deck[mid + mid // 2 - 1], "xi": 1.0}],
        "damping": {"damping_ratios": [0.02, 0.02]},
    }


if __name__ == "__main__":
    out = Path(__file__).with_name("single_tower.json")
    out.write_text(json.dumps(main(), indent=1) + "\n")
    print(f"wrote {out}")
