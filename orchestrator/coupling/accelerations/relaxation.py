"""Relaxation accelerations: none, constant and dynamic (Aitken) under-relaxation.

References
----------
.. [1] B. M. Irons, R. C. Tuck, "A version of the Aitken accelerator for
   computer iteration", Int. J. Numer. Meth. Eng. 1 (1969) 275-277.
.. [2] U. Küttler, W. A. Wall, "Fixed-point fluid-structure interaction solvers
   with dynamic relaxation", Comput. Mech. 43 (2008) 61-72.
"""

from __future__ import annotations

import math

import numpy as np

from ..validation import _require_real
from .base import Acceleration

__all__ = ["AitkenRelaxation", "ConstantRelaxation", "NoAcceleration"]


class NoAcceleration(Acceleration):
    """Plain fixed-point iteration: ``v_{k+1} = v~_k``."""

    name = "none"

    def _update(self, values, values_tilde, residual, scaled_residual) -> None:
        np.copyto(values, values_tilde)


class ConstantRelaxation(Acceleration):
    """Constant under-relaxation: ``v_{k+1} = v_k + omega r_k``.

    Parameters
    ----------
    omega : float
        Relaxation factor, > 0 (usually in (0, 1]; 1 is the plain iteration).
    scale : optional
        Accepted for uniformity; a scalar factor is unaffected by scaling.
    """

    name = "constant"

    def __init__(self, *, omega: float = 0.5, scale=None) -> None:
        super().__init__(scale=scale)
        self.omega = _require_real("constant acceleration", "omega", omega, minimum=0.0)

    def _update(self, values, values_tilde, residual, scaled_residual) -> None:
        values += self.omega * residual


class AitkenRelaxation(Acceleration):
    """Dynamic (Aitken / Irons-Tuck) under-relaxation [1]_, [2]_.

    ``omega_k = -omega_{k-1} (r_{k-1} . (r_k - r_{k-1})) / ||r_k - r_{k-1}||^2``
    with the inner products taken on the scaled residuals, then
    ``v_{k+1} = v_k + omega_k r_k``. The factor is reset to ``initial_omega``
    at every step start (as preCICE does) and clipped to
    ``[min_omega, max_omega]``; with ``min_omega=None`` only ``|omega|`` is
    clipped to ``max_omega`` and the sign is free (the classic rule).

    Why a positive lower bound by default: if the plain iteration contracts
    (spectral radius rho < 1), every omega in (0, 1] keeps it contracting
    (radius <= 1 - omega + omega rho), and added-mass instabilities (negative
    real eigenvalues lambda) need omega = 1 / (1 - lambda) > 0 as well; a
    negative or vanishing factor from the secant estimate, by contrast, was
    seen to stall or blow up on random non-normal linear problems. Negative
    factors only help when an eigenvalue exceeds 1.

    On a linear problem the factor is the minimal-residual step along the
    previous residual, so it can shrink towards zero (stagnation) when the
    iteration operator is far from normal in the scaled inner product; this
    is typical of Jacobi, where IQN-ILS is the better choice (as preCICE
    advises for parallel coupling).

    Parameters
    ----------
    initial_omega : float
        Factor of the first iteration of each step, > 0.
    max_omega : float
        Upper bound of ``omega`` (of ``|omega|`` if ``min_omega`` is None), > 0.
    min_omega : float or None
        Lower bound of ``omega``, > 0; None lets omega take either sign.
        0.01 still admits the optimum ``1 / (1 - lambda)`` down to
        ``lambda = -99``.
    scale : optional
        See :class:`Acceleration`.
    """

    name = "aitken"

    def __init__(self, *, initial_omega: float = 0.5, max_omega: float = 1.0,
                 min_omega: float | None = 0.01, scale=None) -> None:
        super().__init__(scale=scale)
        owner = "aitken acceleration"
        self.min_omega = (None if min_omega is None
                          else _require_real(owner, "min_omega", min_omega, minimum=0.0))
        self.initial_omega = _require_real(owner, "initial_omega", initial_omega, minimum=0.0)
        self.max_omega = _require_real(owner, "max_omega", max_omega, minimum=0.0)
        if self.initial_omega > self.max_omega:
            raise ValueError(
                f"{owner} option 'initial_omega' = {initial_omega!r} exceeds "
                f"'max_omega' = {max_omega!r}; expected initial_omega <= max_omega"
            )
        if self.min_omega is not None and self.min_omega > self.initial_omega:
            raise ValueError(
                f"{owner} option 'min_omega' = {min_omega!r} exceeds "
                f"'initial_omega' = {initial_omega!r}; expected min_omega <= initial_omega"
            )
        self.omega = self.initial_omega
        self._previous: np.ndarray | None = None
        self._delta: np.ndarray | None = None
        self._have_previous = False

    def _allocate(self, n: int) -> None:
        super()._allocate(n)
        self._previous = np.empty(n)
        self._delta = np.empty(n)

    def start_step(self) -> None:
        self.omega = self.initial_omega
        self._have_previous = False

    def reset(self) -> None:
        super().reset()
        self.start_step()

    def _update(self, values, values_tilde, residual, scaled_residual) -> None:
        if self._have_previous:
            delta = np.subtract(scaled_residual, self._previous, out=self._delta)
            denominator = float(delta @ delta)
            if denominator > 0.0:
                omega = -self.omega * float(self._previous @ delta) / denominator
                if self.min_omega is None:
                    self.omega = math.copysign(min(abs(omega), self.max_omega), omega)
                else:
                    self.omega = min(max(omega, self.min_omega), self.max_omega)
        np.copyto(self._previous, scaled_residual)
        self._have_previous = True
        values += self.omega * residual
