"""The coupled (monolithic) train-bridge solver: eqs. (20)-(30) by direct time integration.

Bridge DOFs and the vehicles' upper DOFs are solved together each step. With the integrator's
``d_dot = cv d + hv`` and ``d_ddot = ca d + ha`` at the evaluation point, the step is solved
without refactoring anything:

* the effective bridge matrix ``Keff = k_b + ca m_b + cv c_b`` is factorised once, and its inverse
  restricted to the deck's vertical and rotational DOFs is precomputed (:class:`BridgeOperator`);
* the vehicles' upper DOFs are condensed into an affine contact law (eq. 9 with A26-A29)
  ``F = F0 + A_z z + A_zd zd + m_w zdd`` of the rail motion under the wheels (:class:`VehicleStepper`);
  ``A_z`` and ``A_zd`` are the condensed ``k_II`` and ``c_II`` of eqs. (22)-(30);
* the rail motion is eqs. (17)-(19) of the bridge displacement ``d = d* - Keff^-1 N_b^T F``,
  where ``d*`` is the displacement under the history terms alone;
* substituting gives one small system on the contact forces, ``S F = rhs`` (n_axles x n_axles),
  solved on the window of deck DOFs under the train, plus one solve with the prefactored
  ``Keff`` for ``d*``.

Where the paper's terms are: the moving-mass, -damper and -spring terms that eqs. (22), (25) and
(28) add to ``m_bb``, ``c_bb`` and ``k_bb`` are the three blocks of :class:`ContactCoefficients`
(applied to the ``N_b``, ``N_b'`` and ``N_b''`` rows of ``Keff^-1 N_b^T``); the coupling blocks
``c_tb, c_bt, k_tb, k_bt`` of eqs. (23), (24), (26), (27) are the condensation of the upper DOFs
(``F0`` and the recovery of ``q``); the loads ``p_u``, ``p_b`` of eqs. (29), (30) are ``R_w`` in
``F0`` and the irregularity load of :func:`_irregularity_load`. The test suite checks the
solution against independent ones.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.linalg.lapack import dgesv as _dgesv

from ..bridge.linear import LinearBridge
from ..bridge.modal_bridge import Reduction, damping_summary, make_operator
from ..bridge.responses import Response
from ..contact.compiled import ContactLaw
from ..contact.laws import ContactEventRecorder, active_set_solve, check_contact
from ..contact.rules import landing_impulse
from ..contact.rail import rail_acceleration, rail_elevation, rail_velocity, wheel_kinematics
from ..integrators import make_integrator
from ..vehicles.stepper import VehicleBlocks, VehicleStepper
from ..vehicles.trains import Train, train_matrices
from .coupled_terms import ContactCoefficients, StepBlock, step_block
from .deck_acceleration import DeckAccelerationMeter
from .kernel_args import BlockOut, Meter, Motion, StepRows, VehicleArrays, Wheels, bridge_arrays, compiles, step_coefficients
from .kernel_args import csr_arrays as _csr_arrays
from .kinematics import Passage
from .recorder import ResponseRecorder
from .results import HistoryRecorder, PassageResult

__all__ = ["CoupledOptions", "CoupledSolver", "ContactCoefficients", "Passage", "ResponseRecorder",
           "SolverDivergedError", "StepBlock", "solve_coupled", "step_block"]

log = logging.getLogger(__name__)

#: Steps per block of precomputed kinematics and buffered responses.
BLOCK_STEPS = 256

#: Implementations of the step (same algebra; the compiled one is the default).
KERNELS = ("compiled", "numpy")


class SolverDivergedError(RuntimeError):
    """The integration produced non-finite or unbounded values."""

    def __init__(self, step: int, time_s: float, what: str):
        self.step, self.time_s, self.what = step, time_s, what
        super().__init__(f"integration diverged at step {step} (t = {time_s:.4f} s): {what}")

    def __reduce__(self):  # picklable, so a failure in a study worker reaches the parent intact
        return (type(self), (self.step, self.time_s, self.what), self.__dict__)


class UndefinedMotionError(SolverDivergedError):
    """The passage reaches a state the model does not define (a massless wheelset leaving the rail)."""

    def __init__(self, step: int, time_s: float, what: str):
        super().__init__(step, time_s, what)
        self.args = (f"step {step} (t = {time_s:.4f} s): {what}",)

    def __str__(self) -> str:
        return self.args[0]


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
    kernel : str
        ``"compiled"`` (default): blocks of Newmark steps in compiled loops
        (:mod:`~trainbridge.models.solvers.coupled_kernels`); ``"numpy"``: :meth:`CoupledSolver.step`, the
        reference. Wilson's method, a bridge matrix without a band factor, or a machine without
        numba step with numpy whatever is asked.
    reduction : Reduction
        The full FE model (default) or its lowest modes
        (:mod:`~trainbridge.models.bridge.modal_bridge`).
    deck_acceleration : bool
        Track the largest vertical acceleration of every deck node (modes up to the Eurocode
        cutoff, :mod:`~trainbridge.models.solvers.deck_acceleration`).
    contact : str
        ``"bilateral"`` (the paper's, default) or ``"unilateral"``: a wheel leaves the rail
        rather than be pulled down (:mod:`~trainbridge.models.contact.laws`; Newmark only).
    record_every : int
        Keep every k-th step of the histories (the extremes and the separation are still those
        of every step): memory grows with the steps kept, not with the steps.
    """

    dt: float = 0.005
    integrator: str = "newmark"
    wilson_theta: float = 1.4
    divergence_bound: float = 100.0
    record_every: int = 1
    kernel: str = "compiled"
    reduction: Reduction = Reduction()
    deck_acceleration: bool = True
    contact: str = "bilateral"

    def __post_init__(self) -> None:
        if self.kernel not in KERNELS:
            raise ValueError(f"kernel = {self.kernel!r}: expected one of {', '.join(KERNELS)}")
        if check_contact(self.contact) == "unilateral" and self.integrator != "newmark":
            raise ValueError(f"integrator = {self.integrator!r}: unilateral contact needs 'newmark' (a flying "
                             "wheel is integrated at the end of the step)")

    @property
    def unilateral(self) -> bool:
        """Whether the wheels may leave the rail."""
        return self.contact == "unilateral"


def integrator_for(options: CoupledOptions):
    """The integrator named by the options, from the registry (theta for Wilson's method)."""
    extra = {"theta": options.wilson_theta} if options.integrator == "wilson" else {}
    return make_integrator(options.integrator, **extra)


class StepTerms(NamedTuple):
    """What a numpy step starts from: the bridge's histories and its displacement under no contact
    force (``hv_b, ha_b, d_star``), the contact law's state part and the vehicles' histories
    (``F0, hu, hv_q, ha_q``), the deck window ``[lo, lo + w)`` with ``N_b, N_b', N_b''`` on it
    (``W``), and those rows of ``Keff^-1 N_b^T`` (``Q``) and of ``(d*, hv, ha)`` (``P3``)."""

    hv_b: np.ndarray
    ha_b: np.ndarray
    d_star: np.ndarray
    F0: np.ndarray
    hu: np.ndarray
    hv_q: np.ndarray
    ha_q: np.ndarray
    lo: int
    w: int
    W: np.ndarray
    Q: np.ndarray
    P3: np.ndarray


class CoupledSolver:
    """The monolithic solver of one passage: set up once, then :meth:`run`.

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
    """

    def __init__(self, bridge: LinearBridge, train: Train, irregularity, passage: Passage,
                 responses: list[Response], options: CoupledOptions = CoupledOptions()):
        self.bridge, self.train, self.irregularity = bridge, train, irregularity
        self.passage, self.responses, self.options = passage, responses, options
        self.h = h = float(options.dt)
        self.scheme = integrator_for(options)
        self.op = make_operator(bridge, h, self.scheme, options.reduction)
        self.veh = VehicleStepper(VehicleBlocks.of(train_matrices(train)), h, self.scheme)
        self.coef = ContactCoefficients.of(self.veh, passage.speed, self.op.ca, self.op.cv)
        self._B = self.coef.stacked
        self.recorder = ResponseRecorder(bridge, responses, self.op)
        self.n_steps = passage.n_steps(train, bridge.x_range[1], h)  # the last axle ends strictly past the deck end
        self._eye = np.eye(train.n_axles)
        self._H = np.empty((self.op.n_dd + 1, 3))  # d*, hv, ha on the window (reused buffer)
        self._compiled = self._compiled_arguments() if options.kernel == "compiled" else None

    def _compiled_arguments(self):
        """The constant arguments of the compiled step
        (:func:`~trainbridge.models.solvers.coupled_kernels.bilateral_block` and
        :func:`~trainbridge.models.solvers.coupled_kernels.unilateral_block`), or None where it does
        not apply (Wilson, no band factor, no numba)."""
        from . import coupled_kernels as kernels  # numba is imported only by a solver that uses it

        op, veh, b = self.op, self.veh, self.veh.b
        if not (kernels.available() and compiles(op, self.scheme)):
            log.debug("coupled step: numpy (the compiled step needs numba, Newmark and a band factor)")
            return None
        coef = step_coefficients(self.scheme, op, self.passage.speed)
        bridge = bridge_arrays(op)
        f = np.ascontiguousarray
        law = ContactLaw(_csr_arrays(self._B), f(veh.A_z, dtype=float), f(veh.A_zd, dtype=float),
                         f(b.m_w, dtype=float))
        csr = _csr_arrays  # the vehicle blocks are block diagonal, one block per vehicle
        vehicles = VehicleArrays(f(b.static_loads, dtype=float), csr(b.M_uu), csr(b.C_uu), csr(b.C_lu), csr(veh.P),
                                 csr(veh.Ku_inv), csr(b.C_ul), csr(b.K_ul))
        return kernels, coef, bridge, law, vehicles

    def step(self, bstate, vstate, blk: StepBlock, c: int, k: int):
        """Advance bridge and vehicles over step ``k`` (row ``c`` of ``blk``); return ``(bstate, vstate, F)``.

        ``F`` is the contact force at the evaluation point, N.
        """
        veh, V, cv, ca = self.veh, self.passage.speed, self.op.cv, self.op.ca
        t = self._wheel_terms(bstate, vstate, blk, c)
        Q, P3 = t.Q, t.P3
        # eqs. 17-19 with d = d* - Keff^-1 N_b^T F in the contact law give S F = rhs
        S = self._eye + self._B @ Q.reshape(3 * len(t.F0), len(t.F0))
        P0, P1 = P3[0, :, 0], P3[1, :, 0]  # the rail under no contact force (d = d*)
        z_star = rail_elevation(P0, blk.r[c])
        zd_star = rail_velocity(cv, P0, P1, P3[0, :, 1], V, blk.r1[c])
        # the history part of the rail's acceleration (d*'s and the irregularity's are in B and load)
        e_hist = rail_acceleration(ca, cv, 0.0, 0.0, 0.0, P3[1, :, 1], P3[0, :, 2], V, 0.0)
        rhs = (t.F0 + self._B @ P3[:, :, 0].ravel() + veh.A_zd @ P3[0, :, 1] + veh.b.m_w * e_hist + blk.load[c])
        _, _, F, info = _dgesv(S, rhs)
        if info != 0:
            raise SolverDivergedError(k + 1, (k + 1) * self.h, "singular contact system")
        z = z_star - Q[0] @ F
        zd = zd_star - rail_velocity(cv, Q[0], Q[1], 0.0, V, 0.0) @ F
        bstate, vstate = self._advance(bstate, vstate, t, F, z, zd)
        return bstate, vstate, F

    def step_unilateral(self, bstate, vstate, wheels, blk: StepBlock, c: int, k: int):
        """:meth:`step` with unilateral contact (:func:`~trainbridge.models.contact.laws.active_set_solve`).

        Parameters
        ----------
        bstate, vstate : tuple
            Bridge and vehicle states at the start of the step.
        wheels : (ndarray, ndarray, ...)
            The wheels in the air (bool or int8, na) and every wheel's ``z, zd, zdd`` (3, na; m,
            m/s, m/s^2) at the start of the step (further entries are ignored: the step's own
            result can be passed on).
        blk : StepBlock
        c, k : int
            Row of ``blk`` and step number.

        Returns
        -------
        bstate, vstate, F, (air, motion, unsettled, impulse)
            At the end of the step; ``F`` the contact forces (N, 0 in the air); ``unsettled``:
            a wheel still asked to switch after the last solve allowed; ``impulse`` each wheel's
            landing impulse ``m_w (zd_rail - v)`` (N s, 0 but for a wheel landing in the step).
        """
        veh, cv, ca = self.veh, self.op.cv, self.op.ca
        t = self._wheel_terms(bstate, vstate, blk, c)
        start, wst = np.asarray(wheels[0], dtype=bool), wheels[1]
        hw = self.scheme.history(*wst, self.h)
        try:
            F, motion, air, unsettled = active_set_solve(self.coef, veh.A_z, veh.A_zd, veh.b.m_w, ca, cv, self.passage.speed,
                                                         self.h, t.F0, blk.r[c], blk.r1[c], blk.r2[c], t.Q, t.P3,
                                                         start, hw)
        except np.linalg.LinAlgError:
            raise SolverDivergedError(k + 1, (k + 1) * self.h, "singular contact system") from None
        bstate, vstate = self._advance(bstate, vstate, t, F, motion[0], motion[1])
        impulse = np.where(start & ~air, landing_impulse(F, veh.b.m_w, motion[1], motion[2], hw[0], hw[1], self.h, ca, cv),
                           0.0)
        return bstate, vstate, F, (air, motion, unsettled, impulse)

    def _wheel_terms(self, bstate, vstate, blk: StepBlock, c: int) -> StepTerms:
        """What both contact laws' steps start from (:class:`StepTerms`)."""
        op, veh = self.op, self.veh
        hv_b, ha_b, d_star = op.history(bstate)  # d*: the bridge under no contact force
        F0, hu, hv_q, ha_q = veh.affine(vstate)  # contact law F = F0 + A_z z + A_zd zd + m_w zdd
        lo, w = blk.lo[c], blk.width[c]
        W = blk.W[c, :, :, :w]  # N_b, N_b', N_b'' on the window of deck DOFs under the train
        flex = op.Zdd[lo : lo + w, lo : lo + w] @ W[0].T  # Keff^-1 N_b^T on the window
        Q = W @ flex  # (3, na, na): N_b, N_b', N_b'' rows of Keff^-1 N_b^T
        H = self._H
        H[:w, 0] = op.deck_values(d_star, lo, lo + w)
        H[:w, 1] = op.deck_values(hv_b, lo, lo + w)
        H[:w, 2] = op.deck_values(ha_b, lo, lo + w)
        P3 = W @ H[:w]  # (3, na, 3): N_b, N_b', N_b'' rows applied to d*, hv, ha
        return StepTerms(hv_b, ha_b, d_star, F0, hu, hv_q, ha_q, lo, w, W, Q, P3)

    def _advance(self, bstate, vstate, t: StepTerms, F, z, zd):
        """Both states at the end of a step: the bridge under the contact forces ``F`` (N),
        ``d = d* - Keff^-1 N_b^T F``, and the vehicles' upper DOFs driven by the wheel motion
        ``z, zd`` (m, m/s; eqs. 23, 26)."""
        op, veh, cv, ca = self.op, self.veh, self.op.cv, self.op.ca
        d_t = t.d_star - op.Zfull[:, t.lo : t.lo + t.w] @ (t.W[0].T @ F)
        q_t = veh.Ku_inv @ (t.hu - veh.b.C_ul @ zd - veh.b.K_ul @ z)
        bstate = self.scheme.finish(*bstate, d_t, cv * d_t + t.hv_b, ca * d_t + t.ha_b, self.h)
        vstate = self.scheme.finish(*vstate, q_t, cv * q_t + t.hv_q, ca * q_t + t.ha_q, self.h)
        return bstate, vstate

    def _compiled_block(self, bstate, vstate, blk: StepBlock, k0: int, out: BlockOut, meter: Meter, wheels):
        """The steps of one block by the compiled kernel; returns the states after it.

        ``wheels``: the :class:`~trainbridge.models.solvers.kernel_args.Wheels` of unilateral
        contact (updated in place), or None.
        """
        kernels, coef, bridge, law, vehicles = self._compiled
        state = Motion(*(np.array(x, dtype=float) for x in bstate))  # the kernel writes in place
        vst = Motion(*(np.array(x, dtype=float) for x in vstate))
        window = np.stack((blk.lo, blk.lo + blk.width), axis=1).astype(np.int64)
        f = np.ascontiguousarray
        rows = StepRows(np.asarray(blk.dd, dtype=np.int64), window, f(blk.S), f(blk.r), f(blk.r1), f(blk.r2),
                        f(blk.load))
        if wheels is None:
            bad = kernels.bilateral_block(state, vst, coef, bridge, law, vehicles, rows, meter, out)
        else:
            bad = kernels.unilateral_block(state, vst, coef, bridge, law, vehicles, rows, meter, out, wheels)
        if bad >= 0:
            raise SolverDivergedError(k0 + bad + 1, (k0 + bad + 1) * self.h, "singular contact system")
        return tuple(state), tuple(vst)

    def _end_of_step_force(self, vstate, bstate, t1: float) -> tuple[np.ndarray, np.ndarray]:
        """Positions and contact forces at the end of a step whose evaluation point lies beyond it (Wilson)."""
        x = self.passage.positions(self.train, t1)
        pts = self.bridge.deck_interpolation(x)
        kin = wheel_kinematics(pts, *(self.op.physical(s) for s in bstate), self.passage.speed,
                               self.irregularity.evaluate(x))
        return x, self.veh.contact_force(vstate, *kin)

    def _check_flights(self, k0: int, air: np.ndarray, x: np.ndarray) -> None:
        """Refuse the flight of a massless wheelset (``m_w = 0``): with no mass its motion in the air is
        undefined (the bridge FMU refuses it too, see
        :func:`~trainbridge.models.contact.partitioned.settle`)."""
        massless = np.asarray(self.train.m_w) == 0.0
        flying = air[:, massless] != 0
        if flying.any():
            c, j = np.argwhere(flying)[0]
            a = int(np.flatnonzero(massless)[j])
            k = k0 + int(c) + 1
            raise UndefinedMotionError(k, k * self.h, f"axle {a + 1} at x = {x[c, a]:.6g} m leaves the rail, but a "
                                      "massless wheelset cannot: unilateral contact needs the wheelset's mass "
                                      f"(m_w of axle {a + 1} > 0)")

    def _check_block(self, k0: int, F: np.ndarray, d: np.ndarray) -> None:
        """Stop on non-finite forces or unbounded displacements in the block starting at step ``k0``
        (``d``: the states of the block)."""
        h, bound = self.h, self.options.divergence_bound
        if not np.all(np.isfinite(F)):
            bad = k0 + 1 + int(np.flatnonzero(~np.all(np.isfinite(F), axis=1))[0])
            raise SolverDivergedError(bad, bad * h, "non-finite contact forces")
        within = self.op.within(d, bound)
        if not np.all(within):
            bad = k0 + int(np.flatnonzero(~within)[0]) + 1
            raise SolverDivergedError(bad, bad * h, f"bridge displacement beyond {bound} m or non-finite")

    def run(self, progress=None) -> PassageResult:
        """Integrate over the passage.

        Parameters
        ----------
        progress : callable, optional
            Called as ``progress(step, n_steps)`` after every block of steps.

        Raises
        ------
        SolverDivergedError
            If the state becomes non-finite or exceeds ``options.divergence_bound``.
        """
        t_wall, t_cpu = time.perf_counter(), time.process_time()
        h, n_steps, tau, train = self.h, self.n_steps, self.scheme.tau, self.train
        bstate, vstate = self.op.initial_state(), self.veh.initial_state()
        rec = HistoryRecorder(n_steps, len(self.responses), train.n_axles, self.bridge.x_range,
                              self.options.record_every, h)
        x0 = self.passage.positions(train, 0.0)[None, :]
        F0 = train.static_loads[None, :]
        rec.add(self.recorder(bstate[0][None, :], x0, F0), F0, x0)
        # one block of steps at a time: memory is the recorder's, whatever the number of steps
        d_buf = np.empty((BLOCK_STEPS, self.op.n))
        meter = DeckAccelerationMeter(self.bridge, self.op) if self.options.deck_acceleration else None
        followed = meter.kernel_modes if meter is not None else (np.zeros((0, self.op.n_dd + 1)), np.ones(0), np.zeros(0))
        mstate = tuple(np.zeros(len(followed[1])) for _ in range(3))  # at rest, as the bridge
        acc_buf = np.empty((BLOCK_STEPS, len(followed[1])))
        a_buf = np.empty((BLOCK_STEPS, self.op.n)) if self._compiled is None else None  # the numpy step's
        F_buf = np.empty((BLOCK_STEPS, train.n_axles))
        x_buf = np.empty((BLOCK_STEPS, train.n_axles))
        wheels = self._wheels_at_rest(x0[0]) if self.options.unilateral else None
        events = ContactEventRecorder(train.n_axles, h) if wheels is not None else None
        finite = True
        for k0 in range(0, n_steps, BLOCK_STEPS):
            k1 = min(n_steps, k0 + BLOCK_STEPS)
            m = k1 - k0
            xs = self.passage.positions(train, np.arange(k0, k1) * h + tau * h)
            blk = step_block(self.bridge, self.op, self.veh, self.passage.speed, xs, self.irregularity,
                             dense=self._compiled is None)
            if self._compiled is not None:
                bstate, vstate = self._compiled_block(bstate, vstate, blk, k0, BlockOut(F_buf[:m], d_buf[:m], acc_buf[:m]),
                                                      Meter(*followed, *mstate), wheels)
                x_buf[:m] = xs
            else:
                for c, k in enumerate(range(k0, k1)):
                    if wheels is None:
                        bstate, vstate, F = self.step(bstate, vstate, blk, c, k)
                    else:
                        bstate, vstate, F, (air, motion, unsettled, impulse) = self.step_unilateral(
                            bstate, vstate, (wheels.air, wheels.motion), blk, c, k)
                        wheels.air[:], wheels.motion[:], wheels.air_out[c], wheels.unsettled[c] = air, motion, air, unsettled
                        wheels.impulse_out[c] = impulse
                    x = xs[c]
                    if tau != 1.0:  # Wilson: forces at the end of the step, not at t + theta h
                        x, F = self._end_of_step_force(vstate, bstate, (k + 1) * h)
                    F_buf[c], x_buf[c], d_buf[c], a_buf[c] = F, x, bstate[0], bstate[2]
            self._check_block(k0, F_buf[:m], d_buf[:m])
            if meter is not None and a_buf is not None:  # the numpy step: project the states
                meter.add(a_buf[:m])
            elif meter is not None:  # the compiled step followed the modes itself
                meter.add_modal(acc_buf[:m])
            r = self.recorder(d_buf[:m], x_buf[:m], F_buf[:m])
            finite = finite and bool(np.all(np.isfinite(r)))
            rec.add(r, F_buf[:m], x_buf[:m])
            if events is not None:
                self._check_flights(k0, wheels.air_out[:m], x_buf[:m])
                events.add(wheels.air_out[:m], F_buf[:m], wheels.unsettled[:m], impulse=wheels.impulse_out[:m])
            if progress is not None:
                progress(k1, n_steps)
        if not finite or not self.op.within(bstate[0][None, :], self.options.divergence_bound)[0]:
            raise SolverDivergedError(n_steps, n_steps * h, "non-finite or unbounded bridge response")
        wall = time.perf_counter() - t_wall
        log.info("coupled solve: %d steps of %.4g s in %.2f s (%.1f us/step)", n_steps, h, wall,
                 1e6 * wall / max(n_steps, 1))
        t, out_r, out_F, out_x = rec.histories()
        return PassageResult(t=t, responses=out_r, contact=out_F, axle_x=out_x,
                             response_keys=tuple(r.key for r in self.responses),
                             response_units=tuple(r.unit for r in self.responses),
                             x_range=self.bridge.x_range, method="coupled", wall_time_s=wall,
                             cpu_time_s=time.process_time() - t_cpu,
                             extremes=rec.extremes(), bridge_model=self.op.describe(),
                             deck_acceleration=None if meter is None else meter.result(),
                             contact_events=None if events is None else events.result(),
                             damping=None if meter is None else damping_summary(self.bridge))

    def _wheels_at_rest(self, x0: np.ndarray):
        """``(air, motion, air_out, unsettled_out, impulse_out)`` of unilateral contact at t = 0: every
        wheel on the rail of the bridge at rest (``z = r``, ``zd = v r'``, ``zdd = v^2 r''``), buffers
        for a block's flags (the wheels in the air, the steps whose active set did not settle) and
        landing impulses."""
        V = self.passage.speed
        r, r1, r2 = (np.asarray(a, dtype=float) for a in self.irregularity.evaluate(x0))
        flat = np.zeros_like(r)  # the deck at rest: the rail is the irregularity's (eqs. 17-19)
        motion = np.ascontiguousarray(np.stack((rail_elevation(flat, r), rail_velocity(0.0, flat, flat, flat, V, r1),
                                                rail_acceleration(0.0, 0.0, flat, flat, flat, flat, flat, V, r2))))
        return Wheels(np.zeros(len(x0), dtype=np.int8), motion, np.zeros((BLOCK_STEPS, len(x0)), dtype=np.int8),
                      np.zeros(BLOCK_STEPS, dtype=np.int8), np.zeros((BLOCK_STEPS, len(x0))))


def solve_coupled(bridge: LinearBridge, train: Train, irregularity, passage: Passage, responses: list[Response],
                  options: CoupledOptions = CoupledOptions(), progress=None) -> PassageResult:
    """Integrate the coupled train-bridge system over one passage (:class:`CoupledSolver`).

    Returns
    -------
    PassageResult
        Contact forces are total (static part included), N, compression positive. Separation
        (a contact force <= 0 on the bridge) is derived by the result; the run goes on with
        bilateral contact, as in the paper.
    """
    return CoupledSolver(bridge, train, irregularity, passage, responses, options).run(progress)
