"""The co-simulation master: FMI 2.0 slaves, iterative (or explicit) coupling with rollback.

The master knows slaves, their roles (one bridge, several vehicles) and the connections between
vehicle axles and bridge contact slots; it never sees a bridge or vehicle class. Per
communication step ``k`` (time ``t = k h``, integer counter):

1. save the state of every slave once (iterating schemes only);
2. wheel positions at ``t + h`` from the vehicles' outputs at ``t`` (``x + v h``); predict the
   contact forces by extrapolation from past steps;
3. iterate: restore -> set inputs -> doStep -> get outputs, for the bridge (forces -> rail
   motion) and the vehicles (rail motion -> forces), until the convergence measure holds. Gauss-
   Seidel with Newton's acceleration (or none) and the explicit pass run in
   :class:`~trainbridge.orchestrator.coupling.lean.LeanCoupling` (the FMI calls and one compiled
   call per iteration); every other configuration, and any where numba is missing, in the general
   :class:`~trainbridge.orchestrator.coupling.CouplingEngine`, which is also the reference;
4. record the responses, the contact forces and the iteration count (with unilateral contact,
   the bridge's ``airborne`` flags too: the flights of :class:`~trainbridge.models.contact.laws.ContactEvents`).

Where the lean loop runs and every slave is a loaded FMI 2.0 FMU with its C functions at hand,
steps 1-4 run compiled (:mod:`~trainbridge.orchestrator.master_compiled`): a block of whole
steps per call, the FMI functions called by address, the rows recorded in place, no Python per
step; the same calls in the same order as the Python loop, so the same results to the bit. A
step that fails there is reported as the Python loop reports it. ``MasterOptions(compiled=False)``
keeps the Python loop (the reference); a watched run (:mod:`.isolation`) and test subsystems
always use it.

Slaves are anything that implements :class:`Slave`: the fmpy adapter
(:class:`~trainbridge.orchestrator.fmpy_slave.FmpySlave`) and the in-process test subsystems.
Variable names are those of :mod:`trainbridge.fmus.interface`. What each FMU must offer follows
from the connections (:func:`interface_requirements`); every FMU is checked against it before
any of them is loaded or instantiated.
"""
from __future__ import annotations

import logging
import math
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from trainbridge.fmus.interface import CONTACT_CODES, CONTACT_PARAMETER
from trainbridge.models.contact.laws import ContactEventRecorder

from . import isolation
from .coupling import CouplingConfig, CouplingEngine, extrapolate
from .coupling.lean import LeanCoupling, supports
from .errors import FMUError, RunFailed
from .fmpy_slave import FmpyLoader
from .fmu_checks import Requirements, bridge_requirements, vehicle_requirements
from .master_exchange import MAX_WHEEL_FORCE_N, Exchange  # noqa: F401 (re-exported)
from .master_compiled import compiled_steps
from .master_rows import BLOCK_ROWS, AllRows, RowBlock, RowSink

log = logging.getLogger(__name__)


#: Steps between two progress reports of :meth:`Master.run`.
PROGRESS_STEPS = 500


def _stop(k: int, n_steps: int, reporting: bool) -> int:
    """Where a run of compiled steps from step ``k`` (0-based) ends: the end of the passage, or
    just after the next step whose progress is reported."""
    if not reporting:
        return n_steps
    return min(n_steps, -(-k // PROGRESS_STEPS) * PROGRESS_STEPS + 1)


@runtime_checkable
class Slave(Protocol):
    """What the master needs of a co-simulation slave (an FMU instance or a test subsystem).

    Times are in s, ``step`` is the 1-based step being computed (for messages). ``set_real`` and
    ``get_real`` take value references from :meth:`vr` and arrays of float64. ``can_roll_back``
    says whether :meth:`save` and :meth:`restore` work (an iterating master needs them).
    """

    name: str
    can_roll_back: bool

    def vr(self, names: list[str]) -> Any: ...

    def start(self, t0: float) -> None: ...

    def set_real(self, vr: Any, values: np.ndarray, step: int | None = None, t: float | None = None) -> None: ...

    def get_real(self, vr: Any, out: np.ndarray, step: int | None = None, t: float | None = None) -> np.ndarray: ...

    def do_step(self, t: float, h: float, step: int) -> None: ...

    def save(self, step: int | None = None, t: float | None = None) -> None: ...

    def restore(self, step: int | None = None, t: float | None = None) -> None: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class Instance:
    """One FMU instance of a system: its name, FMU file and start values of parameters."""

    name: str
    fmu: Path
    parameters: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class System:
    """A bridge FMU instance, vehicle FMU instances and the axle-to-slot connections.

    Attributes
    ----------
    bridge : Instance
    vehicles : list of Instance
        In train order (front to back).
    axles : list of int
        Number of axles of each vehicle; vehicle ``j``'s axle ``i`` uses bridge slot
        ``sum(axles[:j]) + i`` (1-based), in the order of the train's axles.
    responses : list of str
        Bridge output names to record (e.g. ``moment_G``).
    """

    bridge: Instance
    vehicles: list[Instance]
    axles: list[int]
    responses: list[str]

    @property
    def n_slots(self) -> int:
        return int(sum(self.axles))

    @property
    def unilateral(self) -> bool:
        """Whether the bridge's parameters choose unilateral contact (wheels may leave the rail)."""
        return self.bridge.parameters.get(CONTACT_PARAMETER.name, 0) == CONTACT_CODES["unilateral"]


def interface_requirements(system: System) -> dict[str, Requirements]:
    """What the master needs of each FMU instance of ``system``, by instance name: the bridge's
    slots and responses, each vehicle's axles, and the start values the master sets."""
    out = {system.bridge.name: bridge_requirements(system.n_slots, system.responses, system.bridge.parameters)}
    for inst, na in zip(system.vehicles, system.axles):
        out[inst.name] = vehicle_requirements(int(na), inst.parameters)
    return out


@dataclass(frozen=True)
class MasterOptions:
    """Options of the master (the coupling parts are in :class:`CouplingConfig`).

    Attributes
    ----------
    dt : float
        Communication step, s.
    t_end : float
        End time, s (rounded up to whole steps).
    predictor_order : int
        Order of the extrapolation of the contact forces from past steps (0, 1 or 2).
    deck : (float, float), optional
        The deck's extent, m: an axle that never reaches it fails the run (a vehicle FMU whose
        positions are wrong would otherwise give a passage with no response).
    lean : bool
        Couple with :class:`~trainbridge.orchestrator.coupling.lean.LeanCoupling` (one compiled
        call per iteration) where it supports the configuration; False: always with the general
        :class:`~trainbridge.orchestrator.coupling.CouplingEngine` (the reference).
    compiled : bool
        With the lean coupling and loaded FMI 2.0 FMUs, run whole blocks of steps in one compiled
        call (:mod:`~trainbridge.orchestrator.master_compiled`: the FMI calls by address, no
        Python per step) where the run allows it; False: the lean coupling's Python loop (the
        reference of the compiled steps, bit for bit).
    """

    dt: float
    t_end: float
    predictor_order: int = 1
    deck: tuple[float, float] | None = None
    lean: bool = True
    compiled: bool = True


@dataclass(frozen=True)
class MasterResult:
    """What the master recorded: per step (row 0: t = 0) the responses and the slot values.

    Attributes
    ----------
    t : ndarray (n,)
        s.
    responses : ndarray (n, n_responses)
        The bridge outputs named in :attr:`System.responses`.
    contact, axle_x : ndarray (n, K)
        Contact force (N) and position (m) of every slot.
    iterations : ndarray of int (n,)
    converged : ndarray of bool (n,)
    wall_time_s : float
    acceleration : str
        The acceleration used (the fallback's when Newton's had no Jacobians).
    contact_events : ContactEvents or None
        The wheels' flights (unilateral contact; slot ``k`` is axle ``k``), else None.
    cpu_time_s : float
        Processor time of the time loop, s (this process: the master and in-process FMUs).
    """

    t: np.ndarray
    responses: np.ndarray
    contact: np.ndarray
    axle_x: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    wall_time_s: float = 0.0
    acceleration: str = ""
    contact_events: Any = None
    cpu_time_s: float = 0.0


class Master:
    """Steps a :class:`System` with iterative (or explicit) coupling.

    Parameters
    ----------
    system : System
    coupling : CouplingConfig
    options : MasterOptions
    slave_factory : callable, optional
        ``factory(instance, workdir) -> Slave``; default, per run, an
        :class:`~trainbridge.orchestrator.fmpy_slave.FmpyLoader` checking every FMU against
        :func:`interface_requirements`. The master makes every slave before it starts any.
    """

    def __init__(self, system: System, coupling: CouplingConfig, options: MasterOptions,
                 slave_factory: Callable[[Instance, Path], Slave] | None = None,
                 fallback: CouplingConfig | None = None):
        self.system, self.coupling, self.options = system, coupling, options
        self.slave_factory = slave_factory
        self.fallback = fallback or CouplingConfig(
            scheme="gauss-seidel", acceleration="iqn-imvj", relative_tolerance=coupling.relative_tolerance,
            absolute_tolerance=coupling.absolute_tolerance, max_iterations=coupling.max_iterations,
            on_nonconvergence=coupling.on_nonconvergence)

    def _config(self, ex: Exchange) -> CouplingConfig:
        """The configuration used: the fallback's when Newton's acceleration has no Jacobians."""
        if self.coupling.acceleration_name == "newton" and not ex.has_jacobian:
            log.info("%s offer%s no step Jacobian outputs: coupling with %s instead of newton",
                     ", ".join(f"instance '{n}'" for n in ex.without_jacobian), "s" if len(ex.without_jacobian) == 1 else "",
                     self.fallback.acceleration_name)
            return self.fallback
        return self.coupling

    def _coupler(self, ex: Exchange, cfg: CouplingConfig, F0: np.ndarray,
                 h: float) -> tuple[Callable, LeanCoupling | None]:
        """``couple(k, t) -> (forces, iterations, converged)`` of step ``k + 1`` from ``t``: the lean
        loop where it supports ``cfg`` (returned too), else the general engine with the
        extrapolation of the forces (and None)."""
        order = self.options.predictor_order
        newton = cfg.acceleration_name == "newton"
        if self.options.lean and supports(cfg, ex.has_jacobian):
            lean = LeanCoupling(cfg, ex.K, order, ex.bridge_jacobian if newton else None,
                                ex.vehicle_jacobian if newton else None, piecewise=ex.unilateral)
            lean.start(F0)
            return (lambda k, t: lean.step(ex.bridge_half, ex.vehicle_half, k + 1, t + h)), lean
        engine = CouplingEngine(cfg)
        if newton:
            engine.acceleration.jacobian_source = ex.interface_jacobian
            # unilateral: the bridge is affine per set of wheels in the air, which may change between iterations
            engine.acceleration.piecewise = ex.unilateral
        history = [F0]

        def couple(k: int, t: float):
            res = engine.step(ex.bridge_half, ex.vehicle_half, extrapolate(history, order=order), step_index=k + 1,
                              time=t + h)
            history.append(np.array(res.x, dtype=float))  # the slaves hold the last iteration
            del history[:-3]
            return history[-1], res.iterations, res.converged
        return couple, None

    def _start(self, work: Path, slaves: list[Slave], factory: Callable[[Instance, Path], Slave]) -> Exchange:
        """Make and check every slave, then initialise them (appended to ``slaves`` so they are
        always closed): no FMU is loaded or instantiated unless all of them pass."""
        for inst in (self.system.bridge, *self.system.vehicles):
            slaves.append(factory(inst, work))
        for s in slaves:
            if self.coupling.iterates and not s.can_roll_back:
                # the FMU's declared capabilities, known before anything runs: bad input
                raise FMUError(s.name, "fmi2GetFMUstate", "unsupported", bad_input=True,
                               detail="the FMU does not declare canGetAndSetFMUstate; an iterating master must "
                                      "roll back (use method = 'explicit' for such FMUs)")
        for s in slaves:
            s.start(0.0)
        return Exchange(self.system, slaves[0], slaves[1:])

    def run(self, progress=None, rows: RowSink | None = None) -> MasterResult:
        """Run to ``options.t_end``; ``progress(step, n_steps)`` is called every 500 steps.

        ``rows`` receives the recorded rows in blocks (default: all of them kept in memory); a
        sink that keeps every k-th row bounds the memory of a long run.

        Raises
        ------
        RunFailed
            An FMU fault, divergence or non-convergence; ``partial`` holds the steps done.
        """
        work = Path(tempfile.mkdtemp(prefix="trainbridge-master-"))
        loader = FmpyLoader(interface_requirements(self.system)) if self.slave_factory is None else None
        slaves: list[Slave] = []
        try:
            return self._loop(self._start(work, slaves, self.slave_factory or loader), slaves, progress, rows)
        finally:
            for s in slaves:
                s.close()
            if loader is not None:  # after the slaves: their libraries live in the lease's folders
                loader.close()
            shutil.rmtree(work, ignore_errors=True)

    def _step(self, ex: Exchange, couple: Callable, saving, k: int, h: float, reached: np.ndarray,
              block: RowBlock) -> tuple[int, bool]:
        """Step ``k + 1`` from ``t = k h`` in Python: save, couple, record; its iterations and convergence."""
        t = k * h
        ex.begin_step(k + 1, t, h)  # messages name the step being computed (1-based)
        for s in saving:
            s.save(k, t)
        _, iterations, converged = couple(k, t)
        ex.read_positions(k + 1, t + h)
        deck, K = self.options.deck, ex.K
        if deck is not None:
            reached |= (ex.xv[:K] >= deck[0]) & (ex.xv[:K] <= deck[1])
        resp, Fc = ex.read_record(k + 1, t + h)
        if not math.isfinite(float(np.dot(ex.rec_buf, ex.rec_buf))):
            raise RunFailed(f"co-simulation diverged at step {k + 1} (t = {t + h:.4f} s): non-finite outputs")
        block.put(resp, Fc, ex.xv[:K], ex.airborne)
        return iterations, converged

    def _never_on_deck(self, ex: Exchange, reached: np.ndarray, step: int, t: float) -> None:
        """Fail the run for the first slot whose axle never reached the deck, naming its vehicle FMU."""
        slot, (lo, hi) = int(np.flatnonzero(~reached)[0]), self.options.deck
        j = int(np.searchsorted(ex.offs, slot, side="right")) - 1
        i = slot - int(ex.offs[j]) + 1
        raise FMUError(ex.vehicles[j].name, f"fmi2GetReal x[{i}]", "implausible output", step, t,
                       f"axle {i} never reached the deck [{lo:g}, {hi:g}] m in the whole passage (x[{i}] = "
                       f"{ex.xv[slot]!r} m at the end): the vehicle FMU's positions do not follow its speed")

    def _loop(self, ex: Exchange, slaves: list[Slave], progress, rows: RowSink | None) -> MasterResult:
        h = float(self.options.dt)
        n_steps = int(np.ceil(self.options.t_end / h - 1e-9))
        K, n_resp = ex.K, len(self.system.responses)
        sink = rows if rows is not None else AllRows(n_steps, n_resp, K, h)
        events = ContactEventRecorder(K, h) if ex.unilateral else None
        block = RowBlock(min(n_steps + 1, BLOCK_ROWS), n_resp, K, sink, events)
        iterations, converged = np.zeros(n_steps + 1, dtype=int), np.ones(n_steps + 1, dtype=bool)
        t_wall, t_cpu = time.perf_counter(), time.process_time()
        ex.read_positions(0, 0.0)
        F0 = ex.read_forces(0, 0.0).copy()
        # at rest the contact forces are the wheelset forces (no inertia yet)
        block.put(ex.read_responses(0, 0.0), F0, ex.xv[:K], ex.airborne)
        cfg = self._config(ex)
        couple, lean = self._coupler(ex, cfg, F0, h)
        saving = slaves if self.coupling.iterates else ()  # an explicit pass never rolls back: no states
        deck = self.options.deck
        reached = np.zeros(K, dtype=bool)  # the slots whose axle was on the deck at some step
        beacon = isolation.BEACON  # a watched run (orchestrator/isolation.py): report each step done
        if beacon is not None:
            beacon.step(0, 0.0)  # set up: the step limit applies from here
        fast = (compiled_steps(ex, slaves, lean, deck, reached, iterations, converged, block)
                if self.options.compiled else None)
        k = 0  # steps completed
        try:
            while k < n_steps:
                if fast is not None:
                    k = fast.advance(k, _stop(k, n_steps, progress is not None), h)
                else:
                    iterations[k + 1], converged[k + 1] = self._step(ex, couple, saving, k, h, reached, block)
                    k += 1
                    if beacon is not None:
                        beacon.step(k, (k - 1) * h + h)  # as t + h of the step
                if progress is not None and (k - 1) % PROGRESS_STEPS == 0:
                    progress(k - 1, n_steps)
        except RunFailed as exc:  # keep what was computed, for the run's output folder
            done = fast.done if fast is not None else k
            block.flush()
            exc.partial = MasterResult(*sink.histories(), iterations[: done + 1], converged[: done + 1],
                                       time.perf_counter() - t_wall, cfg.acceleration_name,
                                       events.result() if events is not None else None, time.process_time() - t_cpu)
            raise
        block.flush()
        if deck is not None and not reached.all():
            self._never_on_deck(ex, reached, n_steps, n_steps * h)
        wall = time.perf_counter() - t_wall
        log.info("co-simulation: %d steps in %.2f s, %.2f iterations per step%s", n_steps, wall,
                 iterations[1:].mean(), " (compiled steps)" if fast is not None else "")
        return MasterResult(*sink.histories(), iterations, converged, wall, cfg.acceleration_name,
                            events.result() if events is not None else None, time.process_time() - t_cpu)
