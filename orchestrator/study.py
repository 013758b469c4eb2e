"""The impact-factor study (section 5 of the paper): a grid of runs, in parallel, resumable.

A study scenario is a base scenario plus a ``[study]`` table of groups; each group is the
Cartesian product of speeds, damping cases, trains, models, methods and contact laws. Identical runs shared by
several groups are computed once. Every finished run is stored at once as
``runs/<run_id>.json`` (atomic rename), so an interrupted study resumes where it stopped and its
final files are the same as those of an uninterrupted one. The run id hashes the run's whole
resolved scenario and the contents of the files it reads, so a changed input is never mistaken
for a finished run. A failed run (even one whose worker process died) never costs another run
its result.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import sys
import time
from collections import Counter
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from .errors import RunFailed, ScenarioError, classify, portable
from .executors import DaskCluster, LocalProcesses, StudyProgress
from .progress import run_work
from .io import atomic_write_text
from .spec import Scenario
from .study_plan import (
    check_trains,
    expand,
    resolve_study,
    run_scenario_of,
)
from .study_rows import rows_of, write_csv
from .study_setup import SetupPlan, install, prepare, static_of
from .study_statistics import write_statistics
from .workers import unpin_malloc

log = logging.getLogger(__name__)

#: ``record_every`` of a study run: its extremes only (a study writes no history).
EXTREMES_ONLY = 2**62



_static = static_of  # the name the tests of run_one's set-up know it by


def run_one(scenario: Scenario | Mapping[str, Any], spec: dict, fmu_dir: str | None = None) -> dict:
    """Compute one study run (in a worker process): impact factors of every monitored response."""
    import numpy as np
    from trainbridge.models.eurocode.impact import impact_factors

    from .factory import RunModels, make_passage
    from .run import solve

    scenario = Scenario.of(scenario)
    bridge, responses, env, train = static_of(scenario, spec)  # built once in the study (.study_setup)
    t0, c0 = time.perf_counter(), time.process_time()
    rows = {}
    separation = False
    landing = float("nan")  # kN s, the largest landing impulse of a run with unilateral contact
    deck_acc = 0.0  # at rest
    if spec["speed_kmh"] == 0.0:
        # zero speed: the passage is quasi-static, R_d = R_s and I = 0 by definition
        for j, key in enumerate(env.keys):
            rows[key] = {"R_s": float(env.magnitude[j]), "R_d": float(env.magnitude[j]), "I": 0.0}
    else:
        run = run_scenario_of(scenario, spec)
        models = RunModels(bridge.structure, train, make_passage(run))  # the configuration's, built once
        # no history is written: keep only the extremes of every step, not the rows
        history = solve(run, run.solver.method, bridge=bridge, models=models,
                        fmu_dir=Path(fmu_dir) if fmu_dir else None, record_every=EXTREMES_ONLY)
        rows = impact_factors(env, np.vstack(history.response_range), list(history.response_keys))
        separation = bool(history.separation.occurred)
        events = history.contact_events
        if events is not None:  # the impulse of the impact (m_w dv), as the run's summary gives it
            landing = events.largest_landing_kns()
        acc = history.deck_acceleration  # the co-simulation's from its contact forces (orchestrator/cosim.py)
        deck_acc = float(acc.peak.max()) if acc is not None else float("nan")
    units = {r.key: r.unit for r in responses}
    return {**spec, "results": rows, "units": units, "separation": separation, "landing_kNs": landing,
            "deck_acc_m_s2": deck_acc,
            "code": code_factors_of(scenario, bridge, spec["speed_kmh"]), "wall_time_s": time.perf_counter() - t0,
            "cpu_time_s": time.process_time() - c0}  # CPU time of this process: the run's speed, whatever the load


def code_factors_of(scenario: Scenario, bridge, speed_kmh: float) -> dict:
    """EN 1991-2 factors of one run: Phi_2, Phi_3 of the determinant length and the Annex C factor
    ``1 + phi' + 0.5 phi''`` of the speed and the bridge's first frequency."""
    from trainbridge.models.bridge.modal_bridge import first_bending_hz
    from trainbridge.models.eurocode import code_factors as cf

    from .factory import bridge_spans

    L = scenario.study.determinant_length_m or cf.determinant_length(bridge_spans(scenario.bridge))
    n0 = first_bending_hz(bridge)
    return {"L_phi_m": L, "n0_hz": n0, "phi2": float(cf.phi2(L)), "phi3": float(cf.phi3(L)),
            "annex_c": float(cf.real_train_factor(speed_kmh / 3.6, L, n0))}


def run_task(task: Callable[[Scenario, dict, str | None], dict], scenario: Scenario, spec: dict,
             fmu_dir: str | None, shared: dict | None = None) -> dict:
    """Worker entry point: ``task(scenario, spec, fmu_dir)``, its failure made safe to send back.

    ``shared`` is the set-up the study's main process sends with the run (:mod:`.study_setup`),
    put in this worker's registry first. An exception that the parent cannot unpickle breaks the
    whole process pool, and with it every other run in flight; so a failure is sent back as
    itself only when it survives pickling, and otherwise as a :class:`RunFailed` with its message.
    """
    try:
        unpin_malloc()  # a Dask worker's allocator (.workers.unpin_malloc)
        if shared:
            install(shared)
        return task(scenario, spec, fmu_dir)
    except Exception as exc:
        raise portable(exc) from None


def setup_task(scenario: Scenario, spec: dict, kinds: tuple[str, ...], shared: dict | None = None) -> dict:
    """Worker entry point of a set-up task (:func:`.study_setup.prepare`; ``shared``: the set-up it
    builds on, the bridge of an envelope), its failure made safe to send back."""
    try:
        unpin_malloc()
        if shared:
            install(shared)
        return prepare(scenario, spec, kinds)
    except Exception as exc:
        raise portable(exc) from None


#: Deaths of its worker process after which a run is recorded failed. The first death is
#: retried in a fresh process: it may have another cause (the out-of-memory killer).
MAX_WORKER_DEATHS = 2

#: Keys every stored run result holds (what :func:`rows_of` reads).
RESULT_KEYS = ("run_id", "speed_kmh", "damping_case", "train", "model", "method", "dt_s", "results", "units",
               "separation", "wall_time_s")


def execute(scenario: Scenario | Mapping[str, Any], runs: list[dict], out: Path, workers: int | None = None,
            scheduler: str | None = None, fmu_dir: Path | None = None,
            task: Callable[[Scenario, dict, str | None], dict] = run_one) -> tuple[list[dict], list[dict]]:
    """Compute the runs not yet stored under ``out/runs``; returns (results, failures) in run order.

    Parameters
    ----------
    scenario : Scenario
        The resolved study scenario (what each worker receives).
    runs : list of dict
        The runs of :func:`expand`.
    out : Path
        The study folder (runs are stored in ``out/runs``).
    workers : int, optional
        Local worker processes (default: one per CPU).
    scheduler : str, optional
        Address of a Dask scheduler, instead of local processes.
    fmu_dir : Path, optional
        The FMU build cache.
    task : callable, optional
        What computes one run in a worker, ``task(scenario, spec, fmu_dir) -> result`` (a
        module-level function: it is sent to the worker by name). :func:`run_one` by default.
    """
    scenario = Scenario.of(scenario)
    store = out / "runs"
    if store.is_symlink() or (store.exists() and not store.is_dir()):
        raise ScenarioError("--out", str(out), f"a study folder whose runs/ is a folder of its own ({store} is "
                                               f"{'a symbolic link' if store.is_symlink() else 'not a folder'}: "
                                               "the runs would be written elsewhere)")
    store.mkdir(parents=True, exist_ok=True)
    done = {r["run_id"]: res for r in runs if (res := _stored(store, r["run_id"])) is not None}
    todo = [r for r in runs if r["run_id"] not in done]
    log.info("study: %d runs, %d already done, %d to compute", len(runs), len(done), len(todo))
    failures: dict[str, dict] = {}
    if todo:
        ex = DaskCluster(scheduler) if scheduler else LocalProcesses(workers or os.cpu_count() or 1)
        # the time left once the first wave of runs (one per worker) has measured the rate
        progress = StudyProgress(len(runs), len(done), warmup=ex.capacity, todo_work=sum(map(run_work, todo)))
        try:
            _compute(ex, task, scenario, todo, store, str(fmu_dir) if fmu_dir else None, done, failures, progress)
        finally:
            ex.close()
            progress.close()
    results = [{**done[r["run_id"]], "groups": r["groups"]} for r in runs if r["run_id"] in done]
    return results, [failures[r["run_id"]] for r in runs if r["run_id"] in failures]


def _compute(ex, task, scenario: Scenario, todo: list[dict], store: Path, fmu_dir: str | None, results: dict,
             failures: dict, progress: StudyProgress) -> None:
    """Run ``todo`` on ``ex``; each outcome goes to ``results`` or ``failures`` (by run id) and to disk.

    At most ``ex.capacity`` tasks are in flight, so a worker that dies takes only its own run
    with it; that run is retried in a fresh worker, up to :data:`MAX_WORKER_DEATHS` deaths. The
    set-up runs share (bridges, static envelopes) is built by set-up tasks, once in the study
    (:class:`~.study_setup.SetupPlan`).
    """
    # longest runs (low speeds) first so that the tail of the study stays short
    queue = sorted(todo, key=lambda r: -1.0 / max(r["speed_kmh"], 1.0))
    plan = SetupPlan(scenario)
    deaths: Counter[str] = Counter()
    pending: dict[Any, tuple[dict, tuple[str, ...]]] = {}  # future -> (run, set-up kinds: () for the run itself)
    while queue or pending:
        _fill(ex, plan, queue, pending, (task, scenario, fmu_dir))
        for fut in ex.wait(pending.keys()):
            spec, kinds = pending.pop(fut)
            died = ex.release(fut)
            if kinds:  # a set-up task: a failure is the runs' own to report, each as it would alone
                plan.ended(spec, kinds, None if died or fut.exception() is not None else fut.result())
                continue
            rid = spec["run_id"]
            if died:
                deaths[rid] += 1
                if deaths[rid] < MAX_WORKER_DEATHS:
                    log.warning("run %s: %s; retrying it in a fresh process", rid, died)
                    queue.insert(0, spec)
                    continue
            _fill(ex, plan, queue, pending, (task, scenario, fmu_dir))  # the next run first: no worker waits for the disk
            if died:
                failures[rid] = _failed(store, spec, f"{died} ({deaths[rid]} times, so it was not retried again)")
            elif fut.exception() is not None:
                failures[rid] = _failed(store, spec, classify(fut.exception())[1])
            else:
                results[rid] = _succeeded(store, spec, fut.result())
            progress.update(rid in results, run_work(spec))


def _fill(ex, plan: SetupPlan, queue: list[dict], pending: dict, job: tuple) -> None:
    """Send runs of ``queue`` (in its order) to ``ex`` up to its capacity; a run whose shared set-up
    is missing sends a set-up task for it first, and one whose set-up is being built waits."""
    task, scenario, fmu_dir = job
    i = 0
    while i < len(queue) and (ex.capacity is None or len(pending) < ex.capacity):
        what, send, kinds = plan.ticket(queue[i])
        if what == "wait":
            i += 1
        elif what == "build":
            plan.started(queue[i], kinds)
            pending[ex.submit(setup_task, scenario, queue[i], kinds, send)] = (queue[i], kinds)
            i += 1
        else:
            spec = queue.pop(i)
            pending[ex.submit(run_task, task, scenario, spec, fmu_dir, send)] = (spec, ())


def result_digest(res: dict) -> str:
    """SHA-256 of a stored run's content (every key but ``digest``): a stored run edited by hand, or
    damaged, no longer matches and is computed again."""
    body = json.dumps({k: v for k, v in res.items() if k != "digest"}, sort_keys=True)
    return hashlib.sha256(body.encode()).hexdigest()


def _succeeded(store: Path, spec: dict, res: dict) -> dict:
    """Store a finished run (with its :func:`result_digest`); returns it as it reads back from its file."""
    res["groups"] = spec["groups"]
    res["digest"] = result_digest(res)
    text = json.dumps(res, sort_keys=True)
    atomic_write_text(store / f"{spec['run_id']}.json", text)
    stale = store / f"{spec['run_id']}.failed.json"
    if stale.exists():
        stale.unlink()
    return json.loads(text)  # what a resumed study reads: both give identical tables


def _failed(store: Path, spec: dict, message: str) -> dict:
    """Record a failed run in ``runs/<id>.failed.json``; the study goes on."""
    record = {**spec, "message": message}
    atomic_write_text(store / f"{spec['run_id']}.failed.json", json.dumps(record))
    log.warning("run %s (%s km/h, case %s, %s, %s, %s) failed: %s", spec["run_id"], spec["speed_kmh"],
                spec["damping_case"], spec["train"], spec["model"], spec["method"], message)
    return record


def _stored(store: Path, rid: str) -> dict | None:
    """The stored result of run ``rid``, or None when there is none or it is unreadable.

    A truncated or corrupt file (a full disk, an edit by hand) means "not done": it is
    logged and the run is computed again, and its file replaced.
    """
    path = store / f"{rid}.json"
    if not path.is_file():
        return None
    try:
        res = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        log.warning("run %s: stored result %s is unreadable (%s); computing it again", rid, path, exc)
        return None
    if not _is_result(res, rid):
        log.warning("run %s: stored result %s is incomplete; computing it again", rid, path)
        return None
    if res.get("digest") != result_digest(res):
        log.warning("run %s: stored result %s does not match its digest (edited or damaged); computing it again",
                    rid, path)
        return None
    return res


def _is_result(res: Any, rid: str) -> bool:
    """Whether ``res`` has the shape of the stored result of run ``rid``."""
    if not isinstance(res, dict) or any(k not in res for k in RESULT_KEYS) or res["run_id"] != rid:
        return False
    rows, units = res["results"], res["units"]
    return (isinstance(rows, dict) and isinstance(units, dict)
            and all(isinstance(v, dict) and {"R_d", "R_s", "I"} <= set(v) and k in units and ":" in k
                    for k, v in rows.items()))


def failure_summary(failures: list[dict], n_runs: int, out: Path, shown: int = 3) -> str:
    """The study's final error message: how many runs failed, and why (the distinct messages).

    Parameters
    ----------
    failures : list of dict
        The failed runs, each with its ``message``.
    n_runs : int
        Number of runs in the study.
    out : Path
        The study folder.
    shown : int, optional
        Most distinct messages given (the others are counted).
    """
    counts = Counter(f["message"] for f in failures)
    why = [f"{m} ({k} run{'s' if k > 1 else ''})" for m, k in counts.most_common(shown)]
    if len(counts) > shown:
        why.append(f"and {len(counts) - shown} other message(s)")
    return (f"{len(failures)} of {n_runs} runs failed (see {out}/runs/*.failed.json); rerun to retry them: "
            + "; ".join(why))


def check_workers(workers: int | None) -> None:
    """``--workers``: None (one per CPU) or 1 to 256 processes."""
    if workers is not None and not (1 <= workers <= 256):
        raise ScenarioError("--workers", workers, "an integer in [1, 256]")


def write_en1991(scenario: Scenario, rows: list[dict], out: Path, *, quick: bool, failures: list[dict],
                 wall_time_s: float) -> None:
    """The EN 1991-2 check of a study's rows and its report (:mod:`.en1991`, :mod:`.report.en1991`)."""
    from .en1991 import check_context, en_check
    from .report.en1991 import write_en_report

    check = en_check(scenario, rows, check_context(scenario))
    write_en_report(check, rows, out, scenario=scenario, quick=quick, failures=failures, wall_time_s=wall_time_s)


def run_study(source: str | Scenario | Mapping[str, Any], out: Path, *, quick: bool = False, workers: int | None = None,
              scheduler: str | None = None, fmu_dir: Path | None = None) -> int:
    """``trainbridge study``: compute (or resume) the study and write its tables, figures and report.

    ``source`` is a study file or shipped name, or a scenario :func:`resolve_study` returned
    (so a caller that has checked it does not load it again); ``fmu_dir`` is the FMU build
    cache of co-simulation runs.

    Raises
    ------
    ScenarioError
        Bad input, found before any run starts.
    RunFailed
        Some runs failed (the others are stored); the message gives the reasons.
    """
    from .report import write_report

    check_workers(workers)
    scenario = resolve_study(source) if isinstance(source, (str, Path)) else Scenario.of(source)
    out = Path(out)
    runs = expand(scenario, quick=quick)
    trains = check_trains(scenario, runs)  # every user FMU read and checked before the first run starts
    t0 = time.perf_counter()
    results, failures = execute(scenario, runs, out, workers=workers, scheduler=scheduler, fmu_dir=fmu_dir)
    rows = rows_of(results)
    write_csv(rows, out / "impact_factors.csv")
    write_statistics(rows, out, scenario.study.fractile)  # a seed axis: statistics of I over the seeds
    if scenario.study.kind == "en1991":  # the EN 1991-2 check's own report
        write_en1991(scenario, rows, out, quick=quick, failures=failures, wall_time_s=time.perf_counter() - t0)
    else:
        write_report(rows, out, scenario=scenario, quick=quick, failures=failures,
                     wall_time_s=time.perf_counter() - t0, trains=trains)
    sys.stdout.write(f"study: {len(results)}/{len(runs)} runs; wrote {out}/impact_factors.csv and {out}/report.html\n")
    if failures:
        raise RunFailed(failure_summary(failures, len(runs), out))
    return 0
