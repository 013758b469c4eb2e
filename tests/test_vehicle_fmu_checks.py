"""The checks of what a vehicle FMU reports of itself, without an FMU (orchestrator/vehicle_fmus.py,
orchestrator/fmu_checks.vehicle_interface_problems): each fault gives the problem naming its
variable, and a faithful report gives none."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from trainbridge.orchestrator.fmu_checks import vehicle_interface_problems
from trainbridge.orchestrator.vehicle_fmus import (
    LOAD_RTOL,
    VehicleFacts,
    array_problem,
    replacement_problems,
    stated_problems,
    value_problems,
)

BOUND = {"x0": 10.0, "speed": 25.0}
GOOD = {"x": np.array([10.0, 1.0]), "v": np.array([25.0, 25.0]), "F": np.array([2.0e5, 2.0e5])}


def _subjects(problems) -> list[str]:
    return [p.subject for p in problems]


def test_a_faithful_report_has_no_problem():
    assert value_problems(GOOD, BOUND) == []
    assert value_problems({**GOOD, "m_w": np.array([1300.0, 0.0])}, BOUND) == []


@pytest.mark.parametrize("key, index, value, subject", [
    ("F", 0, np.nan, "output 'F[1]' at t = 0"),
    ("x", 1, np.inf, "output 'x[2]' at t = 0"),
    ("x", 0, 15.0, "output 'x[1]' at t = 0"),            # the leading axle not at x0
    ("x", 1, 12.0, "output 'x[2]' at t = 0"),            # an axle ahead of the one before it
    ("v", 1, 50.0, "output 'v[2]' at t = 0"),            # not at the train's speed
    ("F", 1, 0.0, "output 'F[2]' at t = 0"),             # no static load
    ("F", 0, -1.0, "output 'F[1]' at t = 0"),
])
def test_each_fault_of_the_report_names_its_variable(key, index, value, subject):
    out = {k: v.copy() for k, v in GOOD.items()}
    out[key][index] = value
    assert _subjects(value_problems(out, BOUND)) == [subject]


def test_positions_and_speeds_are_checked_to_a_relative_tolerance():
    out = {k: v.copy() for k, v in GOOD.items()}
    out["x"][0] += 1e-12 * 10.0  # within 1e-9 of x0
    out["v"][1] *= 1 + 1e-12
    assert value_problems(out, BOUND) == []
    out["x"][0] = 10.0 + 1e-6
    assert _subjects(value_problems(out, BOUND)) == ["output 'x[1]' at t = 0"]


def test_a_negative_wheelset_mass_is_refused():
    problems = value_problems({**GOOD, "m_w": np.array([1300.0, -1.0])}, BOUND)
    assert _subjects(problems) == ["parameter 'm_w[2]'"]


def _facts(loads, offsets=(0.0, 9.0)) -> VehicleFacts:
    return VehicleFacts(fmu="w.fmu", offsets=np.array(offsets), static_loads=np.array(loads), wheel_masses=None,
                        declared=frozenset(), bound={})


def test_what_the_scenario_states_is_checked_with_both_numbers():
    f = _facts([2.0e5, 1.0e5])
    assert stated_problems(f, 2, [2.0e5, 1.0e5], "train.vehicles[0]") == []
    assert stated_problems(f, None, None, "train.vehicles[0]") == []
    just_within = 2.0e5 * LOAD_RTOL * 0.5
    assert stated_problems(f, None, [2.0e5, 1.0e5 + just_within], "v") == []
    (p,) = stated_problems(f, None, [2.0e5, 1.1e5], "train.vehicles[0]")
    assert p.subject == "the static load F[2] at t = 0" and "100000 N in the FMU" in p.found and "110000 N as" in p.expected
    (p,) = stated_problems(f, 4, None, "train.vehicles[0]")
    assert "2 axles in the FMU" in p.found and "4 axles" in p.expected
    (p,) = stated_problems(f, None, [1.0, 2.0, 3.0], "train.vehicles[0]")
    assert "3 axles" in p.expected


def test_a_stand_in_must_carry_the_axles_and_loads_of_the_model_it_replaces():
    f = _facts([2.0e5, 2.0e5], (0.0, 12.0))
    assert replacement_problems(f, [0.0, 12.0], [2.0e5, 2.0e5], "sprung_2axle") == []
    (p,) = replacement_problems(f, [0.0, 12.0], [2.0e5, 1.0e5], "sprung_2axle")
    assert p.subject == "the static load F[2] at t = 0" and "R_s" in p.expected
    (p,) = replacement_problems(f, [0.0, 10.0], [2.0e5, 2.0e5], "sprung_2axle")
    assert p.subject == "output 'x[2]' at t = 0"
    (p,) = replacement_problems(f, [0.0, 3.0, 12.0], [1.0, 1.0, 1.0], "sprung_4axle")
    assert "3 axles" in p.expected


def test_arrays_of_different_lengths_are_one_problem_naming_the_longest():
    p = array_problem({"x": 3, "v": 2, "F": 2, "z": 2, "zd": 2})
    assert "x[3]" in p.found and "one per axle" in p.expected


def _md(*variables):
    return SimpleNamespace(modelVariables=[SimpleNamespace(name=n, type=t, causality=c, variability=v, start=s)
                                           for n, t, c, v, s in variables])


SIGNALS = [(f"x[{i}]", "Real", "output", "continuous", None) for i in (1, 2)]


def test_the_declared_interface_version_is_required_and_checked():
    version = ("interface_version", "Integer", "parameter", "fixed", "2")
    assert vehicle_interface_problems(_md(*SIGNALS, version)) == []
    assert "no such variable" in vehicle_interface_problems(_md(*SIGNALS))[0].found
    (p,) = vehicle_interface_problems(_md(*SIGNALS, ("interface_version", "Integer", "parameter", "fixed", "1")))
    assert "interface version 1" in p.found
    (p,) = vehicle_interface_problems(_md(*SIGNALS, ("interface_version", "Real", "parameter", "fixed", "2")))
    assert "Real" in p.found


def test_a_version_1_input_and_partial_wheelset_masses_are_refused():
    version = ("interface_version", "Integer", "parameter", "fixed", "2")
    zdd = ("zdd[1]", "Real", "input", "continuous", None)
    (p,) = vehicle_interface_problems(_md(*SIGNALS, version, zdd))
    assert "zdd[1]" in p.subject and "version 1" in p.found
    mass = ("m_w[1]", "Real", "parameter", "fixed", "1300")
    problems = vehicle_interface_problems(_md(*SIGNALS, version, mass))
    assert "m_w[1] .. m_w[2]" in problems[0].expected
    both = [mass, ("m_w[2]", "Real", "calculatedParameter", "fixed", "1300")]
    assert vehicle_interface_problems(_md(*SIGNALS, version, *both)) == []
    bad = [mass, ("m_w[2]", "Real", "output", "continuous", None)]
    assert "causality" in vehicle_interface_problems(_md(*SIGNALS, version, *bad))[0].found
