"""Vehicles stepped on their own, driven by the rail motion under their wheels.

:class:`VehicleStepper` takes the rail motion under the wheels at the end of a step
(``z, zd, zdd``) and returns the contact forces (eq. 9 with A20-A29 of Au, Wang & Cheung 2001).
The coupled solver condenses the vehicles with it, and the vehicle FMUs step with it. States are
plain tuples of arrays, passed in and returned: nothing is stored between steps.
"""
from __future__ import annotations

import numpy as np

from ..integrators import make_integrator
from .base import wheel_force
from .trains import TrainMatrices

#: The blocks of eq. (8) for one vehicle or a whole train (block-diagonal), SI units.
VehicleBlocks = TrainMatrices


class VehicleStepper:
    """Step vehicles whose wheels follow a prescribed vertical motion.

    With the wheel motion at the evaluation point of the step the upper DOFs solve
    ``(K_uu + ca M_uu + cv C_uu) q = -M_uu ha - C_uu hv - C_ul zd - K_ul z`` and the contact force is
    affine in the wheel motion: ``F = F0 + A_z z + A_zd zd + m_w zdd``.

    Parameters
    ----------
    blocks : VehicleBlocks
    h : float
        Step, s.
    integrator : str or object
        ``"newmark"`` (default) or ``"wilson"`` or an integrator instance.
    """

    def __init__(self, blocks: VehicleBlocks, h: float, integrator="newmark"):
        self.b = blocks
        self.h = float(h)
        self.scheme = make_integrator(integrator)
        ca, cv = self.scheme.coefficients(self.h)
        self.ca, self.cv = ca, cv
        nu = blocks.M_uu.shape[0]
        if nu:
            Ku = blocks.K_uu + ca * blocks.M_uu + cv * blocks.C_uu
            self.Ku_inv = np.linalg.inv(Ku)
        else:
            self.Ku_inv = np.zeros((0, 0))
        self.P = (cv * blocks.C_lu + blocks.K_lu) @ self.Ku_inv  # (na, nu)
        self.A_z = blocks.K_ll - self.P @ blocks.K_ul
        self.A_zd = blocks.C_ll - self.P @ blocks.C_ul
        self.n_upper, self.n_axles = nu, len(blocks.m_w)

    def initial_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """At rest in static equilibrium on rigid smooth track."""
        z = np.zeros(self.n_upper)
        return z, z.copy(), z.copy()

    def affine(self, state) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(F0, hu, hv, ha)``: the state-dependent part of the contact force and the histories."""
        q, qd, qdd = state
        hv, ha = self.scheme.history(q, qd, qdd, self.h)
        hu = -(self.b.M_uu @ ha + self.b.C_uu @ hv)
        F0 = self.b.static_loads + self.b.C_lu @ hv + self.P @ hu
        return F0, hu, hv, ha

    def step(self, state, z, zd, zdd):
        """Advance one step with the wheel motion at the evaluation point; return ``(state, F)``.

        ``F`` (N, compression positive) is the contact force at the evaluation point.
        """
        F0, hu, hv, ha = self.affine(state)
        F = F0 + self.A_z @ z + self.A_zd @ zd + self.b.m_w * zdd
        q_t = self.Ku_inv @ (hu - self.b.C_ul @ zd - self.b.K_ul @ z)
        new = self.scheme.finish(*state, q_t, self.cv * q_t + hv, self.ca * q_t + ha, self.h)
        return new, F

    def contact_force(self, state, z, zd, zdd) -> np.ndarray:
        """Contact force (N) of a state with the given wheel motion (eq. 9)."""
        q, qd, _ = state
        return wheel_force(self.b, q, qd, z, zd, zdd)
