"""Convergence measures of the coupling iteration and the norms they use.

A measure looks at one iteration's :class:`IterationData` and says whether the step has
converged; measures combine with ``&`` (:class:`AllOf`).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .validation import _require_choice, _require_int, _require_real

__all__ = [
    "NORMS",
    "AbsoluteConvergence",
    "AllOf",
    "ConvergenceMeasure",
    "IterationData",
    "MinIterations",
    "RelativeConvergence",
]

def norm2(v: np.ndarray) -> float:
    """Euclidean norm of a 1-D array: ``sqrt(v . v)`` as numpy's ``norm`` computes it, without
    its per-call overhead (numpy's ``norm`` only where the sum of squares overflows)."""
    s = float(np.dot(v, v))
    return math.sqrt(s) if math.isfinite(s) else float(np.linalg.norm(v))


#: Supported vector norms: ``"2"`` is the plain Euclidean norm over all
#: components (not divided by sqrt(n)); ``"max"`` is the largest absolute value.
NORMS: dict[str, Callable[[np.ndarray], float]] = {
    "2": norm2,
    "max": lambda v: float(np.max(np.abs(v))) if v.size else 0.0,
}


@dataclass(frozen=True, slots=True)
class IterationData:
    """What a convergence measure sees after one coupling iteration.

    Attributes
    ----------
    iteration : int
        1-based count of coupling iterations in the current step.
    x : numpy.ndarray
        Forces handed to ``first`` in this iteration (``x_k``).
    x_tilde : numpy.ndarray
        Forces returned by ``second`` in this iteration.
    x_residual : numpy.ndarray
        ``x_tilde - x``.
    y : numpy.ndarray
        Kinematics returned by ``first`` in this iteration.
    y_change : numpy.ndarray or None
        Change of the kinematics between iterations: ``y - y_previous`` for
        Gauss-Seidel (``None`` in the first iteration unless the caller gave
        ``y0``), ``y~_k - y_k`` for Jacobi.
    values_tilde, residual : numpy.ndarray
        The accelerated vector's image ``v~_k`` and residual ``r_k``
        (``x``-sized for Gauss-Seidel, ``[x; y]`` for Jacobi).

    Notes
    -----
    The arrays are the engine's work buffers: valid only until the next
    iteration. Copy what must be kept.
    """

    iteration: int
    x: np.ndarray
    x_tilde: np.ndarray
    x_residual: np.ndarray
    y: np.ndarray
    y_change: np.ndarray | None
    values_tilde: np.ndarray
    residual: np.ndarray


class ConvergenceMeasure(ABC):
    """A test on one iteration's :class:`IterationData`; combine with :class:`AllOf`."""

    @abstractmethod
    def __call__(self, data: IterationData) -> bool:
        """Return True if this criterion is satisfied."""

    def __and__(self, other: ConvergenceMeasure) -> AllOf:
        return AllOf(self, other)


def _measured(quantity: str, data: IterationData) -> tuple[np.ndarray | None, np.ndarray]:
    """(change, reference) for ``quantity`` "x" (forces) or "y" (kinematics)."""
    if quantity == "x":
        return data.x_residual, data.x_tilde
    return data.y_change, data.y


@dataclass(frozen=True)
class AbsoluteConvergence(ConvergenceMeasure):
    """``||change|| <= tol``.

    Parameters
    ----------
    tol : float
        Tolerance, in the units of the quantity (N for forces, m for kinematics).
    quantity : {"x", "y"}
        ``"x"``: the residual ``x~ - x`` of the forces; ``"y"``: the change of
        the kinematics between iterations (not satisfied while unknown).
    norm : {"2", "max"}
        Euclidean norm over all components, or the max-norm.
    """

    tol: float
    quantity: str = "x"
    norm: str = "2"

    def __post_init__(self) -> None:
        _require_real(type(self).__name__, "tol", self.tol, minimum=0.0)
        _require_choice(type(self).__name__, "quantity", self.quantity, ("x", "y"))
        _require_choice(type(self).__name__, "norm", self.norm, tuple(NORMS))

    def __call__(self, data: IterationData) -> bool:
        change, _ = _measured(self.quantity, data)
        if change is None:
            return False
        return NORMS[self.norm](change) <= self.tol


@dataclass(frozen=True)
class RelativeConvergence(ConvergenceMeasure):
    """``||change|| <= tol * max(||reference||, floor)``.

    The reference is the newest value: ``x~`` for ``quantity="x"`` and ``y``
    for ``quantity="y"``. The floor keeps the test meaningful when the
    reference is (close to) zero; a relative test on a quantity that can be
    exactly zero (kinematics before a wheel is on the deck) is better replaced
    by :class:`AbsoluteConvergence`.

    Parameters
    ----------
    tol : float
        Relative tolerance (dimensionless).
    quantity : {"x", "y"}
        See :class:`AbsoluteConvergence`.
    norm : {"2", "max"}
        Norm used for both the change and the reference.
    floor : float
        Lower bound of the reference norm, in the quantity's units.
    """

    tol: float
    quantity: str = "x"
    norm: str = "2"
    floor: float = 1e-12

    def __post_init__(self) -> None:
        _require_real(type(self).__name__, "tol", self.tol, minimum=0.0)
        _require_choice(type(self).__name__, "quantity", self.quantity, ("x", "y"))
        _require_choice(type(self).__name__, "norm", self.norm, tuple(NORMS))
        _require_real(type(self).__name__, "floor", self.floor, minimum=0.0)

    def __call__(self, data: IterationData) -> bool:
        change, reference = _measured(self.quantity, data)
        if change is None:
            return False
        norm = NORMS[self.norm]
        return norm(change) <= self.tol * max(norm(reference), self.floor)


@dataclass(frozen=True)
class MinIterations(ConvergenceMeasure):
    """Satisfied from the ``n``-th coupling iteration of a step on."""

    n: int

    def __post_init__(self) -> None:
        _require_int(type(self).__name__, "n", self.n, minimum=1)

    def __call__(self, data: IterationData) -> bool:
        return data.iteration >= self.n


class AllOf(ConvergenceMeasure):
    """Satisfied when every contained measure is satisfied."""

    def __init__(self, *measures: ConvergenceMeasure) -> None:
        if not measures:
            raise ValueError("AllOf needs at least one convergence measure; got none")
        for m in measures:
            if not isinstance(m, ConvergenceMeasure):
                raise ValueError(
                    f"AllOf accepts ConvergenceMeasure instances; got {m!r}"
                )
        flat: list[ConvergenceMeasure] = []
        for m in measures:
            flat.extend(m.measures if isinstance(m, AllOf) else (m,))
        self.measures: tuple[ConvergenceMeasure, ...] = tuple(flat)

    def __call__(self, data: IterationData) -> bool:
        return all(m(data) for m in self.measures)

    def __repr__(self) -> str:
        return f"AllOf({', '.join(map(repr, self.measures))})"
