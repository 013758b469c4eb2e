"""The coupled (monolithic) train-bridge solver: eqs. (20)-(30) by direct time integration.

Bridge DOFs and the vehicles' upper DOFs are solved together each step. The moving contacts
are handled without refactoring anything:

* the effective bridge matrix ``Keff = K + ca M + cv C`` is factorised once, and its inverse
  restricted to the deck's vertical and rotational DOFs is precomputed (:class:`BridgeOperator`);
* the vehicles' upper DOFs are condensed into an affine contact law ``F = F0 + A w`` with ``w`` the
  rail motion under the wheels (:class:`VehicleStepper`);
* per step the only system solved is the small Schur complement on the contact forces,
  ``(I + B Keff^-1 N^T) F = rhs`` (n_axles x n_axles), plus one solve with the prefactored ``Keff``
  for the history terms.

This is algebraically the same as assembling eqs. (21)-(30) with their time-varying ``N_b`` terms
and solving the whole system; the test suite checks it against independent solutions.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg.lapack import dgesv as _dgesv

from .bridge import LinearBridge
from .integrators import make_integrator
from .kinematics import Passage, wheel_kinematics
from .partitioned import BridgeOperator, VehicleBlocks, VehicleStepper
from .responses import PointLoadCorrection, Response, response_matrix
from .trains import Train, train_matrices

log = logging.getLogger(__name__)


class SolverDivergedError(RuntimeError):
    """The integration produced non-finite or unbounded values."""

    def __init__(self, step: int, time_s: float, what: str):
        self.step, self.time_s = step, time_s
        super().__init__(f"integration diverged at step {step} (t = {time_s:.4f} s): {what}")


@dataclass(frozen=True)
class CoupledOptions:
    """Options of the monolithic solver.

    Attributes
    ----------
    dt : float
        Time step, s.
    integrator : str
        ``"newmark"`` (average acceleration) or ``"wilson"`` (Wilson theta).
    wilson_theta : float
        Theta of Wilson's method.
    divergence_bound : float
        A bridge displacement beyond this (m) is treated as divergence.
    """

    dt: float = 0.005
    integrator: str = "newmark"
    wilson_theta: float = 1.4
    divergence_bound: float = 100.0


@dataclass
class History:
    """Time histories of one passage (results; kept apart from the models)."""

    t: np.ndarray
    responses: np.ndarray  # (n_steps + 1, n_responses)
    contact: np.ndarray  # (n_steps + 1, n_axles)
    axle_x: np.ndarray  # (n_steps + 1, n_axles)
    response_keys: list[str]
    response_units: list[str]
    separation: dict = field(default_factory=dict)
    wall_time_s: float = 0.0
    extra: dict = field(default_factory=dict)  # e.g. x_range: the deck extent, m


def integrator_for(options: CoupledOptions):
    """The integrator named by the options, from the registry (theta for Wilson's method)."""
    extra = {"theta": options.wilson_theta} if options.integrator == "wilson" else {}
    return make_integrator(options.integrator, **extra)


class ResponseRecorder:
    """Responses as ``R d + correction(x) F`` (point-load correction of nodal section forces)."""

    def __init__(self, bridge: LinearBridge, responses: list[Response]):
        self.R = response_matrix(bridge, responses).tocsr()
        self.correction = PointLoadCorrection.of(bridge, responses)

    def __call__(self, d: np.ndarray, x: np.ndarray, F: np.ndarray) -> np.ndarray:
        """Responses of a block of steps: ``d`` (m, n), positions and forces (m, n_axles)."""
        out = np.asarray(self.R @ d.T).T
        self.correction.add_to(out, x, F)
        return out


@dataclass
class _Chunk:
    """Deck interpolation and irregularity precomputed for a block of steps (arrays (m, na, ...)).

    Weights of restrained DOFs are zeroed and their indices sent to DOF 0, so gathers need no
    padding; ``Nraw`` keeps the plain Hermite values for the section-force correction.
    """

    index: np.ndarray
    ddi: np.ndarray
    N: np.ndarray
    dN: np.ndarray
    d2N: np.ndarray
    Nraw: np.ndarray
    on: np.ndarray
    element: np.ndarray
    r: np.ndarray
    r1: np.ndarray
    r2: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    ok: np.ndarray

    def scatter_weights(self, na: int) -> None:
        """``W[m, (N, N', N''), axle, window + 1]``: interpolation weights on each step's window."""
        m = self.N.shape[0]
        self.width = self.hi - self.lo
        wmax = int(self.width.max())
        W = np.zeros((m, 3, na, wmax + 1))
        loc = np.where(self.ok, self.ddi - self.lo[:, None, None], wmax)  # restrained: spare column
        ci = np.broadcast_to(np.arange(m)[:, None, None], loc.shape)
        ai = np.broadcast_to(np.arange(na)[None, :, None], loc.shape)
        for q, arr in enumerate((self.N, self.dN, self.d2N)):
            W[ci, q, ai, loc] = arr
        self.W = W

    @classmethod
    def of(cls, bridge: LinearBridge, op: BridgeOperator, x: np.ndarray, irregularity) -> "_Chunk":
        m, na = x.shape
        pts = bridge.deck_interpolation(x.ravel())
        valid = pts.index < bridge.n
        index = np.where(valid, pts.index, 0)
        shp = (m, na, 4)
        dd = op.dmap[pts.index].reshape(shp)
        ok = valid.reshape(shp)
        big = np.iinfo(dd.dtype).max
        lo = np.where(ok, dd, big).min(axis=(1, 2))
        hi = np.where(ok, dd, -1).max(axis=(1, 2)) + 1
        empty = hi <= 0
        lo[empty], hi[empty] = 0, 1
        ddi = np.where(ok, dd, lo[:, None, None])  # restrained/off-deck: any DOF of the window, weight 0
        N, dN, d2N = (np.where(valid, w, 0.0) for w in (pts.N, pts.dN, pts.d2N))
        r, r1, r2 = irregularity.evaluate(x)
        return cls(index.reshape(shp), ddi, N.reshape(shp), dN.reshape(shp), d2N.reshape(shp),
                   pts.N.reshape(shp), pts.on.reshape(m, na), pts.element.reshape(m, na),
                   np.asarray(r).reshape(m, na), np.asarray(r1).reshape(m, na), np.asarray(r2).reshape(m, na),
                   lo, hi, ok)


def solve_coupled(
    bridge: LinearBridge,
    train: Train,
    irregularity,
    passage: Passage,
    responses: list[Response],
    options: CoupledOptions = CoupledOptions(),
    progress=None,
) -> History:
    """Integrate the coupled train-bridge system over one passage.

    Parameters
    ----------
    bridge : LinearBridge
        Linearised bridge (displacements from the dead-load state).
    train : Train
    irregularity : object
        ``evaluate(x) -> (r, r', r'')``, zero off the bridge.
    passage : Passage
    responses : list of Response
        Monitored responses.
    options : CoupledOptions
    progress : callable, optional
        Called as ``progress(step, n_steps)`` every few hundred steps.

    Returns
    -------
    History
        Contact forces are total (static part included), N, compression positive. Separation
        (a contact force <= 0 on the bridge) is recorded, the run going on with bilateral contact.

    Raises
    ------
    SolverDivergedError
        If the state becomes non-finite or exceeds ``options.divergence_bound``.
    """
    t_wall = time.perf_counter()
    h = float(options.dt)
    scheme = integrator_for(options)
    op = BridgeOperator(bridge, h, scheme)
    veh = VehicleStepper(VehicleBlocks.of(train_matrices(train)), h, scheme)
    rec = ResponseRecorder(bridge, responses)
    x_end = bridge.x_range[1]
    T = passage.duration(train, x_end)
    n_steps = int(np.floor(T / h + 1e-9)) + 1  # the last axle ends strictly past the deck end
    na = train.n_axles
    V, Acc = passage.speed, 0.0
    ca, cv = op.ca, op.cv
    tau = scheme.tau
    m_w = veh.b.m_w

    bstate = op.initial_state()
    vstate = veh.initial_state()
    out_r = np.empty((n_steps + 1, len(responses)))
    out_F = np.empty((n_steps + 1, na))
    out_x = np.empty((n_steps + 1, na))
    x0 = passage.positions(train, 0.0)
    out_r[0] = rec(bstate[0][None, :], x0[None, :], train.static_loads[None, :])[0]
    out_F[0] = train.static_loads
    out_x[0] = x0
    eye = np.eye(na)
    # constant blocks of the contact system (constant speed): S = I + [B0 B1 B2] [Q0; Q1; Q2]
    Mw = np.diag(m_w)
    Bst = np.hstack([veh.A_z + cv * veh.A_zd + ca * Mw, V * veh.A_zd + (2 * V * cv + Acc) * Mw, V * V * Mw])
    H = np.empty((op.n_dd + 1, 3))
    sep_first = None
    CH = 256  # steps per chunk of precomputed kinematics and buffered responses
    d_buf = np.empty((CH, bridge.n))
    for k0 in range(0, n_steps, CH):
        k1 = min(n_steps, k0 + CH)
        ks = np.arange(k0, k1)
        xs = passage.speed * 0 + np.stack([passage.positions(train, kk * h + tau * h) for kk in ks])
        ch = _Chunk.of(bridge, op, xs, irregularity)
        ch.scatter_weights(na)
        # irregularity part of the contact-law right-hand side, for the whole chunk
        ch.g = ch.r @ veh.A_z.T + (V * ch.r1) @ veh.A_zd.T + m_w * (Acc * ch.r1 + V * V * ch.r2)
        for c, k in enumerate(ks):
            idx, ddi = ch.index[c], ch.ddi[c]
            N, dN, d2N = ch.N[c], ch.dN[c], ch.d2N[c]
            r, r1, r2 = ch.r[c], ch.r1[c], ch.r2[c]
            hv_b, ha_b, d_star = op.history(bstate)
            F0, hu, hv_q, ha_q = veh.affine(vstate)
            # Work on the window of deck DOFs under the train (deck space is ordered along x);
            # W[(N, N', N''), axle, window] was scattered for the whole chunk
            lo, w = ch.lo[c], ch.width[c]
            W = ch.W[c, :, :, :w]
            Tz = op.Zdd[lo : lo + w, lo : lo + w] @ W[0].T  # Keff^-1 N^T on the window
            Q = W @ Tz  # (3, na, na): N, N', N'' rows applied to Keff^-1 N^T
            full = op.deck_dofs[lo : lo + w]
            H[:w, 0] = d_star[full]
            H[:w, 1] = hv_b[full]
            H[:w, 2] = ha_b[full]
            P3 = W @ H[:w]  # (3, na, 3): rows applied to d*, hv, ha
            # rail motion w = (z, zd, zdd) = G d + g with d = d* - Keff^-1 N^T F; the contact law
            # F = F0 + A_z z + A_zd zd + m_w zdd then gives (I + Bst Q) F = rhs
            S = eye + Bst @ Q.reshape(3 * na, na)
            z0 = P3[0, :, 0] + r
            zd0 = cv * P3[0, :, 0] + V * P3[1, :, 0] + P3[0, :, 1] + V * r1
            rhs = F0 + Bst @ P3[:, :, 0].ravel() + veh.A_zd @ P3[0, :, 1] + m_w * (P3[0, :, 2] + 2 * V * P3[1, :, 1]) + ch.g[c]
            _, _, F, info = _dgesv(S, rhs)
            if info != 0:
                raise SolverDivergedError(k + 1, (k + 1) * h, "singular contact system")
            d_t = d_star - op.Zfull[:, lo : lo + w] @ (W[0].T @ F)
            z = z0 - Q[0] @ F
            zd = zd0 - (cv * Q[0] + V * Q[1]) @ F
            q_t = veh.Ku_inv @ (hu - veh.b.C_ul @ zd - veh.b.K_ul @ z)
            v_t = cv * d_t + hv_b
            a_t = ca * d_t + ha_b
            bstate = scheme.finish(*bstate, d_t, v_t, a_t, h)
            vstate = scheme.finish(*vstate, q_t, cv * q_t + hv_q, ca * q_t + ha_q, h)
            t1 = (k + 1) * h
            x = xs[c]
            on = ch.on[c]
            if tau != 1.0:  # Wilson: forces at the end of the step, not at t + theta h
                x = passage.positions(train, t1)
                pts1 = bridge.deck_interpolation(x)
                on = pts1.on
                F = veh.contact_force(vstate, *wheel_kinematics(pts1, *bstate, V, irregularity.evaluate(x)))
            out_F[k + 1] = F
            out_x[k + 1] = x
            d_buf[c] = bstate[0]
            if sep_first is None:
                lost = on & (F <= 0.0)
                if lost.any():
                    sep_first = (t1, int(np.flatnonzero(lost)[0]) + 1)
                    log.info("wheel-rail separation at t = %.4f s, axle %d (run continues with bilateral contact)",
                                *sep_first)
        n_c = k1 - k0
        if not np.all(np.isfinite(out_F[k0 + 1 : k1 + 1])):
            bad = k0 + 1 + int(np.flatnonzero(~np.all(np.isfinite(out_F[k0 + 1 : k1 + 1]), axis=1))[0])
            raise SolverDivergedError(bad, bad * h, "non-finite contact forces")
        if not np.all(np.abs(d_buf[:n_c]) < options.divergence_bound):
            bad = k0 + int(np.flatnonzero(~np.all(np.abs(d_buf[:n_c]) < options.divergence_bound, axis=1))[0]) + 1
            raise SolverDivergedError(bad, bad * h, f"bridge displacement beyond {options.divergence_bound} m or non-finite")
        out_r[k0 + 1 : k1 + 1] = rec(d_buf[:n_c], out_x[k0 + 1 : k1 + 1], out_F[k0 + 1 : k1 + 1])
        if progress is not None:
            progress(k1, n_steps)
    if not np.all(np.isfinite(out_r)) or np.abs(bstate[0]).max() > options.divergence_bound:
        raise SolverDivergedError(n_steps, n_steps * h, "non-finite or unbounded bridge response")
    wall = time.perf_counter() - t_wall
    log.info("coupled solve: %d steps of %.4g s in %.2f s (%.1f us/step)", n_steps, h, wall, 1e6 * wall / max(n_steps, 1))
    return History(
        t=np.arange(n_steps + 1) * h, responses=out_r, contact=out_F, axle_x=out_x,
        response_keys=[r.key for r in responses], response_units=[r.unit for r in responses],
        separation={"occurred": sep_first is not None, "first_time_s": None if sep_first is None else sep_first[0],
                    "axle": None if sep_first is None else sep_first[1]},
        wall_time_s=wall, extra={"x_range": bridge.x_range},
    )
