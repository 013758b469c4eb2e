"""The study: impact factors, parallel execution (local processes and Dask), resumption."""
from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from trainbridge.orchestrator.cli import main
from trainbridge.orchestrator.study import expand, resolve_study, run_one

DATA = Path(__file__).parent / "data"
SMALL = str(DATA / "small_study.toml")


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_static_envelope_of_a_moving_force_is_the_closed_form():
    """R_s of a single moving force at midspan of a simple beam: P L / 4 and P L^3 / (48 EI)."""
    from trainbridge.models.bridge.linear import linearise
    from trainbridge.models.bridge.responses import section_responses
    from trainbridge.models.eurocode.impact import impact_factors, static_envelope
    from trainbridge.models.presets.beams import simple_beam
    from trainbridge.models.vehicles.registry import moving_force
    from trainbridge.models.vehicles.trains import train_from_vehicles

    L, E, I, P = 30.0, 3.5e10, 3.0, 2.0e5
    s = simple_beam(L, 12, E, I, 5.0, 1.5e4)
    b = linearise(s, None)
    rs = section_responses(s.section("mid"), ("deflection", "moment"))
    env = static_envelope(b, train_from_vehicles([moving_force(P)]), rs, ds=0.05)
    np.testing.assert_allclose(env.value, [-P * L**3 / (48 * E * I), P * L / 4], rtol=1e-9)
    hist = np.array([[-1.2 * P * L**3 / (48 * E * I), 1.1 * P * L / 4]])
    I_ = impact_factors(env, hist, [r.key for r in rs])
    assert I_["deflection:mid"]["I"] == pytest.approx(0.2) and I_["moment:mid"]["I"] == pytest.approx(0.1)


def test_zero_speed_is_static_and_the_cars_midspan_impact_grows_from_60_to_120_kmh():
    """At rest R_d = R_s (I = 0), the static envelope of the moving runs. Moving, the 10-DOF car's
    mid-span I grows from 60 to 120 km/h (measured: deflection 0.020 -> 0.157, moment 0.035 ->
    0.215): the rail's 11.5 m sine shakes the car at 1.4 Hz, then 2.9 Hz, nearer the beam's
    first mode (about 4.6 Hz). Not a law of speed: in this study the quarter-point moment and
    the moving forces' I fall between the same speeds."""
    sc = resolve_study(SMALL)
    runs = {(r["speed_kmh"], r["model"]): r for r in expand(sc)}
    r0, slow, fast = (run_one(sc, runs[(v, "car_10dof")])["results"] for v in (0.0, 60.0, 120.0))
    assert set(r0) == set(fast) == {"deflection:mid", "moment:mid", "deflection:q", "moment:q"}
    for key, at_rest in r0.items():
        assert at_rest["I"] == 0.0 and at_rest["R_d"] == at_rest["R_s"] == fast[key]["R_s"] > 0, key
        assert fast[key]["R_d"] > fast[key]["R_s"] and slow[key]["R_d"] > slow[key]["R_s"], key
    for key in ("deflection:mid", "moment:mid"):
        assert fast[key]["I"] > 2 * slow[key]["I"] > 0, key


def test_study_writes_outputs_and_resumes_identically(tmp_path, capsys):
    out = tmp_path / "s"
    assert main(["study", SMALL, "--out", str(out), "--workers", "2"]) == 0
    rows = read_csv(out / "impact_factors.csv")
    n_runs = len(expand(resolve_study(SMALL)))
    assert len({r["run_id"] for r in rows}) == n_runs
    assert {"R_d", "R_s", "I", "speed_kmh", "damping_case", "train", "model", "method", "separation"} <= set(rows[0])
    page = (out / "report.html").read_text()
    assert "<h1>Impact study of a cable-stayed bridge under railway traffic: reproduction of Au, Wang &amp; " \
           "Cheung (2001)</h1>" in page
    assert f"<li><b>Scenario:</b> small_study</li><li><b>Runs:</b> {n_runs} with results, 0 failed</li>" in page
    assert "<li>damping: damping cases 2; trains locomotive; models car_10dof, moving_force_4axle; " \
           "methods coupled</li>" in page
    for model in ("car_10dof", "moving_force_4axle"):  # the EN 1991-2 table: each configuration's largest I
        top = max((r for r in rows if r["model"] == model), key=lambda r: float(r["I"]))
        row = f"<tr><td>case 2, locomotive, {model}</td><td>{1 + float(top['I']):.3f} ({top['response']} @ " \
              f"{float(top['speed_kmh']):g})</td>"
        assert row in page, model
    first = (out / "impact_factors.csv").read_bytes()
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "runs").glob("*.json")}
    assert main(["study", SMALL, "--out", str(out)]) == 0  # nothing left to compute
    assert (out / "impact_factors.csv").read_bytes() == first
    assert {p.name: p.stat().st_mtime_ns for p in (out / "runs").glob("*.json")} == stamps


def test_killed_study_resumes_with_identical_results(tmp_path):
    slow = str(DATA / "slow_study.toml")
    ref = tmp_path / "ref"
    assert main(["study", slow, "--out", str(ref), "--workers", "2"]) == 0
    out = tmp_path / "killed"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "trainbridge.orchestrator.cli", "study", slow, "--out", str(out),
                             "--workers", "1"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t0 = time.time()
    while time.time() - t0 < 120:
        done = list((out / "runs").glob("*.json")) if (out / "runs").exists() else []
        if len(done) >= 2:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = [p for p in (out / "runs").glob("*.json") if not p.name.endswith(".failed.json")]
    total = len(expand(resolve_study(slow)))
    assert 2 <= len(done) < total, "the study finished before it could be interrupted"
    before = {p.name: p.stat().st_mtime_ns for p in done}
    assert not list((out / "runs").glob("*.part"))  # no half-written run files
    assert main(["study", slow, "--out", str(out), "--workers", "2"]) == 0
    after = {p.name: p.stat().st_mtime_ns for p in (out / "runs").glob("*.json") if p.name in before}
    assert after == before  # finished runs were not recomputed
    assert (out / "impact_factors.csv").read_bytes() == (ref / "impact_factors.csv").read_bytes()


def test_dask_cluster_gives_the_same_numbers(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    try:
        out = tmp_path / "dask"
        assert main(["study", SMALL, "--out", str(out), "--scheduler", cluster.scheduler_address]) == 0
        local = tmp_path / "local"
        assert main(["study", SMALL, "--out", str(local), "--workers", "1"]) == 0
        assert (out / "impact_factors.csv").read_bytes() == (local / "impact_factors.csv").read_bytes()
    finally:
        cluster.close()


def test_unreachable_scheduler_is_a_clear_error(tmp_path, capsys):
    dask = pytest.importorskip("dask")
    pytest.importorskip("dask.distributed")
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):  # not the users' 10 s
        assert main(["study", SMALL, "--out", str(tmp_path / "x"), "--scheduler", "tcp://127.0.0.1:1"]) == 2
    err = capsys.readouterr().err
    assert "--scheduler" in err and "a reachable Dask scheduler" in err


def test_the_scheduler_connect_timeout_is_dasks_setting_else_ten_seconds():
    dask = pytest.importorskip("dask")
    pytest.importorskip("dask.distributed")
    from trainbridge.orchestrator.executors import scheduler_connect_timeout

    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        assert scheduler_connect_timeout() == "1s"
    with dask.config.set({"distributed.comm.timeouts.connect": "45s"}):
        assert scheduler_connect_timeout() == "45s"
    shipped = dask.config.merge(*dask.config.defaults)["distributed"]["comm"]["timeouts"]["connect"]
    with dask.config.set({"distributed.comm.timeouts.connect": shipped}):
        assert scheduler_connect_timeout() == "10s"


def test_a_study_run_keeping_only_extremes_gives_the_impact_factors_of_every_step():
    from trainbridge.models.eurocode.impact import impact_factors
    from trainbridge.orchestrator.run import simulate
    from trainbridge.orchestrator.study import _static, run_scenario_of

    scenario = resolve_study(SMALL)
    spec = next(s for s in expand(scenario) if s["speed_kmh"] > 0 and s["method"] == "coupled")
    got = run_one(scenario, spec)["results"]
    history = simulate(run_scenario_of(scenario, spec))  # every step kept
    assert len(history.t) > 100
    assert got == impact_factors(_static(scenario, spec)[2], history.responses, list(history.response_keys))


def test_the_static_part_is_built_once_per_configuration_and_the_bridge_once_per_damping_case():
    from trainbridge.orchestrator import study_setup
    from trainbridge.orchestrator.study import _static

    scenario = resolve_study(SMALL)
    runs = [s for s in expand(scenario) if s["speed_kmh"] > 0]
    for kind, registry in study_setup._REGISTRY.items():
        registry.clear()
        study_setup.BUILT[kind] = 0
    by_config = {}
    for spec in runs:
        by_config.setdefault((spec["damping_case"], spec["train"], spec["model"]), []).append(_static(scenario, spec))
    assert study_setup.BUILT[study_setup.STATIC] == len(by_config)
    assert study_setup.BUILT[study_setup.BRIDGE] == len({c[0] for c in by_config})
    for parts in by_config.values():
        # every speed of a configuration shares them (the bridge, responses, envelope and train objects)
        assert all(a is b for p in parts for a, b in zip(p, parts[0]))


def test_a_longer_step_for_the_slow_runs_only_where_the_study_says():
    from trainbridge.orchestrator import scenario as sc
    from trainbridge.orchestrator.errors import ScenarioError

    data = sc.tomllib.loads(Path(SMALL).read_text())
    base = sc.validate(data, DATA)
    assert {r["dt_s"] for r in expand(base)} == {base["solver"]["dt"]}  # absent: one step for all
    data["study"]["low_speed_dt"] = {"up_to_kmh": 60.0, "dt": 0.01}
    s = sc.validate(data, DATA)
    assert {(r["speed_kmh"], r["dt_s"]) for r in expand(s)} == {(0.0, 0.01), (60.0, 0.01), (120.0, base["solver"]["dt"])}
    for bad, key in [(5, "low_speed_dt"), ({"up_to_kmh": -1.0, "dt": 0.01}, "up_to_kmh"),
                     ({"up_to_kmh": 60.0, "dt": 0.0}, "dt"), ({"up_to_kmh": 60.0}, "dt"),
                     ({"up_to_kmh": 60.0, "dt": 0.01, "below": 1}, "below")]:
        data["study"]["low_speed_dt"] = bad
        with pytest.raises(ScenarioError) as err:
            sc.validate(data, DATA)
        assert err.value.path.startswith("study.low_speed_dt") and err.value.path.endswith(key), err.value.path


def test_workers_are_started_with_one_blas_thread_and_the_parent_keeps_its_environment(monkeypatch):
    """A spawned worker imports the parent's main module before its initializer: the BLAS limit
    must already be in the environment it starts with (two workers with a thread per core each
    ran their steps up to 2.5 times slower), and the parent's own environment comes back."""
    import os

    from trainbridge.orchestrator.executors import blas_threads_for_children
    from trainbridge.orchestrator.workers import BLAS_THREAD_VARIABLES

    for v in BLAS_THREAD_VARIABLES:
        monkeypatch.delenv(v, raising=False)
    monkeypatch.setenv("MKL_NUM_THREADS", "3")  # one the user set stays as set
    with blas_threads_for_children():
        assert os.environ["OPENBLAS_NUM_THREADS"] == "1" and os.environ["OMP_NUM_THREADS"] == "1"
        assert os.environ["MKL_NUM_THREADS"] == "3"
    assert "OPENBLAS_NUM_THREADS" not in os.environ and "OMP_NUM_THREADS" not in os.environ
    assert os.environ["MKL_NUM_THREADS"] == "3"
