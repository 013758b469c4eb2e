"""The co-simulation master: FMI 2.0 FMUs on fmpy, iterative coupling with rollback.

The master knows FMUs, their roles (one bridge, several vehicles) and the connections between
vehicle axles and bridge contact slots; it never sees a bridge or vehicle class. Per
communication step ``k`` (time ``t = k h``, integer counter):

1. save the state of every FMU once;
2. wheel positions at ``t + h`` from the vehicles' outputs at ``t`` (``x + v h``); predict the
   contact forces by extrapolation from past steps;
3. iterate with :class:`~trainbridge.orchestrator.coupling.CouplingEngine`:
   restore -> set inputs -> doStep -> get outputs, for the bridge (forces -> rail motion) and the
   vehicles (rail motion -> forces), until the convergence measure holds;
4. free the states, record the responses and the iteration count.

Value references are resolved once by name; each FMU gets one set and one get call per direction
and iteration through preallocated buffers (their ctypes pointers are made once). A slave that
has not been changed since its state was saved or restored (no ``setReal``, no ``doStep``) is
not restored again: the first iteration of a step skips the ``fmi2SetFMUstate`` calls.
"""
from __future__ import annotations

import ctypes
import logging
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .coupling import CouplingConfig, CouplingEngine, extrapolate
from .errors import RunFailed
from .errors import ScenarioError

log = logging.getLogger(__name__)

_STATUS = {0: "fmi2OK", 1: "fmi2Warning", 2: "fmi2Discard", 3: "fmi2Error", 4: "fmi2Fatal", 5: "fmi2Pending"}


class FMUError(RunFailed):
    """An FMU call failed; the message names the instance, the call, the step, the time and the status."""

    def __init__(self, instance: str, call: str, status: int | str, step: int | None = None, time_s: float | None = None,
                 detail: str = ""):
        self.instance, self.call, self.status, self.step, self.time_s = instance, call, status, step, time_s
        where = f" at step {step} (t = {time_s:.4f} s)" if step is not None else ""
        st = _STATUS.get(status, status) if isinstance(status, int) else status
        super().__init__(f"FMU instance '{instance}': {call} failed{where} with status {st}" + (f": {detail}" if detail else ""))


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


class Slave:
    """An fmpy co-simulation instance with fast vectorised access to its real variables."""

    def __init__(self, inst: Instance, workdir: Path):
        from fmpy import read_model_description

        from .archive import safe_extract
        from fmpy.fmi2 import FMU2Slave

        self.name = inst.name
        if not Path(inst.fmu).is_file():
            raise FMUError(inst.name, "load", "missing", detail=f"no FMU file at {inst.fmu}")
        try:
            self.unzip = str(safe_extract(Path(inst.fmu), workdir / inst.name))
            self.md = read_model_description(self.unzip)
            self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzip,
                                 modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=inst.name)
        except FMUError:
            raise
        except RunFailed as exc:
            raise FMUError(inst.name, "load", "rejected", detail=str(exc)) from None
        except Exception as exc:
            raise FMUError(inst.name, "load", "error", detail=str(exc)) from None
        self.vars = {v.name: v for v in self.md.modelVariables}
        self._raw = getattr(self.fmu, "_functions", {})
        self.params = inst.parameters
        self._state = None
        self._dirty = True  # changed since its state was last saved or restored
        self._ptrs: dict[int, tuple[np.ndarray, Any]] = {}  # id(buffer) -> (buffer, ctypes pointer)

    def _ptr(self, a: np.ndarray):
        """ctypes ``double*`` of a float64 C-contiguous array (made once per preallocated buffer)."""
        hit = self._ptrs.get(id(a))
        if hit is not None and hit[0] is a:
            return hit[1]
        ptr = a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        if len(self._ptrs) > 64:
            self._ptrs.clear()
        self._ptrs[id(a)] = (a, ptr)  # keeps the buffer alive, so its id is not reused
        return ptr

    def vr(self, names: list[str]) -> ctypes.Array:
        missing = [n for n in names if n not in self.vars]
        if missing:
            raise FMUError(self.name, "connect", "error", detail=f"no variable {missing[0]!r} in its modelDescription")
        refs = [self.vars[n].valueReference for n in names]
        return (ctypes.c_uint * len(refs))(*refs)

    def _check(self, call: str, status, step=None, t=None):
        if isinstance(status, int) and status > 1:
            raise FMUError(self.name, call, status, step, t)

    def start(self, t0: float) -> None:
        """Instantiate, set parameters, initialise at ``t0``."""
        try:
            self.fmu.instantiate(loggingOn=False)
            self.fmu.setupExperiment(startTime=t0)
            for name, value in self.params.items():
                if name not in self.vars:
                    raise FMUError(self.name, "set parameter", "error", detail=f"no parameter {name!r}")
                v = self.vars[name]
                ref = [v.valueReference]
                if v.type == "Real":
                    self.fmu.setReal(ref, [float(value)])
                elif v.type in ("Integer", "Enumeration"):
                    self.fmu.setInteger(ref, [int(value)])
                elif v.type == "Boolean":
                    self.fmu.setBoolean(ref, [bool(value)])
                else:
                    self.fmu.setString(ref, [str(value)])
            self.fmu.enterInitializationMode()
            self.fmu.exitInitializationMode()
        except FMUError:
            raise
        except Exception as exc:
            raise FMUError(self.name, "initialisation", "error", detail=str(exc)) from None

    # --- hot path: raw FMI calls with preallocated buffers
    def set_real(self, vr: ctypes.Array, values: np.ndarray, step=None, t=None) -> None:
        self._dirty = True
        f = self._raw.get("fmi2SetReal")
        if f is None:
            self.fmu.setReal(list(vr), np.asarray(values, dtype=np.float64).tolist())
            return
        if type(values) is np.ndarray and values.dtype == np.float64 and values.flags.c_contiguous:
            ptr = self._ptr(values)  # a preallocated buffer: pointer made once
        else:
            values = np.ascontiguousarray(values, dtype=np.float64)
            ptr = values.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self._check("fmi2SetReal", f(self.fmu.component, vr, len(vr), ptr), step, t)

    def get_real(self, vr: ctypes.Array, out: np.ndarray, step=None, t=None) -> np.ndarray:
        f = self._raw.get("fmi2GetReal")
        if f is None or not (out.dtype == np.float64 and out.flags.c_contiguous):
            out[:] = self.fmu.getReal(list(vr))
            return out
        self._check("fmi2GetReal", f(self.fmu.component, vr, len(vr), self._ptr(out)), step, t)
        return out

    def do_step(self, t: float, h: float, step: int) -> None:
        self._dirty = True
        f = self._raw.get("fmi2DoStep")
        try:
            status = f(self.fmu.component, t, h, 0) if f is not None else self.fmu.doStep(t, h, noSetFMUStatePriorToCurrentPoint=False)
        except Exception as exc:
            raise FMUError(self.name, "fmi2DoStep", "error", step, t, str(exc)) from None
        self._check("fmi2DoStep", status, step, t)

    def require_rollback(self) -> None:
        """Refuse an FMU that cannot save and restore its state (an iterating master needs both)."""
        cs = self.md.coSimulation
        if not getattr(cs, "canGetAndSetFMUstate", False):
            raise FMUError(self.name, "fmi2GetFMUstate", "unsupported",
                           detail="the FMU does not declare canGetAndSetFMUstate; an iterating master must roll back "
                                  "(use method = 'explicit' for such FMUs)")

    def save(self, step=None, t=None) -> None:
        try:
            if self._state is None:
                self._state = self.fmu.getFMUstate()
            else:  # reuse the state object: FMI allows updating a saved state in place
                from ctypes import byref

                f = self._raw.get("fmi2GetFMUstate")
                self._check("fmi2GetFMUstate", f(self.fmu.component, byref(self._state)), step, t)
        except FMUError:
            raise
        except Exception as exc:
            raise FMUError(self.name, "fmi2GetFMUstate", "error", step, t, str(exc)) from None
        self._dirty = False

    def restore(self, step=None, t=None) -> None:
        """Set the saved state, unless nothing was set or stepped since it was saved or set."""
        if not self._dirty or self._state is None:  # nothing to undo, or nothing saved (explicit)
            return
        f = self._raw.get("fmi2SetFMUstate")
        try:
            status = f(self.fmu.component, self._state) if f is not None else self.fmu.setFMUstate(self._state)
        except Exception as exc:
            raise FMUError(self.name, "fmi2SetFMUstate", "error", step, t, str(exc)) from None
        self._check("fmi2SetFMUstate", status, step, t)
        self._dirty = False

    def close(self) -> None:
        if getattr(self.fmu, "component", None) is None:  # never instantiated: nothing to free
            return
        try:
            if self._state is not None:
                self.fmu.freeFMUstate(self._state)
                self._state = None
            self.fmu.terminate()
            self.fmu.freeInstance()
            self.fmu.component = None
        except Exception:  # closing after a failure must not hide the failure
            log.debug("closing %s failed", self.name, exc_info=True)


@dataclass
class MasterOptions:
    """Options of the master (the coupling parts are in :class:`CouplingConfig`)."""

    dt: float
    t_end: float
    predictor_order: int = 1
    iterate: bool = True


class Master:
    """Steps a :class:`System` with iterative (or explicit) coupling."""

    def __init__(self, system: System, coupling: CouplingConfig, options: MasterOptions, slave_factory=None):
        self.system, self.coupling, self.options = system, coupling, options
        # anything with Slave's methods can stand in for an FMU (in-process test subsystems)
        self.slave_factory = slave_factory or Slave

    def run(self, progress=None) -> dict[str, Any]:
        sysm, opt = self.system, self.options
        h = float(opt.dt)
        n_steps = int(np.ceil(opt.t_end / h - 1e-9))
        K = sysm.n_slots
        work = Path(tempfile.mkdtemp(prefix="trainbridge-master-"))
        slaves: list[Slave] = []
        t_wall = time.perf_counter()
        try:
            bridge = self.slave_factory(sysm.bridge, work)
            slaves.append(bridge)
            vehicles = []
            for inst in sysm.vehicles:
                vehicles.append(self.slave_factory(inst, work))
                slaves.append(vehicles[-1])
            iterate = self.coupling.scheme != "explicit"
            for s in slaves:
                if iterate and hasattr(s, "require_rollback"):
                    s.require_rollback()
                s.start(0.0)
            idx = lambda pre, n: [f"{pre}[{i}]" for i in range(1, n + 1)]  # noqa: E731
            b_in = bridge.vr(idx("x", K) + idx("v", K) + idx("F", K))
            b_out = bridge.vr(idx("z", K) + idx("zd", K) + idx("zdd", K))
            b_resp = bridge.vr(list(sysm.responses))
            v_in, v_F, v_xv = [], [], []
            for s, na in zip(vehicles, sysm.axles):
                v_in.append(s.vr(idx("z", na) + idx("zd", na) + idx("zdd", na)))
                v_F.append(s.vr(idx("F", na)))
                v_xv.append(s.vr(idx("x", na) + idx("v", na)))
            offs = np.concatenate([[0], np.cumsum(sysm.axles)]).astype(int)
            # buffers
            bin_buf = np.zeros(3 * K)
            y_buf = np.zeros(3 * K)
            F_buf = np.zeros(K)
            xv = np.zeros(2 * K)
            tmp = [np.zeros(2 * na) for na in sysm.axles]
            tmpF = [np.zeros(na) for na in sysm.axles]
            tmpW = [np.zeros(3 * na) for na in sysm.axles]  # z, zd, zdd of each vehicle
            resp = np.zeros(len(sysm.responses))
            out_r = np.empty((n_steps + 1, len(sysm.responses)))
            out_F = np.empty((n_steps + 1, K))
            out_x = np.empty((n_steps + 1, K))
            iters = np.zeros(n_steps + 1, dtype=int)
            conv = np.ones(n_steps + 1, dtype=bool)

            def read_xv(step, t):
                for j, s in enumerate(vehicles):
                    s.get_real(v_xv[j], tmp[j], step, t)
                    na = sysm.axles[j]
                    xv[offs[j]:offs[j + 1]] = tmp[j][:na]
                    xv[K + offs[j]:K + offs[j + 1]] = tmp[j][na:]

            def read_F(step, t):
                for j, s in enumerate(vehicles):
                    s.get_real(v_F[j], tmpF[j], step, t)
                    if not np.isfinite(tmpF[j]).all():
                        raise FMUError(s.name, "fmi2GetReal F", "non-finite output", step, t)
                    F_buf[offs[j]:offs[j + 1]] = tmpF[j]
                return F_buf.copy()

            read_xv(0, 0.0)
            F0 = read_F(0, 0.0)
            bridge.get_real(b_resp, resp, 0, 0.0)
            out_r[0], out_F[0], out_x[0] = resp, F0, xv[:K]
            engine = CouplingEngine(self.coupling)
            history = [F0.copy()]
            x_end = np.zeros(K)
            v_end = np.zeros(K)
            state = {"k": 0, "t": 0.0}

            def first(F):  # bridge: forces at t + h -> rail motion under the wheels
                k, t = state["k"], state["t"]
                bridge.restore(k, t)
                bin_buf[:K], bin_buf[K:2 * K], bin_buf[2 * K:] = x_end, v_end, F
                bridge.set_real(b_in, bin_buf, k, t)
                bridge.do_step(t, h, k)
                bridge.get_real(b_out, y_buf, k, t)
                if not np.isfinite(y_buf).all():
                    raise FMUError(bridge.name, "fmi2GetReal z", "non-finite output", k, t)
                return y_buf

            def second(y):  # vehicles: rail motion at t + h -> forces
                k, t = state["k"], state["t"]
                for j, s in enumerate(vehicles):
                    a, b = offs[j], offs[j + 1]
                    na, w = b - a, tmpW[j]
                    w[:na], w[na:2 * na], w[2 * na:] = y[a:b], y[K + a:K + b], y[2 * K + a:2 * K + b]
                    s.restore(k, t)
                    s.set_real(v_in[j], w, k, t)
                    s.do_step(t, h, k)
                return read_F(k, t)

            done = 0  # steps completed
            try:
                for k in range(n_steps):
                    t = k * h
                    state["k"], state["t"] = k + 1, t  # messages name the step being computed (1-based)
                    x_end[:] = xv[:K] + xv[K:] * h
                    v_end[:] = xv[K:]
                    if iterate:  # an explicit pass never rolls back: no states to save
                        for s in slaves:
                            s.save(k, t)
                    x0 = extrapolate(history[-3:], order=opt.predictor_order)
                    res = engine.step(first, second, x0, step_index=k + 1, time=t + h)
                    iters[k + 1] = res.iterations
                    conv[k + 1] = res.converged
                    # the FMUs hold the last iteration; read what the step ends with
                    Fk = np.asarray(res.x, dtype=float)
                    history.append(Fk.copy())
                    if len(history) > 3:
                        history.pop(0)
                    read_xv(k + 1, t + h)
                    bridge.get_real(b_resp, resp, k + 1, t + h)
                    if not (np.all(np.isfinite(resp)) and np.all(np.isfinite(Fk))):
                        raise RunFailed(f"co-simulation diverged at step {k + 1} (t = {t + h:.4f} s): non-finite outputs")
                    out_r[k + 1], out_F[k + 1], out_x[k + 1] = resp, Fk, xv[:K]
                    if progress is not None and k % 500 == 0:
                        progress(k, n_steps)
                    done = k + 1
            except Exception as exc:  # keep what was computed for the run's output folder
                n = done + 1
                exc.partial = {"t": np.arange(n) * h, "responses": out_r[:n], "contact": out_F[:n], "axle_x": out_x[:n]}
                raise
            wall = time.perf_counter() - t_wall
        finally:
            for s in slaves:
                s.close()
            shutil.rmtree(work, ignore_errors=True)
        log.info("co-simulation: %d steps in %.2f s, %.2f iterations per step", n_steps, wall, iters[1:].mean())
        return {"t": np.arange(n_steps + 1) * h, "responses": out_r, "contact": out_F, "axle_x": out_x,
                "iterations": iters, "converged": conv, "wall_time_s": wall}


def fmu_cache_dir() -> Path:
    """Where built FMUs are kept between runs (``TRAINBRIDGE_FMU_CACHE`` or ``~/.cache/trainbridge/fmus``)."""
    import os

    root = os.environ.get("TRAINBRIDGE_FMU_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "trainbridge" / "fmus"


def coupling_config(solver: dict[str, Any], method: str, n_slots: int) -> CouplingConfig:
    """The coupling parts from a resolved ``[solver]`` table."""
    if method == "explicit":
        return CouplingConfig(scheme="explicit", acceleration="none", max_iterations=1)
    acc = solver["acceleration"]
    opts: dict[str, Any] = {}
    if acc == "constant":
        opts = {"omega": solver["relaxation"]}
    elif acc == "aitken":
        opts = {"initial_omega": solver["relaxation"]}
    elif acc == "iqn-ils":
        opts = {"initial_omega": solver["relaxation"], "reuse": solver["iqn_reuse"]}
    if solver["scheme"] == "jacobi" and acc in ("aitken", "iqn-ils", "constant"):
        # forces ~1e5 N and rail motion ~1e-3 m share one vector: scale them for the least squares
        opts["scale"] = np.r_[np.full(n_slots, 1e5), np.full(3 * n_slots, 1e-3)]
    return CouplingConfig(scheme=solver["scheme"], acceleration=acc, acceleration_options=opts,
                          relative_tolerance=solver["tolerance"], absolute_tolerance=solver["abs_tolerance"] or None,
                          max_iterations=solver["max_iterations"], on_nonconvergence=solver["on_nonconvergence"])


def run_cosimulation(scenario: dict[str, Any], method: str = "iterative", progress=None, fmu_dir: Path | None = None):
    """Run a scenario through the FMUs: build (or reuse) them, couple them, return ``(History, extra)``."""
    from trainbridge.fmus.build import build_fmus
    from trainbridge.fmus.interface import response_output_name
    from trainbridge.models.coupled import History

    from .factory import make_bridge, make_passage, make_train, monitored_responses

    if method not in ("iterative", "explicit"):
        raise ValueError(f"method {method!r}: expected 'iterative' or 'explicit' for the FMI master")
    fmu_dir = Path(fmu_dir) if fmu_dir else fmu_cache_dir()
    slots = (scenario.get("fmus") or {}).get("slots")
    train = make_train(scenario)
    if slots is not None and slots < train.n_axles:
        raise ScenarioError("fmus.slots", slots, f"at least the train's {train.n_axles} axles (one contact slot per axle)")
    fmus = build_fmus(scenario, fmu_dir, n_slots=slots)
    bridge, _ = make_bridge(scenario)
    responses = monitored_responses(scenario, bridge)
    t_end = make_passage(scenario).duration(train, bridge.x_range[1])
    h = scenario["solver"]["dt"]
    n_steps = int(np.floor(t_end / h + 1e-9)) + 1  # as the coupled solver: the last axle ends past the deck
    user = scenario.get("fmus") or {"vehicles": {}, "parameters": {}}
    names = {v.name for v in fmus.instances}
    for inst in user.get("parameters", {}):
        if inst not in names:
            raise ScenarioError(f"fmus.parameters.{inst}", inst, f"an instance name of this train {sorted(names)}")
    system = System(
        bridge=Instance("bridge", fmus.bridge, {"dt": h}),
        # a user FMU replaces the shipped one of its model type; extra parameters go to named instances
        vehicles=[Instance(v.name, Path(user["vehicles"].get(v.model, fmus.fmu(v))),
                           {**v.parameters, **user.get("parameters", {}).get(v.name, {})}) for v in fmus.instances],
        axles=[len(v.slots) for v in fmus.instances],
        responses=[response_output_name(r.quantity, r.name) for r in responses],
    )
    cfg = coupling_config(scenario["solver"], method, fmus.n_slots)
    keys, units = [r.key for r in responses], [r.unit for r in responses]
    try:
        out = Master(system, cfg, MasterOptions(dt=h, t_end=n_steps * h)).run(progress)
    except RunFailed as exc:
        part = getattr(exc, "partial", None)
        if part is not None:  # what was computed before the failure, for the run's output folder
            exc.partial = History(t=part["t"], responses=part["responses"], contact=part["contact"][:, : train.n_axles],
                                  axle_x=part["axle_x"][:, : train.n_axles], response_keys=keys, response_units=units)
        raise
    F = out["contact"][:, : train.n_axles]
    on = (out["axle_x"] >= bridge.x_range[0]) & (out["axle_x"] <= bridge.x_range[1])
    lost = on & (F <= 0)
    sep = {"occurred": bool(lost.any()), "first_time_s": None, "axle": None}
    if lost.any():
        k, a = np.argwhere(lost)[0]
        sep.update(first_time_s=float(out["t"][k]), axle=int(a) + 1)
    hist = History(t=out["t"], responses=out["responses"], contact=F, axle_x=out["axle_x"][:, : train.n_axles],
                   response_keys=[r.key for r in responses], response_units=[r.unit for r in responses],
                   separation=sep, wall_time_s=out["wall_time_s"], extra={"x_range": bridge.x_range})
    it = out["iterations"][1:]
    extra = {"coupling": {"scheme": cfg.scheme if isinstance(cfg.scheme, str) else cfg.scheme.__name__,
                          "acceleration": cfg.acceleration if isinstance(cfg.acceleration, str) else cfg.acceleration.__name__,
                          "tolerance": cfg.relative_tolerance, "iterations_mean": float(it.mean()),
                          "iterations_max": int(it.max()), "nonconverged_steps": int((~out["converged"][1:]).sum())},
             "_columns": {"iterations": out["iterations"]}}
    return hist, extra
