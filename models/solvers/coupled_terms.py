"""The wheel-side terms of a coupled step: the contact law's coefficients and the deck under the
wheels of a block of steps (eqs. 15, 17-19), shared by the numpy and compiled steps of
:mod:`~trainbridge.models.solvers.coupled`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..bridge.deck_table import deck_window
from ..bridge.linear import DECK_END_TOLERANCE, LinearBridge
from ..bridge.operator import BridgeOperator
from ..vehicles.stepper import VehicleStepper


@dataclass(frozen=True)
class ContactCoefficients:
    """Wheel-side coefficients of the contact system, constant at constant speed and step.

    With the rail motion ``z = N_b d + r``, ``zd = N_b d' + v N_b' d + v r'`` and
    ``zdd = N_b d'' + 2v N_b' d' + v^2 N_b'' d + v^2 r''`` (eqs. 17-19) and the integrator's
    ``d' = cv d + hv``, ``d'' = ca d + ha``, the contact law's dependence on ``d`` is
    ``on_N N_b d + on_dN N_b' d + on_d2N N_b'' d``.

    Attributes
    ----------
    on_N : ndarray (na, na)
        ``A_z + cv A_zd + ca m_w``: the ``N_b^T k_II N_b`` of eq. (28), ``N_b^T c_II N_b`` of
        eq. (25) and ``N_b^T m_II N_b`` of eq. (22), N/m.
    on_dN : ndarray (na, na)
        ``v A_zd + 2 v cv m_w``: the ``v N_b^T c_II N_b'`` of eq. (28) and ``2v N_b^T m_II N_b'``
        of eq. (25), N.
    on_d2N : ndarray (na, na)
        ``v^2 m_w``: the ``v^2 N_b^T m_II N_b''`` of eq. (28), N m.
    """

    on_N: np.ndarray
    on_dN: np.ndarray
    on_d2N: np.ndarray

    @classmethod
    def of(cls, veh: VehicleStepper, speed: float, ca: float, cv: float) -> ContactCoefficients:
        Mw = np.diag(veh.b.m_w)
        return cls(veh.A_z + cv * veh.A_zd + ca * Mw, speed * veh.A_zd + (2 * speed * cv) * Mw, speed * speed * Mw)

    @property
    def stacked(self) -> np.ndarray:
        """``[on_N, on_dN, on_d2N]`` side by side, (na, 3 na)."""
        return np.hstack([self.on_N, self.on_dN, self.on_d2N])


def _irregularity_load(veh: VehicleStepper, speed: float, r, r1, r2) -> np.ndarray:
    """The irregularity's part of the contact force, ``A_z r + A_zd v r' + m_w v^2 r''`` (N).

    It is the ``k_II r``, ``v c_II r'`` and ``v^2 m_II r''`` of eqs. (29)-(30); arrays (..., na).
    """
    return r @ veh.A_z.T + (speed * r1) @ veh.A_zd.T + veh.b.m_w * (speed * speed * r2)


@dataclass(frozen=True)
class StepBlock:
    """Deck interpolation and irregularity of a block of steps at their evaluation points.

    Attributes
    ----------
    lo, width : ndarray of int (m,)
        Window of deck-space DOFs under the train at each step.
    W : ndarray (m, 3, na, w_max + 1) or None
        ``N_b``, ``N_b'``, ``N_b''`` of each axle on its step's window (restrained DOFs and
        off-deck wheels in a spare zero column); None unless asked for (the numpy step).
    dd : ndarray of int (m, na, 4)
        Deck-space index of each axle's four element DOFs (``n_dd`` if restrained or off the deck).
    S : ndarray (m, 3, na, 4)
        ``N_b``, ``N_b'``, ``N_b''`` at those DOFs (zero where not valid).
    r, r1 : ndarray (m, na)
        Irregularity and its slope under each axle (m, -).
    load : ndarray (m, na)
        Irregularity load of the contact law (:func:`_irregularity_load`), N.
    r2 : ndarray (m, na)
        Curvature of the irregularity, 1/m (unilateral contact takes the load apart per wheel).
    """

    lo: np.ndarray
    width: np.ndarray
    W: np.ndarray | None
    dd: np.ndarray
    S: np.ndarray
    r: np.ndarray
    r1: np.ndarray
    load: np.ndarray
    r2: np.ndarray


def step_block(bridge: LinearBridge, op: BridgeOperator, veh: VehicleStepper, speed: float,
               x: np.ndarray, irregularity, dense: bool = True) -> StepBlock:
    """Precompute the deck interpolation of a block of steps with axle positions ``x`` (m, na).

    ``dense``: the numpy step's form (with the window matrices ``W``); otherwise the compiled
    step's (:func:`~trainbridge.models.solvers.coupled_kernels.deck_block`).
    """
    m, na = x.shape
    shp = (m, na, 4)
    if dense:
        pts = bridge.deck_interpolation(x.ravel())
        dd = op.dmap[pts.index].reshape(shp)
        ok = (pts.index < bridge.n).reshape(shp)
        lo, hi = deck_window(dd, ok)
        S = np.stack([np.where(ok, arr.reshape(shp), 0.0) for arr in (pts.N, pts.dN, pts.d2N)], axis=1)
    else:  # the compiled step's own pass over the wheels (the same eq. 15)
        from . import coupled_kernels as kernels

        dd, S, window = np.empty(shp, dtype=np.int64), np.empty((m, 3, na, 4)), np.empty((m, 2), dtype=np.int64)
        kernels.deck_block(np.ascontiguousarray(x), bridge.deck_ends, bridge.deck_index.astype(np.int64),
                           op.dmap.astype(np.int64), bridge.n, DECK_END_TOLERANCE, dd, S, window)
        lo, hi = window[:, 0], window[:, 1]
    width = hi - lo
    W = None
    if dense:
        w_max = int(width.max())
        W = np.zeros((m, 3, na, w_max + 1))
        loc = np.where(ok, dd - lo[:, None, None], w_max)  # restrained: spare column
        ci = np.broadcast_to(np.arange(m)[:, None, None], loc.shape)
        ai = np.broadcast_to(np.arange(na)[None, :, None], loc.shape)
        for q in range(3):
            W[ci, q, ai, loc] = S[:, q]
    r, r1, r2 = (np.asarray(a).reshape(m, na) for a in irregularity.evaluate(x))
    return StepBlock(lo, width, W, dd, S, r, r1, _irregularity_load(veh, speed, r, r1, r2), r2)
