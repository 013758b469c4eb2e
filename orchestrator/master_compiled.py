"""The master's steps compiled: runs of whole communication steps in one call, no Python per step.

:class:`CompiledSteps` drives :func:`~.master_kernels.steps` for a run whose slaves are all
loaded FMI 2.0 FMUs (:class:`~.fmpy_slave.FmpySlave` with their C functions at hand) and whose
coupling runs in :class:`~.coupling.lean.LeanCoupling`: it takes the functions' addresses, the
component pointers and the value references once, shares the buffers of the run's
:class:`~.master_exchange.Exchange`, of the lean coupling and of the master's row block, and
calls the compiled steps until a block of rows is full (or a progress report is due). A step
that stops (an FMU status of fmi2Discard or worse, a non-finite or absurd value, divergence,
the iteration limit) is reported here as the Python path reports it: the same exceptions with
the same messages, and the same warning for a step accepted at the iteration limit.

:func:`compiled_steps` says whether a run can step this way (numba, FMUs with the raw C
functions, no watchdog beacon: a watched run's master reports every FMU call to its watchdog
from Python); the Python path (:meth:`~.master.Master.run` with ``compiled=False``) stays the
reference and the fallback.
"""
from __future__ import annotations

import ctypes
import logging
import time
from typing import Any

import numpy as np

from trainbridge.models import jit as _jit

from . import fmi_calls as fc
from . import isolation
from . import master_kernels as mk
from .coupling.errors import CouplingDivergedError
from .coupling.lean import LeanCoupling
from .errors import FMUError, RunFailed
from .fmpy_slave import FmpySlave
from .master_exchange import MAX_WHEEL_FORCE_N, Exchange
from .master_rows import RowBlock

log = logging.getLogger(__name__)

__all__ = ["CallProfile", "CompiledSteps", "compiled_steps"]


class CallProfile:
    """Processor time spent in the FMI calls of the compiled steps (a profile; timing costs time).

    Set :data:`PROFILE` to one before a run: the compiled steps of later runs time each FMI call
    with POSIX ``clock_gettime(CLOCK_PROCESS_CPUTIME_ID)`` and add up ``spent`` (2, 6), ns, the
    bridge's (row 0) and the vehicles' per call of :data:`~.fmi_calls.SLOTS`; ``counts`` (2, 6)
    the timed calls (each costs two clock readings, see :meth:`clock_ns`).
    """

    def __init__(self) -> None:
        libc = ctypes.CDLL(None)
        clock_id = getattr(time, "CLOCK_PROCESS_CPUTIME_ID", 2)
        self.ctl = np.array([fc.address(libc.clock_gettime), clock_id], dtype=np.int64)
        self.ts = np.zeros(2, dtype=np.int64)
        self.spent = np.zeros((2, len(fc.SLOTS)))
        self.counts = np.zeros((2, len(fc.SLOTS)), dtype=np.int64)

    def timer(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return self.ctl, self.ts, self.spent, self.counts

    def clock_ns(self, n: int = 100_000) -> float:
        """The processor time of one clock reading, ns (the mean of ``n``)."""
        return float(mk.clock_cost(self.timer(), n))


#: The profile the compiled steps add to (None: the calls are not timed).
PROFILE: CallProfile | None = None
_NO_TIMER = (np.zeros(2, dtype=np.int64), np.zeros(2, dtype=np.int64), np.zeros((2, len(fc.SLOTS))),
             np.zeros((2, len(fc.SLOTS)), dtype=np.int64))


def unsupported(ex: Exchange, slaves: list[Any], lean: LeanCoupling | None) -> str | None:
    """Why the run cannot step compiled (one phrase), or None if it can."""
    if not _jit.available() or fc.intrinsic is None:
        return "numba is missing"
    if lean is None:
        return "the coupling runs in the general engine"
    if isolation.BEACON is not None:
        return "a watched run reports every FMU call from Python"
    needed = fc.SLOTS if lean.iterates else fc.SLOTS[: fc.GET_STATE]
    for s in slaves:
        if not isinstance(s, FmpySlave) or s.component is None:
            return f"slave '{getattr(s, 'name', s)}' is not a loaded FMI 2.0 FMU"
        functions = s.c_functions()
        missing = [n for n in needed if functions.get(n) is None]
        if missing:
            return f"FMU instance '{s.name}' offers no raw {missing[0]}"
    return None


def compiled_steps(ex: Exchange, slaves: list[Any], lean: LeanCoupling | None, deck: tuple[float, float] | None,
                   reached: np.ndarray, iterations: np.ndarray, converged: np.ndarray,
                   block: RowBlock) -> CompiledSteps | None:
    """The compiled stepper of this run, or None (logged at debug level) where it cannot run."""
    why = unsupported(ex, slaves, lean)
    if why is not None:
        log.debug("the master steps in Python: %s", why)
        return None
    log.debug("the master steps compiled: %d FMU instances", len(slaves))
    return CompiledSteps(ex, slaves, lean, deck, reached, iterations, converged, block)


def _refs(groups: list[Any]) -> tuple[np.ndarray, np.ndarray]:
    """All value references (uint32) and each group's ``[start, end)``."""
    arrays = [np.array(list(g), dtype=np.uint32) for g in groups]
    ends = np.cumsum([len(a) for a in arrays])
    seg = np.stack([ends - [len(a) for a in arrays], ends], axis=1).astype(np.int64)
    return np.concatenate(arrays), seg


class CompiledSteps:
    """Runs of whole steps of one master run in one compiled call each (see the module's docstring).

    Parameters
    ----------
    ex : Exchange
    slaves : list of FmpySlave
        The bridge first, then the vehicles (as ``ex``).
    lean : LeanCoupling
        Started (its first prediction made); its arrays are shared.
    deck : (float, float) or None
        The deck's extent, m, for ``reached``.
    reached, iterations, converged : ndarray
        The master's per-slot and per-step arrays, written in place.
    block : RowBlock
        The master's rows; written in place, its sink fed when full.
    """

    def __init__(self, ex: Exchange, slaves: list[FmpySlave], lean: LeanCoupling, deck, reached: np.ndarray,
                 iterations: np.ndarray, converged: np.ndarray, block: RowBlock):
        self.ex, self.slaves, self.lean, self.block = ex, slaves, lean, block
        fns = np.array([fc.addresses(s.c_functions()) for s in slaves], dtype=np.int64)
        comps = np.array([s.component for s in slaves], dtype=np.int64)
        self.states = np.zeros(len(slaves), dtype=np.int64)
        groups = [ex.b_xv, ex.b_F, ex.b_out, ex.b_rec, ex.b_J if ex.b_J is not None else []]
        for j in range(len(ex.vehicles)):
            groups += [ex.v_in[j], ex.v_F[j], ex.v_xv[j], ex.v_J[j] if ex.v_J is not None else []]
        refs, seg = _refs(groups)
        self.fmi = (fns, comps, self.states, refs, seg, PROFILE.timer() if PROFILE is not None else _NO_TIMER)
        w_index = np.concatenate(ex.w_index).astype(np.int64)
        na = np.diff(ex.offs)
        work = np.zeros(int(max(2 * na.max() * na.max(), 2 * na.max())))
        self.exb = (ex.offs.astype(np.int64), w_index, ex.xv, ex.xv_end, ex.y_buf, ex.F_buf, ex.rec_buf, work)
        self.counters = np.array([lean.n_hist, int(lean.have_vehicle_jacobian), lean.order, int(lean.iterates)], dtype=np.int64)
        self.ln = (lean.x, lean.Ft, lean.r, lean.Jv, lean.Jb, lean.Jb_flat, lean.M, lean.piv, lean.d, lean.hist,
                   lean.state, lean.opts, lean.out, self.counters)
        air = block.air if block.air is not None else np.zeros((len(block.r), 0))
        on = np.array([deck[0], deck[1], 1.0] if deck is not None else [0.0, 0.0, 0.0])
        self.rec_out = (block.r, block.F, block.x, air, iterations, converged, reached, on)
        self.info = np.zeros(mk.N_INFO, dtype=np.int64)
        self.fail_at_limit = lean.config.on_nonconvergence == "fail"
        self.steps_run = 0  # steps done compiled (for the log and the tests)
        self.done = 0  # steps of the run completed

    def advance(self, k: int, k_stop: int, h: float) -> int:
        """Steps from ``k`` to ``k_stop - 1`` at most, until the row block is full; the next step's index.

        Raises
        ------
        RunFailed
            As the Python path raises it (:class:`FMUError`, :class:`CouplingDivergedError`), after
            the rows of the steps completed were handed to the block.
        """
        lean, block, info = self.lean, self.block, self.info
        self._share_states()
        self.counters[0], self.counters[1] = lean.n_hist, int(lean.have_vehicle_jacobian)
        try:
            mk.steps(k, k_stop, block.n, h, self.fail_at_limit, MAX_WHEEL_FORCE_N, self.fmi, self.exb, self.ln,
                     self.rec_out, info)
        finally:
            self._take_states()
            lean.n_hist, lean.have_vehicle_jacobian = int(self.counters[0]), bool(self.counters[1])
            block.n += int(info[mk.I_ROWS])
        done = self.done = k + int(info[mk.I_DONE])
        self.steps_run += int(info[mk.I_DONE])
        if info[mk.I_WARN]:  # the step after the last one done, or the last one, was accepted at the limit
            at = done if info[mk.I_CODE] == mk.DONE else done + 1
            lean.not_converged(at, (at - 1) * h + h, int(info[mk.I_IT]), float(lean.out[0]))  # Python's t + h
        if info[mk.I_CODE] != mk.DONE:
            self._raise(done, h)
        if block.n == len(block.r):
            block.flush()
        return done

    def _share_states(self) -> None:
        for i, s in enumerate(self.slaves):
            self.states[i] = s.state_handle

    def _take_states(self) -> None:
        """The slaves' own view: the states the compiled steps saved, and changed since."""
        for i, s in enumerate(self.slaves):
            s.adopt_state(int(self.states[i]))

    def _raise(self, k: int, h: float) -> None:
        """The failure of step ``k + 1`` (0-based ``k``, from ``t = k h``) as the Python path raises it."""
        info, ex, lean = self.info, self.ex, self.lean
        code, t, step = int(info[mk.I_CODE]), k * h, k + 1
        ex.k, ex.t, ex.h = step, t, h
        if code == mk.FMI_STATUS:
            s = self.slaves[int(info[mk.I_SLAVE])]
            s.failed(int(info[mk.I_STATUS]))  # what close() may still call
            phase = int(info[mk.I_PHASE])
            at_step, at_t = {mk.SAVING: (k, t), mk.COUPLING: (step, t)}.get(phase, (step, t + h))
            raise FMUError(s.name, fc.SLOTS[int(info[mk.I_CALL])], int(info[mk.I_STATUS]), at_step, at_t)
        if code == mk.BRIDGE_NON_FINITE:
            raise FMUError(ex.bridge.name, "fmi2GetReal z", "non-finite output", step, t)
        if code == mk.BAD_FORCE:
            ex.check_forces(step, t)
        if code == mk.RECORD_NON_FINITE:
            raise RunFailed(f"co-simulation diverged at step {step} (t = {t + h:.4f} s): non-finite outputs")
        it, residual = int(info[mk.I_IT]), float(lean.out[0])
        if code == mk.RESIDUAL_NON_FINITE:
            raise CouplingDivergedError(step, t + h, residual, iterations=it, reason="produced a non-finite residual")
        if code == mk.SINGULAR:
            raise CouplingDivergedError(step, t + h, residual, iterations=it,
                                        reason="met a singular I - J in Newton's step")
        if code == mk.AT_LIMIT:
            lean.not_converged(step, t + h, it, residual)
        raise RunFailed(f"co-simulation stopped at step {step} (t = {t:.4f} s) with code {code}")  # pragma: no cover
