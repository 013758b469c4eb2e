"""A user's bridge from a file: the versioned bridge schema, read and written in one place.

``[bridge] file = "my_bridge.json"`` (or ``.toml``) names a planar bridge of beams and cables in
the schema below (version :data:`SCHEMA_VERSION`, SI units); ``trainbridge bridge export`` writes
exactly this schema (:func:`bridge_data`), with what it computed under ``"results"``, which a
reader ignores: an exported bridge read back is the same model.

Top-level keys: ``schema`` (``"trainbridge.bridge"``), ``version``, ``name``, ``units`` (exactly
:data:`UNITS`), ``nodes`` (``id``, ``x``, ``y`` in m), ``elements`` (``id``, ``kind`` beam or cable,
``nodes`` [i, j], ``E`` Pa, ``A`` m², ``I`` m⁴ (beams), ``mass_per_length`` kg/m, ``group``; a
cable's ``cable_no`` and ``pretension``, N or ``"find"``), ``supports`` (``node``, ``fixed`` from
ux, uy, rz), ``ties`` (``nodes`` [master, slave], ``dofs``), ``deck`` (the element ids the wheels
run on, in order along +x), ``sections`` (``name``, ``element``, ``xi``) and optionally
``damping`` (``rayleigh_alpha`` 1/s and ``rayleigh_beta`` s, or ``damping_ratios``).

Every problem is one :class:`BridgeFileError` naming the file, the item, the value and what was
expected; a bridge that is a mechanism is refused before any analysis, naming the free DOFs.
"""
from __future__ import annotations

import json
import math
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg as sla

from trainbridge.models.bridge.assembly import assemble_stiffness, constraint_map, reduce
from trainbridge.models.bridge.structure import MonitorPoint, Structure, Support, Tie

from .errors import ScenarioError

SCHEMA = "trainbridge.bridge"
SCHEMA_VERSION = 1
UNITS = {"length": "m", "force": "N", "mass": "kg", "time": "s"}
DOF_NAMES = ("ux", "uy", "rz")
#: Largest bridge file read, bytes.
MAX_BYTES = 20_000_000
#: Most nodes of a bridge from a file (the mechanism check is a dense eigenproblem).
MAX_NODES = 2000
#: A constrained stiffness eigenvalue below this fraction of the largest is a mechanism.
MECHANISM_RTOL = 1e-11
_KEYS = ("schema", "version", "name", "units", "nodes", "elements", "supports", "ties", "deck", "sections", "damping",
         "results")


class BridgeFileError(ScenarioError):
    """A bridge file is invalid: the file, the item (``elements[3].E``), the value, what was expected."""

    def __init__(self, file: str, item: str, value: Any, expected: str):
        super().__init__(item, value, expected)
        self.file = str(file)
        shown = repr(value)
        shown = shown if len(shown) <= 80 else shown[:77] + "..."
        ValueError.__init__(self, f"bridge file '{file}', item '{item}': got {shown}, expected {expected}")

    def __reduce__(self):
        return (type(self), (self.file, self.path, self.value, self.expected))


@dataclass(frozen=True, eq=False)
class BridgeFile:
    """A bridge read from a file: its structure, its cables' pretensions and its damping.

    Attributes
    ----------
    structure : Structure
    pretension : ndarray or None
        Cable force per element at the undeformed chord length, N (0 for beams); None: the
        dead-load fit chooses them (every cable ``"find"``).
    damping : dict or None
        The file's ``damping`` table, if any.
    """

    structure: Structure
    pretension: np.ndarray | None
    damping: dict[str, Any] | None


class _Reader:
    """Checks of one file's items, each failure a :class:`BridgeFileError` naming the item."""

    def __init__(self, file: str):
        self.file = file

    def fail(self, item: str, value: Any, expected: str):
        raise BridgeFileError(self.file, item, value, expected)

    def table(self, value: Any, item: str, keys: tuple[str, ...], required: tuple[str, ...]) -> dict:
        if not isinstance(value, Mapping):
            self.fail(item, value, "a table")
        unknown = sorted(set(value) - set(keys))
        if unknown:
            self.fail(f"{item}.{unknown[0]}" if item else unknown[0], value[unknown[0]], f"no such key (known: {list(keys)})")
        for k in required:
            if k not in value:
                self.fail(f"{item}.{k}" if item else k, "<missing>", "a value (required)")
        return dict(value)

    def number(self, value: Any, item: str, unit: str, positive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
            self.fail(item, value, f"a finite number ({unit})")
        if positive and value <= 0:
            self.fail(item, value, f"a positive number ({unit})")
        if value < 0:
            self.fail(item, value, f"a number >= 0 ({unit})")
        return float(value)

    def integer(self, value: Any, item: str) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(item, value, "an integer")
        return int(value)

    def items(self, value: Any, item: str) -> list:
        if not isinstance(value, list):
            self.fail(item, value, "a list")
        return value

    def dofs(self, value: Any, item: str) -> tuple[int, ...]:
        if not isinstance(value, list) or not value or any(d not in DOF_NAMES for d in value) or len(set(value)) < len(value):
            self.fail(item, value, f"a non-empty list of distinct DOFs from {list(DOF_NAMES)}")
        return tuple(DOF_NAMES.index(d) for d in value)


def read(path: str | Path) -> dict:
    """The parsed content of a bridge file (JSON, or TOML by its ``.toml`` suffix)."""
    p = Path(path)
    r = _Reader(str(p))
    try:
        raw = p.read_bytes()[: MAX_BYTES + 1]
    except OSError as exc:
        r.fail("<file>", str(p), f"a readable file ({exc.strerror or exc})")
    if len(raw) > MAX_BYTES:
        r.fail("<file>", f"<more than {MAX_BYTES} bytes>", f"a bridge file under {MAX_BYTES // 10**6} MB")
    try:
        text = raw.decode("utf-8")
        return tomllib.loads(text) if p.suffix.lower() == ".toml" else json.loads(text)
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        r.fail("<file>", str(p), f"a {'TOML' if p.suffix.lower() == '.toml' else 'JSON'} file ({exc})")


def bridge_of(data: Any, file: str) -> BridgeFile:
    """The bridge described by ``data`` (a parsed bridge file named ``file``), checked item by item."""
    r = _Reader(file)
    d = r.table(data, "", _KEYS, ("schema", "version", "units", "nodes", "elements", "supports", "deck"))
    if d["schema"] != SCHEMA:
        r.fail("schema", d["schema"], repr(SCHEMA))
    version = r.integer(d["version"], "version")
    if version > SCHEMA_VERSION:
        r.fail("version", version, f"a schema version up to {SCHEMA_VERSION} (this file is from a newer trainbridge)")
    if version < 1:
        r.fail("version", version, "a schema version >= 1")
    if d["units"] != UNITS:
        r.fail("units", d["units"], f"exactly {UNITS} (every number of the file is in these SI units)")
    name = d.get("name", Path(file).stem)
    if not isinstance(name, str) or not name.strip():
        r.fail("name", name, "a non-empty string")
    nodes, coords = _nodes(r, d["nodes"])
    rows, pretension = _elements(r, d["elements"], nodes, coords)
    el_ids = {row["id"]: k for k, row in enumerate(rows)}
    _unused(r, d["nodes"], rows, nodes)
    supports = _supports(r, d["supports"], nodes)
    ties = _ties(r, d.get("ties", []), nodes)
    deck = _deck(r, d["deck"], el_ids, rows, coords)
    sections = _sections(r, d.get("sections", []), el_ids)
    cable_no = _cable_numbers(r, rows)
    try:
        structure = Structure(
            name=name, coords=coords, conn=np.array([row["nodes"] for row in rows], dtype=int).reshape(-1, 2),
            kind=tuple(row["kind"] for row in rows), E=np.array([row["E"] for row in rows]),
            A=np.array([row["A"] for row in rows]), I=np.array([row["I"] for row in rows]),
            mass_per_length=np.array([row["mass_per_length"] for row in rows]),
            group=tuple(row["group"] for row in rows), cable_no=cable_no, supports=supports, ties=ties,
            deck_elements=deck, sections=sections)
    except ValueError as exc:
        r.fail("elements", "<the model>", f"a valid structure ({exc})")
    mechanism(structure, r)
    damping = d.get("damping")
    if damping is not None:
        damping = _damping(r, damping)
    return BridgeFile(structure, pretension, damping)


def _nodes(r: _Reader, items: Any) -> tuple[dict[int, int], np.ndarray]:
    nodes: dict[int, int] = {}
    coords = []
    items = r.items(items, "nodes")
    if not items or len(items) > MAX_NODES:
        r.fail("nodes", f"<{len(items)} nodes>", f"1 to {MAX_NODES} nodes")
    for k, n in enumerate(items):
        t = r.table(n, f"nodes[{k}]", ("id", "x", "y"), ("id", "x", "y"))
        i = r.integer(t["id"], f"nodes[{k}].id")
        if i in nodes:
            r.fail(f"nodes[{k}].id", i, f"an id not used by another node (nodes[{nodes[i]}] has it)")
        nodes[i] = k
        coords.append([_coordinate(r, t["x"], f"nodes[{k}].x"), _coordinate(r, t["y"], f"nodes[{k}].y")])
    return nodes, np.array(coords, dtype=float)


def _coordinate(r: _Reader, v: Any, item: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)) or abs(v) > 1e6:
        r.fail(item, v, "a finite coordinate within 1000 km (m)")
    return float(v)


def _node(r: _Reader, nodes: dict[int, int], v: Any, item: str) -> int:
    i = r.integer(v, item)
    if i not in nodes:
        r.fail(item, i, "the id of a node of the file")
    return nodes[i]


def _two_nodes(r: _Reader, nodes: dict[int, int], ends: Any, item: str, roles: str) -> tuple[int, int]:
    """The indices of two different nodes named by the ids ``ends`` (an element's, a tie's)."""
    if not isinstance(ends, list) or len(ends) != 2:
        r.fail(item, ends, f"two node ids {roles}")
    a, b = (_node(r, nodes, n, f"{item}[{m}]") for m, n in enumerate(ends))
    if a == b:
        r.fail(item, ends, "two different nodes")
    return a, b


_BEAM_KEYS = ("id", "kind", "nodes", "E", "A", "I", "mass_per_length", "group")
_CABLE_KEYS = ("id", "kind", "nodes", "E", "A", "mass_per_length", "group", "cable_no", "pretension", "I")


def _elements(r: _Reader, items: Any, nodes: dict[int, int], coords: np.ndarray) -> tuple[list[dict], np.ndarray | None]:
    rows, ids, tension = [], {}, []
    for k, e in enumerate(r.items(items, "elements")):
        where = f"elements[{k}]"
        kind = e.get("kind") if isinstance(e, Mapping) else None
        if kind not in ("beam", "cable"):
            r.fail(f"{where}.kind", kind, "'beam' or 'cable'")
        t = r.table(e, where, _BEAM_KEYS if kind == "beam" else _CABLE_KEYS,
                    ("id", "nodes", "E", "A", "mass_per_length") + (("I",) if kind == "beam" else ()))
        i = r.integer(t["id"], f"{where}.id")
        if i in ids:
            r.fail(f"{where}.id", i, f"an id not used by another element (elements[{ids[i]}] has it)")
        ids[i] = k
        ends = t["nodes"]
        a, b = _two_nodes(r, nodes, ends, f"{where}.nodes", "[i, j]")
        if np.array_equal(coords[a], coords[b]):
            r.fail(f"{where}.nodes", ends, f"two nodes at different places (both are at {coords[a].tolist()} m: zero length)")
        I = r.number(t["I"], f"{where}.I", "m^4", positive=True) if kind == "beam" else r.number(t.get("I", 0.0), f"{where}.I", "m^4")
        if kind == "cable" and I != 0.0:
            r.fail(f"{where}.I", I, "0 or nothing: a cable has no bending stiffness")
        group = t.get("group", kind)
        if not isinstance(group, str) or not group:
            r.fail(f"{where}.group", group, "a non-empty string")
        rows.append({"id": i, "kind": kind, "nodes": [a, b], "E": r.number(t["E"], f"{where}.E", "Pa", positive=True),
                     "A": r.number(t["A"], f"{where}.A", "m^2", positive=True), "I": I,
                     "mass_per_length": r.number(t["mass_per_length"], f"{where}.mass_per_length", "kg/m"),
                     "group": group, "cable_no": t.get("cable_no")})
        if kind == "cable":
            p = t.get("pretension", "find")
            tension.append((k, None if p == "find" else r.number(p, f"{where}.pretension", "N, or 'find'", positive=True)))
    given = [p for _, p in tension if p is not None]
    if given and len(given) < len(tension):
        k = next(k for k, p in tension if p is None)
        r.fail(f"elements[{k}].pretension", "find", "a pretension (N) as the other cables have: every cable's, or "
               "'find' for all (the dead-load fit chooses them together)")
    if not given:
        return rows, None
    out = np.zeros(len(rows))
    for k, p in tension:
        out[k] = p
    return rows, out


def _unused(r: _Reader, items: list, rows: list[dict], nodes: dict[int, int]) -> None:
    used = {n for row in rows for n in row["nodes"]}
    for node_id, k in nodes.items():
        if k not in used:
            r.fail(f"nodes[{k}]", items[k], "a node that an element uses (this one is in none)")


def _supports(r: _Reader, items: Any, nodes: dict[int, int]) -> tuple[Support, ...]:
    out = []
    for k, s in enumerate(r.items(items, "supports")):
        t = r.table(s, f"supports[{k}]", ("node", "fixed"), ("node", "fixed"))
        dofs = r.dofs(t["fixed"], f"supports[{k}].fixed")
        out.append(Support(_node(r, nodes, t["node"], f"supports[{k}].node"), tuple(d in dofs for d in range(3))))
    return tuple(out)


def _ties(r: _Reader, items: Any, nodes: dict[int, int]) -> tuple[Tie, ...]:
    out = []
    for k, s in enumerate(r.items(items, "ties")):
        t = r.table(s, f"ties[{k}]", ("nodes", "dofs"), ("nodes", "dofs"))
        a, b = _two_nodes(r, nodes, t["nodes"], f"ties[{k}].nodes", "[master, slave]")
        out.append(Tie(a, b, r.dofs(t["dofs"], f"ties[{k}].dofs")))
    return tuple(out)


def _deck(r: _Reader, items: Any, el_ids: dict[int, int], rows: list[dict], coords: np.ndarray) -> np.ndarray:
    """The deck line: beams in order along +x, each starting where the previous ends, at one height."""
    items = r.items(items, "deck")
    if not items:
        r.fail("deck", items, "the ids of the deck's beams, in order along +x (at least one)")
    out = []
    for k, i in enumerate(items):
        e = el_ids.get(r.integer(i, f"deck[{k}]"))
        if e is None:
            r.fail(f"deck[{k}]", i, "the id of an element of the file")
        if rows[e]["kind"] != "beam":
            r.fail(f"deck[{k}]", i, "a beam (the wheels run on beams, not on cables)")
        a, b = rows[e]["nodes"]
        if not coords[b, 0] > coords[a, 0]:
            r.fail(f"deck[{k}]", i, "a deck beam whose second node lies further along +x than its first")
        if abs(coords[b, 1] - coords[a, 1]) > 1e-9 * max(1.0, abs(coords[a, 1])):
            r.fail(f"deck[{k}]", i, "a horizontal beam (the deck is a horizontal line)")
        if out and rows[out[-1]]["nodes"][1] != a:
            r.fail(f"deck[{k}]", i, f"a beam starting at the node where deck[{k - 1}] ends: the deck is one connected path")
        out.append(e)
    return np.array(out, dtype=int)


def _sections(r: _Reader, items: Any, el_ids: dict[int, int]) -> tuple[MonitorPoint, ...]:
    out, names = [], set()
    for k, s in enumerate(r.items(items, "sections")):
        t = r.table(s, f"sections[{k}]", ("name", "element", "xi"), ("name", "element"))
        name = t["name"]
        if not isinstance(name, str) or not name.strip() or name in names:
            r.fail(f"sections[{k}].name", name, "a non-empty name not used by another section")
        names.add(name)
        e = el_ids.get(r.integer(t["element"], f"sections[{k}].element"))
        if e is None:
            r.fail(f"sections[{k}].element", t["element"], "the id of an element of the file")
        xi = r.number(t.get("xi", 0.0), f"sections[{k}].xi", "fraction of the element's length")
        if xi > 1.0:
            r.fail(f"sections[{k}].xi", xi, "a position in [0, 1] along the element")
        out.append(MonitorPoint(name, e, xi))
    return tuple(out)


def _cable_numbers(r: _Reader, rows: list[dict]) -> np.ndarray:
    """Each cable's number (1-based): as given, else in file order; 0 for beams."""
    out = np.zeros(len(rows), dtype=int)
    cables = [k for k, row in enumerate(rows) if row["kind"] == "cable"]
    given = [rows[k]["cable_no"] for k in cables]
    if all(g is None for g in given):
        out[cables] = np.arange(1, len(cables) + 1)
        return out
    for k, g in zip(cables, given):
        if g is None or isinstance(g, bool) or not isinstance(g, int) or not (1 <= g <= len(cables)):
            r.fail(f"elements[{k}].cable_no", g, f"a number in 1..{len(cables)} for every cable (or for none)")
        out[k] = g
    if len(set(out[cables])) < len(cables):
        r.fail("elements", sorted(out[cables].tolist()), "distinct cable numbers")
    return out


def _damping(r: _Reader, value: Any) -> dict[str, Any]:
    t = r.table(value, "damping", ("rayleigh_alpha", "rayleigh_beta", "damping_ratios"), ())
    if "damping_ratios" in t:
        if len(t) > 1:
            r.fail("damping", t, "either damping_ratios or rayleigh_alpha and rayleigh_beta")
        z = t["damping_ratios"]
        if not isinstance(z, list) or len(z) != 2:
            r.fail("damping.damping_ratios", z, "two damping ratios (at the two lowest modes)")
        return {"damping_ratios": [r.number(x, f"damping.damping_ratios[{k}]", "-") for k, x in enumerate(z)]}
    return {"rayleigh_alpha": r.number(t.get("rayleigh_alpha", 0.0), "damping.rayleigh_alpha", "1/s"),
            "rayleigh_beta": r.number(t.get("rayleigh_beta", 0.0), "damping.rayleigh_beta", "s")}


def mechanism(structure: Structure, r: _Reader) -> None:
    """Refuse a structure whose supports and ties leave it a mechanism (before any analysis).

    The elastic stiffness (no dead load) with the constraints applied must be positive
    definite: an eigenvalue at most :data:`MECHANISM_RTOL` of the largest is a rigid-body or
    mechanism mode, and the DOFs it moves most are named.
    """
    T = constraint_map(structure)
    K = reduce(T, assemble_stiffness(structure)).toarray()
    d = np.sqrt(np.abs(np.diag(K)))
    d[d == 0.0] = 1.0
    Ks = K / d[:, None] / d[None, :]  # scaled: the DOFs' units (m, rad) do not weigh
    w, v = sla.eigh(Ks)
    if w[0] > MECHANISM_RTOL * max(w[-1], 1.0):
        return
    mode = T @ (v[:, 0] / d)
    mode /= np.max(np.abs(mode))
    free = np.flatnonzero(np.abs(mode) > 0.5)[:6]
    named = ", ".join(f"node {n // 3} {DOF_NAMES[n % 3]}" for n in free)
    hint = "; a node held only by cables needs its rz fixed" if all(n % 3 == 2 for n in free) else ""
    r.fail("supports", f"<a mechanism moving {named}>", "supports and ties that hold the bridge (the constrained "
           f"stiffness has an eigenvalue {w[0]:.3g} times the largest{hint})")


_CACHE: dict[tuple, BridgeFile] = {}


def load(path: str | Path) -> BridgeFile:
    """Read and check a bridge file (once per process while it is unchanged)."""
    st = os.stat(path)
    key = (str(path), st.st_size, st.st_mtime_ns, st.st_ino)
    if key not in _CACHE:
        _CACHE[key] = bridge_of(read(path), str(path))
    return _CACHE[key]


def bridge_data(structure: Structure, pretension: np.ndarray | None, damping: Mapping[str, Any] | None = None,
                results: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """``structure`` in the bridge file schema (what :func:`bridge_of` reads back), with ``results``."""
    s = structure
    elements = []
    for e in range(s.n_elements):
        row: dict[str, Any] = {"id": e, "kind": s.kind[e], "nodes": [int(n) for n in s.conn[e]], "E": float(s.E[e]),
                               "A": float(s.A[e])}
        if s.kind[e] == "beam":
            row["I"] = float(s.I[e])
        row.update(mass_per_length=float(s.mass_per_length[e]), group=s.group[e])
        if s.kind[e] == "cable":
            row["cable_no"] = int(s.cable_no[e])
            row["pretension"] = "find" if pretension is None else float(pretension[e])
        elements.append(row)
    out: dict[str, Any] = {
        "schema": SCHEMA, "version": SCHEMA_VERSION, "name": s.name, "units": dict(UNITS),
        "nodes": [{"id": k, "x": float(x), "y": float(y)} for k, (x, y) in enumerate(s.coords)],
        "elements": elements,
        "supports": [{"node": int(sp.node), "fixed": [DOF_NAMES[d] for d in range(3) if sp.fixed[d]]} for sp in s.supports],
        "ties": [{"nodes": [int(t.master), int(t.slave)], "dofs": [DOF_NAMES[d] for d in t.dofs]} for t in s.ties],
        "deck": [int(e) for e in s.deck_elements],
        "sections": [{"name": m.name, "element": int(m.element), "xi": float(m.xi)} for m in s.sections],
    }
    if damping is not None:
        out["damping"] = dict(damping)
    if results is not None:
        out["results"] = dict(results)
    return out
