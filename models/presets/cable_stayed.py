"""A parametric planar cable-stayed bridge (preset ``cable_stayed``): one or two towers.

The designer's numbers are a :class:`CableStayed`; :func:`cable_stayed_bridge` builds the
:class:`~trainbridge.models.bridge.structure.Structure`. The paper's bridge (:mod:`.paper`) is the
special case :data:`PAPER_CABLE_STAYED`, defined from that module's constants.

Geometry. The deck lies along y = 0 from x = 0: a side span, the main span and (two towers) a
second side span. Each tower stands on a fixed base ``tower_height_below`` under the deck and
rises ``tower_height_above`` over it. Each tower carries ``stays_per_side`` stays on its side-span
side and as many on its main-span side; stay k (k = 1 next to the tower) is anchored on the deck
at ``offset + (k - 1) spacing`` from the tower, skipping a position that falls on a pier, and on
the tower at anchor level k (1 = lowest) of both sides:

* ``"fan"``: every stay at the tower top;
* ``"semi-fan"``: levels ``tower_anchor_pitch`` apart, the highest at the top;
* ``"harp"``: levels spread over the tower so that the main-span stays are parallel, the
  outermost at the top.

Cables are numbered 1, 2, ... by their deck anchor from the left. The deck rests on vertical
bearings at its ends and at the side-span piers and is connected to each tower at deck level.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ..bridge.structure import Structure
from ..checks import ModelInputError
from ..constants import G_DEFAULT
from . import paper
from .cable_stayed_geometry import CONNECTIONS, TOL, anchor_distances, anchor_levels, assemble, generic_section_names

LAYOUTS = ("fan", "semi-fan", "harp")


class CableStayedInputError(ModelInputError):
    """A bad :class:`CableStayed` parameter: its ``parameter`` name, ``value`` and what was ``expected``."""

    def __init__(self, parameter: str, value, expected: str):
        super().__init__(f"{parameter} = {value!r}: expected {expected}")
        self.parameter, self.value, self.expected = parameter, value, expected


@dataclass(frozen=True)
class Section:
    """A beam's section: modulus E (Pa), area A (m^2), second moment I (m^4), mass (kg/m)."""

    E: float
    A: float
    I: float  # noqa: E741  (the second moment of area, as the structure names it)
    mass_per_length: float


@dataclass(frozen=True)
class CableStayed:
    """The parameters of a cable-stayed bridge (see the module docstring for the geometry).

    Attributes
    ----------
    spans : tuple of float
        ``(side, main, side)`` (two towers) or ``(side, main)`` (one tower), m.
    tower_height_above, tower_height_below : float
        Tower height over the deck (to the top) and under it (to the fixed base), m.
    stays_per_side : int
        Stays of each tower on each of its sides.
    deck_anchor_spacing, deck_anchor_offset : tuple of float
        ``(side, main)``: spacing of the deck anchors and distance of the first from the tower, m.
    tower_anchor_pitch : float
        Vertical spacing of the tower anchor levels, m (``"semi-fan"`` only).
    deck_side, deck_main : Section
        Deck of the side spans and of the main span.
    tower_anchorage, tower_free, tower_below : Section
        Tower in its anchor zone, above the deck under the anchors, and under the deck.
    cable_modulus : float
        Young's modulus of the stays, Pa.
    cable_areas : tuple of float or None
        Areas of one tower's ``2 stays_per_side`` stays in number order (side span from its end
        to the tower, then main span from the tower), m^2; the other tower mirrors them.
    cable_masses : tuple of float or None
        Their masses, kg/m (default ``cable_density`` times the area).
    cable_stress : float or None
        Target dead-load stress, Pa: sizes the areas instead of ``cable_areas`` (a main-span stay
        carrying the deck weight of one anchor spacing, a side-span stay balancing it at the
        tower, :func:`sized_areas`).
    cable_density : float
        Density of the stays, kg/m^3, for masses not given.
    side_piers : tuple of float
        Intermediate piers of each side span, m from the deck end (mirrored on the right).
    connections : tuple of str
        Deck-tower connection per tower, left to right: ``"hinge"``, ``"sliding"`` or ``"fixed"``.
    deck_element_length : float
        Longest deck element, m: the deck is meshed between its anchors, piers and towers.
    tower_elements_below, tower_elements_free : int
        Tower elements under the deck and above it under the anchors (one per anchor pitch above).
    section_names : tuple of (str, str)
        Renamed monitored sections ``(generic name, name)`` (see :func:`generic_section_names`).
    name : str
        Structure name.
    """

    spans: tuple[float, ...]
    tower_height_above: float
    tower_height_below: float
    stays_per_side: int
    deck_anchor_spacing: tuple[float, float]
    deck_anchor_offset: tuple[float, float]
    deck_side: Section
    deck_main: Section
    tower_anchorage: Section
    tower_free: Section
    tower_below: Section
    cable_modulus: float
    layout: str = "semi-fan"
    tower_anchor_pitch: float = 2.5
    cable_areas: tuple[float, ...] | None = None
    cable_masses: tuple[float, ...] | None = None
    cable_stress: float | None = None
    cable_density: float = 7850.0
    side_piers: tuple[float, ...] = ()
    connections: tuple[str, ...] = ("hinge", "sliding")
    deck_element_length: float = 10.0
    tower_elements_below: int = 3
    tower_elements_free: int = 2
    section_names: tuple[tuple[str, str], ...] = ()
    name: str = "cable_stayed"

    def __post_init__(self) -> None:
        _check(self)

    @property
    def n_towers(self) -> int:
        return len(self.spans) - 1


def _bad(parameter: str, value, expected: str) -> CableStayedInputError:
    return CableStayedInputError(parameter, value, expected)


def _positive(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or not math.isfinite(value) \
            or value <= 0:
        raise _bad(name, value, "a finite number > 0")
    return float(value)


def _numbers(name: str, values, length: int | None = None) -> tuple[float, ...]:
    if not isinstance(values, (tuple, list)) or (length is not None and len(values) != length):
        raise _bad(name, values, f"a sequence of {length} numbers" if length else "a sequence of numbers")
    return tuple(_positive(f"{name}[{k}]", v) for k, v in enumerate(values))


def _count(name: str, value, low: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise _bad(name, value, f"an integer >= {low}")
    return int(value)


def _check(s: CableStayed) -> None:
    """Every parameter of ``s``, then the geometry they make (anchors on the deck, in the tower)."""
    if not isinstance(s.spans, (tuple, list)) or len(s.spans) not in (2, 3):
        raise _bad("spans", s.spans, "(side, main) or (side, main, side), m")
    _numbers("spans", s.spans)
    for key in ("tower_height_above", "tower_height_below", "tower_anchor_pitch", "cable_modulus",
                "cable_density", "deck_element_length"):
        _positive(key, getattr(s, key))
    _count("stays_per_side", s.stays_per_side)
    _count("tower_elements_below", s.tower_elements_below)
    _count("tower_elements_free", s.tower_elements_free)
    _numbers("deck_anchor_spacing", s.deck_anchor_spacing, 2)
    _numbers("deck_anchor_offset", s.deck_anchor_offset, 2)
    if s.layout not in LAYOUTS:
        raise _bad("layout", s.layout, f"one of {list(LAYOUTS)}")
    for f in fields(s):
        if f.type == "Section":
            sec = getattr(s, f.name)
            if not isinstance(sec, Section):
                raise _bad(f.name, sec, "a Section (E Pa, A m^2, I m^4, mass_per_length kg/m)")
            for key in ("E", "A", "I", "mass_per_length"):
                _positive(f"{f.name}.{key}", getattr(sec, key))
    _check_cables(s)
    _check_supports(s)
    _check_anchors(s)
    names = generic_section_names(s)
    for generic, new in s.section_names:
        if generic not in names:
            raise _bad("section_names", generic, f"a monitored section of this bridge ({list(names)})")
        if not isinstance(new, str) or not new:
            raise _bad(f"section_names.{generic}", new, "a non-empty name")


def _check_cables(s: CableStayed) -> None:
    n = 2 * s.stays_per_side
    if (s.cable_areas is None) == (s.cable_stress is None):
        raise _bad("cable_areas", s.cable_areas, "either cable_areas or cable_stress (not both, not neither)")
    if s.cable_areas is not None:
        _numbers("cable_areas", s.cable_areas, n)
    else:
        _positive("cable_stress", s.cable_stress)
    if s.cable_masses is not None:
        if s.cable_areas is None:
            raise _bad("cable_masses", s.cable_masses, "cable masses only with cable_areas")
        _numbers("cable_masses", s.cable_masses, n)


def _check_supports(s: CableStayed) -> None:
    piers = _numbers("side_piers", s.side_piers) if len(s.side_piers) else ()
    side = min(s.spans[0], s.spans[-1]) if s.n_towers == 2 else s.spans[0]
    if any(b - a <= TOL for a, b in zip((0.0,) + piers, piers + (side,))):
        raise _bad("side_piers", s.side_piers, f"distances from the deck end ascending within (0, {side:g}) m")
    if not isinstance(s.connections, (tuple, list)) or len(s.connections) != s.n_towers:
        raise _bad("connections", s.connections, f"one connection per tower ({s.n_towers})")
    for k, c in enumerate(s.connections):
        if not isinstance(c, str) or c not in CONNECTIONS:
            raise _bad(f"connections[{k}]", c, f"one of {list(CONNECTIONS)}")
    if all(c == "sliding" for c in s.connections):  # the deck would slide away along x
        raise _bad("connections", s.connections, "at least one 'hinge' or 'fixed' (the deck needs a longitudinal restraint)")


def _check_anchors(s: CableStayed) -> None:
    n = s.stays_per_side
    if s.layout == "semi-fan" and s.tower_anchor_pitch * (n - 1) >= s.tower_height_above - TOL:
        raise _bad("tower_anchor_pitch", s.tower_anchor_pitch,
                   f"an anchor zone ({n - 1} pitches) shorter than the tower over the deck "
                   f"(tower_height_above = {s.tower_height_above:g} m)")
    main_reach = s.spans[1] / 2 if s.n_towers == 2 else s.spans[1]
    sides = [("side", 0, s.spans[0])] + ([("side", 0, s.spans[2])] if s.n_towers == 2 else [])
    for which, k, reach in sides + [("main", 1, main_reach)]:
        what = "a side span" if which == "side" else ("half the main span" if s.n_towers == 2 else "the main span")
        if s.deck_anchor_offset[k] >= reach - TOL:
            raise _bad(f"deck_anchor_offset[{k}]", s.deck_anchor_offset[k],
                       f"a first {which}-span anchor within {what} ({reach:g} m from the tower)")
        if len(anchor_distances(s, which, reach)) < n:  # more stays than anchor positions
            raise _bad("stays_per_side", n, f"stays whose {which}-span anchors (offset {s.deck_anchor_offset[k]:g} m, "
                       f"spacing {s.deck_anchor_spacing[k]:g} m) fit within {what} ({reach:g} m from the tower)")


def sized_areas(s: CableStayed, g: float = G_DEFAULT) -> np.ndarray:
    """Stay areas of one tower from ``cable_stress``, m^2, in number order (see ``cable_areas``).

    Main-span stay k carries the deck weight of one anchor spacing (its tributary length) along
    its chord, ``T = w s / sin(theta)``; side-span stay k balances its horizontal pull on the tower
    at their common level, so that the dead load bends the tower little. ``A = T / cable_stress``.
    An estimate: the dead-load analysis settles the tensions (the stresses scatter about the target).
    """
    levels = anchor_levels(s)
    d_main = anchor_distances(s, "main", s.spans[1] / s.n_towers)
    d_side = anchor_distances(s, "side", s.spans[0])
    chord_main, chord_side = np.hypot(d_main, levels), np.hypot(d_side, levels)
    t_main = s.deck_main.mass_per_length * g * s.deck_anchor_spacing[1] * chord_main / levels
    t_side = t_main * (d_main / chord_main) / (d_side / chord_side)
    return np.concatenate([t_side[::-1], t_main]) / s.cable_stress  # side stays numbered from the end inwards


def cable_properties(s: CableStayed) -> tuple[np.ndarray, np.ndarray]:
    """Areas (m^2) and masses (kg/m) of one tower's stays in number order."""
    if s.cable_areas is not None:
        A = np.array(s.cable_areas, dtype=float)
        m = s.cable_density * A if s.cable_masses is None else np.array(s.cable_masses, dtype=float)
        return A, m
    A = sized_areas(s)
    return A, s.cable_density * A


def cable_stayed_bridge(spec: CableStayed) -> Structure:
    """The planar cable-stayed bridge of ``spec``.

    Parameters
    ----------
    spec : CableStayed
        The bridge's parameters (checked when it was made).

    Returns
    -------
    Structure
        Deck nodes first (x ascending, y = 0), then each tower base to top; elements: deck beams,
        tower beams, stays by number. Members are grouped ``deck_side``, ``deck_main``,
        ``tower_below_deck_<X>``, ``tower_below_anchors_<X>``, ``tower_anchorage_<X>`` (``X`` the
        tower's support letter, :func:`~.cable_stayed_geometry.support_labels`) and ``cable``.
    """
    areas, masses = cable_properties(spec)
    return assemble(spec, areas, masses)


# ----------------------------------------------------------------------------- the paper's bridge
def _paper_section(E: float, table1: tuple[float, float, float]) -> Section:
    """A Table 1 row ``(A m^2, I m^4, mass t/m)`` with its modulus (Pa) as a :class:`Section`."""
    a, inertia, mass = table1
    return Section(E, a, inertia, mass * 1000.0)


#: The paper's monitored sections (section 5) by their generic names.
PAPER_SECTION_NAMES = (("side_mid_1", "G"), ("pier_1", "H"), ("side_mid_2", "B"), ("tower_deck", "S"),
                       ("tower_base", "R"), ("tower_below_deck", "S_tower"))
_PAPER_CABLES = [paper.cable_section(j) for j in range(1, 2 * paper.N_ANCHOR_LEVELS + 1)]
#: Deck element lengths of the paper's side and main spans, m: a stay at every node.
_PAPER_PITCH = ((paper.X_TOWER_C - paper.X_PIER_A) / paper.N_SIDE, (paper.X_TOWER_D - paper.X_TOWER_C) / paper.N_MAIN)

#: :mod:`.paper`'s bridge as a :class:`CableStayed`: ``cable_stayed_bridge(PAPER_CABLE_STAYED)``
#: builds the structure of :func:`~.paper.paper_bridge`.
PAPER_CABLE_STAYED = CableStayed(
    spans=(paper.X_TOWER_C - paper.X_PIER_A, paper.X_TOWER_D - paper.X_TOWER_C, paper.X_PIER_F - paper.X_TOWER_D),
    tower_height_above=paper.TOWER_ABOVE_DECK,
    tower_height_below=paper.TOWER_BELOW_DECK,
    stays_per_side=paper.N_ANCHOR_LEVELS,
    deck_anchor_spacing=_PAPER_PITCH,
    deck_anchor_offset=_PAPER_PITCH,
    deck_side=_paper_section(paper.E_CONCRETE, paper.DECK_SIDE),
    deck_main=_paper_section(paper.E_STEEL, paper.DECK_MAIN),
    tower_anchorage=_paper_section(paper.E_CONCRETE, paper.TOWER_ANCHOR),
    tower_free=_paper_section(paper.E_CONCRETE, paper.TOWER_FREE),
    tower_below=_paper_section(paper.E_CONCRETE, paper.TOWER_BELOW),
    cable_modulus=paper.E_STEEL,
    layout="semi-fan",
    tower_anchor_pitch=paper.ANCHOR_PITCH,
    cable_areas=tuple(a for a, _ in _PAPER_CABLES),
    cable_masses=tuple(m for _, m in _PAPER_CABLES),
    side_piers=(paper.X_PIER_B - paper.X_PIER_A,),
    connections=("hinge", "sliding"),
    deck_element_length=_PAPER_PITCH[1],
    tower_elements_below=paper.N_TOWER_BELOW,
    tower_elements_free=paper.N_TOWER_FREE,
    section_names=PAPER_SECTION_NAMES,
    name="paper",
)
