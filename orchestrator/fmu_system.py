"""Translate a resolved scenario into the inputs of the FMU builder (``trainbridge.fmus.build``).

The FMU layer takes model objects only; this module is where a scenario meets it. A run builds
its bridge and train once and hands them over (:func:`fmu_inputs`), so an iterative run does one
dead-load analysis and one train build in all; :func:`scenario_system` builds them for the
``trainbridge fmus build`` command.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from trainbridge.fmus.build import SystemInputs
from trainbridge.models.bridge.linear import LinearBridge
from trainbridge.models.bridge.responses import Response
from trainbridge.models.eurocode.hslm import is_point_train, point_train
from trainbridge.models.vehicles.trains import Train

from .factory import make_bridge, make_passage, make_reduction, make_train, monitored_responses, train_of, train_specs
from .spec import Scenario


def fmu_inputs(scenario: Scenario | Mapping[str, Any], bridge: LinearBridge, responses: list[Response], train: Train) -> SystemInputs:
    """The FMU builder's inputs for a resolved scenario whose bridge, responses and train are built.

    Parameters
    ----------
    scenario : Scenario
        A resolved scenario with a ``[train]``.
    bridge : LinearBridge
        ``make_bridge(scenario)[0]``.
    responses : list of Response
        ``monitored_responses(scenario, bridge)``.
    train : Train
        ``make_train(scenario)``.
    """
    s = Scenario.of(scenario)
    t = train_of(s)
    if is_point_train(train):  # an HSLM train: one single-axle FMU instance per axle, the same axles
        train = point_train(train, s.gravity)
    return SystemInputs(
        name=str(s.name), bridge=bridge, responses=tuple(responses),
        irregularity=s.irregularity.as_dict(), vehicles=train_specs(s), train=train,
        speed=float(t.speed_kmh) / 3.6, start_x=t.start_x, dt=float(s.solver.dt),
        duration=make_passage(s).duration(train, bridge.x_range[1]),
        external_models=frozenset(s.fmus.vehicles.keys()), pinned_names=frozenset(s.fmus.parameters.keys()),
        reduction=make_reduction(s.bridge), contact=s.solver.contact)


def scenario_system(scenario: Scenario | Mapping[str, Any]) -> SystemInputs:
    """Build the bridge, responses and train of a resolved scenario and return :func:`fmu_inputs`.

    Raises
    ------
    ScenarioError
        The scenario has no ``[train]``.
    """
    s = Scenario.of(scenario)
    train_of(s)
    bridge, _ = make_bridge(s)
    return fmu_inputs(s, bridge, monitored_responses(s, bridge), make_train(s))
