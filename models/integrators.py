"""Implicit one-step integrators for linear second-order systems ``M a + C v + K d = p``.

Each scheme enforces the equation of motion at ``t + tau*h`` (``tau = 1`` for Newmark, ``theta``
for Wilson) where the new velocity and acceleration are affine in the new displacement:
``v_tau = cv * d_tau + hv``, ``a_tau = ca * d_tau + ha``. The effective stiffness is then
``K + ca M + cv C`` and the history terms ``hv, ha`` depend on the state at ``t`` only. This one
form serves the monolithic solver, the partitioned steppers and the FMUs alike.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Newmark:
    """Newmark's method; the defaults are the average-acceleration (trapezoidal) rule.

    Unconditionally stable and second-order accurate for ``gamma = 1/2``, ``beta = 1/4``.
    """

    beta: float = 0.25
    gamma: float = 0.5
    tau: float = 1.0
    name: str = "newmark"

    def coefficients(self, h: float) -> tuple[float, float]:
        """``(ca, cv)`` of the affine relations for step ``h`` (s)."""
        ca = 1.0 / (self.beta * h * h)
        return ca, self.gamma * h * ca

    def history(self, d, v, a, h):
        """``(hv, ha)`` from the state at the start of the step (arrays of any matching shape)."""
        ca, _ = self.coefficients(h)
        ha = -ca * (d + h * v) - (0.5 - self.beta) / self.beta * a
        hv = v + h * (1.0 - self.gamma) * a + h * self.gamma * ha
        return hv, ha

    def finish(self, d, v, a, d_tau, v_tau, a_tau, h):
        """State at ``t + h`` from the solution at ``t + tau h`` (here the same point)."""
        return d_tau, v_tau, a_tau


@dataclass(frozen=True)
class WilsonTheta:
    """Wilson's theta method (linear acceleration over ``theta h``), unconditionally stable for theta >= 1.37."""

    theta: float = 1.4
    name: str = "wilson"

    def __post_init__(self) -> None:
        if not self.theta >= 1.37:
            raise ValueError(f"Wilson theta must be >= 1.37 for unconditional stability, got {self.theta!r}")

    @property
    def tau(self) -> float:
        return self.theta

    def coefficients(self, h: float) -> tuple[float, float]:
        t = self.theta * h
        return 6.0 / (t * t), 3.0 / t

    def history(self, d, v, a, h):
        t = self.theta * h
        ca, cv = self.coefficients(h)
        ha = -ca * d - 6.0 / t * v - 2.0 * a
        hv = -cv * d - 2.0 * v - 0.5 * t * a
        return hv, ha

    def finish(self, d, v, a, d_tau, v_tau, a_tau, h):
        a1 = a + (a_tau - a) / self.theta
        v1 = v + 0.5 * h * (a + a1)
        d1 = d + h * v + h * h / 6.0 * (a1 + 2.0 * a)
        return d1, v1, a1


INTEGRATORS = {"newmark": Newmark, "wilson": WilsonTheta}


def make_integrator(spec, **options):
    """An integrator from a registry name, a class, or an instance (like ``solve_ivp(method=...)``)."""
    if isinstance(spec, str):
        if spec not in INTEGRATORS:
            raise ValueError(f"unknown integrator {spec!r}, expected one of {sorted(INTEGRATORS)}")
        return INTEGRATORS[spec](**options)
    if isinstance(spec, type):
        return spec(**options)
    return spec


def integrate_linear(M, C, K, p_of_t, d0, v0, h, n_steps, integrator="newmark"):
    """Integrate ``M a + C v + K d = p(t)`` (dense, small systems) and return ``(t, d)``.

    A reference stepper of the schemes on their own (their accuracy and exactness are checked
    through it); ``p_of_t(t)`` gives the load.
    """
    scheme = make_integrator(integrator)
    M, C, K = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (M, C, K))
    ca, cv = scheme.coefficients(h)
    Keff = K + ca * M + cv * C
    d, v = np.array(d0, dtype=float), np.array(v0, dtype=float)
    a = np.linalg.solve(M, p_of_t(0.0) - C @ v - K @ d)
    out = [d.copy()]
    for k in range(n_steps):
        hv, ha = scheme.history(d, v, a, h)
        t_tau = k * h + scheme.tau * h
        p = p_of_t(t_tau)
        dt = np.linalg.solve(Keff, p - M @ ha - C @ hv)
        d, v, a = scheme.finish(d, v, a, dt, cv * dt + hv, ca * dt + ha, h)
        out.append(d.copy())
    return np.arange(n_steps + 1) * h, np.array(out)
