"""The typed scenario: built once from the resolved dict and giving it back unchanged, frozen,
shared by a study's runs without copies, with one step count for budget and solvers."""
from __future__ import annotations

import dataclasses
import json
import pickle
import tomllib
from pathlib import Path

import pytest

from trainbridge.orchestrator import budget
from trainbridge.orchestrator import scenario as sc
from trainbridge.orchestrator.factory import run_models
from trainbridge.orchestrator.run import simulate
from trainbridge.orchestrator.spec import OutputSpec, Scenario, SolverSpec, StudySpec
from trainbridge.orchestrator.study import expand, run_scenario_of

DATA = Path(__file__).parent / "data"
SCENARIOS = sorted(sc.shipped_scenarios().values()) + sorted(DATA.glob("*.toml"))
BEAM = {"bridge": {"preset": "simple_beam", "span": 20.0, "elements": 6, "E": 3.0e10, "I": 2.0,
                   "mass_per_length": 1.0e4, "damping": {"damping_ratios": [0.02, 0.02]}},
        "train": {"speed_kmh": 150.0, "vehicles": [{"model": "moving_force", "force": 1.0e5}]},
        "solver": {"dt": 0.01, "tail": 0.05}}


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_the_typed_scenario_gives_the_resolved_one_back_key_for_key_and_in_order(path):
    resolved = sc.validate(tomllib.loads(path.read_text()), path.parent)
    typed = sc.load(path)
    assert json.dumps(typed.as_dict()) == json.dumps(resolved)  # what summary.json and the run ids hold
    assert typed == Scenario.of(resolved) and Scenario.of(typed) is typed
    assert pickle.loads(pickle.dumps(typed)) == typed and hash(typed) == hash(Scenario.of(resolved))


def test_the_typed_scenario_is_frozen():
    s = sc.load("paper")
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.solver.dt = 0.001
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.train.speed_kmh = 1.0


def test_the_defaults_are_those_of_the_dataclasses():
    s = Scenario.of(sc.validate({"bridge": BEAM["bridge"], "study": {"groups": [{"name": "g", "speeds_kmh": [100]}]}}))
    assert s.solver == SolverSpec() and s.output == OutputSpec()
    assert dataclasses.replace(s.study, groups=()) == StudySpec(groups=())


def test_a_study_run_shares_what_it_does_not_change():
    study = sc.load(str(DATA / "small_study.toml"))
    spec = next(r for r in expand(study) if r["speed_kmh"] > 0)
    run = run_scenario_of(study, spec)
    assert run.study is None and run.track is study.track and run.fmus is study.fmus  # no copy
    assert run.output.points is study.output.points and run.output.plot is False
    assert (run.train.speed_kmh, run.solver.method, run.solver.dt) == (spec["speed_kmh"], spec["method"], spec["dt_s"])
    assert study.study is not None  # the study's own scenario is untouched


def test_a_variant_changes_only_its_fields():
    s = sc.load("paper")
    v = s.with_solver(dt=0.001, tail=0.5).with_train(speed_kmh=200.0)
    assert (v.solver.dt, v.solver.tail, v.train.speed_kmh) == (0.001, 0.5, 200.0)
    assert dataclasses.replace(v.solver, dt=s.solver.dt, tail=s.solver.tail) == s.solver
    assert dataclasses.replace(v.train, speed_kmh=s.train.speed_kmh) == s.train
    assert v.bridge is s.bridge and v.track is s.track and s.solver.dt == 0.005  # the loaded one is untouched
    with pytest.raises(ValueError, match="without \\[train\\]"):
        Scenario.of(sc.validate({"bridge": BEAM["bridge"]})).with_train(speed_kmh=100.0)


def test_set_contact_and_set_reduction_return_a_new_scenario():
    s = sc.load(str(DATA / "small_study.toml"))
    uni = sc.set_contact(s, "unilateral")
    assert uni.solver.contact == "unilateral" and {g.contacts for g in uni.study.groups} == {("unilateral",)}
    assert s.solver.contact == "bilateral" and "contact" not in s.as_dict()["solver"]
    modal = sc.set_reduction(s, "modal")
    assert modal.as_dict()["bridge"]["reduction"] == {"kind": "modal", "modes": None, "cutoff_hz": None,
                                                     "static_correction": True}
    assert sc.set_reduction(modal, "none").as_dict() == s.as_dict()


def test_one_step_count_for_the_budget_and_the_solver():
    s = Scenario.of(sc.validate(BEAM))
    models = run_models(s)
    steps = models.n_steps(s.solver.dt)
    # (20 m + 0 m wheelbase) / (150 / 3.6 m/s) + 0.05 s = 0.53 s: 53 steps of 0.01 s, and the last
    assert steps == 54
    assert budget.estimate(s, models).steps == steps == budget.estimate(s).steps
    assert simulate(s, models=models).n_steps == steps


def test_a_run_builds_its_structure_and_train_once(tmp_path, monkeypatch):
    from trainbridge.orchestrator import factory
    from trainbridge.orchestrator.run import run_scenario

    calls = {"make_structure": 0, "make_train": 0}
    for name in calls:
        def counted(*args, _name=name, _f=getattr(factory, name), **kwargs):
            calls[_name] += 1
            return _f(*args, **kwargs)
        monkeypatch.setattr(factory, name, counted)
    result = run_scenario(sc.validate(BEAM), tmp_path / "out")
    assert result.success and calls == {"make_structure": 1, "make_train": 1}  # budget and solver share them


def test_the_command_lines_method_is_validated_with_the_scenario(tmp_path):
    """``[fmus]`` in a coupled scenario is refused, unless the command line asks for a co-simulation
    method: ``trainbridge run X --method iterative`` validates the scenario with that method."""
    from trainbridge.orchestrator import scenario as sc
    from trainbridge.orchestrator.errors import ScenarioError

    (tmp_path / "wagon.fmu").write_bytes(b"")  # only its existence is checked when the scenario is read
    text = (Path(__file__).parent / "data" / "bad" / "fmus_with_coupled_only.toml").read_text()
    path = tmp_path / "coupled_with_fmus.toml"
    path.write_text(text.replace("junk.toml", "wagon.fmu"))
    with pytest.raises(ScenarioError, match="fmus.vehicles.moving_force"):
        sc.load(path)
    s = sc.load(path, method="iterative")
    assert s.solver.method == "iterative" and s.fmus.vehicles.as_dict() == {"moving_force": str(tmp_path / "wagon.fmu")}
