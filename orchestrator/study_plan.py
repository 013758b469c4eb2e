"""A study's plan: its runs (the grid of each group, shared runs once), their ids and scenarios,
and the checks made before the first run starts (output points, user FMUs).

:func:`expand` gives the distinct runs in a stable order, :func:`run_id` the content hash of
everything that determines a run's numbers, :func:`run_scenario_of` the scenario a worker runs;
:func:`resolve_study` loads a study and :func:`check_outputs`, :func:`check_trains` refuse what
cannot run before anything is computed.
"""
from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from .errors import ScenarioError
from .inputs import input_digests
from .scenario import load
from .spec import DEFAULT_CONTACT, Entries, Scenario, TrainSpec
from .study_schema import OWN_VEHICLES
from .study_seeds import seeds_of, with_seed
from .train_schema import is_fmu_vehicle

#: What a stored run holds; a run stored by an older version is computed again.
RESULT_VERSION = 3  # 2: the largest deck acceleration; 3: the EN 1991-2 factors (hashed into run_id)


# ----------------------------------------------------------------------------- runs
def expand(scenario: Scenario | Mapping[str, Any], quick: bool = False) -> list[dict]:
    """The distinct runs of a study, in a stable order (group order, then the grid order, the
    seeds of a group's random profile innermost: each seed is a run with its own id)."""
    s = Scenario.of(scenario)
    study = s.study
    digests = input_digests(s)  # once per study: FMU files may be large
    runs: dict[str, dict] = {}
    for g in study.groups:
        speeds = g.speeds_kmh
        if quick:
            q = set(study.quick_speeds_kmh)
            speeds = sorted(q | ({0.0} if 0.0 in speeds else set()))
        for case in g.damping_cases:
            for train in g.trains:
                models = (OWN_VEHICLES,) if train in s.trains else g.models  # a train of its own lists its vehicles
                for model, method, contact in itertools.product(models, g.methods, g.contacts):
                    for v, seed in itertools.product(speeds, seeds_of(g)):
                        spec = {"speed_kmh": float(v), "damping_case": case, "train": train, "model": model,
                                "method": method, "dt_s": step_of(s, float(v))}
                        if contact != DEFAULT_CONTACT:  # bilateral runs keep their ids
                            spec["contact"] = contact
                        if seed is not None:  # runs without a seed axis keep their ids
                            spec["seed"] = seed
                        rid = run_id(s, spec, digests)
                        if rid in runs:
                            runs[rid]["groups"].append(g.name)
                        else:
                            runs[rid] = {"run_id": rid, "groups": [g.name], **spec}
    return list(runs.values())


def step_of(scenario: Scenario, speed_kmh: float) -> float:
    """The time step of a study run at ``speed_kmh`` (s): ``low_speed_dt`` up to its speed, else
    ``[study] dt``, else ``[solver] dt``; an EN 1991-2 check's from its cutoff unless ``[study] dt``
    is given (:func:`.en1991.check_time_step`)."""
    study = scenario.study
    if study.kind == "en1991":
        from .en1991 import check_time_step

        return check_time_step(scenario)
    low = study.low_speed_dt
    if low is not None and speed_kmh <= low["up_to_kmh"]:
        return low["dt"]
    return study.dt or scenario.solver.dt


def run_id(scenario: Scenario | Mapping[str, Any], spec: dict, digests: dict[str, str] | None = None) -> str:
    """Content hash of everything that determines a run's numbers.

    That is the run's whole resolved scenario (what the worker receives: bridge, train, track,
    solver, output points and cables, ``[fmus]`` with resolved paths, ...), the static step, and
    the SHA-256 of every file the run reads (:func:`.inputs.input_digests`). Only the names that do not
    change a number are left out.

    Parameters
    ----------
    scenario : Scenario
        The resolved study scenario.
    spec : dict
        One grid point (speed in km/h, damping case, train, model, method, dt in s).
    digests : dict, optional
        :func:`.inputs.input_digests` of the scenario, when the caller already has them.
    """
    s = Scenario.of(scenario)
    run = run_scenario_of(s, spec).as_dict()
    run.pop("name", None)  # renaming a study does not change its runs
    files = input_digests(s) if digests is None else digests
    blob = json.dumps({"run": run, "spec": spec, "static_step": s.study.static_step, "files": files,
                       "version": RESULT_VERSION}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def run_scenario_of(scenario: Scenario | Mapping[str, Any], spec: dict) -> Scenario:
    """The scenario of one study run: the study's, with the grid point's damping, train, model,
    method, step and contact law (:func:`dataclasses.replace`: nothing is copied), and the seed
    of its random rail profile when the grid point has one."""
    s = Scenario.of(scenario)
    bridge = s.bridge
    if bridge.preset == "paper" or (bridge.preset == "cable_stayed" and "damping_case" in bridge.damping):  # Table 3
        bridge = replace(bridge, damping=Entries.of({"damping_case": spec["damping_case"]}))
    start_x = s.train.start_x if s.train is not None else TrainSpec.start_x
    if spec["train"] in s.trains:  # one of the scenario's own trains: its vehicles as listed
        train = TrainSpec(speed_kmh=spec["speed_kmh"], damping_case=spec["damping_case"], start_x=start_x,
                          vehicles=s.trains[spec["train"]]["vehicles"])
    else:
        train = TrainSpec(speed_kmh=spec["speed_kmh"], damping_case=spec["damping_case"], start_x=start_x,
                          preset=spec["train"], model=spec["model"],
                          hslm_b=s.study.hslm_b if spec["train"] == "hslm_b" else None)
    contact = spec["contact"] if "contact" in spec else DEFAULT_CONTACT
    solver = replace(s.solver, method=spec["method"], dt=spec["dt_s"], contact=contact)
    return replace(with_seed(s, spec.get("seed")), bridge=bridge, train=train, solver=solver,
                   output=replace(s.output, plot=False), study=None, trains=Entries())


def first_run_of(scenario: Scenario) -> Scenario:
    """The one run ``trainbridge run`` and ``fmus build`` make of a study scenario: its first
    group's first train, model, method, damping case and contact law, at ``[train] speed_kmh``
    (else the group's first speed) and the study's step for that speed. A study's ``[train]``
    holds only a speed (the trains are the groups'), so running it as it stands would run the
    default train, not one of the study's."""
    g = scenario.study.groups[0]
    speed = scenario.train.speed_kmh if scenario.train is not None else g.speeds_kmh[0]
    train = g.trains[0]
    spec = {"speed_kmh": float(speed), "damping_case": g.damping_cases[0], "train": train,
            "model": OWN_VEHICLES if train in scenario.trains else g.models[0], "method": g.methods[0],
            "dt_s": step_of(scenario, float(speed))}
    if g.contacts[0] != DEFAULT_CONTACT:
        spec["contact"] = g.contacts[0]
    run = run_scenario_of(scenario, spec)
    return replace(run, output=scenario.output)  # the scenario's own plots


def resolve_study(source: str) -> Scenario:
    """Load a study scenario; the name ``paper`` means the shipped ``paper_study``.

    Raises
    ------
    ScenarioError
        The scenario is invalid, has no ``[study]``, or asks for outputs its bridge lacks.
    """
    if source == "paper" and not Path(source).exists():
        source = "paper_study"
    scenario = load(source)
    if scenario.study is None:
        raise ScenarioError("study", "<missing>", "a [study] table with [[study.groups]]")
    check_outputs(scenario)
    return scenario


def check_outputs(scenario: Scenario) -> None:
    """The study's output points on the deck and its cables on the bridge, checked before any worker starts.

    The same check as a single run's (:func:`.factory.monitored_responses`), on the study's
    bridge: the runs of a study differ in damping, train and speed, never in the structure.

    Raises
    ------
    ScenarioError
        ``output.points[k].x`` off the deck, or ``output.cables`` naming a missing cable.
    """
    out = scenario.output
    if not out.points and out.cables is None:
        return  # only the bridge's own sections: always valid, no need to build it
    from .factory import make_bridge, monitored_responses

    g = scenario.study.groups[0]
    spec = {"speed_kmh": 100.0, "damping_case": g.damping_cases[0], "train": g.trains[0],
            "model": g.models[0], "method": "coupled", "dt_s": scenario.solver.dt}
    run = run_scenario_of(scenario, spec)
    bridge, _ = make_bridge(run)
    monitored_responses(run, bridge)


def check_trains(scenario: Scenario, runs: list[dict]) -> dict[str, list[str]]:
    """Build the train of every run configuration that has a user's vehicle FMU, before any run starts.

    Each FMU is instantiated once and checked (:mod:`.vehicle_fmus`): its interface, the values it
    reports, and what the scenario states of it; an FMU standing in for a shipped model type
    (``[fmus] vehicles``) has its interface checked. Returns, for the report, each of the
    scenario's own trains as lines naming its vehicles (a user FMU with the axles and static
    loads it reports).

    Raises
    ------
    FMUCheckError, ScenarioError
        A vehicle FMU or the scenario's statement of it is wrong: no run has started.
    """
    from trainbridge.fmus.interface import VEHICLE_KINDS

    from .factory import make_train
    from .vehicle_fmus import describe

    out: dict[str, list[str]] = {}
    for name in dict.fromkeys(r["train"] for r in runs if r["train"] in scenario.trains):
        spec = next(r for r in runs if r["train"] == name)
        run = run_scenario_of(scenario, {**spec, "speed_kmh": max(spec["speed_kmh"], 1.0)})
        train = make_train(run)
        lines = []
        for v, table in zip(train.vehicles, run.train.vehicles):
            if is_fmu_vehicle(table):
                loads = ", ".join(f"{f / 1e3:.1f}" for f in v.static_loads)
                lines.append(f"{v.name}: vehicle FMU {Path(table['fmu']).name}, {v.n_axles} axles, static loads {loads} kN "
                             "(as the FMU reports them)")
            else:
                lines.append(f"{v.name}: built-in {table['model']}" + (f" ({table['preset']})" if "preset" in table else ""))
        out[name] = lines
    speed = (scenario.train.speed_kmh if scenario.train is not None else 100.0) / 3.6
    for model, path in scenario.fmus.vehicles.items:  # the interface of each FMU standing in for a shipped type
        describe(path, {}, speed, scenario.solver.dt, f"[fmus] vehicles.{model}", declared_only=True,
                 n_axles=VEHICLE_KINDS[model].n_axles)
    return out
