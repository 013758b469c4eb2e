"""Write the corpus of bad bridge files (each a small bridge with one fault) and ``expect.json``.

``expect.json`` maps each file to a fragment its error message must contain (the item named).
Run from this folder: ``python make_corpus.py``.
"""
import copy
import json
from pathlib import Path

UNITS = {"length": "m", "force": "N", "mass": "kg", "time": "s"}
BEAM = {"E": 2.1e11, "A": 0.4, "I": 0.5, "mass_per_length": 8000.0}


def base() -> dict:
    """Two 20 m spans of a beam on three bearings, with a 12 m pylon at the middle and two stays."""
    nodes = [{"id": k, "x": 10.0 * k, "y": 0.0} for k in range(5)] + [{"id": 5, "x": 20.0, "y": -2.0},
                                                                      {"id": 6, "x": 20.0, "y": 12.0}]
    elements = [{"id": k, "kind": "beam", "nodes": [k, k + 1], **BEAM, "group": "deck"} for k in range(4)]
    elements += [{"id": 4, "kind": "beam", "nodes": [5, 6], **BEAM, "group": "tower"},
                 {"id": 5, "kind": "cable", "nodes": [1, 6], "E": 1.95e11, "A": 0.002, "mass_per_length": 16.0,
                  "group": "cable", "pretension": "find"},
                 {"id": 6, "kind": "cable", "nodes": [3, 6], "E": 1.95e11, "A": 0.002, "mass_per_length": 16.0,
                  "group": "cable", "pretension": "find"}]
    return {"schema": "trainbridge.bridge", "version": 1, "name": "bad", "units": dict(UNITS), "nodes": nodes,
            "elements": elements,
            "supports": [{"node": 0, "fixed": ["uy"]}, {"node": 4, "fixed": ["uy"]}, {"node": 5, "fixed": ["ux", "uy", "rz"]}],
            "ties": [{"nodes": [5, 2], "dofs": ["ux", "uy"]}], "deck": [0, 1, 2, 3],
            "sections": [{"name": "M", "element": 0, "xi": 1.0}]}


def case(edit):
    d = copy.deepcopy(base())
    edit(d)
    return d


def _set(path, value):
    def edit(d):
        *head, last = path
        for k in head:
            d = d[k]
        d[last] = value
    return edit


CASES = {
    "future_version.json": (_set(["version"], 2), "item 'version'"),
    "no_units.json": (lambda d: d.pop("units"), "item 'units'"),
    "millimetres.json": (_set(["units", "length"], "mm"), "item 'units'"),
    "unknown_key.json": (_set(["colour"], "red"), "item 'colour'"),
    "duplicate_node.json": (lambda d: d["nodes"].append({"id": 3, "x": 45.0, "y": 0.0}), "item 'nodes[7].id'"),
    "unused_node.json": (lambda d: d["nodes"].append({"id": 9, "x": 45.0, "y": 0.0}), "item 'nodes[7]'"),
    "zero_length.json": (lambda d: d["nodes"].append({"id": 9, "x": 20.0, "y": 12.0}) or
                         d["elements"].append({"id": 9, "kind": "beam", "nodes": [6, 9], **BEAM, "group": "tower"}),
                         "item 'elements[7].nodes'"),
    "unknown_node.json": (_set(["elements", 1, "nodes"], [1, 42]), "item 'elements[1].nodes[1]'"),
    "deck_gap.json": (_set(["deck"], [0, 2, 3]), "item 'deck[1]'"),
    "deck_cable.json": (_set(["deck"], [0, 1, 2, 3, 5]), "item 'deck[4]'"),
    "deck_backwards.json": (_set(["elements", 2, "nodes"], [3, 2]), "item 'deck[2]'"),
    "mechanism.json": (lambda d: d.update(supports=[{"node": 0, "fixed": ["uy"]}, {"node": 4, "fixed": ["uy"]}], ties=[]),
                       "mechanism moving node"),
    "negative_modulus.json": (_set(["elements", 0, "E"], -2.1e11), "item 'elements[0].E'"),
    "bad_dof.json": (_set(["supports", 0, "fixed"], ["uz"]), "item 'supports[0].fixed'"),
    "cable_with_inertia.json": (_set(["elements", 5, "I"], 0.1), "item 'elements[5].I'"),
    "mixed_pretension.json": (_set(["elements", 5, "pretension"], 1.0e6), "item 'elements[6].pretension'"),
    "section_off_model.json": (_set(["sections", 0, "element"], 77), "item 'sections[0].element'"),
    "buckled.json": (lambda d: [e.update(pretension=1.0) for e in d["elements"][5:]], "negative eigenvalue"),
    "no_equilibrium.json": (lambda d: [e.update(pretension=1.0) for e in d["elements"][5:]] and d["elements"].append(
        {"id": 7, "kind": "cable", "nodes": [1, 5], "E": 1.95e11, "A": 0.002, "mass_per_length": 16.0, "group": "cable",
         "pretension": 1.0}), "residual"),
    "slack_cable.json": (lambda d: [e.update(pretension=4.0e5) for e in d["elements"][5:]] and d["elements"].append(
        {"id": 7, "kind": "cable", "nodes": [1, 5], "E": 1.95e11, "A": 0.002, "mass_per_length": 16.0, "group": "cable",
         "pretension": 1.0}), "slack"),
}

if __name__ == "__main__":
    here = Path(__file__).parent
    expect = {}
    for name, (edit, fragment) in CASES.items():
        (here / name).write_text(json.dumps(case(edit), indent=1) + "\n")
        expect[name] = fragment
    (here / "not_json.json").write_text("{ this is not JSON\n")
    expect["not_json.json"] = "item '<file>'"
    (here / "expect.json").write_text(json.dumps(expect, indent=1) + "\n")
    print(f"wrote {len(expect)} bad bridge files")
