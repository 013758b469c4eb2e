"""Generic FMI masters (libcosimpy, FMPy) run the exported system without iteration, stably, for
vehicles with wheelset mass (interface version 2), and so does our explicit method."""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from trainbridge.fmus.build import build_system
from trainbridge.fmus.response_outputs import response_output_name
from trainbridge.orchestrator import scenario as sc
from trainbridge.orchestrator.fmu_system import scenario_system
from trainbridge.orchestrator.run import simulate

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "benchmarks" / "data"
pytestmark = pytest.mark.integration


def _benchmark():
    """The benchmark's runners and error measures (one implementation for the test and the table)."""
    spec = importlib.util.spec_from_file_location("generic_masters", ROOT / "benchmarks" / "generic_masters.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def bench():
    if not (ROOT / "benchmarks" / "generic_masters.py").is_file():
        pytest.skip("not run from a source checkout")
    return _benchmark()


@pytest.fixture(scope="module")
def exported(fmu_cache):
    """``exported(case)``: the coupled solution of a benchmark case (dt = 5 ms) and its system's SSP,
    built once per case, for both masters, into the FMU builds shared by the test run
    (tests/conftest.py)."""
    done = {}

    def of(case: str):
        if case not in done:
            s = sc.load(DATA / f"{case}.toml").with_solver(dt=0.005)
            out = fmu_cache / f"generic_{case}"
            out.mkdir(exist_ok=True)
            done[case] = simulate(s, "coupled"), build_system(scenario_system(s), out)
        return done[case]

    return of


@pytest.mark.parametrize("case", ["loco_beam25", "moving_mass20t"])
@pytest.mark.parametrize("tool", ["libcosimpy", "FMPy"])
def test_generic_master_runs_to_the_end(case, tool, bench, exported):
    ref, ssp = exported(case)
    n, na = ref.n_steps, ref.contact.shape[1]
    run = bench.run_libcosim if tool == "libcosimpy" else bench.run_fmpy
    R, F = run(ssp, 0.005, n, response_output_name("deflection", "mid"), na)
    assert len(R) == n and np.all(np.isfinite(R)) and np.all(np.isfinite(F))
    peak, force = bench.errors(R, F, ref)
    # one step of lag: the peak deflection within 3 %, the contact forces within half their range
    # (with the wheelsets' inertia on the vehicle's side these runs grew without bound)
    assert abs(peak) < 0.03 and force < 0.5


def test_explicit_method_completes_and_compare_reports_it(tmp_path, monkeypatch, fmu_cache):
    """The locomotive with two carriages (heavy wheelsets): `run --method explicit` completes,
    and `compare` reports the explicit master's error against the coupled solver."""
    from trainbridge.orchestrator.cli import main

    monkeypatch.setenv("TRAINBRIDGE_FMU_CACHE", str(fmu_cache))
    s = sc.load(DATA / "loco2_beam25.toml")
    path = tmp_path / "loco2.toml"
    path.write_text((DATA / "loco2_beam25.toml").read_text().replace("dt = 0.001", "dt = 0.005"))
    assert main(["run", str(path), "--method", "explicit", "--out", str(tmp_path / "run")]) == 0
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "complete" and summary["steps"] == simulate(s, "coupled").n_steps // 5 + 1
    assert main(["compare", str(path), "--out", str(tmp_path / "cmp")]) == 0
    rep = json.loads((tmp_path / "cmp" / "comparison.json").read_text())
    # the explicit pass's largest error is at the step where an axle drops off the deck end (the
    # sine stops there): one step late, about 8 % of the peak force; iterated, it is gone
    assert 0 < rep["methods"]["explicit"]["max_rel_diff"]["contact_force"] < 0.1
    assert rep["methods"]["iterative"]["max_rel_diff"]["contact_force"] < 1e-5
