"""Coupling schemes: which values feed which subsystem in one coupling iteration.

Gauss-Seidel (serial) accelerates the forces ``x``; Jacobi (parallel) accelerates ``[x; y]``;
the explicit scheme is a single Gauss-Seidel pass per step. :data:`SCHEMES` maps the names
used in options and scenarios to the classes.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from .convergence import IterationData

__all__ = [
    "SCHEMES",
    "CouplingScheme",
    "ExplicitScheme",
    "GaussSeidelScheme",
    "JacobiScheme",
    "Subsystem",
]

#: A subsystem of one communication step: end-of-step inputs in, end-of-step outputs out.
Subsystem = Callable[[np.ndarray], np.ndarray]


def _take(value: Any, buffer: np.ndarray | None, name: str, size: int | None) -> np.ndarray:
    """Copy a subsystem's output into ``buffer`` (reallocated only when its size changes)."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 1 or (size is not None and arr.shape[0] != size):
        expected = "a 1-D array" if size is None else f"a 1-D array of length {size}"
        raise ValueError(f"subsystem '{name}' returned shape {arr.shape}; expected {expected}")
    if buffer is None or buffer.shape != arr.shape:
        buffer = np.empty(arr.shape[0])
    np.copyto(buffer, arr)
    return buffer


class CouplingScheme(ABC):
    """Which values feed which subsystem in one coupling iteration.

    A scheme owns the work buffers of one step: :meth:`initialize` returns the
    accelerated vector ``v_0`` (which the acceleration then overwrites in
    place) and :meth:`evaluate` runs both subsystems once.
    """

    #: Registry name, for messages.
    name: ClassVar[str] = "scheme"
    #: Whether the scheme iterates within a step; False for a single pass per
    #: step (explicit). :attr:`CouplingConfig.iterates` reads it.
    implicit: ClassVar[bool] = True
    #: True if ``y`` is part of the iterate, so that a vanishing ``x`` residual
    #: alone does not mean convergence (Jacobi).
    iterates_y: ClassVar[bool] = False

    @abstractmethod
    def initialize(self, first: Subsystem, x0: np.ndarray, y0: np.ndarray | None) -> np.ndarray:
        """Set up a step from the predicted forces ``x0`` (and kinematics ``y0``)."""

    @abstractmethod
    def evaluate(self, first: Subsystem, second: Subsystem, values: np.ndarray,
                 iteration: int) -> IterationData:
        """Run both subsystems once on the current iterate ``values``."""


class GaussSeidelScheme(CouplingScheme):
    """``y = first(x_k)``, ``x~ = second(y)``; accelerated vector ``x``."""

    name = "gauss-seidel"
    implicit = True

    def __init__(self) -> None:
        self._values: np.ndarray | None = None
        self._x_tilde: np.ndarray | None = None
        self._residual: np.ndarray | None = None
        self._y: np.ndarray | None = None
        self._y_previous: np.ndarray | None = None
        self._y_change: np.ndarray | None = None
        self._have_y_previous = False

    def initialize(self, first, x0, y0):
        n = x0.shape[0]
        if self._values is None or self._values.shape[0] != n:
            self._values = np.empty(n)
            self._x_tilde = np.empty(n)
            self._residual = np.empty(n)
        np.copyto(self._values, x0)
        self._have_y_previous = y0 is not None
        if y0 is not None:
            self._y_previous = _take(y0, self._y_previous, "y0", None)
        return self._values

    def evaluate(self, first, second, values, iteration):
        # Alternate two buffers so that the previous kinematics stay available.
        y = _take(first(values), self._y, "first", None)
        self._y = y
        _take(second(y), self._x_tilde, "second", values.shape[0])
        np.subtract(self._x_tilde, values, out=self._residual)
        y_change = None
        if self._have_y_previous and self._y_previous.shape == y.shape:
            if self._y_change is None or self._y_change.shape != y.shape:
                self._y_change = np.empty_like(y)
            y_change = np.subtract(y, self._y_previous, out=self._y_change)
        self._y, self._y_previous = self._y_previous, y
        self._have_y_previous = True
        return IterationData(iteration, values, self._x_tilde, self._residual, y, y_change,
                             self._x_tilde, self._residual)


class ExplicitScheme(GaussSeidelScheme):
    """One Gauss-Seidel pass, no iteration, always reported converged."""

    name = "explicit"
    implicit = False


class JacobiScheme(CouplingScheme):
    """``y~ = first(x_k)``, ``x~ = second(y_k)``; accelerated vector ``[x; y]``.

    Without ``y0`` the step starts from ``y_0 = first(x_0)``; that answer is
    also the first iteration's ``y~`` (``first`` is deterministic from the
    checkpoint), so no call is wasted.
    """

    name = "jacobi"
    implicit = True
    iterates_y = True

    def __init__(self) -> None:
        self._values: np.ndarray | None = None
        self._values_tilde: np.ndarray | None = None
        self._residual: np.ndarray | None = None
        self._n_x = 0
        self._cached_first = False

    def initialize(self, first, x0, y0):
        n_x = x0.shape[0]
        if y0 is None:
            y0 = np.asarray(first(x0), dtype=float)
            self._cached_first = True
        else:
            self._cached_first = False
        y0 = _take(y0, None, "first" if self._cached_first else "y0", None)
        n = n_x + y0.shape[0]
        if self._values is None or self._values.shape[0] != n or self._n_x != n_x:
            self._values = np.empty(n)
            self._values_tilde = np.empty(n)
            self._residual = np.empty(n)
        self._n_x = n_x
        self._values[:n_x] = x0
        self._values[n_x:] = y0
        return self._values

    def evaluate(self, first, second, values, iteration):
        n_x = self._n_x
        vt = self._values_tilde
        n_y = vt.shape[0] - n_x
        if self._cached_first:
            vt[n_x:] = values[n_x:]     # first(x_0) was computed by initialize()
            self._cached_first = False
        else:
            vt[n_x:] = _check_shape(first(values[:n_x]), "first", n_y)
        vt[:n_x] = _check_shape(second(values[n_x:]), "second", n_x)
        r = np.subtract(vt, values, out=self._residual)
        return IterationData(iteration, values[:n_x], vt[:n_x], r[:n_x], vt[n_x:], r[n_x:],
                             vt, r)


def _check_shape(value: Any, name: str, size: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (size,):
        raise ValueError(
            f"subsystem '{name}' returned shape {arr.shape}; expected a 1-D array of length {size}"
        )
    return arr


#: Coupling-scheme registry; :class:`CouplingConfig` also accepts a subclass
#: of :class:`CouplingScheme` directly.
SCHEMES: dict[str, type[CouplingScheme]] = {
    "gauss-seidel": GaussSeidelScheme,
    "jacobi": JacobiScheme,
    "explicit": ExplicitScheme,
}
