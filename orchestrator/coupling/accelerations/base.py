"""The shared base of the accelerations: sizes, scaling and the step lifecycle."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import ClassVar

import numpy as np

__all__ = ["Acceleration"]


class Acceleration(ABC):
    """Forms the next iterate ``v_{k+1}`` from ``v_k`` and ``v~_k``.

    Template method: :meth:`update` does the bookkeeping (sizes, scaling) and
    calls the subclass's ``_update``. An instance carries state across steps
    (bracketed by :meth:`start_step` and :meth:`end_step`), so use one
    instance per coupled problem.

    Parameters
    ----------
    scale : float or array_like, optional
        Positive per-component scale of the accelerated vector. The
        acceleration works on ``v / scale``, so that quantities of different
        magnitude (forces ~1e5 N, displacements ~1e-3 m in Jacobi) weigh alike
        in inner products and least squares. Does not change the fixed point.
    """

    #: Registry name, for messages.
    name: ClassVar[str] = "acceleration"

    #: Whether it carries what it learnt from earlier steps into a step (a Jacobian, secant
    #: pairs): a step that stalls on that history is retried once without it.
    remembers_steps = False

    def __init__(self, *, scale: float | Sequence[float] | np.ndarray | None = None) -> None:
        self._scale_option = scale
        self._inv_scale: np.ndarray | float | None = None
        if scale is not None:
            s = np.asarray(scale, dtype=float)
            if s.ndim > 1 or s.size == 0 or not np.all(np.isfinite(s)) or np.any(s <= 0):
                raise ValueError(
                    f"acceleration option 'scale' must be a positive finite number or a "
                    f"1-D array of them; got {scale!r}"
                )
            self._inv_scale = 1.0 / s if s.ndim == 1 else 1.0 / float(s)
        self._size: int | None = None
        self._scaled: np.ndarray | None = None

    # -- lifecycle ---------------------------------------------------------------

    def start_step(self) -> None:
        """Prepare for the first iteration of a new communication step."""

    def end_step(self, converged: bool) -> None:
        """Close the current step; ``converged`` says whether it converged."""

    def reset(self) -> None:
        """Forget everything learned (history across steps, interface size)."""
        self._size = None
        self._scaled = None

    # -- iteration -----------------------------------------------------------------

    def update(self, values: np.ndarray, values_tilde: np.ndarray, residual: np.ndarray) -> None:
        """Overwrite ``values`` (``v_k``) in place with the next iterate ``v_{k+1}``.

        Parameters
        ----------
        values : numpy.ndarray
            Current iterate ``v_k``; overwritten.
        values_tilde : numpy.ndarray
            The subsystems' answer ``v~_k``.
        residual : numpy.ndarray
            ``v~_k - v_k``.
        """
        n = values.shape[0]
        if self._size != n:
            self._allocate(n)
        if self._inv_scale is None:
            scaled = residual
        else:
            scaled = np.multiply(residual, self._inv_scale, out=self._scaled)
        self._update(values, values_tilde, residual, scaled)

    def record(self, values_tilde: np.ndarray, residual: np.ndarray) -> None:
        """See the converged iteration's answer and residual (no update follows).

        The engine calls this once per converged step, before :meth:`end_step`,
        so that an acceleration that learns across steps also keeps the last
        secant pair. The default ignores it.
        """
        if self._size != values_tilde.shape[0]:
            return
        if self._inv_scale is None:
            scaled = residual
        else:
            scaled = np.multiply(residual, self._inv_scale, out=self._scaled)
        self._record(values_tilde, scaled)

    def _record(self, values_tilde: np.ndarray, scaled_residual: np.ndarray) -> None:
        """Subclass part of :meth:`record`; the default does nothing."""

    def _allocate(self, n: int) -> None:
        """Size the work arrays for an interface vector of length ``n``."""
        if self._size is not None:
            raise ValueError(
                f"{self.name}: the accelerated interface vector changed length from "
                f"{self._size} to {n}; call reset() before coupling a different problem"
            )
        if isinstance(self._inv_scale, np.ndarray) and self._inv_scale.shape[0] != n:
            raise ValueError(
                f"acceleration option 'scale' has length {self._inv_scale.shape[0]} but the "
                f"accelerated interface vector has length {n} (Jacobi accelerates [x; y])"
            )
        self._size = n
        self._scaled = np.empty(n)

    @abstractmethod
    def _update(self, values: np.ndarray, values_tilde: np.ndarray, residual: np.ndarray,
                scaled_residual: np.ndarray) -> None:
        """Scheme-specific part of :meth:`update` (``values`` overwritten in place)."""
