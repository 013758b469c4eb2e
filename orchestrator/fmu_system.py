"""Translate a resolved scenario into the inputs of the FMU builder (``trainbridge.fmus.build``).

The FMU layer takes model objects only; this module is where a scenario meets it. A run builds
its bridge and train once and hands them over (:func:`fmu_inputs`), so an iterative run does one
dead-load analysis and one train build in all; :func:`scenario_system` builds them for the
``trainbridge fmus build`` command.
"""
from __future__ import annotations

from typing import Any

from trainbridge.fmus.build import SystemInputs
from trainbridge.models.bridge.linear import LinearBridge
from trainbridge.models.bridge.responses import Response
from trainbridge.models.vehicles.trains import Train

from .factory import make_bridge, make_passage, make_reduction, make_train, monitored_responses, train_specs


def fmu_inputs(scenario: dict[str, Any], bridge: LinearBridge, responses: list[Response], train: Train) -> SystemInputs:
    """The FMU builder's inputs for a resolved scenario whose bridge, responses and train are built.

    Parameters
    ----------
    scenario : dict
        A resolved scenario with a ``[train]``.
    bridge : LinearBridge
        ``make_bridge(scenario)[0]``.
    responses : list of Response
        ``monitored_responses(scenario, bridge)``.
    train : Train
        ``make_train(scenario)``.
    """
    t = scenario["train"]
    user = scenario.get("fmus") or {}
    return SystemInputs(
        name=str(scenario["name"]), bridge=bridge, responses=tuple(responses),
        irregularity=dict(scenario["track"]["irregularity"]), vehicles=train_specs(scenario), train=train,
        speed=float(t["speed_kmh"]) / 3.6, start_x=t["start_x"], dt=float(scenario["solver"]["dt"]),
        duration=make_passage(scenario).duration(train, bridge.x_range[1]),
        external_models=frozenset(user.get("vehicles") or {}), pinned_names=frozenset(user.get("parameters") or {}),
        reduction=make_reduction(scenario["bridge"]), contact=scenario["solver"].get("contact", "bilateral"))


def scenario_system(scenario: dict[str, Any]) -> SystemInputs:
    """Build the bridge, responses and train of a resolved scenario and return :func:`fmu_inputs`."""
    if "train" not in scenario:
        raise ValueError("the scenario has no [train]")
    bridge, _ = make_bridge(scenario)
    return fmu_inputs(scenario, bridge, monitored_responses(scenario, bridge), make_train(scenario))
