"""A user's own vehicle FMU in runs, comparisons and studies (examples/vehicle_fmu).

* The example's own commands (README "Running it") run, compare and study the wagon.
* The wagon with ``body_inertia = body_mass (wheelbase / 2)^2`` is exactly two sprung masses: on
  the iterating master it gives the contact forces of the coupled solver with the equivalent
  built-in ``sprung_2axle`` (derived independently here from the car data) to 1e-6 of the
  static load, and the same impact factors in a study.
* The static loads come from the FMU: a stated load that disagrees is refused with both numbers;
  without a statement R_s scales with the load the FMU reports.
* Each FMU of the bad corpus (tests/data/bad/vehicle_fmus) is refused with exit 2 and one
  message naming the FMU, its instance and the variable.
"""
from __future__ import annotations

import csv
import json
import re
import shlex
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from test_vehicle_fmu_example import _tool, readme_build_command

from trainbridge.orchestrator import scenario as sc
from trainbridge.orchestrator.cli import main
from trainbridge.orchestrator.run import simulate

pytestmark = pytest.mark.integration

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "vehicle_fmu"
BAD = Path(__file__).parent / "data" / "bad" / "vehicle_fmus"
G = 9.81  # m/s2
# a custom car for the built-in sprung_2axle (SI units: kg, kg.m2, N/m, N.s/m, m)
CAR = {"m_v": 38000.0, "I_v": 1.9e6, "m_f": 3000.0, "I_f": 2.0e3, "m_w": 700.0, "k_1": 4.0e6, "c_1": 6.0e4,
       "k_2": 6.0e6, "c_2": 5.0e4, "l_1": 10.0, "l_2": 2.0, "l_3": 16.0}

BRIDGE = """
[bridge]
preset = "simple_beam"
span = 30.0
elements = 12
E = 3.5e10
I = 3.0
A = 5.0
mass_per_length = 15000.0
[bridge.damping]
damping_ratios = [0.02, 0.02]

[track.irregularity]
kind = "sine"
amplitude = 0.002
wavelength = 11.5
"""


def _series(a: float, b: float) -> float:
    return 1.0 / (1.0 / a + 1.0 / b)


def equivalent_wagon(car: dict) -> dict:
    """The wagon's parameters equal to ``sprung_2axle`` of ``car`` (section 5.3, Figure 13e): two sprung
    masses ``(m_v + 2 m_f) / 2`` on twice the per-axle suspension ``(2/k_1 + 1/k_2)^-1`` over wheel
    masses ``2 m_w``, at the bogie centres ``l_1`` apart; decoupled ends need ``I = m (l_1 / 2)^2``."""
    m = car["m_v"] + 2.0 * car["m_f"]
    return {"body_mass": m, "body_inertia": m * (car["l_1"] / 2.0) ** 2, "wheelbase": car["l_1"],
            "stiffness": 2.0 * _series(car["k_1"] / 2.0, car["k_2"]), "damping": 2.0 * _series(car["c_1"] / 2.0, car["c_2"]),
            "wheel_mass": 2.0 * car["m_w"], "g": G}


def _toml_table(d: dict) -> str:
    """An inline TOML table (nested tables inline too)."""
    return "{ " + ", ".join(f"{k} = {_toml_table(v) if isinstance(v, dict) else json.dumps(v)}" for k, v in d.items()) + " }"


@pytest.fixture(scope="module")
def wagon(tmp_path_factory) -> Path:
    """The example wagon built with the README's command."""
    d = tmp_path_factory.mktemp("wagon")
    shutil.copy(EXAMPLE / "wagon.py", d / "wagon.py")
    cmd = readme_build_command()
    subprocess.run([_tool("pythonfmu"), *cmd[1:]], cwd=d, check=True, capture_output=True)
    return d / "build" / "TwoAxleWagon.fmu"


@pytest.fixture(autouse=True)
def _fmu_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("TRAINBRIDGE_FMU_CACHE", str(tmp_path_factory.getbasetemp() / "fmu_cache"))


def test_the_example_runs_compares_and_studies_from_its_own_commands(wagon, tmp_path, monkeypatch):
    """Every ``trainbridge run|compare|study`` line of the example's README, in the example's folder, exits 0."""
    work = tmp_path / "vehicle_fmu"
    shutil.copytree(EXAMPLE, work, ignore=shutil.ignore_patterns("build", "results"))
    (work / "build").mkdir()
    shutil.copy(wagon, work / "build" / "TwoAxleWagon.fmu")
    monkeypatch.chdir(work)
    lines = [ln.strip() for ln in (EXAMPLE / "README.md").read_text().splitlines()
             if re.match(r"trainbridge (run|compare|study) ", ln.strip())]
    assert [shlex.split(ln)[1] for ln in lines] == ["run", "compare", "study"]
    for ln in lines:
        assert main(shlex.split(ln)[1:]) == 0, ln
    summary = json.loads((work / "results/passage/summary.json").read_text())
    assert summary["status"] == "complete" and summary["method"] == "iterative"
    report = json.loads((work / "results/compare/comparison.json").read_text())
    assert report["reference"] == "iterative" and "coupled" not in report["methods"] and "black box" in report["note"]
    rows = list(csv.DictReader(open(work / "results/study/impact_factors.csv")))
    assert {r["train"] for r in rows} == {"wagons", "locomotive"}
    assert {r["model"] for r in rows if r["train"] == "wagons"} == {"own_vehicles"}
    assert "TwoAxleWagon.fmu, 2 axles" in (work / "results/study/report.html").read_text()


def _passage(tmp_path: Path, vehicle: str, method: str, name: str) -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(f'name = "{name}"\n{BRIDGE}\n[train]\nspeed_kmh = 120.0\nvehicles = [{vehicle}]\n\n'
                    f'[solver]\nmethod = "{method}"\ndt = 0.004\n')
    return path


def test_an_fmu_equal_to_a_built_in_vehicle_gives_its_forces_and_impact_factors(wagon, tmp_path):
    built_in = _toml_table({"model": "sprung_2axle", **CAR})
    own = _toml_table({"fmu": str(wagon), "parameters": equivalent_wagon(CAR)})
    ref = simulate(sc.load(_passage(tmp_path, built_in, "coupled", "built_in")))
    out = simulate(sc.load(_passage(tmp_path, own, "iterative", "own")))
    static = (CAR["m_v"] + 2 * CAR["m_f"] + 4 * CAR["m_w"]) / 2 * G  # N per axle of the 2-axle model
    assert out.contact.shape == ref.contact.shape
    assert np.abs(out.contact - ref.contact).max() / static < 1e-6
    assert np.abs(ref.contact - static).max() / static > 1e-3  # the forces do vary: the check is not of constants
    # trainbridge compare: with compare_with, the coupled solver runs the built-in equivalent as the reference
    paired = _toml_table({"fmu": str(wagon), "parameters": equivalent_wagon(CAR), "compare_with": {"model": "sprung_2axle", **CAR}})
    assert main(["compare", str(_passage(tmp_path, paired, "iterative", "paired")), "--out", str(tmp_path / "c")]) == 0
    report = json.loads((tmp_path / "c" / "comparison.json").read_text())
    assert report["reference"] == "coupled" and "compare_with" in report["note"]
    assert report["methods"]["iterative"]["max_rel_diff"]["contact_force"] < 1e-6  # of the coupled range

    study = tmp_path / "study.toml"
    study.write_text(f'name = "equal"\n{BRIDGE}\n[solver]\ndt = 0.004\n[study]\nstatic_step = 0.1\n'
                     f'[trains.own]\nvehicles = [{own}]\n[trains.built_in]\nvehicles = [{built_in}]\n'
                     '[[study.groups]]\nname = "own"\ntrains = ["own"]\nspeeds_kmh = [90.0, 150.0]\n'
                     '[[study.groups]]\nname = "built_in"\ntrains = ["built_in"]\nspeeds_kmh = [90.0, 150.0]\n')
    assert main(["study", str(study), "--out", str(tmp_path / "s")]) == 0
    rows = list(csv.DictReader(open(tmp_path / "s" / "impact_factors.csv")))
    by = {(r["train"], r["method"], r["speed_kmh"], r["response"]): r for r in rows}
    pairs = [(by[k], by[("built_in", "coupled", *k[2:])]) for k in by if k[0] == "own"]
    assert len(pairs) >= 4 and {k[1] for k in by if k[0] == "own"} == {"iterative"}
    for a, b in pairs:
        assert float(a["R_s"]) == pytest.approx(float(b["R_s"]), rel=1e-9)  # R_s from the FMU's loads
        assert abs(float(a["I"]) - float(b["I"])) < 1e-6


def test_the_static_loads_come_from_the_fmu(wagon, tmp_path, capsys):
    """A stated load that disagrees is refused with both numbers; without one, R_s follows the FMU's load."""
    loaded = (40.0e3 / 2 + 1.3e3) * G  # N, the wagon's defaults
    bad = _passage(tmp_path, _toml_table({"fmu": str(wagon), "static_loads": [loaded, 0.9 * loaded]}), "iterative", "bad")
    assert main(["run", str(bad), "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err
    assert "F[2]" in err and f"{loaded:.9g} N in the FMU" in err and f"{0.9 * loaded:.9g} N as" in err
    assert not (tmp_path / "bad").exists()

    heavy = {"body_mass": 80.0e3}
    study = tmp_path / "loads.toml"
    study.write_text(f'name = "loads"\n{BRIDGE}\n[solver]\ndt = 0.004\n[study]\nstatic_step = 0.1\n'
                     f'[trains.light]\nvehicles = [{_toml_table({"fmu": str(wagon)})}]\n'
                     f'[trains.heavy]\nvehicles = [{_toml_table({"fmu": str(wagon), "parameters": heavy})}]\n'
                     '[[study.groups]]\nname = "g"\ntrains = ["light", "heavy"]\nspeeds_kmh = [0.0]\n')
    assert main(["study", str(study), "--out", str(tmp_path / "s")]) == 0
    rows = {(r["train"], r["response"]): float(r["R_s"]) for r in csv.DictReader(open(tmp_path / "s" / "impact_factors.csv"))}
    ratio = (80.0e3 / 2 + 1.3e3) / (40.0e3 / 2 + 1.3e3)  # the axle loads' ratio: a static response is linear in them
    for (train, response), value in rows.items():
        if train == "heavy":
            assert value == pytest.approx(ratio * rows[("light", response)], rel=1e-9)


def test_the_coupled_solver_refuses_a_vehicle_fmu_with_the_reason(wagon, tmp_path, capsys):
    path = _passage(tmp_path, _toml_table({"fmu": str(wagon)}), "coupled", "coupled")
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "black box" in capsys.readouterr().err


def test_a_stated_axle_count_that_disagrees_is_refused(wagon, tmp_path, capsys):
    path = _passage(tmp_path, _toml_table({"fmu": str(wagon), "n_axles": 4}), "iterative", "axles")
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "2 axles in the FMU" in err and "4 axles as train.vehicles[0].n_axles" in err


BAD_SOURCES = sorted(p.name for p in BAD.glob("*.py"))


@pytest.mark.parametrize("source", BAD_SOURCES)
def test_a_bad_vehicle_fmu_is_refused_naming_the_fmu_and_the_variable(source, tmp_path, capsys):
    text = (BAD / source).read_text()
    expect = re.search(r"expect: *([^\s\"]+)", text.splitlines()[0]).group(1)
    # built by PythonFMU's command (in this process, after FMUs ran, ``import pythonfmu`` may find an
    # FMU's embedded copy, which has no binaries)
    subprocess.run([_tool("pythonfmu"), "build", "-f", str(BAD / source), "-d", str(tmp_path), "--handle-state",
                    "--serialize-state"], check=True, capture_output=True)
    (fmu,) = tmp_path.glob("*.fmu")
    path = _passage(tmp_path, _toml_table({"fmu": str(fmu)}), "iterative", "bad")
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert f"FMU file '{fmu}'" in err and "instance 'vehicle01'" in err and expect in err, err
    assert not (tmp_path / "o").exists()


def test_a_group_without_trains_in_a_scenario_with_its_own_is_refused(wagon, tmp_path, capsys):
    """Left out, a group's trains would be the paper's: not what a scenario with its own trains means."""
    study = tmp_path / "s.toml"
    study.write_text(f'name = "s"\n{BRIDGE}\n[solver]\ndt = 0.004\n[study]\n'
                     f'[trains.mine]\nvehicles = [{_toml_table({"fmu": str(wagon)})}]\n'
                     '[[study.groups]]\nname = "g"\nspeeds_kmh = [80.0]\n')
    assert main(["study", str(study), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "study.groups[0].trains" in err and "mine" in err


def test_an_fmu_that_fails_its_initialisation_is_refused_naming_the_instance(wagon, tmp_path):
    """In a process of its own: a PythonFMU instance that failed with fmi2Fatal stays in the process
    unfreed (FMI allows no further call), which a test process should not carry to its exit."""
    import sys

    path = _passage(tmp_path, _toml_table({"fmu": str(wagon), "parameters": {"body_mass": -5.0}}), "iterative", "neg")
    r = subprocess.run([sys.executable, "-m", "trainbridge.orchestrator.cli", "run", str(path), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    assert "vehicle01" in r.stderr and "initialisation" in r.stderr, r.stderr


RUN_FAULTS = Path(__file__).parent / "data" / "bad" / "vehicle_fmus_run"


@pytest.mark.parametrize("stem", ["huge_force", "far_away"])
def test_a_vehicle_fmu_that_goes_wrong_while_running_fails_the_run_by_name(stem, tmp_path, capsys):
    """Faults that only show while stepping (an absurd force, axles that never reach the deck) fail
    the run (exit 1, a failed summary.json) with a message naming the FMU instance, the variable and
    the step; they are not an internal error, nor a complete passage with no response."""
    from test_vehicle_fmu_example import expected_name

    source = RUN_FAULTS / f"{stem}.py"
    work = tmp_path / "build"
    options = [a for a in readme_build_command()[2:] if a.startswith("--")]
    subprocess.run([_tool("pythonfmu"), "build", "-f", str(source), "-d", str(work), *options], check=True,
                   capture_output=True, timeout=300)
    (fmu,) = work.glob("*.fmu")
    vehicle = _toml_table({"fmu": str(fmu), "parameters": {}})
    out = tmp_path / "out"
    assert main(["run", str(_passage(tmp_path, vehicle, "iterative", stem)), "--out", str(out)]) == 1
    summary = json.loads((out / "summary.json").read_text())
    message = summary["message"]
    assert summary["status"] == "failed"
    name = expected_name(source)
    assert f"fmi2GetReal {name}" in message and "FMU instance '" in message and re.search(r"at step \d+", message)
    assert "internal error" not in message and "internal error" not in capsys.readouterr().err


@pytest.mark.parametrize("stem, how", [("hangs", "no step completed for 5 s"),
                                       ("exits", "exited with code 0 without a result"),
                                       ("crashes", "was killed by signal SIGSEGV")])
def test_a_vehicle_fmu_that_hangs_exits_or_crashes_fails_the_run(stem, how, tmp_path, capsys):
    """A user's FMU runs in a watched child process: a doStep that does not return is stopped by the
    watchdog ([fmus] step_timeout_s), an exit or a crash inside it is a failure, never exit 0; the
    run's folder gets a failed summary.json naming the step and the FMU instance."""
    source = RUN_FAULTS / f"{stem}.py"
    work = tmp_path / "build"
    options = [a for a in readme_build_command()[2:] if a.startswith("--")]
    subprocess.run([_tool("pythonfmu"), "build", "-f", str(source), "-d", str(work), *options], check=True,
                   capture_output=True, timeout=300)
    (fmu,) = work.glob("*.fmu")
    path = _passage(tmp_path, _toml_table({"fmu": str(fmu), "parameters": {}}), "iterative", stem)
    path.write_text(path.read_text() + "\n[fmus]\nstep_timeout_s = 5.0\n")
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed"
    message = summary["message"]
    assert how in message and re.search(r"step \d+ \(t = ", message), message
    assert "FMU instance '" in message, message
    assert "internal error" not in capsys.readouterr().err


def test_a_study_run_whose_fmu_hangs_is_stopped_and_recorded_failed(tmp_path):
    """In a study too: the run is stopped by the watchdog, recorded failed with the reason, and the
    study ends (exit 1) instead of waiting forever."""
    work = tmp_path / "build"
    options = [a for a in readme_build_command()[2:] if a.startswith("--")]
    subprocess.run([_tool("pythonfmu"), "build", "-f", str(RUN_FAULTS / "hangs.py"), "-d", str(work), *options],
                   check=True, capture_output=True, timeout=300)
    (fmu,) = work.glob("*.fmu")
    study = tmp_path / "study.toml"
    study.write_text(f'name = "hang"\n{BRIDGE}\n[solver]\ndt = 0.004\n[fmus]\nstep_timeout_s = 3.0\n'
                     f'[study]\nstatic_step = 0.1\n[trains.own]\nvehicles = [{_toml_table({"fmu": str(fmu)})}]\n'
                     '[[study.groups]]\nname = "g"\ntrains = ["own"]\nspeeds_kmh = [120.0]\n')
    assert main(["study", str(study), "--out", str(tmp_path / "s"), "--workers", "1"]) == 1
    (failed,) = (tmp_path / "s" / "runs").glob("*.failed.json")
    assert "no step completed for 3 s" in json.loads(failed.read_text())["message"]
