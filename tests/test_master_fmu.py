"""The iterative FMI master (real FMUs) against the coupled solver, and strong coupling."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from trainbridge.orchestrator import scenario as sc
from trainbridge.orchestrator.cosim import run_cosimulation
from trainbridge.orchestrator.run import simulate

DATA = Path(__file__).parent / "data" / "master"
pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def fmu_dir(fmu_cache):
    return fmu_cache  # the FMU builds shared by the test run (tests/conftest.py)


def rel_diff(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


def check_same(s, fmu_dir, tol=1e-6):
    ref = simulate(s, "coupled")
    it = run_cosimulation(s, "iterative", fmu_dir=fmu_dir)
    coupling = it.coupling.as_dict()
    assert rel_diff(it.contact, ref.contact) < tol
    for j, key in enumerate(ref.response_keys):
        assert rel_diff(it.responses[:, j], ref.responses[:, j]) < tol, key
    assert coupling["nonconverged_steps"] == 0
    assert it.separation == ref.separation
    return coupling


@pytest.mark.parametrize("name", ["sprung", "heavy_mass", "locomotive_beam"])
def test_iterative_reproduces_coupled(name, fmu_dir):
    s = sc.load(DATA / f"{name}.toml").with_solver(acceleration="iqn-ils")
    check_same(s, fmu_dir)


def test_paper_train_on_paper_bridge(fmu_dir):
    s = sc.load("paper").with_train(speed_kmh=200.0)  # the shortest passage of the study
    s = s.with_solver(tolerance=1e-10, max_iterations=100)
    c = check_same(s, fmu_dir)
    assert c["iterations_mean"] < 10


def test_heavy_wheel_mass_converges_without_acceleration(fmu_dir):
    """A 40 t moving mass on a light beam: with the wheelsets' mass on the bridge's side
    (interface version 2) no inertia crosses the interface, so even plain fixed-point iteration
    converges, in one iteration (a moving mass puts a constant force on its wheelset)."""
    s = sc.load(DATA / "heavy_mass.toml")
    for acc in ("none", "aitken", "iqn-ils"):
        c = check_same(s.with_solver(acceleration=acc, max_iterations=30), fmu_dir)
        assert c["iterations_max"] <= 2


def test_jacobi_reaches_the_same_fixed_point(fmu_dir):
    s = sc.load(DATA / "sprung.toml").with_solver(scheme="jacobi", acceleration="iqn-ils", tolerance=1e-9)
    check_same(s, fmu_dir)


def test_nonconvergence_policy_accept_records_steps(fmu_dir):
    s = sc.load(DATA / "sprung.toml").with_solver(acceleration="constant", relaxation=0.3, max_iterations=2,
                                                  on_nonconvergence="accept")
    coupling = run_cosimulation(s, "iterative", fmu_dir=fmu_dir).coupling.as_dict()
    assert coupling["nonconverged_steps"] > 0
    assert coupling["iterations_max"] == 2


def test_run_and_compare_commands(tmp_path, monkeypatch, fmu_dir):
    from trainbridge.orchestrator import compare
    from trainbridge.orchestrator.cli import main

    drawn = []
    encode = compare.png_bytes
    monkeypatch.setattr(compare, "png_bytes", lambda fig, dpi=120: drawn.append(fig) or encode(fig, dpi))

    monkeypatch.setenv("TRAINBRIDGE_FMU_CACHE", str(fmu_dir))
    out = tmp_path / "it"
    assert main(["run", str(DATA / "sprung.toml"), "--method", "iterative", "--out", str(out)]) == 0
    import json

    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "complete" and summary["coupling"]["iterations_mean"] >= 1
    timing = summary["timing"]  # the time loop apart from the set-up, so that methods compare per step
    assert timing["steps"] == summary["steps"] == len(np.loadtxt(out / "history.csv", delimiter=",", skiprows=1)) - 1
    assert 0 < timing["stepping_s"] == summary["wall_time_s"] and timing["setup_s"] > 0
    assert timing["stepping_us_per_step"] == pytest.approx(1e6 * timing["stepping_s"] / timing["steps"])
    assert 0 < timing["stepping_cpu_s"]
    header = (out / "history.csv").read_text().split("\n", 1)[0]
    assert header.endswith("iterations")
    assert main(["compare", str(DATA / "sprung.toml"), "--out", str(tmp_path / "cmp")]) == 0
    rep = json.loads((tmp_path / "cmp" / "comparison.json").read_text())
    assert rep["methods"]["iterative"]["max_rel_diff"]["contact_force"] < 1e-6
    assert (tmp_path / "cmp" / "comparison.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "cmp" / "comparison.md").is_file()
    # one figure: each method's history and its difference from coupled, checked against the
    # history CSVs in tests/test_compare.py
    (fig,) = drawn
    assert len(fig.axes) == 6 and fig.axes[0].get_ylabel() == "deflection:mid (mm)"


def test_spare_contact_slots_carry_nothing(fmu_dir):
    s = sc.load(DATA / "sprung.toml")
    s = replace(s, fmus=replace(s.fmus, slots=3))  # a bridge FMU with more slots than the train has axles
    check_same(s, fmu_dir)


def test_saved_states_do_not_accumulate(fmu_dir):
    """The master saves every FMU's state once per step. PythonFMU makes a new state object on
    every fmi2GetFMUstate, even when asked to update one in place, so the master frees the old
    one first: the memory the FMUs' Python objects hold must not grow with the steps."""
    import gc
    import tracemalloc

    s = sc.load(DATA / "sprung.toml")
    run_cosimulation(s, "iterative", fmu_dir=fmu_dir)  # builds and loads the FMUs once
    grown = []
    for tail in (0.0, 1.0):  # 0.93 s of passage, then 1 s more: about 1000 more steps
        run = s.with_solver(tail=tail)
        gc.collect()
        tracemalloc.start()
        base = tracemalloc.get_traced_memory()[0]
        h = run_cosimulation(run, "iterative", fmu_dir=fmu_dir)
        gc.collect()
        grown.append((tracemalloc.get_traced_memory()[0] - base, h.n_steps))
        tracemalloc.stop()
    (m0, n0), (m1, n1) = grown
    assert n1 > n0 + 900
    assert (m1 - m0) / (n1 - n0) < 200  # bytes per step (a leaked state is several kB)
