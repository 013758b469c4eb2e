"""A study on a Dask cluster whose worker is killed mid-run: the run is computed again elsewhere and
every run is stored once; with no retries allowed the scheduler gives up on it (``KilledWorker``),
the study records it as failed (with any run that worker held), and a resumed study computes
those runs alone."""
from __future__ import annotations

import csv
import json
import os
import signal
import threading
import time
from collections import Counter
from pathlib import Path

import pytest

from trainbridge.orchestrator.study import execute, expand, resolve_study, run_one
from trainbridge.orchestrator.study_rows import rows_of, write_csv

distributed = pytest.importorskip("dask.distributed")
dask = pytest.importorskip("dask")

SMALL = str(Path(__file__).parent / "data" / "small_study.toml")
STARTS = "TRAINBRIDGE_TEST_DASK_STARTS"  # the folder where each start of a run leaves a file


def marked_run(scenario: dict, spec: dict, fmu_dir: str | None) -> dict:
    """A study task that records each start (``<run id>.<pid>``); the first run to start anywhere
    also writes ``victim`` (its run id and process id) and waits to be killed (at most 30 s)."""
    starts = Path(os.environ[STARTS])
    (starts / f"{spec['run_id']}.{os.getpid()}").touch()
    try:  # the first start anywhere claims the part of the victim (the claim is never removed)
        os.close(os.open(starts / "victim.claim", os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        return run_one(scenario, spec, fmu_dir)
    (starts / "victim.tmp").write_text(json.dumps({"run_id": spec["run_id"], "pid": os.getpid()}))
    os.replace(starts / "victim.tmp", starts / "victim")
    time.sleep(30.0)
    return run_one(scenario, spec, fmu_dir)


def kill_the_victim(starts: Path, timeout: float = 20.0) -> dict:
    """Wait for the run that waits to be killed; SIGKILL its worker process; its run id and pid."""
    t0 = time.monotonic()
    while not (starts / "victim").exists():
        assert time.monotonic() - t0 < timeout, "no run started on the cluster"
        time.sleep(0.05)
    victim = json.loads((starts / "victim").read_text())
    os.kill(victim["pid"], signal.SIGKILL)
    return victim


def study_with_a_kill(tmp_path: Path, cluster) -> tuple[dict, list, list, dict]:
    """Run the small study on ``cluster`` with :func:`marked_run`, killing the first worker to start
    a run; (scenario, runs, (results, failures), victim)."""
    sc = resolve_study(SMALL)
    runs = expand(sc)
    outcome: list = []
    study = threading.Thread(target=lambda: outcome.append(
        execute(sc, runs, tmp_path / "out", scheduler=cluster.scheduler_address, task=marked_run)))
    study.start()
    try:
        victim = kill_the_victim(tmp_path / "starts")
    finally:
        study.join(timeout=60.0)
    assert not study.is_alive() and outcome, "the study did not finish"
    return sc, runs, outcome[0], victim


@pytest.fixture
def starts(tmp_path, monkeypatch):
    folder = tmp_path / "starts"
    folder.mkdir()
    monkeypatch.setenv(STARTS, str(folder))  # the cluster's worker processes inherit it
    return folder


def local_cluster(**config):
    """Two single-thread worker processes (the scheduler may give each more than one run at a time)."""
    with dask.config.set({"distributed.comm.timeouts.connect": "5s", **config}):
        return distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)


def started(starts: Path, run_id: str) -> set[int]:
    """Process ids in which a run started."""
    return {int(p.suffix[1:]) for p in starts.glob(f"{run_id}.*")}


def test_a_killed_worker_costs_its_run_one_more_start_and_every_run_is_stored_once(tmp_path, starts):
    cluster = local_cluster()
    try:
        sc, runs, (results, failures), victim = study_with_a_kill(tmp_path, cluster)
    finally:
        cluster.close()
    ids = [r["run_id"] for r in runs]
    assert failures == []
    assert [r["run_id"] for r in results] == ids  # every run, once, in run order
    stored = sorted(p.name for p in (tmp_path / "out" / "runs").iterdir())
    assert stored == sorted(f"{i}.json" for i in ids)
    # and impact_factors.csv holds every run once: each run id with one row per response, no more
    rows = rows_of(results)
    write_csv(rows, tmp_path / "out" / "impact_factors.csv")
    with open(tmp_path / "out" / "impact_factors.csv", newline="") as f:
        per_run = Counter(r["run_id"] for r in csv.DictReader(f))
    assert set(per_run) == set(ids)
    assert all(per_run[r["run_id"]] == len(r["results"]) for r in results)
    # the killed run started again in another process, and its result is the run's own
    pids = started(starts, victim["run_id"])
    assert victim["pid"] in pids and len(pids) >= 2
    spec = next(r for r in runs if r["run_id"] == victim["run_id"])
    again = next(r for r in results if r["run_id"] == victim["run_id"])
    assert again["results"] == run_one(sc, spec)["results"]


def test_with_no_retry_the_killed_worker_fails_its_runs_and_a_resumed_study_computes_them(tmp_path, starts):
    cluster = local_cluster(**{"distributed.scheduler.allowed-failures": 0})
    try:
        sc, runs, (results, failures), victim = study_with_a_kill(tmp_path, cluster)
        # the killed run failed, and with it any run the scheduler had handed to that worker
        # (held there, not yet started): every failure a KilledWorker, every other run stored
        failed = [f["run_id"] for f in failures]
        assert victim["run_id"] in failed and len(failed) <= len(runs) // 2
        for f in failures:
            assert "KilledWorker" in f["message"], f["message"]
        for rid in set(failed) - {victim["run_id"]}:
            assert not started(starts, rid)
        assert sorted(failed + [r["run_id"] for r in results]) == sorted(r["run_id"] for r in runs)
        store = tmp_path / "out" / "runs"
        assert all((store / f"{rid}.failed.json").is_file() for rid in failed)
        before = {p.name: p.stat().st_mtime_ns for p in store.glob("*.json") if not p.name.endswith(".failed.json")}
        # resumed: only the failed run is computed, the others are read back untouched
        results, failures = execute(sc, runs, tmp_path / "out", scheduler=cluster.scheduler_address, task=marked_run)
    finally:
        cluster.close()
    assert failures == [] and [r["run_id"] for r in results] == [r["run_id"] for r in runs]
    assert not any((store / f"{rid}.failed.json").exists() for rid in failed)
    after = {p.name: p.stat().st_mtime_ns for p in store.glob("*.json")}
    assert {k: after[k] for k in before} == before and set(after) == set(before) | {f"{rid}.json" for rid in failed}
    assert len(started(starts, victim["run_id"])) == 2  # killed once, then resumed
