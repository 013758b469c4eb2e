"""Build the trainbridge FMUs and the SSP system of a train on a bridge (PythonFMU).

The builder takes model objects, never a scenario: a :class:`~trainbridge.models.bridge.linear.LinearBridge`
with its monitored responses and rail irregularity for the bridge FMU, the train's
:class:`~trainbridge.models.presets.vehicle_specs.VehicleSpec` list and :class:`~trainbridge.models.vehicles.trains.Train`
for the vehicle instances, all in one :class:`SystemInputs` for a whole system. (The orchestrator
translates a scenario into these, ``trainbridge.orchestrator.fmu_inputs``.)

A vehicle FMU built alone is generic (one file per vehicle model type and consist size, its
parameters' built-in defaults, ``<ClassName>[_x<n>].fmu``). A vehicle FMU built for a system
defaults to its role there: its parameters' start values are those of the instance it was built
for (preset, damping case, car data, ``x0``, ``speed``, ``dt``, ``g``, ...), so a tool that
ignores the SSD's parameter bindings still runs the same train; the file name carries the build
key (``<ClassName>[_x<n>]_<key>.fmu``) and instances with different values (e.g. two cars at
different ``x0``) get different files. The bridge FMU embeds one bridge (keyed name too). Every
FMU has a ``DefaultExperiment``: start 0, the system's step and passage duration (built alone:
the ``dt`` default and :data:`STANDALONE_STOP_TIME`). Every FMU may be built without the step
Jacobian outputs (``jacobians=False``; file stem followed by :data:`NO_JACOBIANS`): a master that
records every output (FMPy's ``simulate_ssp``) then pays only for the coupling signals and the
responses; :func:`build_system` writes those by default. Staging, hashing and the build cache are
in :mod:`trainbridge.fmus.vendor`, the grouping of vehicles into instances in
:mod:`trainbridge.fmus.instances`, the data formats in :mod:`trainbridge.fmus.resources`.

Public functions: :func:`build_vehicle_fmu`, :func:`build_vehicle_fmus`, :func:`build_bridge_fmu`,
:func:`build_fmus` and :func:`build_system` (the ``trainbridge fmus build`` command).
"""
from __future__ import annotations

import json
import logging
import re
import tempfile
import zipfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from trainbridge.models.bridge.linear import LinearBridge
from trainbridge.models.bridge.modal_bridge import Reduction
from trainbridge.models.bridge.responses import Response
from trainbridge.models.presets.vehicle_specs import VehicleSpec
from trainbridge.models.vehicles.trains import Train

from . import interface as I
from . import resources as R
from .instances import VehicleInstance, vehicle_instances
from .response_outputs import response_output
from .ssp import Component, Connector, Parameter, System, connect_slots, write_ssp
from .vendor import SLAVES, build_fmu, code_hash

__all__ = ["SLAVES", "STANDALONE_STOP_TIME", "NO_JACOBIANS", "SystemInputs", "SystemFMUs", "VehicleInstance", "build_vehicle_fmu",
           "build_vehicle_fmus", "build_bridge_fmu", "bridge_start", "build_fmus", "build_system", "code_hash",
           "vehicle_instances"]

log = logging.getLogger(__name__)

#: Stop time of the default experiment of an FMU built alone (no system, no passage), s.
STANDALONE_STOP_TIME = 10.0
#: Added to the file stem of an FMU built without the step Jacobian outputs (``TrainbridgeCar10dof_nojac.fmu``).
NO_JACOBIANS = "_nojac"


def _experiment(step_size: float, stop_time: float | None) -> dict[str, float]:
    """The ``DefaultExperiment`` of an FMU (manifest entry): start 0, ``stop_time``, ``step_size``, s."""
    stop = STANDALONE_STOP_TIME if stop_time is None else float(stop_time)
    step = float(step_size)
    if not (np.isfinite(step) and step > 0 and np.isfinite(stop) and stop > 0):
        raise ValueError(f"default experiment: step {step!r} s and stop time {stop!r} s must be positive")
    return {"start_time": 0.0, "stop_time": stop, "step_size": step}


# ----------------------------------------------------------------------------------- vehicles
def build_vehicle_fmu(model: str, out: Path, *, n_cars: int = 1, defaults: Mapping[str, Any] | None = None,
                      dt: float | None = None, stop_time: float | None = None, force: bool = False,
                      jacobians: bool = True) -> Path:
    """Build the vehicle FMU of ``model`` (a key of :data:`interface.VEHICLE_KINDS`) into ``out``.

    Parameters
    ----------
    model : str
        Vehicle model type.
    out : Path
        Output folder.
    n_cars : int, default 1
        Number of identical cars the FMU carries (a consist, coupled one behind the other): its
        axles are ``x[1..n_cars * na]`` in train order, ``x0`` is the first car's leading axle.
    defaults : mapping, optional
        Start values of its parameters (the instance of a system it is built for; ``x0`` in m,
        ``speed`` in m/s, ``dt`` in s, ...). None: the built-in defaults.
    dt : float, optional
        Step size of the default experiment, s (default: ``defaults["dt"]``, else the ``dt``
        parameter's built-in default).
    stop_time : float, optional
        Stop time of the default experiment, s (default :data:`STANDALONE_STOP_TIME`).
    force : bool
        Rebuild even if an up-to-date FMU exists.
    jacobians : bool, default True
        Whether the FMU has the step Jacobian outputs ``dF_dz[i,j]``, ``dF_dzd[i,j]``; without
        them the stem is followed by :data:`NO_JACOBIANS`.

    Returns
    -------
    Path
        ``out / "<ClassName>.fmu"`` (one car) or ``out / "<ClassName>_x<n>.fmu"`` when built
        alone (``..._nojac.fmu`` without the Jacobians); with ``defaults`` or ``stop_time`` (built
        for a system) the stem is followed by ``_<build key>`` (10 hex digits), so that different
        roles never share a file.
    """
    if model not in I.VEHICLE_KINDS:
        raise ValueError(f"vehicle model {model!r}: expected one of {sorted(I.VEHICLE_KINDS)}")
    kind = I.VEHICLE_KINDS[model]
    stem = I.vehicle_fmu_stem(model, n_cars) + ("" if jacobians else NO_JACOBIANS)
    start = {v.name: v.start for v in I.vehicle_variables(model, defaults, n_cars) if v.causality == "parameter"}
    step = start["dt"] if dt is None else dt
    config: dict[str, Any] = {"kind": "vehicle", "model": model, "n_cars": int(n_cars), "jacobians": bool(jacobians),
                              "default_experiment": _experiment(step, stop_time)}
    if defaults:
        config["defaults"] = {k: start[k] for k in defaults}  # cast to the variables' types
    keyed = bool(defaults) or stop_time is not None
    return build_fmu(kind.module, kind.class_name, Path(out), stem, config, {}, force, keyed=keyed)


def build_vehicle_fmus(out: Path, models: Iterable[str] | None = None, *, force: bool = False,
                       jacobians: bool = True) -> dict[str, Path]:
    """Build the vehicle FMUs of ``models`` (all types by default); ``{model: path}``."""
    return {m: build_vehicle_fmu(m, out, force=force, jacobians=jacobians) for m in (models or I.VEHICLE_KINDS)}


# ------------------------------------------------------------------------------------- bridge
def _response_config(responses: Sequence[Response]) -> list[dict[str, Any]]:
    out = []
    for r in responses:
        ro = response_output(r.quantity, r.name)
        out.append({"quantity": r.quantity, "name": r.name, "element": int(r.element), "xi": float(r.xi),
                    "output": ro.name, "unit": ro.unit, "description": ro.description})
    names = [c["output"] for c in out]
    if len(set(names)) != len(names):
        raise ValueError(f"monitored responses give duplicate output names {names}; rename the output points")
    return out


def _bridge_payload(bridge: LinearBridge) -> bytes:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bridge.npz"
        R.write_bridge(bridge, path)
        return path.read_bytes()


def build_bridge_fmu(bridge: LinearBridge, responses: Sequence[Response], irregularity: Mapping[str, Any], *,
                     n_slots: int, dt: float, name: str, out: Path, stop_time: float | None = None,
                     start: Mapping[str, float] | None = None, force: bool = False, jacobians: bool = True) -> Path:
    """Build the bridge FMU of a linearised bridge into ``out``.

    Parameters
    ----------
    bridge : LinearBridge
        The bridge about its dead-load state.
    responses : sequence of Response
        Monitored responses (outputs of the FMU, in this order).
    irregularity : mapping
        Resolved rail irregularity specification (``kind`` and its parameters, as
        ``models.track.registry.make_irregularity`` takes it); a ``"file"`` profile is embedded.
    n_slots : int
        Number of contact slots K (at least the number of axles of the train).
    dt : float
        Expected communication step, s (the default of the ``dt`` parameter and the step size
        of the default experiment).
    name : str
        System name; the FMU is ``out / "TrainbridgeBridge_<name>_<build key>.fmu"`` (the key,
        10 hex digits, changes with the bridge, responses, irregularity, K, ``dt`` and the stop
        time).
    out : Path
        Output folder.
    stop_time : float, optional
        Stop time of the default experiment (the passage duration), s; default
        :data:`STANDALONE_STOP_TIME`.
    start : mapping, optional
        Start values of slot inputs and parameters by name (``x[k]``, ``v[k]``, ``F[k]``,
        ``m_w[k]``, ``reduction``, ...; see :func:`interface.bridge_variables`); part of the
        build key.
    force : bool
        Rebuild even if an up-to-date FMU exists.
    jacobians : bool, default True
        Whether the FMU has the step Jacobian outputs ``dz_dF[i,j]``, ``dzd_dF[i,j]``; without
        them the file is ``TrainbridgeBridge_<name>_nojac_<build key>.fmu``.
    """
    if isinstance(n_slots, bool) or not isinstance(n_slots, (int, np.integer)) or n_slots < 1:
        raise ValueError(f"n_slots = {n_slots!r}: expected an integer >= 1")
    irregularity = dict(irregularity)
    data = {"bridge.npz": _bridge_payload(bridge)}
    if irregularity.get("kind") == "file":
        src = Path(irregularity["path"])
        data["irregularity" + src.suffix] = src.read_bytes()
        irregularity["path"] = "irregularity" + src.suffix
    config = {"kind": "bridge", "bridge": {
        "name": bridge.structure.name, "file": "bridge.npz", "n_slots": int(n_slots),
        "dt": float(dt), "responses": _response_config(responses),
        "irregularity": irregularity, "x_range": list(bridge.x_range),
        "start": {k: float(v) for k, v in (start or {}).items()}},
        "jacobians": bool(jacobians), "default_experiment": _experiment(dt, stop_time)}
    slug = re.sub(r"[^A-Za-z0-9_-]", "_", str(name)) + ("" if jacobians else NO_JACOBIANS)
    return build_fmu(I.BRIDGE_MODULE, I.BRIDGE_CLASS, Path(out), f"{I.BRIDGE_CLASS}_{slug}", config, data, force,
                     keyed=True)


# ----------------------------------------------------------------------------- system of a train
@dataclass(frozen=True)
class SystemInputs:
    """The models of one train-bridge system, as the FMU builder takes them.

    Attributes
    ----------
    name : str
        System name (the SSP system; part of the bridge FMU's file name).
    bridge : LinearBridge
        The linearised bridge.
    responses : tuple of Response
        Its monitored responses.
    irregularity : mapping
        Resolved rail irregularity specification (see :func:`build_bridge_fmu`).
    vehicles : tuple of VehicleSpec
        The train's vehicles, front to back.
    train : Train
        The train built from ``vehicles``.
    speed : float
        Train speed, m/s.
    start_x : float
        Position of the leading axle at t = 0, m.
    dt : float
        Communication step, s.
    duration : float
        Passage time (until the last axle leaves the deck, plus the tail), s: the SSP's stop time.
    external_models : frozenset of str
        Vehicle models served by user-supplied FMUs (one vehicle per instance).
    pinned_names : frozenset of str
        Instance names addressed by user parameters (one vehicle per instance).
    reduction : Reduction
        The bridge's representation, the full FE model by default (the bridge FMU's parameters
        ``reduction, modes, cutoff_hz, static_correction``).
    contact : {"bilateral", "unilateral"}
        The wheel-rail contact law (the bridge FMU's parameter ``contact``).
    """

    name: str
    bridge: LinearBridge
    responses: tuple[Response, ...]
    irregularity: Mapping[str, Any]
    vehicles: tuple[VehicleSpec, ...]
    train: Train
    speed: float
    start_x: float
    dt: float
    duration: float
    external_models: frozenset[str] = frozenset()
    pinned_names: frozenset[str] = frozenset()
    reduction: Reduction = Reduction()
    contact: str = "bilateral"

    def bridge_parameters(self, n_slots: int) -> dict[str, object]:
        """The bridge FMU's parameter values in this system (:func:`interface.bridge_parameter_values`)."""
        return I.bridge_parameter_values(self.dt, self.train.m_w, n_slots, asdict(self.reduction), self.contact)

    def instances(self, consist: bool = True) -> list[VehicleInstance]:
        """The train's vehicles as FMU instances (:func:`instances.vehicle_instances`)."""
        return vehicle_instances(self.vehicles, self.train, speed=self.speed, start_x=self.start_x, dt=self.dt,
                                 external_models=self.external_models, pinned_names=self.pinned_names,
                                 consist=consist)


@dataclass(frozen=True)
class SystemFMUs:
    """The FMUs of a system: the bridge FMU, the vehicle FMUs and the vehicle instances.

    ``vehicles`` maps each instance's name to its FMU file (built for that instance's role;
    instances with equal model, consist size and parameter values share one file); :meth:`fmu`
    gives an instance's FMU.
    """

    bridge: Path
    vehicles: dict[str, Path]
    instances: list[VehicleInstance]
    n_slots: int

    def fmu(self, instance: VehicleInstance) -> Path:
        """The FMU file of a vehicle instance (a user's, or the one built for it)."""
        return Path(instance.fmu) if instance.fmu is not None else self.vehicles[instance.name]


def bridge_start(system: SystemInputs) -> dict[str, float | int | bool]:
    """The bridge FMU's role defaults in a system: each slot's wheel at t = 0 and its wheelset mass,
    the bridge's representation (a modal one; the full model is the parameters' default) and the
    contact law (unilateral; bilateral is the default).

    Slot ``k`` carries the train's axle ``k`` (at ``start_x`` less its offset, at the train's
    speed, with its static wheel load and wheelset mass); spare slots keep their defaults (off
    the deck, massless).
    """
    train = system.train
    x0 = system.start_x - np.asarray(train.axle_offsets, dtype=float)
    out: dict[str, float | int | bool] = {}
    for k in range(train.n_axles):
        out.update({f"x[{k + 1}]": float(x0[k]), f"v[{k + 1}]": float(system.speed),
                    f"F[{k + 1}]": float(train.static_loads[k]), f"m_w[{k + 1}]": float(train.m_w[k])})
    chosen = {p.name for p in I.REDUCTION_PARAMETERS} | {I.CONTACT_PARAMETER.name}
    out.update({k: v for k, v in system.bridge_parameters(train.n_axles).items() if k in chosen})
    return out


def build_fmus(system: SystemInputs, out: Path, *, n_slots: int | None = None, force: bool = False,
               consist: bool = True, roles: bool = True, jacobians: bool = True) -> SystemFMUs:
    """Build the bridge FMU and the vehicle FMUs of a system.

    ``n_slots``: contact slots of the bridge FMU (default: one per axle of the train).
    ``consist``: consecutive identical cars share one consist FMU instance (see
    :func:`instances.vehicle_instances`); False gives one single-car instance per vehicle.
    ``roles`` (default, for third-party masters that bind nothing): every FMU's default
    experiment is the passage (``system.duration``) at ``system.dt``, each vehicle FMU defaults
    to the parameters of its instance (one build per distinct role) and the bridge to the
    train's start (:func:`bridge_start`). ``roles=False``, for a master that binds every
    parameter and the bridge's start inputs itself: role-free FMUs (one vehicle FMU per model and
    consist size, the bridge without start values or passage), the same files for every speed.
    ``jacobians``: every FMU with the step Jacobian outputs (default, for an iterating master that
    uses Newton's method), or without them (:data:`NO_JACOBIANS` in their names).
    """
    instances = system.instances(consist)
    total = sum(len(v.slots) for v in instances)
    n_slots = total if n_slots is None else n_slots
    if n_slots < total:
        raise ValueError(f"n_slots = {n_slots}: the train has {total} axles, each needs a slot")
    bridge = build_bridge_fmu(system.bridge, system.responses, system.irregularity, n_slots=n_slots, dt=system.dt,
                              name=system.name, out=out, stop_time=system.duration if roles else None,
                              start=bridge_start(system) if roles else None, force=force, jacobians=jacobians)
    built: dict[str, Path] = {}
    vehicles = {}
    for inst in instances:
        # a user's FMU serves it: none is built (a master that binds everything takes the user's file
        # for a replaced model type too)
        if inst.fmu is not None or (not roles and inst.model in system.external_models):
            continue
        role = json.dumps([inst.model, inst.n_cars, inst.parameters if roles else None], sort_keys=True)
        if role not in built:
            built[role] = (build_vehicle_fmu(inst.model, out, n_cars=inst.n_cars, defaults=inst.parameters,
                                             dt=system.dt, stop_time=system.duration, force=force,
                                             jacobians=jacobians) if roles
                           else build_vehicle_fmu(inst.model, out, n_cars=inst.n_cars, force=force, jacobians=jacobians))
        vehicles[inst.name] = built[role]
    return SystemFMUs(bridge, vehicles, instances, n_slots)


def _types(variables) -> dict[str, str]:
    return {v.name: v.type for v in variables}


def build_system(system: SystemInputs, out: Path, *, n_slots: int | None = None, force: bool = False,
                 consist: bool = True, jacobians: bool = False) -> Path:
    """Build the FMUs of a system and ``out / "system.ssp"``; return the SSP path.

    The system has one bridge instance (``bridge``) and one vehicle instance per vehicle of the
    train (``vehicle01``, ...), or per consist of identical cars (``vehicle02_08``; ``consist``,
    see :func:`instances.vehicle_instances`), each with its parameter values bound in the SSD.
    The FMUs have no step Jacobian outputs unless ``jacobians``: an SSP is for the masters of other
    tools, and some of them read and record every connector after every step (FMPy's
    ``simulate_ssp``); the SSD's connectors are every input and output of the FMUs, 433 for the
    paper system without the Jacobians, 4 081 with them.
    Connections: vehicle ``x[i], v[i], F[i]`` -> bridge ``x[k], v[k], F[k]`` and bridge
    ``z[k], zd[k], zdd[k]`` -> vehicle ``z[i], zd[i], zdd[i]`` (axle i of the vehicle is the
    train's axle k). The default experiment is ``system.duration`` at ``system.dt``. Without
    iteration a plain FMI master lags the coupling by one step.
    """
    out = Path(out)
    fmus = build_fmus(system, out, n_slots=n_slots, force=force, consist=consist, jacobians=jacobians)
    bridge_src = f"resources/{fmus.bridge.name}"
    files = {bridge_src: fmus.bridge}
    with zipfile.ZipFile(fmus.bridge) as zf:
        cfg = json.loads(zf.read(f"resources/{R.MANIFEST}"))["bridge"]
    bridge_vars = I.bridge_variables(cfg["n_slots"], [I.ResponseOutput(r["output"], r["unit"], r["description"])
                                                      for r in cfg["responses"]], cfg["dt"], jacobians=jacobians)
    bridge_connectors = [Connector(v.name, v.causality, v.type) for v in bridge_vars if v.causality != "parameter"]
    types = _types(bridge_vars)
    params = tuple(Parameter(k, types[k], v) for k, v in system.bridge_parameters(fmus.n_slots).items())
    components = [Component("bridge", bridge_src, tuple(bridge_connectors), params)]
    connections = []
    for inst in fmus.instances:
        src = f"resources/{fmus.fmu(inst).name}"
        files[src] = fmus.fmu(inst)
        if inst.fmu is None:
            variables = I.vehicle_variables(inst.model, n_cars=inst.n_cars, jacobians=jacobians)
        else:  # a user's FMU: the coupling signals of its axles, and its parameters by their values' types
            na = len(inst.slots)
            variables = (I.signal_variables(I.WHEEL_SIGNALS, na, "output") + I.signal_variables(I.RAIL_SIGNALS, na, "input")
                         + [I.Variable(k, I.value_type(v), "parameter", v) for k, v in inst.parameters.items()])
        types = _types(variables)
        connectors = tuple(Connector(v.name, v.causality, v.type) for v in variables if v.causality != "parameter")
        params = tuple(Parameter(k, types[k], v) for k, v in inst.parameters.items())
        components.append(Component(inst.name, src, connectors, params))
        connections += connect_slots(inst.name, "bridge", list(enumerate(inst.slots, start=1)))
    structure = System(name=str(system.name), components=tuple(components), connections=tuple(connections),
                 stop_time=float(system.duration), step_size=float(system.dt),
                 description="trainbridge train-bridge system: one bridge FMU, one FMU instance per vehicle or consist",
                 files=files)
    return write_ssp(structure, out / "system.ssp")
