"""Turn a resolved scenario into model objects (structure, linear bridge, train, track, responses).

Every function takes the typed :class:`~.spec.Scenario` (or the resolved dict, typed here once).
A run builds its structure and train once (:func:`run_models`) and hands them to the budget
check and to the solver.
"""
from __future__ import annotations

import functools

import logging
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from trainbridge.models.bridge.linear import Damping, LinearBridge, build_bridge
from trainbridge.models.bridge.modal_bridge import Reduction
from trainbridge.models.bridge.responses import (
    Response,
    cable_response,
    section_responses,
)
from trainbridge.models.bridge.statics import (
    DeadLoadState,
    StaticsError,
    StaticsOptions,
)
from trainbridge.models.bridge.structure import MonitorPoint, Structure
from trainbridge.models.presets.beams import continuous_beam, simple_beam
from trainbridge.models.presets.paper import (
    MONITORED_CABLES,
    paper_bridge,
    paper_damping,
)

from .cable_stayed_schema import cable_stayed_spans, cable_stayed_structure
from .errors import RunFailed, ScenarioError
from .spec import BridgeSpec, Scenario, TrainSpec
from .train_schema import is_fmu_vehicle

if TYPE_CHECKING:  # the vehicle and kinematics modules are imported where a train is built
    from trainbridge.models.solvers.kinematics import Passage
    from trainbridge.models.vehicles.trains import Train

log = logging.getLogger(__name__)



@dataclass(frozen=True)
class RunModels:
    """The models of one run built from its scenario before anything is computed.

    Attributes
    ----------
    structure : Structure
        The bridge's geometry and sections (no dead-load analysis yet).
    train : Train
        The train.
    passage : Passage
        Its speed (m/s), start (m) and tail (s).
    """

    structure: Structure
    train: Train
    passage: Passage

    def n_steps(self, h: float) -> int:
        """Time steps of the passage at step ``h`` (s), as every solver counts them."""
        return self.passage.n_steps(self.train, float(self.structure.deck_x[1]), h)


def run_models(scenario: Scenario | Mapping[str, Any]) -> RunModels:
    """The structure, train and passage of a scenario with a ``[train]``, each built once."""
    s = Scenario.of(scenario)
    return RunModels(make_structure(s.bridge), make_train(s), make_passage(s))


def make_structure(bridge: BridgeSpec) -> Structure:
    """The bridge structure of a ``[bridge]`` table."""
    p = bridge.preset
    if p == "file":  # read and checked once per process (bridge_file.load)
        from .bridge_file import load as load_bridge_file

        return load_bridge_file(bridge.file).structure
    try:
        if p == "paper":
            return paper_bridge()
        if p == "cable_stayed":
            return cable_stayed_structure(bridge.parameters, spans=bridge.spans)
        common = {"E": bridge.E, "I": bridge.I, "A": bridge.A, "mass_per_length": bridge.mass_per_length}
        if p == "simple_beam":
            return simple_beam(bridge.span, bridge.elements, **common)
        return continuous_beam(list(bridge.spans), bridge.elements, **common)
    except ValueError as exc:
        raise ScenarioError("bridge", p, f"a buildable bridge ({exc})") from None


def bridge_spans(bridge: BridgeSpec) -> list[float]:
    """The spans of a ``[bridge]`` table between its vertical supports, m."""
    if bridge.preset == "paper":
        from trainbridge.models.presets import paper

        x = [paper.X_PIER_A, paper.X_PIER_B, paper.X_TOWER_C, paper.X_TOWER_D, paper.X_PIER_E, paper.X_PIER_F]
        return [b - a for a, b in zip(x, x[1:])]
    if bridge.preset == "file":  # between the deck's vertical supports (and ties to supported nodes)
        return _file_spans(make_structure(bridge))
    if bridge.preset == "cable_stayed":
        return cable_stayed_spans(bridge.parameters, spans=bridge.spans)
    return [bridge.span] if bridge.preset == "simple_beam" else list(bridge.spans)


def _file_spans(s: Structure) -> list[float]:
    """The spans of a bridge from a file: between the deck nodes held vertically, by a support or
    by a tie to another node (a tower), m; the whole deck if none is."""
    held = {sp.node for sp in s.supports if sp.fixed[1]} | {n for t in s.ties if 1 in t.dofs for n in (t.master, t.slave)}
    nodes = [int(s.conn[e][0]) for e in s.deck_elements] + [int(s.conn[s.deck_elements[-1]][1])]
    x = [float(s.coords[n, 0]) for n in nodes if n in held]
    x0, x1 = s.deck_x
    x = sorted({x0, *x, x1})
    return [b - a for a, b in zip(x, x[1:]) if b - a > 1e-9]


def make_reduction(bridge: BridgeSpec) -> Reduction:
    """The bridge representation of a ``[bridge]`` table (the full model without a reduction)."""
    r = bridge.reduction
    if r is None:
        return Reduction("none")
    return Reduction(r.kind, modes=r.modes, cutoff_hz=r.cutoff_hz, static_correction=r.static_correction)


def make_damping(bridge: BridgeSpec) -> Damping:
    d = bridge.damping
    if "damping_case" in d:
        return paper_damping(d["damping_case"])
    if "damping_ratios" in d:
        return Damping(ratios=tuple(d["damping_ratios"]))
    if "ratio" in d:  # one ratio for every mode: modal damping on a modal bridge, else Rayleigh at f1 and the cutoff
        return Damping(ratio=d["ratio"], modal=bridge.reduction is not None and bridge.reduction.kind == "modal")
    return Damping(rayleigh=(d["rayleigh_alpha"], d["rayleigh_beta"]))


def make_bridge(scenario: Scenario | Mapping[str, Any], n_modes: int = 20,
                structure: Structure | None = None) -> tuple[LinearBridge, DeadLoadState | None]:
    """Dead-load state and linearised bridge of a scenario (of ``structure`` when already built)."""
    s = Scenario.of(scenario)
    return linear_bridge(s.bridge, s.gravity, n_modes, structure)


def linear_bridge(bridge: BridgeSpec, g: float, n_modes: int = 20,
                  structure: Structure | None = None) -> tuple[LinearBridge, DeadLoadState | None]:
    """Dead-load state and linearised bridge of a ``[bridge]`` at gravity ``g`` (m/s^2)."""
    structure = make_structure(bridge) if structure is None else structure
    pretension = None
    if bridge.preset == "file":
        from .bridge_file import load as load_bridge_file

        pretension = load_bridge_file(bridge.file).pretension
    try:
        return build_bridge(structure, make_damping(bridge), options=StaticsOptions(g=g), n_modes=n_modes,
                            pretension=pretension)
    except ValueError as exc:  # a model that cannot be analysed (mechanism, inconsistent damping)
        raise ScenarioError("bridge", bridge.preset, f"an analysable bridge ({exc})") from None
    except StaticsError as exc:
        if bridge.preset in ("file", "cable_stayed"):  # a design of the user that cannot stand under its own weight
            raise ScenarioError(f"bridge.{'file' if bridge.file else 'preset'}", bridge.file or bridge.preset,
                                f"a bridge in equilibrium under its dead load ({exc})") from None
        raise RunFailed(str(exc)) from None  # a preset's: a failed computation, not bad input


def monitored_responses(scenario: Scenario | Mapping[str, Any], bridge: LinearBridge) -> list[Response]:
    """Default monitored responses plus the user's points.

    Every named section gives its deflection and bending moment (towers: moment only), every
    monitored cable its tension; ``[[output.points]]`` add deck points by x.
    """
    output = Scenario.of(scenario).output
    s = bridge.structure
    out: list[Response] = []
    restrained = np.asarray(abs(bridge.T).sum(axis=1)).ravel() == 0
    for sec in s.sections:
        tower = s.group[sec.element].startswith("tower")
        node = s.conn[sec.element][0 if sec.xi == 0.0 else 1] if sec.xi in (0.0, 1.0) else None
        on_support = node is not None and restrained[3 * node + 1]
        # deflection over a support is zero by construction: not monitored
        out += section_responses(sec, ("moment",) if tower or on_support else ("deflection", "moment"))
    for k, p in enumerate(output.points):
        try:
            e, xi = s.locate_on_deck(p.x)
        except ValueError:
            x0, x1 = s.deck_x
            raise ScenarioError(f"output.points[{k}].x", p.x, f"a position on the deck, {x0:g} <= x <= {x1:g} m") from None
        if any(r.name == p.name for r in out):
            raise ScenarioError("output.points.name", p.name, "a name not already used by a built-in section")
        out += section_responses(MonitorPoint(p.name, e, xi), ("deflection", "moment"))
    cables = output.cables
    if cables is None:
        cables = list(MONITORED_CABLES) if s.name == "paper" else []
    n_cables = int(s.cable_no.max()) if len(s.cable_no) else 0
    for c in cables:
        if c > n_cables:
            raise ScenarioError("output.cables", c, f"a cable number in 1..{n_cables}" if n_cables else
                                f"no cables: bridge '{s.name}' has none")
        out.append(cable_response(bridge, c))
    return out


def make_vehicle(spec: Mapping[str, Any], g: float, path: str = "train.vehicles"):
    """One vehicle from a resolved vehicle table (a mapping, or its :class:`~.spec.Entries`)."""
    from trainbridge.models.presets.vehicle_specs import VehicleSpec, vehicle_from_spec

    try:
        return vehicle_from_spec(VehicleSpec.from_table(_table(spec), g))
    except ValueError as exc:
        raise ScenarioError(path, spec["model"], f"a valid vehicle ({exc})") from None


def _table(spec: Mapping[str, Any]) -> dict[str, Any]:
    """A plain dict of a vehicle or profile table (what the model registries read)."""
    return spec.as_dict() if hasattr(spec, "as_dict") else dict(spec)


def train_of(scenario: Scenario) -> TrainSpec:
    """The scenario's ``[train]``; bad input without one (a bridge alone has no run)."""
    if scenario.train is None:
        raise ScenarioError("train", "<missing>", "a [train] table for a run")
    return scenario.train


def train_specs(scenario: Scenario | Mapping[str, Any]):
    """The vehicle specifications (:class:`VehicleSpec`) of a resolved ``[train]``, front to back."""
    from trainbridge.fmus.instances import UserVehicleFMU
    from trainbridge.models.presets.vehicle_specs import VehicleSpec, paper_train_specs
    from trainbridge.models.vehicles.trains import PAPER_N_CARRIAGES

    s = Scenario.of(scenario)
    t, g = train_of(s), s.gravity
    if t.vehicles is not None:  # a user's FMU is its file and parameter values
        return tuple(UserVehicleFMU(v["fmu"], v["parameters"].as_dict()) if is_fmu_vehicle(v) else VehicleSpec.from_table(_table(v), g)
                     for v in t.vehicles)
    if t.preset.startswith("hslm_"):  # on the FMUs: one single-axle moving force or mass per axle
        from trainbridge.models.eurocode.hslm import point_train

        key = "mass" if t.model == "moving_mass" else "force"
        axles = point_train(make_train(s), g).vehicles
        return tuple(VehicleSpec(t.model, params=((key, float(v.m_w[0] if key == "mass" else v.static_loads[0])),), g=g)
                     for v in axles)
    n_carriages = 0 if t.preset == "locomotive" else PAPER_N_CARRIAGES
    return paper_train_specs(t.model, t.damping_case, n_carriages=n_carriages, g=g)


def make_train(scenario: Scenario | Mapping[str, Any]):
    """The train of a resolved ``[train]`` table."""
    from trainbridge.models.presets.vehicle_specs import train_from_specs
    from trainbridge.models.vehicles.trains import train_from_vehicles

    s = Scenario.of(scenario)
    t = train_of(s)
    if t.vehicles is not None:  # one vehicle at a time, so a bad one is named by its index
        return train_from_vehicles([fmu_vehicle(s, k) if is_fmu_vehicle(v) else make_vehicle(v, s.gravity, f"train.vehicles[{k}]")
                                    for k, v in enumerate(t.vehicles)])
    if t.preset.startswith("hslm_"):
        from trainbridge.models.eurocode.hslm import hslm_vehicle

        dims = (t.hslm_b["n"], t.hslm_b["d"]) if t.hslm_b is not None else None  # HSLM-B's N and d
        return train_from_vehicles([hslm_vehicle(t.preset, t.model, s.gravity, dims)])
    return train_from_specs(train_specs(s))


def fmu_vehicle(scenario: Scenario, k: int):
    """Vehicle ``k`` of the train, a user's FMU, as the FMU describes itself (:mod:`.vehicle_fmus`).

    Its axles, their static loads and wheelset masses are read from the FMU, with its parameter
    values (the vehicle table's, then ``[fmus.parameters]`` of its instance); what the scenario
    states of it (``n_axles``, ``static_loads``) must agree.

    Raises
    ------
    FMUCheckError
        The FMU does not fit the interface, reports bad values, or disagrees with the scenario.
    """
    from trainbridge.fmus.instances import instance_name
    from trainbridge.models.vehicles.external import external_vehicle

    from .fmu_checks import raise_first
    from .vehicle_fmus import describe, stated_problems

    t = train_of(scenario)
    v = t.vehicles[k]
    name = instance_name(k, len(t.vehicles))
    pinned = scenario.fmus.parameters[name].as_dict() if name in scenario.fmus.parameters else {}
    params = {**v["parameters"].as_dict(), **pinned}
    facts = describe(v["fmu"], params, t.speed_kmh / 3.6, scenario.solver.dt, name)
    where = f"train.vehicles[{k}]"
    raise_first(stated_problems(facts, v["n_axles"], v["static_loads"], where), v["fmu"], name)
    try:
        return external_vehicle(v["name"] or Path(v["fmu"]).stem, facts.offsets, facts.static_loads, facts.wheel_masses,
                                v["length"])
    except ValueError as exc:  # e.g. a length shorter than its axles' span
        raise ScenarioError(f"{where}.length", v["length"], f"a length that holds the FMU's axles ({exc})") from None


def make_track(scenario: Scenario | Mapping[str, Any], bridge: LinearBridge):
    """The rail irregularity on the deck of ``bridge``."""
    from trainbridge.models.track.registry import make_irregularity

    spec = _table(Scenario.of(scenario).irregularity)
    x0, x1 = bridge.x_range
    try:
        return make_irregularity(spec, x0, x1)
    except (ValueError, OSError) as exc:
        raise ScenarioError("track.irregularity", spec["path"] if "path" in spec else spec["kind"], f"a usable irregularity ({exc})") from None


def make_passage(scenario: Scenario | Mapping[str, Any]):
    """The passage of a scenario's train: speed (m/s), start (m) and the solver's tail (s)."""
    from trainbridge.models.solvers.kinematics import Passage

    s = Scenario.of(scenario)
    t = train_of(s)
    return Passage(speed=t.speed_kmh / 3.6, start_x=t.start_x, tail=s.solver.tail)


@functools.lru_cache(maxsize=8)
def shared_linear_bridge(bridge: BridgeSpec, gravity: float):
    """The linear bridge of a ``[bridge]`` at ``gravity`` (m/s^2): shared by every train, model
    and speed of a damping case, so a worker builds each once."""
    return linear_bridge(bridge, gravity)[0]
