"""Deck interpolation for a few wheels per step, at the cost of a handful of array operations.

:meth:`LinearBridge.deck_interpolation` is the reference (eq. 15); a partitioned bridge calls
the interpolation once per step for a few dozen wheels, where the cost is the number of array
operations, not their size. :class:`DeckTable` keeps per deck element what does not depend on
the wheel positions (ends, Hermite coefficients scaled by the length, deck-space DOFs and the
span of each element in deck space) and :meth:`DeckTable.at` evaluates the shape functions of
all wheels as one product of the powers of the local coordinate with the coefficients.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .linear import DECK_END_TOLERANCE, LinearBridge

#: Coefficients of ``1, xi, xi^2, xi^3`` (rows) of the Hermite functions of a unit-length
#: element: ``N`` (columns 0-3), ``dN/dxi`` (4-7) and ``d2N/dxi^2`` (8-11), eq. (15).
HERMITE_POWERS = np.array([
    [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, -6.0, -4.0, 6.0, -2.0],
    [0.0, 1.0, 0.0, 0.0, -6.0, -4.0, 6.0, -2.0, 12.0, 6.0, -12.0, 6.0],
    [-3.0, -2.0, 3.0, -1.0, 6.0, 3.0, -6.0, 3.0, 0.0, 0.0, 0.0, 0.0],
    [2.0, 1.0, -2.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
])


@dataclass(frozen=True)
class WheelPoints:
    """The deck under a set of wheels: shape functions, DOFs and the deck-space window.

    Attributes
    ----------
    S : ndarray (3, m, 4)
        ``N`` (-, m), ``N'`` (1/m, -) and ``N''`` (1/m^2, 1/m) of each wheel; zero for restrained
        DOFs and for wheels off the deck.
    index : ndarray of int (m, 4)
        Reduced DOF of each entry (0 where the weight is zero, so gathers need no padding).
    local : ndarray of int (m, 4)
        Position of each entry in the window (0 where the weight is zero).
    lo, hi : int
        The window ``[lo, hi)`` of deck-space DOFs the wheels touch (``(0, 1)`` if none).
    """

    S: np.ndarray
    index: np.ndarray
    local: np.ndarray
    lo: int
    hi: int

    @property
    def width(self) -> int:
        return self.hi - self.lo


@dataclass(frozen=True)
class DeckTable:
    """Per deck element: ends, scaled Hermite coefficients and deck-space DOFs.

    Build with :meth:`of`; ``dmap`` maps a reduced DOF to its deck-space index (``n_dd`` for
    restrained DOFs, as in :class:`~trainbridge.models.solvers.partitioned.BridgeOperator`).
    """

    x_range: tuple[float, float]
    xa: np.ndarray  # (n_el,) left ends, m
    xb: np.ndarray  # (n_el,) right ends, m (contiguous, for the search)
    inv_L: np.ndarray  # (n_el,) 1 / length, 1/m
    scale: np.ndarray  # (n_el, 12) factors of the HERMITE_POWERS columns (1, L, 1/L, 1/L^2), 0 where restrained
    index: np.ndarray  # (n_el, 4) reduced DOFs, 0 where restrained
    dd: np.ndarray  # (n_el, 4) deck-space DOFs, the element's first valid one where restrained
    dd_lo: np.ndarray  # (n_el,) smallest valid deck-space DOF of each element
    dd_hi: np.ndarray  # (n_el,) largest valid deck-space DOF + 1

    @classmethod
    def of(cls, bridge: LinearBridge, dmap: np.ndarray) -> DeckTable:
        ends = np.asarray(bridge.deck_ends, dtype=float)
        L = ends[:, 1] - ends[:, 0]
        one = np.ones_like(L)
        # N: 1, L, 1, L; N' = dN/dxi / L; N'' = d2N/dxi2 / L^2
        scale = np.stack([one, L, one, L, 1 / L, one, 1 / L, one, 1 / L**2, 1 / L, 1 / L**2, 1 / L], axis=1)
        valid = bridge.deck_index < bridge.n
        scale *= np.tile(valid, 3)  # a restrained DOF carries no weight
        dd = dmap[bridge.deck_index]
        big = np.iinfo(dd.dtype).max
        dd_lo = np.where(valid, dd, big).min(axis=1)
        return cls(x_range=bridge.x_range, xa=ends[:, 0].copy(), xb=ends[:, 1].copy(), inv_L=1.0 / L,
                   scale=scale, index=np.where(valid, bridge.deck_index, 0),
                   dd=np.where(valid, dd, dd_lo[:, None]), dd_lo=dd_lo, dd_hi=np.where(valid, dd, -1).max(axis=1) + 1)

    def at(self, x: np.ndarray) -> WheelPoints:
        """The deck under wheels at ``x`` (m, 1-D); wheels off the deck get zero weights.

        The same shape functions as :meth:`LinearBridge.deck_interpolation`, to rounding.
        """
        x0, x1 = self.x_range
        on = (x >= x0 - DECK_END_TOLERANCE) & (x <= x1 + DECK_END_TOLERANCE)
        k = np.searchsorted(self.xb, x)
        np.minimum(k, len(self.xb) - 1, out=k)
        xi = (x - self.xa[k]) * self.inv_L[k]
        np.maximum(xi, 0.0, out=xi)
        np.minimum(xi, 1.0, out=xi)
        S = (xi[:, None] ** _POWERS) @ HERMITE_POWERS
        S *= self.scale[k]  # (m, 12)
        dd = self.dd[k]
        if on.all():
            lo, hi = int(self.dd_lo[k].min()), int(self.dd_hi[k].max())
            local = dd - lo
        elif on.any():
            lo, hi = int(self.dd_lo[k[on]].min()), int(self.dd_hi[k[on]].max())
            S *= on[:, None]
            local = np.where(on[:, None], dd - lo, 0)
        else:
            lo, hi = 0, 1
            S *= 0.0
            local = np.zeros_like(dd)
        return WheelPoints(S.reshape(-1, 3, 4).transpose(1, 0, 2), self.index[k], local, lo, hi)


_POWERS = np.arange(4.0)


def deck_window(dd: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The window ``[lo, hi)`` of deck-space DOFs that the wheels touch.

    Deck space orders the deck's DOFs along x, so the DOFs under a train form a contiguous window;
    loads and rail motion need only those columns of the bridge's inverse.

    Parameters
    ----------
    dd : ndarray of int, shape (..., na, 4)
        Deck-space index of each wheel's four element DOFs.
    valid : ndarray of bool, same shape
        False for restrained DOFs and wheels off the deck.

    Returns
    -------
    lo, hi : ndarray of int, shape (...)
        First and one-past-last deck-space index; ``(0, 1)`` where no DOF is touched.
    """
    big = np.iinfo(dd.dtype).max
    lo = np.where(valid, dd, big).min(axis=(-2, -1))
    hi = np.where(valid, dd, -1).max(axis=(-2, -1)) + 1
    empty = hi <= 0
    return np.where(empty, 0, lo), np.where(empty, 1, hi)


def deck_space(bridge) -> tuple[np.ndarray, np.ndarray]:
    """``(deck_dofs, dmap)``: the deck's reduced DOFs in order of first appearance along x, and the
    map of a reduced DOF (or the pad ``n``) to its deck-space index (``n_dd`` if not on the deck).

    Deck space orders the deck's DOFs along x so that the DOFs under a train form a contiguous
    window (:func:`deck_window`).
    """
    n = bridge.n
    seq = bridge.deck_index.ravel()
    seq = seq[seq < n]
    _, first = np.unique(seq, return_index=True)
    dd = seq[np.sort(first)]
    dmap = np.full(n + 1, len(dd), dtype=int)
    dmap[dd] = np.arange(len(dd))
    return dd, dmap
