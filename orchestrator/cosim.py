"""A scenario through the FMUs: build (or reuse) them, couple them with the master, return the result.

The models are built once per run: one dead-load analysis, one train, handed to the FMU builder
(:func:`~trainbridge.orchestrator.fmu_system.fmu_inputs`) and to the result.
"""
from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from trainbridge.fmus.build import bridge_start, build_fmus
from trainbridge.fmus.interface import RAIL_SIGNALS
from trainbridge.fmus.response_outputs import response_output_name
from trainbridge.models.solvers.results import (
    CouplingStats,
    Extremes,
    HistoryRecorder,
    PassageResult,
)

from .coupling import CouplingConfig
from .errors import RunFailed, ScenarioError
from .factory import RunModels, make_bridge, monitored_responses, run_models
from .fmu_checks import raise_first
from .fmu_system import fmu_inputs
from .master import Instance, Master, MasterOptions, MasterResult, System
from .spec import Scenario, SolverSpec
from .train_schema import MASTER_PARAMETERS
from .vehicle_fmus import describe, replacement_problems

log = logging.getLogger(__name__)

#: Where built FMUs are kept between runs unless the caller names a folder (the CLI reads
#: ``TRAINBRIDGE_FMU_CACHE``).
DEFAULT_FMU_CACHE = Path.home() / ".cache" / "trainbridge" / "fmus"

#: Methods that run on the FMUs.
COSIM_METHODS = ("iterative", "explicit")


def coupling_config(solver: SolverSpec | Mapping[str, Any], method: str, static_loads: np.ndarray,
                    motion_scale: float) -> CouplingConfig:
    """The coupling parts from a resolved ``[solver]`` table.

    ``static_loads`` (N, per slot) and ``motion_scale`` (m) set the scales of the forces and of
    the rail motion where one least-squares vector holds both (the Jacobi scheme).
    """
    if method == "explicit":
        return CouplingConfig(scheme="explicit", acceleration="none", max_iterations=1)
    sv = SolverSpec.of(solver)
    acc = sv.acceleration
    opts: dict[str, Any] = {}
    if acc == "constant":
        opts = {"omega": sv.relaxation}
    elif acc == "aitken":
        opts = {"initial_omega": sv.relaxation}
    elif acc in ("iqn-ils", "iqn-imvj"):
        opts = {"initial_omega": sv.relaxation, "reuse": sv.iqn_reuse}
    # "newton": no options (with FMUs that offer no step Jacobians the master falls back to
    # :func:`fallback_config`)
    if sv.scheme == "jacobi" and acc in ("aitken", "iqn-ils", "iqn-imvj", "constant"):
        K = len(static_loads)
        opts["scale"] = np.r_[np.full(K, float(np.max(np.abs(static_loads)))),
                              np.full(len(RAIL_SIGNALS) * K, motion_scale)]
    return CouplingConfig(scheme=sv.scheme, acceleration=acc, acceleration_options=opts,
                          relative_tolerance=sv.tolerance, absolute_tolerance=sv.abs_tolerance or None,
                          max_iterations=sv.max_iterations, on_nonconvergence=sv.on_nonconvergence)


def fallback_config(solver: SolverSpec | Mapping[str, Any], method: str, static_loads: np.ndarray,
                    motion_scale: float) -> CouplingConfig:
    """What Newton's acceleration falls back to when an FMU offers no step Jacobians: IQN-IMVJ
    with the scenario's relaxation and reuse."""
    return coupling_config(replace(SolverSpec.of(solver), acceleration="iqn-imvj"), method, static_loads, motion_scale)


def run_cosimulation(scenario: Scenario | Mapping[str, Any], method: str = "iterative", progress=None,
                     fmu_dir: Path | None = None, record_every: int = 1,
                     models: RunModels | None = None, bridge=None, jacobians: bool | None = None) -> PassageResult:
    """Run a scenario through the FMUs with the FMI master.

    Parameters
    ----------
    scenario : Scenario
        A resolved scenario with a ``[train]``.
    method : {"iterative", "explicit"}
    progress : callable, optional
        ``progress(step, n_steps)``.
    fmu_dir : Path, optional
        Build cache of the FMUs (default :data:`DEFAULT_FMU_CACHE`).
    record_every : int
        Keep every k-th step of the histories; extremes and separation are those of every step.
    models : RunModels, optional
        The run's structure, train and passage, when the caller built them.
    bridge : LinearBridge, optional
        The scenario's linear bridge, when the caller built it (of ``models.structure``).
    jacobians : bool, optional
        Build the FMUs with their step Jacobian outputs; without them Newton's acceleration
        falls back to :func:`fallback_config` (IQN-IMVJ). Default: with them for the iterative
        master, which reads them, without them for the explicit one, which does not (the bridge
        FMU then makes no Jacobian, a third of its step).

    Raises
    ------
    RunFailed
        With ``partial`` the :class:`PassageResult` of the steps computed before the failure.
    """
    if method not in COSIM_METHODS:
        raise ValueError(f"method {method!r}: expected one of {COSIM_METHODS} for the FMI master")
    s = Scenario.of(scenario)
    models = run_models(s) if models is None else models
    train, user = models.train, s.fmus
    slots = user.slots
    if slots is not None and slots < train.n_axles:
        raise ScenarioError("fmus.slots", slots, f"at least the train's {train.n_axles} axles (one contact slot per axle)")
    if bridge is None:
        bridge, _ = make_bridge(s, structure=models.structure)
    responses = monitored_responses(s, bridge)
    inputs = fmu_inputs(s, bridge, responses, train)
    massless = np.flatnonzero(np.asarray(train.m_w) == 0.0) + 1
    if inputs.contact == "unilateral" and massless.size:  # the bridge FMU cannot let such a wheel fly
        log.warning("unilateral contact: axles %s have no wheelset mass in the bridge FMU and cannot leave the rail; "
                    "the run fails if one of them would", massless.tolist())
    # role-free FMUs: the master binds every parameter and the bridge's start, so one build
    # serves every speed of a sweep
    if jacobians is None:
        jacobians = method != "explicit"
    fmus = build_fmus(inputs, Path(fmu_dir or DEFAULT_FMU_CACHE), n_slots=slots, roles=False, jacobians=jacobians)
    names = {v.name for v in fmus.instances}
    pinned = user.parameters.as_dict()
    for inst in pinned:
        if inst not in names:
            raise ScenarioError(f"fmus.parameters.{inst}", inst, f"an instance name of this train {sorted(names)}")
    h = s.solver.dt
    system = System(
        # dt, wheelset masses, the bridge's representation (modal or full) and each slot's wheel at t = 0
        bridge=Instance("bridge", fmus.bridge, {**bridge_start(inputs), **inputs.bridge_parameters(fmus.n_slots)}),
        vehicles=[_vehicle_instance(v, fmus, user.vehicles.as_dict(), pinned, train, s) for v in fmus.instances],
        axles=[len(v.slots) for v in fmus.instances],
        responses=[response_output_name(r.quantity, r.name) for r in responses])
    n_steps = models.passage.n_steps(train, bridge.x_range[1], h)  # as the coupled solver counts them
    loads = np.r_[train.static_loads, np.zeros(fmus.n_slots - train.n_axles)]
    scale = _motion_scale(bridge, train)
    cfg = coupling_config(s.solver, method, loads, scale)
    fallback = fallback_config(s.solver, method, loads, scale)
    meta = {"keys": tuple(r.key for r in responses), "units": tuple(r.unit for r in responses),
            "x_range": bridge.x_range, "n_axles": train.n_axles, "method": method, "config": cfg,
            "bridge_model": _bridge_model(bridge, inputs.reduction)}
    rows = MeteredRows(HistoryRecorder(n_steps, len(responses), train.n_axles, bridge.x_range, record_every, h),
                       bridge, h, train.n_axles)
    try:
        out = Master(system, cfg, MasterOptions(dt=h, t_end=n_steps * h, deck=tuple(bridge.x_range)),
                     fallback=fallback).run(progress, rows)
    except RunFailed as exc:
        if isinstance(exc.partial, MasterResult):  # what was computed, for the run's output folder
            exc.partial = _passage_result(exc.partial, meta, status="partial", message=str(exc),
                                          extremes=rows.extremes())
        raise
    return with_deck_acceleration(_passage_result(out, meta, extremes=rows.extremes()), bridge, rows.meter)


def _vehicle_instance(v, fmus, replaced: Mapping[str, str], pinned: Mapping[str, dict], train, s: Scenario) -> Instance:
    """The master's instance of vehicle instance ``v``: its FMU file and the parameter values bound.

    A user's FMU (``fmu = ...`` in the train) gets its own parameters, the master's ``x0, speed,
    dt`` and the ``[fmus.parameters]`` of its instance. An FMU standing in for a shipped model
    type (``[fmus] vehicles``) gets the parameters of that type it declares, and must report the
    axle layout and static loads the shipped model has (they set the bridge's wheel slots and R_s).
    """
    params = {**v.parameters, **(pinned[v.name] if v.name in pinned else {})}
    if v.fmu is not None or v.model not in replaced:
        return Instance(v.name, Path(fmus.fmu(v)), params)
    path = replaced[v.model]
    own = {k: x for k, x in params.items() if k not in MASTER_PARAMETERS}
    facts = describe(path, own, s.train.speed_kmh / 3.6, s.solver.dt, v.name, declared_only=True, n_axles=len(v.slots))
    sl = slice(v.slots[0] - 1, v.slots[-1])
    raise_first(replacement_problems(facts, train.axle_offsets[sl] - train.axle_offsets[sl][0], train.static_loads[sl],
                                     v.model), path, v.name)
    return Instance(v.name, Path(path), {**facts.bound, "x0": params["x0"]})


def _bridge_model(bridge, reduction) -> dict | None:
    """The modal basis the bridge FMU chooses with these parameters (the same eigensolution, made
    here too), for the run's summary; None for the full model."""
    if not reduction.modal:
        return None
    from trainbridge.models.bridge.modal_bridge import ModalBasis

    return ModalBasis.of(bridge, reduction).summary(reduction.static_correction)


def _motion_scale(bridge, train) -> float:
    """A representative rail-motion magnitude, m: the largest wheel load over the smallest
    diagonal stiffness of the deck's vertical DOFs.

    It only weights the forces against the rail motion in the least squares of an accelerated
    Jacobi iteration (one vector holds both), so an order of magnitude is all it must get right.
    """
    idx = bridge.deck_index[:, [0, 2]].ravel()
    idx = idx[idx < bridge.n]
    k_min = float(bridge.K.diagonal()[idx].min())
    return float(np.max(np.abs(train.static_loads))) / k_min


class MeteredRows:
    """The master's row sink (a :class:`HistoryRecorder`) that also steps the deck-acceleration
    meter on every row (:class:`~trainbridge.models.solvers.deck_acceleration.LoadMeter`): the
    bridge FMU has no deck outputs, and the history may keep every k-th row only."""

    def __init__(self, rows, bridge, h: float, n_axles: int):
        from trainbridge.models.solvers.deck_acceleration import LoadMeter

        self.rows, self.n_axles = rows, int(n_axles)
        self.meter = LoadMeter(bridge, h)

    def add(self, responses: np.ndarray, contact: np.ndarray, axle_x: np.ndarray) -> None:
        self.rows.add(responses, contact, axle_x)
        self.meter.add(axle_x[:, : self.n_axles], contact[:, : self.n_axles])  # spare slots carry nothing

    def __getattr__(self, name: str):
        return getattr(self.rows, name)


def with_deck_acceleration(result: PassageResult, bridge, meter) -> PassageResult:
    """The result with the bridge's damping per mode and the deck acceleration of its meter."""
    from dataclasses import replace

    from trainbridge.models.bridge.modal_bridge import damping_summary

    return replace(result, damping=damping_summary(bridge), deck_acceleration=meter.result())


def _passage_result(out: MasterResult, meta: dict[str, Any], status: str = "complete",
                    message: str = "", extremes: Extremes | None = None) -> PassageResult:
    na, cfg = meta["n_axles"], meta["config"]
    stats = CouplingStats(scheme=cfg.scheme_name, acceleration=out.acceleration or cfg.acceleration_name, tolerance=cfg.relative_tolerance,
                          iterations=out.iterations, converged=out.converged)
    return PassageResult(t=out.t, responses=out.responses, contact=out.contact[:, :na], axle_x=out.axle_x[:, :na],
                         response_keys=meta["keys"], response_units=meta["units"], x_range=meta["x_range"],
                         method=meta["method"], status=status, message=message, wall_time_s=out.wall_time_s, cpu_time_s=out.cpu_time_s,
                         coupling=None if status == "partial" else stats, extremes=extremes,
                         bridge_model=meta["bridge_model"], contact_events=out.contact_events)
