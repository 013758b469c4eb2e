"""The linearised bridge used by the dynamic analyses: reduced M, C, K and deck interpolation.

``LinearBridge`` is data only; it is built once from a :class:`Structure` and its dead-load state
by :func:`linearise`. Displacements in the dynamic analysis are measured from the dead-load state.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp

from .assembly import assemble_mass, constraint_map, reduce
from .damping import code_rayleigh, rayleigh_ratios, vertical_mask
from .elements import hermite
from .modal import natural_modes, rayleigh_from_modes
from .statics import DeadLoadState, StaticsOptions, solve_dead_load, tangent_stiffness
from .structure import Structure

log = logging.getLogger(__name__)

#: Distance (m) within which a point beyond a deck end still counts as on the deck.
DECK_END_TOLERANCE = 1e-7



@dataclass(frozen=True)
class Damping:
    """Bridge damping: Rayleigh constants, two damping ratios at the two lowest modes, or one
    ratio for every mode of a code check (:mod:`.damping`).

    Exactly one of ``rayleigh``, ``ratios`` or ``ratio`` is used; ``Damping()`` is undamped.
    ``ratio`` with ``modal`` (a modal bridge) gives every retained mode that ratio; without it
    (the full model) Rayleigh damping fitted at the first bending mode and at the cutoff.
    """

    rayleigh: tuple[float, float] | None = None
    ratios: tuple[float, float] | None = None
    ratio: float | None = None
    modal: bool = False

    def constants(self, freq_hz: np.ndarray) -> tuple[float, float]:
        """Rayleigh ``(alpha, beta)``, resolving ratios against the two lowest frequencies (Hz)."""
        if self.ratios is not None:
            return rayleigh_from_modes(freq_hz[0], freq_hz[1], *self.ratios)
        if self.rayleigh is not None:
            return self.rayleigh
        return 0.0, 0.0


class DeckPoints(NamedTuple):
    """Deck interpolation at a set of points (see :meth:`LinearBridge.deck_interpolation`)."""

    index: np.ndarray
    N: np.ndarray
    dN: np.ndarray
    d2N: np.ndarray
    on: np.ndarray
    element: np.ndarray


@dataclass(frozen=True)
class LinearBridge:
    """Reduced linear model of the bridge about its dead-load state.

    Attributes
    ----------
    structure : Structure
    T : sparse, (n_dofs, n)
        Map reduced -> full DOFs.
    M, C, K : sparse csc, (n, n)
        Mass (kg), Rayleigh damping (N s/m) and tangent stiffness (N/m).
    rayleigh : tuple
        ``(alpha, beta)`` used for ``C``.
    deck_ends : ndarray, (n_deck, 2)
        x of the two ends of each deck element, ascending, m.
    deck_index : ndarray of int, (n_deck, 4)
        Reduced DOF index of ``[v_i, phi_i, v_j, phi_j]`` of each deck element; ``n`` (one past the
        last) where the DOF is restrained, so that a zero-padded displacement vector can be indexed.
    frequencies_hz : ndarray
        Lowest natural frequencies about the dead-load state, Hz.
    coords : ndarray, (n_nodes, 2)
        Geometry the matrices were built in (the deformed dead-load geometry), m.
    cable_modulus : ndarray, (n_elements,)
        Modulus per element used in ``K`` (Ernst modulus at dead-load tension for cables), Pa.
    modal_ratio : float or None
        A modal bridge of a code check: the damping ratio every retained mode gets (modal
        damping, instead of ``rayleigh``); None otherwise.
    """

    structure: Structure
    T: sp.csr_matrix
    M: sp.csc_matrix
    C: sp.csc_matrix
    K: sp.csc_matrix
    rayleigh: tuple[float, float]
    deck_ends: np.ndarray
    deck_index: np.ndarray
    frequencies_hz: np.ndarray
    coords: np.ndarray
    cable_modulus: np.ndarray
    modal_ratio: float | None = None

    @property
    def n(self) -> int:
        return self.K.shape[0]

    @property
    def x_range(self) -> tuple[float, float]:
        return float(self.deck_ends[0, 0]), float(self.deck_ends[-1, 1])

    def deck_interpolation(self, x: np.ndarray) -> "DeckPoints":
        """Shape functions of the deck's vertical displacement at abscissae ``x`` (eq. 15).

        Parameters
        ----------
        x : ndarray, (m,)
            Positions along the deck, m. Points off the deck get zero rows.

        Returns
        -------
        index : ndarray of int, (m, 4)
            Reduced DOF indices (``n`` for restrained DOFs and off-deck points).
        N, dN, d2N : ndarray, (m, 4)
            Shape functions and their x-derivatives (-, 1/m, 1/m^2 for translations).
        on : ndarray of bool, (m,)
            Whether each point is on the deck.
        element : ndarray of int, (m,)
            Position of the carrying element in the deck's element list.
        """
        x = np.atleast_1d(np.asarray(x, dtype=float))
        x0, x1 = self.x_range
        # a wheel within rounding distance of a deck end counts as on the deck, so that positions
        # computed along different paths (x0 + v t, or x + v h) agree on which side they are
        on = (x >= x0 - DECK_END_TOLERANCE) & (x <= x1 + DECK_END_TOLERANCE)
        k = np.minimum(np.searchsorted(self.deck_ends[:, 1], x), len(self.deck_ends) - 1)
        xa, xb = self.deck_ends[k, 0], self.deck_ends[k, 1]
        L = xb - xa
        xi = np.clip((x - xa) / L, 0.0, 1.0)
        N, dN, d2N = hermite(xi, L)
        index = self.deck_index[k].copy()
        off = ~on
        if np.any(off):
            index[off] = self.n
            N[off] = dN[off] = d2N[off] = 0.0
        return DeckPoints(index, N, dN, d2N, on, k)


def linearise(
    structure: Structure,
    state: DeadLoadState | None,
    damping: Damping = Damping(),
    n_modes: int = 20,
) -> LinearBridge:
    """Build the reduced linear model about ``state`` (``None``: the unloaded linear model)."""
    T = constraint_map(structure)
    coords = None if state is None else state.coords
    K = reduce(T, tangent_stiffness(structure, state))
    M = reduce(T, assemble_mass(structure, coords))
    n = T.shape[1]  # reduced DOFs: K and M are T^T (.) T
    index = _deck_index(structure, T, n)
    if damping.ratio is not None:
        freq, (alpha, beta) = _code_damping(K, M, index, damping, n_modes)
    else:
        freq, _ = natural_modes(K, M, n_modes)
        alpha, beta = damping.constants(freq)
    if alpha < 0 or beta < 0:
        raise ValueError(
            f"damping gives negative Rayleigh constants (alpha={alpha:.4g}, beta={beta:.4g}); "
            "choose damping ratios that are consistent with the two lowest frequencies"
        )
    C = (alpha * M + beta * K).tocsc()
    deck = structure.deck_elements
    ends = structure.coords[structure.conn[deck], 0]
    if np.any(np.abs(structure.coords[structure.conn[deck], 1] - structure.coords[structure.conn[deck[0]], 1][0]) > 1e-9):
        raise ValueError("the deck must be a straight horizontal line of beam elements")
    if np.any(np.diff(ends[:, 0]) <= 0) or np.any(ends[:, 1] <= ends[:, 0]):
        raise ValueError("deck elements must be ordered along +x, each from left to right")
    log.info("linear bridge %s: %d DOFs, f1 = %.4f Hz, Rayleigh alpha %.4g beta %.4g",
             structure.name, n, freq[0], alpha, beta)
    coords_used = structure.coords if state is None else state.coords
    modulus = structure.E.astype(float) if state is None else state.cable_modulus
    return LinearBridge(structure, T, M, C, K, (alpha, beta), ends, index, freq, coords_used, modulus,
                        damping.ratio if damping.modal else None)


def _deck_index(structure: Structure, T: sp.spmatrix, n: int) -> np.ndarray:
    """Reduced DOF index of ``[v_i, phi_i, v_j, phi_j]`` of each deck element (``n`` if restrained)."""
    deck = structure.deck_elements
    Tcsr = T.tocsr()
    index = np.full((len(deck), 4), n)  # int, as n is
    for k, e in enumerate(deck):
        i, j = structure.conn[e]
        for c, dof in enumerate((3 * i + 1, 3 * i + 2, 3 * j + 1, 3 * j + 2)):
            row = Tcsr.indices[Tcsr.indptr[dof] : Tcsr.indptr[dof + 1]]
            if len(row):
                index[k, c] = row[0]
    return index


def _code_damping(K, M, index: np.ndarray, damping: Damping, n_modes: int):
    """Frequencies (Hz) and Rayleigh constants of a code check's one ratio (:func:`.damping.code_rayleigh`),
    fitted at bending modes only; a warning names the ratio each bending mode up to the cutoff gets
    when the full model carries the damping."""
    n = K.shape[0]
    dofs = np.unique(index[:, [0, 2]].ravel())
    dofs = dofs[dofs < n]
    count = n_modes
    while True:  # enough modes for three bending ones (the cutoff rule) or all there are
        freq, shapes = natural_modes(K, M, count)
        bending = freq[vertical_mask(shapes, dofs)]
        if len(bending) >= 3 or count >= n:
            break
        count = min(n, 2 * count)
    constants, cutoff = code_rayleigh(bending, damping.ratio)
    if not damping.modal:
        kept = bending[bending <= cutoff * (1 + 1e-9)]
        ratios = rayleigh_ratios(constants, kept)
        log.warning("damping ratio %.4g fitted by Rayleigh damping at %.3f Hz and the cutoff %.3f Hz: the bending modes "
                    "up to the cutoff get %s", damping.ratio, bending[0], cutoff,
                    ", ".join(f"{100 * z:.3g} % ({f:.2f} Hz)" for f, z in zip(kept, ratios)))
    return freq[:n_modes], constants


def build_bridge(
    structure: Structure,
    damping: Damping = Damping(),
    nonlinear_dead_load: bool | None = None,
    options: StaticsOptions = StaticsOptions(),
    n_modes: int = 20,
    pretension: np.ndarray | None = None,
) -> tuple[LinearBridge, DeadLoadState | None]:
    """Dead-load state (for structures with cables, or when asked) and the linearised bridge.

    ``pretension``: the cables' forces at their undeformed chord lengths, N per element (0 for
    beams); default the dead-load fit chooses them (:func:`~.statics.fit_pretensions`).
    """
    if nonlinear_dead_load is None:
        nonlinear_dead_load = bool(np.any(structure.is_cable))
    state = solve_dead_load(structure, options, pretension) if nonlinear_dead_load else None
    return linearise(structure, state, damping, n_modes), state
