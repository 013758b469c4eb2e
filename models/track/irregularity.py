"""Rail irregularities r(x): the common interface and the simple kinds.

Every irregularity evaluates ``(r, dr/dx, d2r/dx2)`` (m, -, 1/m), vectorised over any array
shape, and is exactly zero outside its active range (the bridge ``[x_start, x_end]``, or the part
of it covered by a measured file): off the bridge the rail is rigid and smooth (DESIGN.md s. 3).

This module holds the protocol :class:`Irregularity`, the masking shared by every kind, the
piecewise-polynomial evaluator shared by the sampled kinds, and the kinds ``none`` and ``sine``
(the paper's ``r = A sin(2 pi x / L + phase)``, A = 0.005 m, L = 11.5 m).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..checks import positive as _positive
from ..checks import real as _real

__all__ = ["Irregularity", "NoIrregularity", "SineIrregularity", "END_TOLERANCE", "Triple"]

Triple = tuple[np.ndarray, np.ndarray, np.ndarray]


def _check_range(x_start: Any, x_end: Any) -> tuple[float, float]:
    xs, xe = _real("x_start", x_start), _real("x_end", x_end)
    if xe <= xs:
        raise ValueError(f"x_end = {x_end!r}: expected x_end > x_start = {xs!r} m")
    return xs, xe


@runtime_checkable
class Irregularity(Protocol):
    """Rail irregularity on the bridge: ``evaluate(x) -> (r, dr/dx, d2r/dx2)``."""

    x_start: float
    x_end: float

    def evaluate(self, x: Any) -> Triple:  # pragma: no cover - protocol
        """Return ``(r, r', r'')`` (m, -, 1/m) with the shape of ``x``; zero off the bridge."""
        ...


#: Distance (m) within which a point beyond an end of the active range still counts as inside it
#: (equal to ``bridge.DECK_END_TOLERANCE``: positions computed along different paths must agree).
END_TOLERANCE = 1e-7


class _OnBridge:
    """Shared machinery: masking to the active range.

    Subclasses set ``_lo``, ``_hi`` (active range) and implement ``_raw(x)`` for x inside it.
    """

    _lo: float
    _hi: float

    def _raw(self, x: np.ndarray) -> Triple:
        raise NotImplementedError

    def evaluate(self, x: Any) -> Triple:
        """Irregularity and its x-derivatives at positions x.

        Parameters
        ----------
        x : float or array_like
            Positions along the deck, m (any shape).

        Returns
        -------
        r, dr_dx, d2r_dx2 : ndarray
            Same shape as ``x``; units m, -, 1/m. Zero outside the active range.
        """
        x = np.asarray(x, dtype=float)
        shape = x.shape
        flat = x if x.ndim == 1 else x.reshape(-1)  # 1-D inside, so 0-d input works too
        if flat.size == 0:
            return np.zeros(shape), np.zeros(shape), np.zeros(shape)
        profile = self._raw
        # the same rounding allowance at the ends as the deck interpolation (bridge.py)
        lo, hi = self._lo - END_TOLERANCE, self._hi + END_TOLERANCE
        if lo <= flat.min() and flat.max() <= hi:  # common case: all on the bridge
            r, r1, r2 = profile(flat)
        else:
            inside = (flat >= lo) & (flat <= hi)
            r, r1, r2 = np.zeros(flat.size), np.zeros(flat.size), np.zeros(flat.size)
            if inside.any():
                r[inside], r1[inside], r2[inside] = profile(flat[inside])
        if x.ndim == 1:
            return r, r1, r2
        return r.reshape(shape), r1.reshape(shape), r2.reshape(shape)


@dataclass(frozen=True, eq=False)
class _Piecewise:
    """Piecewise polynomial in local t = x - b[i] with value, 1st and 2nd derivative tables.

    ``coef[i, k]`` is the coefficient of ``t**k`` on interval i (ascending powers).
    """

    breaks: np.ndarray
    coef: np.ndarray
    uniform: bool
    _table: np.ndarray = field(init=False, repr=False)
    _powers: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        n, d = self.coef.shape
        k = np.arange(d)
        # Value, 1st and 2nd derivative coefficients, zero-padded to one degree, in one
        # (n, d, 3) table: a single gather and one Horner pass give all three (hot path).
        table = np.zeros((n, d, 3))
        table[:, :, 0] = self.coef
        table[:, : d - 1, 1] = self.coef[:, 1:] * k[1:]
        table[:, : d - 2, 2] = self.coef[:, 2:] * (k[2:] * k[1:-1])
        object.__setattr__(self, "_table", table)
        object.__setattr__(self, "_powers", np.arange(d, dtype=float)[None, :])

    def __call__(self, x: np.ndarray) -> Triple:
        n = self.coef.shape[0]
        if self.uniform:
            b0 = self.breaks[0]
            idx = ((x - b0) * (n / (self.breaks[-1] - b0))).astype(np.intp)
        else:
            idx = np.searchsorted(self.breaks, x, side="right") - 1
        np.minimum(idx, n - 1, out=idx)
        np.maximum(idx, 0, out=idx)
        t = x - self.breaks[idx]
        # Powers of t times the gathered coefficients: one batched product for all three.
        out = (t[:, None, None] ** self._powers @ self._table[idx])[:, 0]
        return out[:, 0], out[:, 1], out[:, 2]


def _quintic_hermite(x: np.ndarray, y: np.ndarray, dy: np.ndarray, d2y: np.ndarray) -> np.ndarray:
    """Coefficients (ascending, local t) of the C2 quintic matching y, y', y'' at both nodes."""
    h = np.diff(x)
    y0, y1, d0, d1, s0, s1 = y[:-1], y[1:], dy[:-1], dy[1:], d2y[:-1], d2y[1:]
    # Remainders after the Taylor part at the left node, then the standard 3x3 solve.
    e0 = y1 - y0 - d0 * h - 0.5 * s0 * h * h
    e1 = (d1 - d0 - s0 * h) * h
    e2 = (s1 - s0) * h * h
    c3 = (10.0 * e0 - 4.0 * e1 + 0.5 * e2) / h**3
    c4 = (-15.0 * e0 + 7.0 * e1 - e2) / h**4
    c5 = (6.0 * e0 - 3.0 * e1 + 0.5 * e2) / h**5
    return np.column_stack([y0, d0, 0.5 * s0, c3, c4, c5])


@dataclass(frozen=True, eq=False)
class NoIrregularity(_OnBridge):
    """Smooth rail: r = 0 everywhere."""

    x_start: float
    x_end: float

    def __post_init__(self) -> None:
        xs, xe = _check_range(self.x_start, self.x_end)
        for k, v in (("x_start", xs), ("x_end", xe), ("_lo", xs), ("_hi", xe)):
            object.__setattr__(self, k, v)

    def evaluate(self, x: Any) -> Triple:
        shape = np.shape(x)
        return np.zeros(shape), np.zeros(shape), np.zeros(shape)

    def _raw(self, x: np.ndarray) -> Triple:
        return np.zeros_like(x), np.zeros_like(x), np.zeros_like(x)


@dataclass(frozen=True, eq=False)
class SineIrregularity(_OnBridge):
    """Sinusoidal profile ``r = A sin(2 pi x / L + phase)`` on the bridge (section 5).

    Parameters
    ----------
    amplitude : float
        A, m (any finite value; the paper uses 0.005).
    wavelength : float
        L, m (> 0; the paper uses 11.5).
    x_start, x_end : float
        Bridge extent, m; x is the global deck coordinate (not measured from x_start).
    phase : float, default 0
        Phase, rad.

    Notes
    -----
    r jumps at ``x_end`` unless ``x_end`` falls on a zero of the sine.
    """

    amplitude: float
    wavelength: float
    x_start: float
    x_end: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        xs, xe = _check_range(self.x_start, self.x_end)
        set_ = object.__setattr__
        set_(self, "amplitude", _real("amplitude", self.amplitude))
        set_(self, "wavelength", _positive("wavelength", self.wavelength))
        set_(self, "phase", _real("phase", self.phase))
        for k, v in (("x_start", xs), ("x_end", xe), ("_lo", xs), ("_hi", xe)):
            set_(self, k, v)

    def _raw(self, x: np.ndarray) -> Triple:
        k = 2.0 * math.pi / self.wavelength
        arg = k * x + self.phase
        s, c = np.sin(arg), np.cos(arg)
        a = self.amplitude
        return a * s, (a * k) * c, (-a * k * k) * s
