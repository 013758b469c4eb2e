"""Model data of a planar bridge: frozen dataclasses of arrays, no results stored here.

DOFs are numbered 3 per node, ``[ux, uy, rz]`` (m, m, rad), node ``n`` owning ``3n .. 3n+2``.
Global axes: x along the deck from its left end, y upward, rotations counter-clockwise.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

BEAM = "beam"
CABLE = "cable"
DOF_NAMES = ("ux", "uy", "rz")


@dataclass(frozen=True)
class Support:
    """A node restrained to the ground.

    Attributes
    ----------
    node : int
        Node index.
    fixed : tuple of bool
        Restrained ``(ux, uy, rz)``.
    """

    node: int
    fixed: tuple[bool, bool, bool]


@dataclass(frozen=True)
class Tie:
    """Equal displacements of two nodes in the listed DOFs (the ``slave`` follows the ``master``).

    Used for the deck-tower connections: translations tied (hinge) or only the vertical one
    (sliding bearing).
    """

    master: int
    slave: int
    dofs: tuple[int, ...]


@dataclass(frozen=True)
class MonitorPoint:
    """A named section where responses are recovered: element index and position along it.

    Attributes
    ----------
    name : str
        Section name (e.g. ``"G"``).
    element : int
        Element index.
    xi : float
        Position along the element, fraction of its length (0 at node i, 1 at node j).
    """

    name: str
    element: int
    xi: float


@dataclass(frozen=True)
class Structure:
    """A planar frame of beams and cables.

    Attributes
    ----------
    name : str
        Model name.
    coords : ndarray, shape (n_nodes, 2)
        Node coordinates x, y, m.
    conn : ndarray of int, shape (n_elements, 2)
        End nodes (i, j) of each element.
    kind : tuple of str
        ``"beam"`` or ``"cable"`` per element.
    E, A, I : ndarray, shape (n_elements,)
        Modulus (Pa), area (m^2), second moment of area (m^4; 0 for cables).
    mass_per_length : ndarray, shape (n_elements,)
        kg/m.
    group : tuple of str
        Member group per element (``"deck_side"``, ``"deck_main"``, ``"tower"``, ``"cable"`` ...).
    cable_no : ndarray of int, shape (n_elements,)
        Cable number (1-based) or 0 for beams.
    supports, ties : tuple
        Boundary conditions and deck-tower connections.
    deck_elements : ndarray of int
        Deck elements ordered along x; the deck is a horizontal line of beams carrying the train.
    sections : tuple of MonitorPoint
        Named sections (the paper's G, H, B, S, M, R ...).
    pretension : ndarray, shape (n_elements,)
        Cable pretension targets, N (0 for beams), set by the preset or by the dead-load solver.
    """

    name: str
    coords: np.ndarray
    conn: np.ndarray
    kind: tuple[str, ...]
    E: np.ndarray
    A: np.ndarray
    I: np.ndarray
    mass_per_length: np.ndarray
    group: tuple[str, ...]
    cable_no: np.ndarray
    supports: tuple[Support, ...]
    ties: tuple[Tie, ...] = ()
    deck_elements: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    sections: tuple[MonitorPoint, ...] = ()

    def __post_init__(self) -> None:
        ne = len(self.conn)
        for name in ("E", "A", "I", "mass_per_length", "cable_no"):
            arr = getattr(self, name)
            if len(arr) != ne:
                raise ValueError(f"Structure.{name} has {len(arr)} entries, expected one per element ({ne})")
        if len(self.kind) != ne or len(self.group) != ne:
            raise ValueError("Structure.kind and Structure.group need one entry per element")
        bad = [k for k in self.kind if k not in (BEAM, CABLE)]
        if bad:
            raise ValueError(f"unknown element kind {bad[0]!r}, expected 'beam' or 'cable'")
        if np.any(self.conn < 0) or np.any(self.conn >= len(self.coords)):
            raise ValueError("element connectivity refers to a node that does not exist")
        L = self.lengths
        if np.any(L <= 0):
            e = int(np.argmin(L))
            raise ValueError(f"element {e} has zero length (nodes {self.conn[e].tolist()})")
        for name in ("E", "A", "mass_per_length"):
            arr = getattr(self, name)
            if np.any(~np.isfinite(arr)) or np.any(arr < 0) or (name != "mass_per_length" and np.any(arr <= 0)):
                raise ValueError(f"Structure.{name} must be finite and positive, got {float(arr.min())!r}")
        beams = np.array([k == BEAM for k in self.kind])
        if np.any(self.I[beams] <= 0):
            raise ValueError("every beam needs a positive second moment of area I")

    # --- derived geometry (cheap, recomputed; nothing cached on the model) ---
    @property
    def n_nodes(self) -> int:
        return len(self.coords)

    @property
    def n_dofs(self) -> int:
        return 3 * len(self.coords)

    @property
    def n_elements(self) -> int:
        return len(self.conn)

    @property
    def lengths(self) -> np.ndarray:
        d = self.coords[self.conn[:, 1]] - self.coords[self.conn[:, 0]]
        return np.hypot(d[:, 0], d[:, 1])

    @property
    def is_cable(self) -> np.ndarray:
        return np.array([k == CABLE for k in self.kind])

    @property
    def cable_elements(self) -> np.ndarray:
        """Element index of each cable, ordered by cable number."""
        idx = np.flatnonzero(self.cable_no > 0)
        return idx[np.argsort(self.cable_no[idx])]

    @property
    def deck_x(self) -> tuple[float, float]:
        """Extent of the deck along x, m."""
        if len(self.deck_elements) == 0:
            raise ValueError(f"structure {self.name!r} has no deck")
        n = self.conn[self.deck_elements]
        xs = self.coords[n.ravel(), 0]
        return float(xs.min()), float(xs.max())

    def element_dofs(self, e: int) -> np.ndarray:
        i, j = self.conn[e]
        return np.array([3 * i, 3 * i + 1, 3 * i + 2, 3 * j, 3 * j + 1, 3 * j + 2])

    def locate_on_deck(self, x: float) -> tuple[int, float]:
        """Deck element and local fraction ``xi`` at abscissa ``x`` (m).

        Raises
        ------
        ValueError
            If ``x`` lies off the deck.
        """
        x0, x1 = self.deck_x
        if not (x0 - 1e-9 <= x <= x1 + 1e-9):
            raise ValueError(f"x = {x!r} m is off the deck, expected {x0} <= x <= {x1}")
        ends = self.coords[self.conn[self.deck_elements], 0]  # (nd, 2)
        k = int(np.searchsorted(ends[:, 1], x - 1e-9))
        k = min(k, len(self.deck_elements) - 1)
        xa, xb = ends[k]
        return int(self.deck_elements[k]), float(np.clip((x - xa) / (xb - xa), 0.0, 1.0))

    def section(self, name: str) -> MonitorPoint:
        for s in self.sections:
            if s.name == name:
                return s
        raise KeyError(f"no section named {name!r}; known: {[s.name for s in self.sections]}")

    def cable_element(self, number: int) -> int:
        hits = np.flatnonzero(self.cable_no == number)
        if len(hits) != 1:
            raise ValueError(f"cable {number!r} does not exist, expected 1..{int(self.cable_no.max())}")
        return int(hits[0])
