"""Geometry of the parametric cable-stayed bridge (:mod:`.cable_stayed`): anchors, mesh, members.

Pure functions of a :class:`~.cable_stayed.CableStayed` (read by attribute, not imported here so
that the parameters module can use them in its checks). Lengths in m.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..bridge.structure import MonitorPoint, Structure, Support, Tie

#: A :class:`~.cable_stayed.CableStayed`, read by attribute: importing it here would make the two
#: modules import each other.
CableStayed = Any

#: Deck-tower connection at deck level: tied DOFs of the deck node to the tower node.
CONNECTIONS = {"hinge": (0, 1), "sliding": (1,), "fixed": (0, 1, 2)}
#: Distance (m) under which two points along the deck or the tower are the same node.
TOL = 1e-6


def anchor_distances(s: CableStayed, which: str, reach: float) -> np.ndarray:
    """Distances of a tower's deck anchors from it, m, stay 1 first, on its ``"side"`` or ``"main"`` side.

    Positions on a pier are skipped (a stay is not anchored over a bearing); the list stops at
    ``stays_per_side`` or beyond ``reach`` (m), so a short list means the stays do not fit.
    """
    k = 0 if which == "side" else 1
    offset, spacing = s.deck_anchor_offset[k], s.deck_anchor_spacing[k]
    # the piers, as distances from the tower (side spans; their deck end lies at ``reach``)
    avoid = [reach - p for p in s.side_piers] if which == "side" else []
    out: list[float] = []
    j = 0
    while len(out) < s.stays_per_side:
        d = offset + j * spacing
        if d >= reach - TOL:
            break
        if all(abs(d - a) > TOL for a in avoid):
            out.append(d)
        j += 1
    return np.array(out)


def anchor_levels(s: CableStayed) -> np.ndarray:
    """Height over the deck of tower anchor levels 1 (lowest) .. ``stays_per_side``, m."""
    n, top = s.stays_per_side, s.tower_height_above
    if s.layout == "fan":
        return np.full(n, top)
    if s.layout == "semi-fan":
        return np.linspace(top - s.tower_anchor_pitch * (n - 1), top, n)
    d = anchor_distances(s, "main", s.spans[1] / 2 if s.n_towers == 2 else s.spans[1])
    return top * d / d[-1]  # harp: parallel main-span stays, the outermost at the top



@dataclass(frozen=True)
class _Layout:
    """Positions along the deck, m: deck ends, towers (with the side their side span lies on), piers."""

    length: float
    towers: tuple[tuple[float, int], ...]  # (x, -1 when the side span is on the left, else +1)
    piers: tuple[float, ...]
    midspan: float


def _layout(s: CableStayed) -> _Layout:
    x_left = s.spans[0]
    length = float(sum(s.spans))
    piers = [p for p in s.side_piers]
    towers = [(x_left, -1)]
    if s.n_towers == 2:
        towers.append((x_left + s.spans[1], +1))
        piers += [length - p for p in reversed(s.side_piers)]
    return _Layout(length, tuple(towers), tuple(float(p) for p in piers), x_left + s.spans[1] / 2)


def _stay_anchors(s: CableStayed, lay: _Layout) -> list[tuple[float, int, int]]:
    """Every stay as ``(deck x m, tower index, anchor level 0-based)``, ordered by deck x."""
    out = []
    for t, (xt, side_dir) in enumerate(lay.towers):
        side_reach = xt if side_dir < 0 else lay.length - xt
        main_reach = s.spans[1] / 2 if s.n_towers == 2 else s.spans[1]
        for which, reach, direction in (("side", side_reach, side_dir), ("main", main_reach, -side_dir)):
            for k, d in enumerate(anchor_distances(s, which, reach)):
                out.append((xt + direction * d, t, k))
    return sorted(out, key=lambda a: a[0])


def _deck_x(s: CableStayed, lay: _Layout, anchors: Sequence[float]) -> np.ndarray:
    """Deck node abscissae, m: ends, piers, towers, midspan and anchors, with intervals meshed so
    that no element is longer than ``deck_element_length``."""
    keys = sorted([0.0, lay.length, lay.midspan, *lay.piers, *(x for x, _ in lay.towers), *anchors])
    points = [keys[0]]
    for x in keys[1:]:
        if x - points[-1] > TOL:
            points.append(x)
    xs = [points[0]]
    for a, b in zip(points, points[1:]):
        n = max(1, math.ceil((b - a) / s.deck_element_length - 1e-9))
        xs += list(np.linspace(a, b, n + 1)[1:])
    return np.array(xs)


def _node_at(xs: np.ndarray, x: float) -> int:
    k = int(np.argmin(np.abs(xs - x)))
    if abs(xs[k] - x) > TOL:
        raise AssertionError(f"no deck node at x = {x} m")  # every key point is a node by construction
    return k


def _tower_y(s: CableStayed) -> tuple[np.ndarray, int, np.ndarray]:
    """Tower node heights from the base (m), the deck-level node and the node of each anchor level.

    Node indices count from the tower base; anchor level k of :func:`anchor_levels` is the node
    ``level_nodes[k]`` (all the top node for a fan).
    """
    levels = anchor_levels(s)
    distinct = np.unique(levels)
    ys = np.concatenate([
        np.linspace(-s.tower_height_below, 0.0, s.tower_elements_below + 1),
        np.linspace(0.0, distinct[0], s.tower_elements_free + 1)[1:],
        distinct[1:],
    ])
    first_anchor = s.tower_elements_below + s.tower_elements_free
    return ys, s.tower_elements_below, first_anchor + np.searchsorted(distinct, levels)


def _deck_rows(s: CableStayed, xs: np.ndarray, lay: _Layout) -> list[tuple]:
    """Deck beams left to right: side-span section outside the towers, main-span section between."""
    x_first, x_last = lay.towers[0][0], lay.towers[-1][0] if s.n_towers == 2 else lay.length
    rows = []
    for k in range(len(xs) - 1):
        side = xs[k] < x_first - 1e-9 or (s.n_towers == 2 and xs[k] >= x_last - 1e-9)
        sec, group = (s.deck_side, "deck_side") if side else (s.deck_main, "deck_main")
        rows.append((k, k + 1, "beam", sec.E, sec.A, sec.I, sec.mass_per_length, group, 0))
    return rows


def _tower_rows(s: CableStayed, ids: np.ndarray, label: str) -> list[tuple]:
    """One tower's beams, base to top: under the deck, free, anchor zone."""
    rows = []
    for k in range(len(ids) - 1):
        if k < s.tower_elements_below:
            sec, g = s.tower_below, "tower_below_deck"
        elif k < s.tower_elements_below + s.tower_elements_free:
            sec, g = s.tower_free, "tower_below_anchors"
        else:
            sec, g = s.tower_anchorage, "tower_anchorage"
        rows.append((int(ids[k]), int(ids[k + 1]), "beam", sec.E, sec.A, sec.I, sec.mass_per_length, f"{g}_{label}", 0))
    return rows


def support_labels(s: CableStayed) -> tuple[str, ...]:
    """Letters of the vertical supports from the left (ends, piers and towers): A, B, C, ..."""
    return tuple(chr(ord("A") + k) for k in range(len(support_x(s))))


def _tower_labels(s: CableStayed, lay: _Layout) -> list[str]:
    xs = list(support_x(s))
    return [support_labels(s)[xs.index(x)] for x, _ in lay.towers]


def _cable_rows(s: CableStayed, stays, xs: np.ndarray, towers: list[np.ndarray], level_nodes: np.ndarray,
                areas: np.ndarray, masses: np.ndarray, right: list[bool]) -> list[tuple]:
    """The stays in number order (deck anchors from the left), deck node first.

    ``areas`` and ``masses`` are one tower's, in its number order; a tower whose side span lies on
    the right (``right``) is the mirror image of the left one, so it takes them reversed.
    """
    seen = [0] * len(towers)
    rows = []
    for number, (x, t, k) in enumerate(stays, start=1):
        i = seen[t]
        seen[t] += 1
        j = len(areas) - 1 - i if right[t] else i
        rows.append((_node_at(xs, x), int(towers[t][level_nodes[k]]), "cable", s.cable_modulus,
                     float(areas[j]), 0.0, float(masses[j]), "cable", number))
    return rows


def _deck_point(xs: np.ndarray, x: float) -> tuple[int, float]:
    """Deck element and fraction along it at ``x`` (m); a node is the end (1) of the element before it."""
    k = int(np.searchsorted(xs, x - TOL))
    if k == 0:
        return 0, 0.0
    if abs(xs[k] - x) <= TOL:
        return k - 1, 1.0
    return k - 1, float((x - xs[k - 1]) / (xs[k] - xs[k - 1]))


def generic_section_names(s: CableStayed) -> tuple[str, ...]:
    """Monitored sections, in order: the middle of each part of the left side span between its
    supports (``side_mid_1`` from the end) and its piers (``pier_1`` ...), the deck at the left
    tower (``tower_deck``), mid main span (``M``), the left tower's base (``tower_base``) and its
    top just under the deck (``tower_below_deck``)."""
    out = []
    for k in range(len(s.side_piers) + 1):
        out.append(f"side_mid_{k + 1}")
        if k < len(s.side_piers):
            out.append(f"pier_{k + 1}")
    return tuple(out) + ("tower_deck", "M", "tower_base", "tower_below_deck")


def _sections(s: CableStayed, xs: np.ndarray, lay: _Layout, first_tower_element: int) -> tuple[MonitorPoint, ...]:
    x_tower = lay.towers[0][0]
    bounds = [0.0, *(p for p in lay.piers if p < x_tower), x_tower]
    points = []
    for a, b in zip(bounds, bounds[1:]):
        points.append(_deck_point(xs, 0.5 * (a + b)))
        if b < x_tower:
            points.append(_deck_point(xs, b))
    points += [_deck_point(xs, x_tower), _deck_point(xs, lay.midspan),
               (first_tower_element, 0.0), (first_tower_element + s.tower_elements_below - 1, 1.0)]
    rename = dict(s.section_names)
    return tuple(MonitorPoint(rename.get(n, n), e, xi) for n, (e, xi) in zip(generic_section_names(s), points))


def _boundary(s: CableStayed, xs: np.ndarray, lay: _Layout, towers: list[np.ndarray],
              deck_level: int) -> tuple[tuple[Support, ...], tuple[Tie, ...]]:
    """Fixed tower bases, vertical bearings at the deck ends and piers, the deck tied to each tower."""
    supports = [Support(int(ids[0]), (True, True, True)) for ids in towers]
    for x in sorted([0.0, lay.length, *lay.piers]):
        supports.append(Support(_node_at(xs, x), (False, True, False)))
    ties = tuple(Tie(int(ids[deck_level]), _node_at(xs, xt), CONNECTIONS[c])
                 for ids, (xt, _), c in zip(towers, lay.towers, s.connections))
    return tuple(supports), ties


def assemble(s: CableStayed, areas: np.ndarray, masses: np.ndarray) -> Structure:
    """The structure of ``s`` with one tower's stay areas (m^2) and masses (kg/m) in number order.

    Nodes: the deck (x ascending, y = 0), then each tower from its base to its top, left to
    right. Elements: the deck beams, each tower's beams, then the stays in number order.
    """
    lay = _layout(s)
    stays = _stay_anchors(s, lay)
    xs = _deck_x(s, lay, [x for x, _, _ in stays])
    n_deck = len(xs)
    ys, deck_level, level_nodes = _tower_y(s)
    coords = [np.column_stack([xs, np.zeros_like(xs)])]
    rows = _deck_rows(s, xs, lay)
    towers = []
    for t, ((xt, _), label) in enumerate(zip(lay.towers, _tower_labels(s, lay))):
        towers.append(np.arange(n_deck + t * len(ys), n_deck + (t + 1) * len(ys)))
        coords.append(np.column_stack([np.full(len(ys), xt), ys]))
        rows += _tower_rows(s, towers[-1], label)
    rows += _cable_rows(s, stays, xs, towers, level_nodes, areas, masses, [d > 0 for _, d in lay.towers])
    supports, ties = _boundary(s, xs, lay, towers, deck_level)
    node_i, node_j, kind, E, A, I, m, group, number = zip(*rows)  # noqa: E741
    return Structure(
        name=s.name, coords=np.vstack(coords), conn=np.array(list(zip(node_i, node_j)), dtype=int),
        kind=tuple(kind), E=np.array(E, dtype=float), A=np.array(A, dtype=float), I=np.array(I, dtype=float),
        mass_per_length=np.array(m, dtype=float), group=tuple(group), cable_no=np.array(number, dtype=int),
        supports=supports, ties=ties, deck_elements=np.arange(n_deck - 1),
        sections=_sections(s, xs, lay, n_deck - 1),
    )


def support_x(s: CableStayed) -> tuple[float, ...]:
    """Abscissae of the deck's vertical supports from the left (ends, piers, towers), m."""
    lay = _layout(s)
    return tuple(sorted([0.0, lay.length, *lay.piers, *(x for x, _ in lay.towers)]))
