"""``[bridge] preset = "cable_stayed"``: the keys of the parametric cable-stayed bridge.

Every key is a field of :class:`~trainbridge.models.presets.cable_stayed.CableStayed` under the
same name, with its unit, bounds and the paper's number as default, so that
``preset = "cable_stayed"`` alone is the paper's bridge (:data:`PAPER_CABLE_STAYED`). The
sections are sub-tables, e.g. ``[bridge.deck_main]`` with ``E`` (Pa), ``A`` (m^2), ``I`` (m^4)
and ``mass_per_length`` (kg/m). Every problem is one :class:`ScenarioError` naming its key path.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any

from trainbridge.models.presets.cable_stayed import (
    LAYOUTS,
    PAPER_CABLE_STAYED,
    PAPER_SECTION_NAMES,
    CableStayed,
    CableStayedInputError,
    Section,
    cable_stayed_bridge,
)
from trainbridge.models.presets.cable_stayed_geometry import CONNECTIONS, generic_section_names, support_x
from trainbridge.models.bridge.structure import Structure

from .errors import ScenarioError
from .schema import Table

#: The section sub-tables, as the dataclass names them.
SECTIONS = ("deck_side", "deck_main", "tower_anchorage", "tower_free", "tower_below")
#: Most deck elements (the deck-restricted inverse is dense, as for the beam presets).
MAX_DECK_ELEMENTS = 2000
#: Name of the structure a scenario builds.
NAME = "cable_stayed"
_P = PAPER_CABLE_STAYED


def cable_stayed_table(t: Table) -> dict[str, Any]:
    """The resolved keys of a ``[bridge]`` table with ``preset = "cable_stayed"`` (defaults: the paper's).

    Reads only this preset's keys (``damping`` and ``reduction`` stay with the caller), then builds
    the bridge once, so that a geometry that does not fit (stays off the deck, an anchor zone
    taller than the tower) is refused here, by the key that caused it.

    Raises
    ------
    ScenarioError
        The first bad key: its path, its value and what was expected.
    """
    spans = t.number_list("spans", list(_P.spans), low=0, low_open=True, high=5000.0, unit="m")
    out: dict[str, Any] = {"spans": spans}
    if len(out["spans"]) not in (2, 3):
        raise ScenarioError(f"{t.path}.spans", out["spans"], "[side, main] (one tower) or [side, main, side] (two towers), m")
    for key in ("tower_height_above", "tower_height_below"):
        out[key] = t.number(key, getattr(_P, key), low=0, low_open=True, high=1000.0, unit="m")
    n = out["stays_per_side"] = t.integer("stays_per_side", _P.stays_per_side, low=1, high=200)
    out["layout"] = t.choice("layout", LAYOUTS, _P.layout)
    if out["layout"] == "semi-fan":
        out["tower_anchor_pitch"] = t.number("tower_anchor_pitch", _P.tower_anchor_pitch, low=0, low_open=True,
                                             high=100.0, unit="m")
    elif t.has("tower_anchor_pitch"):
        raise ScenarioError(f"{t.path}.tower_anchor_pitch", t.data["tower_anchor_pitch"],
                            "only with layout = 'semi-fan' (a fan's stays meet at the top, a harp's spread over the tower)")
    for key in ("deck_anchor_spacing", "deck_anchor_offset"):
        out[key] = t.number_list(key, list(getattr(_P, key)), length=2, low=0, low_open=True, high=1000.0, unit="m")
    for key in SECTIONS:
        out[key] = _section(t.table(key), getattr(_P, key))
    out["cable_modulus"] = t.number("cable_modulus", _P.cable_modulus, low=1e9, high=1e13, unit="Pa")
    out["cable_density"] = t.number("cable_density", _P.cable_density, low=100.0, high=20000.0, unit="kg/m^3")
    out.update(_cables(t, n, out["cable_density"]))
    out["side_piers"] = t.number_list("side_piers", list(_P.side_piers), low=0, low_open=True, high=5000.0,
                                      unit="m", min_length=0)
    out["connections"] = _connections(t, len(out["spans"]) - 1)
    out["deck_element_length"] = t.number("deck_element_length", _P.deck_element_length, low=0.1, high=1000.0, unit="m")
    for key in ("tower_elements_below", "tower_elements_free"):
        out[key] = t.integer(key, getattr(_P, key), low=1, high=200)
    n_deck = len(cable_stayed_structure(out, t.path).deck_elements)
    if n_deck > MAX_DECK_ELEMENTS:
        raise ScenarioError(f"{t.path}.deck_element_length", out["deck_element_length"],
                            f"at most {MAX_DECK_ELEMENTS} deck elements (this length makes {n_deck})")
    return out


def _section(t: Table, default: Section) -> dict[str, float]:
    """A section sub-table; bounds far outside any bridge, as for the beam presets."""
    out = {"E": t.number("E", default.E, low=1e6, high=1e13, unit="Pa"),
           "A": t.number("A", default.A, low=1e-6, high=1e5, unit="m^2"),
           "I": t.number("I", default.I, low=1e-8, high=1e6, unit="m^4"),
           "mass_per_length": t.number("mass_per_length", default.mass_per_length, low=1.0, high=1e7, unit="kg/m")}
    t.done()
    return out


def _cables(t: Table, n: int, density: float) -> dict[str, Any]:
    """``cable_areas`` (with ``cable_masses``) or ``cable_stress``; the paper's stays by default."""
    if t.has("cable_stress"):
        for key in ("cable_areas", "cable_masses"):
            if t.has(key):
                raise ScenarioError(f"{t.path}.{key}", t.data[key],
                                    "either cable_areas (+ cable_masses) or cable_stress, not both")
        return {"cable_stress": t.number("cable_stress", low=0, low_open=True, high=2e9, unit="Pa")}
    count = 2 * n
    if not t.has("cable_areas") and count != len(_P.cable_areas):
        raise ScenarioError(f"{t.path}.cable_areas", "<missing>", f"{count} areas (m^2: one tower's stays in number "
                            "order) or cable_stress (Pa), for stays_per_side other than the paper's")
    areas = t.number_list("cable_areas", list(_P.cable_areas), length=count, low=0, low_open=True, high=10.0, unit="m^2")
    own = t.has("cable_areas")
    masses = t.number_list("cable_masses", None if own else list(_P.cable_masses), length=count, low=0,
                           low_open=True, high=1e5, unit="kg/m")
    return {"cable_areas": areas, "cable_masses": [density * a for a in areas] if masses is None else masses}


def _connections(t: Table, n_towers: int) -> list[str]:
    default = list(_P.connections) if n_towers == 2 else ["hinge"]
    v = t.raw("connections", default)
    if not isinstance(v, list) or len(v) != n_towers:
        raise ScenarioError(f"{t.path}.connections", v, f"a list of {n_towers} deck-tower connections, one per tower "
                            f"from the left, each one of {list(CONNECTIONS)}")
    for k, c in enumerate(v):
        if not isinstance(c, str) or c not in CONNECTIONS:
            raise ScenarioError(f"{t.path}.connections[{k}]", c, f"one of {list(CONNECTIONS)}")
    return list(v)


def _get(d: Any, key: str) -> Any:
    """A key of a resolved table (a dict, or the scenario's immutable ``Entries``)."""
    return d[key] if key in d else None


def cable_stayed_spec(d: Mapping[str, Any] | Any, path: str = "bridge", spans: Any = None) -> CableStayed:
    """The :class:`CableStayed` of a resolved ``[bridge]`` table (:func:`cable_stayed_table`).

    ``d`` is the table (a dict, or the typed scenario's ``BridgeSpec.parameters``); ``spans`` (m)
    replaces its ``spans`` (the typed scenario keeps them in ``BridgeSpec.spans``). The paper's
    section names label the sections this bridge has (G, H, B, S, M, R, S_tower).

    Raises
    ------
    ScenarioError
        A parameter the model refuses, under its key path below ``path``.
    """
    kw: dict[str, Any] = {}
    for key in ("spans", "deck_anchor_spacing", "deck_anchor_offset", "cable_areas", "cable_masses",
                "side_piers", "connections"):
        v = _get(d, key)
        kw[key] = None if v is None else tuple(v)
    if spans is not None:
        kw["spans"] = tuple(spans)
    for key in ("tower_height_above", "tower_height_below", "stays_per_side", "layout", "tower_anchor_pitch",
                "cable_modulus", "cable_stress", "cable_density", "deck_element_length",
                "tower_elements_below", "tower_elements_free"):
        v = _get(d, key)
        if v is not None:
            kw[key] = v
    for key in SECTIONS:
        sec = d[key]
        kw[key] = Section(sec["E"], sec["A"], sec["I"], sec["mass_per_length"])
    try:
        spec = CableStayed(name=NAME, **kw)
        names = generic_section_names(spec)
        return replace(spec, section_names=tuple((g, n) for g, n in PAPER_SECTION_NAMES if g in names))
    except CableStayedInputError as exc:
        raise ScenarioError(f"{path}.{exc.parameter}", exc.value, exc.expected) from None


def cable_stayed_structure(d: Mapping[str, Any] | Any, path: str = "bridge", spans: Any = None) -> Structure:
    """The structure of a resolved ``[bridge]`` table with ``preset = "cable_stayed"`` (see :func:`cable_stayed_spec`)."""
    return cable_stayed_bridge(cable_stayed_spec(d, path, spans))


def cable_stayed_spans(d: Mapping[str, Any] | Any, spans: Any = None) -> list[float]:
    """The spans between the deck's vertical supports (ends, piers, towers), m (see :func:`cable_stayed_spec`)."""
    x = support_x(cable_stayed_spec(d, spans=spans))
    return [b - a for a, b in zip(x, x[1:])]
