"""The impact-factor study (section 5 of the paper): a grid of runs, in parallel, resumable.

A study scenario is a base scenario plus a ``[study]`` table of groups; each group is the
Cartesian product of speeds, damping cases, trains, models and methods. Identical runs shared by
several groups are computed once. Every finished run is stored at once as
``runs/<run_id>.json`` (atomic rename), so an interrupted study resumes where it stopped and its
final files are the same as those of an uninterrupted one.
"""
from __future__ import annotations

import copy
import functools
import hashlib
import json
import logging
import os
import sys
import time
from collections.abc import Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

from .errors import RunFailed, classify
from .io import atomic_write_text
from .errors import ScenarioError
from .scenario import load

log = logging.getLogger(__name__)

CSV_COLUMNS = ("run_id", "groups", "speed_kmh", "damping_case", "train", "model", "method", "dt_s", "response",
               "quantity", "location", "unit", "R_d", "R_s", "I", "separation", "wall_time_s")


# ----------------------------------------------------------------------------- runs
def expand(scenario: dict, quick: bool = False) -> list[dict]:
    """The distinct runs of a study, in a stable order (group order, then the grid order)."""
    study = scenario["study"]
    runs: dict[str, dict] = {}
    for g in study["groups"]:
        speeds = g["speeds_kmh"]
        if quick:
            q = set(study["quick_speeds_kmh"])
            speeds = sorted(q | ({0.0} if 0.0 in speeds else set()))
        for case in g["damping_cases"]:
            for train in g["trains"]:
                for model in g["models"]:
                    for method in g["methods"]:
                        for v in speeds:
                            spec = {"speed_kmh": float(v), "damping_case": case, "train": train, "model": model,
                                    "method": method, "dt_s": study["dt"] or scenario["solver"]["dt"]}
                            rid = run_id(scenario, spec)
                            if rid in runs:
                                runs[rid]["groups"].append(g["name"])
                            else:
                                runs[rid] = {"run_id": rid, "groups": [g["name"]], **spec}
    return list(runs.values())


def run_id(scenario: dict, spec: dict) -> str:
    """Content hash of everything that determines a run's numbers."""
    base = {k: scenario[k] for k in ("gravity", "bridge", "track", "solver")}
    base["train"] = {k: v for k, v in scenario.get("train", {}).items() if k not in ("speed_kmh", "preset", "model", "damping_case")}
    blob = json.dumps({"base": base, "spec": spec, "static_step": scenario["study"]["static_step"]}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def run_scenario_of(scenario: dict, spec: dict) -> dict:
    """The resolved scenario of one study run."""
    s = copy.deepcopy(scenario)
    s.pop("study", None)
    s["bridge"]["damping"] = {"damping_case": spec["damping_case"]} if s["bridge"]["preset"] == "paper" else s["bridge"]["damping"]
    t = s.setdefault("train", {"start_x": 0.0})
    t.pop("vehicles", None)
    t.update(speed_kmh=spec["speed_kmh"], damping_case=spec["damping_case"], preset=spec["train"], model=spec["model"])
    t.setdefault("start_x", 0.0)
    s["solver"]["method"] = spec["method"]
    s["solver"]["dt"] = spec["dt_s"]
    s["output"]["plot"] = False
    return s


def _static_key(scenario: dict, spec: dict) -> str:
    """What the static part of a run depends on (everything but the speed and the method)."""
    return json.dumps([scenario["bridge"], scenario["gravity"], spec["train"], spec["model"], spec["damping_case"],
                       scenario["output"], scenario["study"]["static_step"]], sort_keys=True)


@functools.lru_cache(maxsize=1)  # a worker runs many speeds of one configuration in a row
def _static_of(key: str, scenario_json: str, spec_json: str):
    """Linear bridge, responses and static envelope of a configuration (identical for every speed)."""
    from .factory import make_bridge, make_train, monitored_responses
    from trainbridge.models.impact import static_envelope

    scenario, spec = json.loads(scenario_json), json.loads(spec_json)
    s = run_scenario_of(scenario, {**spec, "speed_kmh": 100.0})
    bridge, _ = make_bridge(s)
    responses = monitored_responses(s, bridge)
    env = static_envelope(bridge, make_train(s), responses, ds=scenario["study"]["static_step"])
    return bridge, responses, env


def _static(scenario: dict, spec: dict):
    return _static_of(_static_key(scenario, spec), json.dumps(scenario, sort_keys=True), json.dumps(spec, sort_keys=True))


def run_one(scenario: dict, spec: dict, fmu_dir: str | None = None) -> dict:
    """Compute one study run (in a worker process): impact factors of every monitored response."""
    from trainbridge.models.impact import impact_factors
    from .run import simulate

    bridge, responses, env = _static(scenario, spec)
    t0 = time.perf_counter()
    rows = {}
    separation = False
    if spec["speed_kmh"] == 0.0:
        # zero speed: the passage is quasi-static, R_d = R_s and I = 0 by definition
        for j, key in enumerate(env.keys):
            rows[key] = {"R_s": float(env.magnitude[j]), "R_d": float(env.magnitude[j]), "I": 0.0}
    else:
        run = run_scenario_of(scenario, spec)
        history = simulate(run, bridge=bridge if run["solver"]["method"] == "coupled" else None,
                           fmu_dir=Path(fmu_dir) if fmu_dir else None)
        rows = impact_factors(env, history.responses, list(history.response_keys))
        separation = bool(history.separation.occurred)
    units = {r.key: r.unit for r in responses}
    return {**spec, "results": rows, "units": units, "separation": separation,
            "wall_time_s": time.perf_counter() - t0}


# ----------------------------------------------------------------------------- executors
class _Local:
    """Processes on this machine (not threads: FMUs and numpy loops share one GIL)."""

    def __init__(self, workers: int):
        import multiprocessing as mp

        from .workers import one_blas_thread

        # one BLAS thread per worker, set in the worker before numpy loads: no oversubscription,
        # bitwise-reproducible results, and the parent's environment untouched
        self.pool = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                        initializer=one_blas_thread)

    def submit(self, fn, *args):
        return self.pool.submit(fn, *args)

    def wait(self, futures):
        done, _ = wait(futures, return_when=FIRST_COMPLETED)
        return done

    def close(self):
        self.pool.shutdown(cancel_futures=True)


class _Dask:
    """Runs on an existing Dask distributed cluster (``--scheduler ADDRESS``)."""

    def __init__(self, address: str):
        try:
            from dask.distributed import Client
        except ImportError:
            raise ScenarioError("--scheduler", address, "dask[distributed] installed (pip install 'trainbridge[dask]')") from None
        try:
            self.client = Client(address, timeout="10s")
        except Exception as exc:
            raise ScenarioError("--scheduler", address, f"a reachable Dask scheduler ({exc})") from None

    def submit(self, fn, *args):
        return self.client.submit(fn, *args, pure=False)

    def wait(self, futures):
        from dask.distributed import wait as dwait

        return dwait(list(futures), return_when="FIRST_COMPLETED").done

    def close(self):
        self.client.close()


class Progress:
    """Runs done, failed and ETA on stderr (one updating line on a terminal, log lines otherwise)."""

    def __init__(self, total: int, skipped: int):
        self.total, self.done, self.failed, self.t0 = total, skipped, 0, time.perf_counter()
        self.start_done = skipped
        self.tty = sys.stderr.isatty()
        self.last = 0.0

    def update(self, ok: bool) -> None:
        self.done += ok
        self.failed += not ok
        now = time.perf_counter()
        new = self.done - self.start_done + self.failed
        rate = new / max(now - self.t0, 1e-9)
        left = self.total - self.done - self.failed
        eta = left / rate if rate > 0 else float("inf")
        msg = f"study: {self.done}/{self.total} runs done, {self.failed} failed, ETA {_hms(eta)}"
        if self.tty:
            sys.stderr.write("\r" + msg + " " * 8)
            sys.stderr.flush()
        elif now - self.last > 10 or left == 0:
            sys.stderr.write(msg + "\n")
            self.last = now

    def close(self) -> None:
        if self.tty:
            sys.stderr.write("\n")


def _hms(s: float) -> str:
    if s == float("inf"):
        return "--"
    s = int(s)
    return f"{s // 3600}h{s % 3600 // 60:02d}m{s % 60:02d}s" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


def execute(scenario: dict, runs: list[dict], out: Path, workers: int | None = None, scheduler: str | None = None,
            fmu_dir: Path | None = None) -> tuple[list[dict], list[dict]]:
    """Compute the runs not yet stored under ``out/runs``; returns (results, failures) in run order."""
    store = out / "runs"
    store.mkdir(parents=True, exist_ok=True)
    todo = [r for r in runs if not (store / f"{r['run_id']}.json").is_file()]
    log.info("study: %d runs, %d already done, %d to compute", len(runs), len(runs) - len(todo), len(todo))
    progress = Progress(len(runs), len(runs) - len(todo))
    failures: dict[str, dict] = {}
    if todo:
        ex = _Dask(scheduler) if scheduler else _Local(workers or os.cpu_count() or 1)
        try:
            # longest runs (low speeds) first so that the tail of the study stays short
            order = sorted(todo, key=lambda r: -1.0 / max(r["speed_kmh"], 1.0))
            cache = str(fmu_dir) if fmu_dir else None
            pending = {ex.submit(run_one, scenario, spec, cache): spec for spec in order}
            while pending:
                for fut in ex.wait(pending.keys()):
                    spec = pending.pop(fut)
                    try:
                        res = fut.result()
                    except Exception as exc:  # a failed run is recorded; the study goes on
                        _, msg = classify(exc)
                        failures[spec["run_id"]] = {**spec, "message": msg}
                        atomic_write_text(store / f"{spec['run_id']}.failed.json", json.dumps(failures[spec["run_id"]]))
                        log.warning("run %s (%s km/h, case %s, %s, %s) failed: %s", spec["run_id"], spec["speed_kmh"],
                                    spec["damping_case"], spec["train"], spec["model"], msg)
                        progress.update(False)
                        continue
                    res["groups"] = spec["groups"]
                    atomic_write_text(store / f"{spec['run_id']}.json", json.dumps(res, sort_keys=True))
                    stale = store / f"{spec['run_id']}.failed.json"
                    if stale.exists():
                        stale.unlink()
                    progress.update(True)
        finally:
            ex.close()
            progress.close()
    results = []
    for r in runs:
        p = store / f"{r['run_id']}.json"
        if p.is_file():
            res = json.loads(p.read_text())
            res["groups"] = r["groups"]
            results.append(res)
    return results, [failures[r["run_id"]] for r in runs if r["run_id"] in failures]


def rows_of(results: Iterable[dict]) -> list[dict]:
    """Long-format rows (one per run and response) of :data:`CSV_COLUMNS`."""
    rows = []
    for res in results:
        for key, v in res["results"].items():
            q, loc = key.split(":", 1)
            rows.append({
                "run_id": res["run_id"], "groups": ";".join(res["groups"]), "speed_kmh": res["speed_kmh"],
                "damping_case": res["damping_case"], "train": res["train"], "model": res["model"],
                "method": res["method"], "dt_s": res["dt_s"], "response": key, "quantity": q, "location": loc,
                "unit": res["units"][key], "R_d": v["R_d"], "R_s": v["R_s"], "I": v["I"],
                "separation": res["separation"], "wall_time_s": res["wall_time_s"],
            })
    return rows


def write_csv(rows: list[dict], path: Path) -> None:
    """``impact_factors.csv`` (wall times are left out: they differ between runs of the same study)."""
    cols = [c for c in CSV_COLUMNS if c != "wall_time_s"]
    lines = [",".join(cols)]
    for r in rows:
        lines.append(",".join(repr(r[c]) if isinstance(r[c], float) else str(r[c]) for c in cols))
    atomic_write_text(path, "\n".join(lines) + "\n")


def resolve_study(source: str) -> dict:
    """Load a study scenario; the name ``paper`` means the shipped ``paper_study``."""
    if source == "paper" and not Path(source).exists():
        source = "paper_study"
    scenario = load(source)
    if "study" not in scenario:
        raise ScenarioError("study", "<missing>", "a [study] table with [[study.groups]]")
    return scenario


def run_study(source: str, out: Path, *, quick: bool = False, workers: int | None = None, scheduler: str | None = None,
              fmu_dir: Path | None = None) -> int:
    """``trainbridge study``: compute (or resume) the study and write its tables, figures and report.

    ``fmu_dir`` is the FMU build cache of co-simulation runs.
    """
    from .report import write_report

    if workers is not None and not (1 <= workers <= 256):
        raise ScenarioError("--workers", workers, "an integer in [1, 256]")
    scenario = resolve_study(source)
    out = Path(out)
    runs = expand(scenario, quick=quick)
    t0 = time.perf_counter()
    results, failures = execute(scenario, runs, out, workers=workers, scheduler=scheduler, fmu_dir=fmu_dir)
    rows = rows_of(results)
    write_csv(rows, out / "impact_factors.csv")
    write_report(rows, out, scenario=scenario, quick=quick, failures=failures, wall_time_s=time.perf_counter() - t0)
    sys.stdout.write(f"study: {len(results)}/{len(runs)} runs; wrote {out}/impact_factors.csv and {out}/report.html\n")
    if failures:
        raise RunFailed(f"{len(failures)} of {len(runs)} runs failed (see {out}/runs/*.failed.json); rerun to retry them")
    return 0
