"""The co-simulation master: FMI 2.0 slaves, iterative (or explicit) coupling with rollback.

The master knows slaves, their roles (one bridge, several vehicles) and the connections between
vehicle axles and bridge contact slots; it never sees a bridge or vehicle class. Per
communication step ``k`` (time ``t = k h``, integer counter):

1. save the state of every slave once (iterating schemes only);
2. wheel positions at ``t + h`` from the vehicles' outputs at ``t`` (``x + v h``); predict the
   contact forces by extrapolation from past steps;
3. iterate with :class:`~trainbridge.orchestrator.coupling.CouplingEngine`: restore -> set inputs
   -> doStep -> get outputs, for the bridge (forces -> rail motion) and the vehicles (rail motion
   -> forces), until the convergence measure holds;
4. record the responses, the contact forces and the iteration count (with unilateral contact,
   the bridge's ``airborne`` flags too: the flights of :class:`~trainbridge.models.contact.laws.ContactEvents`).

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

from trainbridge.fmus.interface import (
    AIRBORNE_SIGNAL,
    BRIDGE_JACOBIAN,
    CONTACT_CODES,
    CONTACT_PARAMETER,
    CONTACT_SIGNAL,
    RAIL_SIGNALS,
    VEHICLE_JACOBIAN,
    WHEEL_SIGNALS,
    jacobian_names,
    signal_names,
)
from trainbridge.models.contact.laws import ContactEventRecorder

from . import isolation
from .coupling import CouplingConfig, CouplingEngine, extrapolate
from .errors import FMUError, RunFailed
from .fmpy_slave import FmpyLoader
from .fmu_checks import Requirements, bridge_requirements, vehicle_requirements
from .master_rows import BLOCK_ROWS, AllRows, RowBlock, RowSink

log = logging.getLogger(__name__)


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
    """

    dt: float
    t_end: float
    predictor_order: int = 1
    deck: tuple[float, float] | None = None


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


#: A wheelset force beyond this (N; some hundred thousand tonnes) is not a vehicle's but a fault.
MAX_WHEEL_FORCE_N = 1e9


class _Exchange:
    """The slaves of one run with their value references and buffers: the two coupling halves.

    :meth:`bridge_half` maps the vehicles' wheelset forces at ``t + h`` to the rail motion under
    the wheels; :meth:`vehicle_half` maps rail motion to wheelset forces. Both restore their slaves
    first, so the coupling engine may call them repeatedly within one step. The contact forces
    (wheelset forces plus the wheelsets' inertia, which the bridge carries) are the bridge's.
    """

    def __init__(self, system: System, bridge: Slave, vehicles: list[Slave]):
        self.bridge, self.vehicles, K = bridge, vehicles, system.n_slots
        self.K = K
        self.offs = np.concatenate([[0], np.cumsum(system.axles)]).astype(int)
        pos, force = WHEEL_SIGNALS[:2], WHEEL_SIGNALS[2:]
        self.b_xv = bridge.vr(signal_names(pos, K))  # set once per step, before the state is saved
        self.b_F = bridge.vr(signal_names(force, K))  # set every iteration
        self.b_out = bridge.vr(signal_names(RAIL_SIGNALS, K))
        # contact forces and responses (and the airborne flags) in one getReal per step
        self.unilateral = system.unilateral
        airborne = signal_names((AIRBORNE_SIGNAL,), K) if self.unilateral else []
        self.b_rec = bridge.vr(signal_names((CONTACT_SIGNAL,), K) + list(system.responses) + airborne)
        self.v_in = [s.vr(signal_names(RAIL_SIGNALS, na)) for s, na in zip(vehicles, system.axles)]
        self.v_F = [s.vr(signal_names(("F",), na)) for s, na in zip(vehicles, system.axles)]
        self.v_xv = [s.vr(signal_names(("x", "v"), na)) for s, na in zip(vehicles, system.axles)]
        n_rail = len(RAIL_SIGNALS)
        self.y_buf, self.F_buf = np.zeros(n_rail * K), np.zeros(K)
        self.F_views = [self.F_buf[a:b] for a, b in zip(self.offs[:-1], self.offs[1:])]  # made once: stable pointers
        n_resp = len(system.responses)
        self.rec_buf = np.zeros(len(self.b_rec))
        self.Fc, self.resp = self.rec_buf[:K], self.rec_buf[K : K + n_resp]
        self.airborne = self.rec_buf[K + n_resp :] if self.unilateral else None
        self.xv = np.zeros(2 * K)  # positions and speeds of every slot, from the vehicles
        self.tmp_xv = [np.zeros(2 * na) for na in system.axles]
        # rail motion under each vehicle: its z, zd blocks gathered from the bridge's by one take
        self.w_index = [np.concatenate([q * K + np.arange(a, b) for q in range(n_rail)])
                        for a, b in zip(self.offs[:-1], self.offs[1:])]
        self.tmp_w = [np.zeros(n_rail * na) for na in system.axles]
        self.xv_end = np.zeros(2 * K)  # slot positions and speeds at t + h
        self.x_end, self.v_end = self.xv_end[:K], self.xv_end[K:]
        self.k, self.t, self.h = 0, 0.0, 0.0  # the step being computed, its start time and size
        self.b_J, self.v_J = self._jacobian_references(system)
        self.Jb = np.zeros(len(RAIL_SIGNALS) * K * K)
        self.Jv: np.ndarray | None = None  # (K, 2K) d F / d [z; zd], read at the first use

    def _jacobian_references(self, system: System):
        """Value references of the step Jacobian outputs, or ``(None, None)`` if a slave lacks them."""
        self.without_jacobian = []  # the slaves that lack them, by name (for the log)
        names = [(self.bridge, jacobian_names(BRIDGE_JACOBIAN, self.K))]
        names += [(s, jacobian_names(VEHICLE_JACOBIAN, na)) for s, na in zip(self.vehicles, system.axles)]
        refs = []
        for slave, wanted in names:
            try:
                refs.append(slave.vr(wanted))
            except (FMUError, KeyError):
                self.without_jacobian.append(slave.name)
        if self.without_jacobian:
            return None, None
        return refs[0], refs[1:]

    @property
    def has_jacobian(self) -> bool:
        """Whether every slave offers its step Jacobian outputs (:data:`BRIDGE_JACOBIAN`, ...)."""
        return self.b_J is not None

    def interface_jacobian(self) -> np.ndarray:
        """``d F~ / d F`` (K, K) of the current step: the vehicles' ``d F / d [z; zd]`` times the
        bridge's ``d [z; zd] / d F``, from the slaves' step Jacobian outputs."""
        k, t, K = self.k, self.t, self.K
        if self.Jv is None:  # constant while the step size is: read once, after a step of h
            Jv = np.zeros((K, len(RAIL_SIGNALS) * K))
            for j, (s, vr) in enumerate(zip(self.vehicles, self.v_J)):
                a, b = self.offs[j], self.offs[j + 1]
                na = b - a
                blocks = s.get_real(vr, np.zeros(len(vr)), k, t).reshape(len(RAIL_SIGNALS), na, na)
                for q in range(len(RAIL_SIGNALS)):
                    Jv[a:b, q * K + a : q * K + b] = blocks[q]
            self.Jv = Jv
        Jb = self.bridge.get_real(self.b_J, self.Jb, k, t).reshape(len(RAIL_SIGNALS) * K, K)
        return self.Jv @ Jb

    def read_positions(self, step: int, t: float) -> None:
        K = self.K
        for j, s in enumerate(self.vehicles):
            buf, a, b = self.tmp_xv[j], self.offs[j], self.offs[j + 1]
            s.get_real(self.v_xv[j], buf, step, t)
            self.xv[a:b], self.xv[K + a:K + b] = buf[: b - a], buf[b - a:]

    def read_forces(self, step: int, t: float) -> np.ndarray:
        """The wheelset forces of every slot (N), in a buffer reused by the next call.

        Raises
        ------
        FMUError
            A force that is not finite or beyond :data:`MAX_WHEEL_FORCE_N`, naming the vehicle, the
            variable and the step.
        """
        for j, s in enumerate(self.vehicles):
            s.get_real(self.v_F[j], self.F_views[j], step, t)
        if not float(np.max(np.abs(self.F_buf))) <= MAX_WHEEL_FORCE_N:  # one check for all vehicles (NaN fails it)
            for j, F in enumerate(self.F_views):
                bad = np.flatnonzero(~(np.abs(F) <= MAX_WHEEL_FORCE_N))
                if bad.size:
                    i = int(bad[0])
                    raise FMUError(self.vehicles[j].name, f"fmi2GetReal F[{i + 1}]", "non-finite or absurd output",
                                   step, t, f"F[{i + 1}] = {F[i]!r} N, expected a finite wheelset force of at most "
                                            f"{MAX_WHEEL_FORCE_N:.0e} N")
        return self.F_buf

    def read_record(self, step: int, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The contact forces of every slot (N) and the responses, from the bridge (one getReal)."""
        self.bridge.get_real(self.b_rec, self.rec_buf, step, t)
        return self.resp, self.Fc

    def read_responses(self, step: int, t: float) -> np.ndarray:
        return self.read_record(step, t)[0]

    def read_contact(self, step: int, t: float) -> np.ndarray:
        """The contact forces of every slot, from the bridge (N)."""
        return self.read_record(step, t)[1]

    def begin_step(self, k: int, t: float, h: float) -> None:
        """Step ``k`` (1-based) from ``t``: wheels at ``t + h`` predicted as ``x + v h`` (exact at constant speed).

        The slot positions and speeds are set on the bridge here, before its state is saved: they
        are the same in every iteration of the step, which then sets only the forces.
        """
        K = self.K
        self.k, self.t, self.h = k, t, h
        np.multiply(self.xv[K:], h, out=self.x_end)
        self.x_end += self.xv[:K]
        self.v_end[:] = self.xv[K:]
        self.bridge.set_real(self.b_xv, self.xv_end, k, t)

    def bridge_half(self, F: np.ndarray) -> np.ndarray:
        """Wheelset forces at ``t + h`` -> rail motion under the wheels (blocks of :data:`RAIL_SIGNALS`)."""
        k, t, b = self.k, self.t, self.bridge
        b.restore(k, t)
        b.set_real(self.b_F, F, k, t)
        b.do_step(t, self.h, k)
        y = b.get_real(self.b_out, self.y_buf, k, t)
        if not math.isfinite(float(np.dot(y, y))):
            raise FMUError(b.name, "fmi2GetReal z", "non-finite output", k, t)
        return y

    def vehicle_half(self, y: np.ndarray) -> np.ndarray:
        """Rail motion at ``t + h`` -> wheelset forces of every slot."""
        k, t, h = self.k, self.t, self.h
        for s, vr, index, w in zip(self.vehicles, self.v_in, self.w_index, self.tmp_w):
            np.take(y, index, out=w)
            s.restore(k, t)
            s.set_real(vr, w, k, t)
            s.do_step(t, h, k)
        return self.read_forces(k, t)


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

    def _engine(self, ex: _Exchange) -> CouplingEngine:
        """The coupling engine; Newton's acceleration gets the slaves' step Jacobians, or the
        fallback configuration is used if a slave does not offer them."""
        if self.coupling.acceleration_name != "newton":
            return CouplingEngine(self.coupling)
        if not ex.has_jacobian:
            log.info("%s offer%s no step Jacobian outputs: coupling with %s instead of newton",
                     ", ".join(f"instance '{n}'" for n in ex.without_jacobian), "s" if len(ex.without_jacobian) == 1 else "",
                     self.fallback.acceleration_name)
            return CouplingEngine(self.fallback)
        engine = CouplingEngine(self.coupling)
        engine.acceleration.jacobian_source = ex.interface_jacobian
        # unilateral: the bridge is affine per set of wheels in the air, which may change between iterations
        engine.acceleration.piecewise = ex.unilateral
        return engine

    def _start(self, work: Path, slaves: list[Slave], factory: Callable[[Instance, Path], Slave]) -> _Exchange:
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
        return _Exchange(self.system, slaves[0], slaves[1:])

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

    def _never_on_deck(self, ex: _Exchange, reached: np.ndarray, step: int, t: float) -> None:
        """Fail the run for the first slot whose axle never reached the deck, naming its vehicle FMU."""
        slot, (lo, hi) = int(np.flatnonzero(~reached)[0]), self.options.deck
        j = int(np.searchsorted(ex.offs, slot, side="right")) - 1
        i = slot - int(ex.offs[j]) + 1
        raise FMUError(ex.vehicles[j].name, f"fmi2GetReal x[{i}]", "implausible output", step, t,
                       f"axle {i} never reached the deck [{lo:g}, {hi:g}] m in the whole passage (x[{i}] = "
                       f"{ex.xv[slot]!r} m at the end): the vehicle FMU's positions do not follow its speed")

    def _loop(self, ex: _Exchange, slaves: list[Slave], progress, rows: RowSink | None) -> MasterResult:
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
        engine = self._engine(ex)
        history = [F0]
        done = 0  # steps completed
        deck = self.options.deck
        reached = np.zeros(K, dtype=bool)  # the slots whose axle was on the deck at some step
        beacon = isolation.BEACON  # a watched run (orchestrator/isolation.py): report each step done
        if beacon is not None:
            beacon.step(0, 0.0)  # set up: the step limit applies from here
        try:
            for k in range(n_steps):
                t = k * h
                ex.begin_step(k + 1, t, h)  # messages name the step being computed (1-based)
                if self.coupling.iterates:  # an explicit pass never rolls back: no states to save
                    for s in slaves:
                        s.save(k, t)
                guess = extrapolate(history[-3:], order=self.options.predictor_order)
                res = engine.step(ex.bridge_half, ex.vehicle_half, guess, step_index=k + 1, time=t + h)
                iterations[k + 1], converged[k + 1] = res.iterations, res.converged
                Fk = np.asarray(res.x, dtype=float)  # the slaves hold the last iteration
                history = (history + [Fk.copy()])[-3:]
                ex.read_positions(k + 1, t + h)
                if deck is not None:
                    reached |= (ex.xv[:K] >= deck[0]) & (ex.xv[:K] <= deck[1])
                resp, Fc = ex.read_record(k + 1, t + h)
                if not math.isfinite(float(np.dot(ex.rec_buf, ex.rec_buf))):
                    raise RunFailed(f"co-simulation diverged at step {k + 1} (t = {t + h:.4f} s): non-finite outputs")
                block.put(resp, Fc, ex.xv[:K], ex.airborne)
                if progress is not None and k % 500 == 0:
                    progress(k, n_steps)
                if beacon is not None:
                    beacon.step(k + 1, t + h)
                done = k + 1
        except RunFailed as exc:  # keep what was computed, for the run's output folder
            block.flush()
            exc.partial = MasterResult(*sink.histories(), iterations[: done + 1], converged[: done + 1],
                                       time.perf_counter() - t_wall, engine.config.acceleration_name,
                                       events.result() if events is not None else None, time.process_time() - t_cpu)
            raise
        block.flush()
        if deck is not None and not reached.all():
            self._never_on_deck(ex, reached, n_steps, n_steps * h)
        wall = time.perf_counter() - t_wall
        log.info("co-simulation: %d steps in %.2f s, %.2f iterations per step", n_steps, wall,
                 iterations[1:].mean())
        return MasterResult(*sink.histories(), iterations, converged, wall, engine.config.acceleration_name,
                            events.result() if events is not None else None, time.process_time() - t_cpu)
