"""One train passage: solve by the chosen method and write summary.json, history.csv and a plot.

Output folder contract: the folder is built beside the target and replaced as a whole under a
lock (:mod:`.outdir`), and ``summary.json`` carries ``status`` = ``"complete"`` or ``"failed"``
(with the message and what was computed so far), so a half-written result is never passed off
as done and no file of an earlier run survives beside a new one.
"""
from __future__ import annotations

import csv
import io
import json
import logging
import time
import warnings
from dataclasses import dataclass, field
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from trainbridge.models.solvers.coupled import CoupledOptions, SolverDivergedError, solve_coupled
from trainbridge.models.solvers.results import PassageResult

from . import budget
from .errors import RunFailed, ScenarioError, classify
from .factory import (
    RunModels,
    make_bridge,
    make_passage,
    make_reduction,
    make_track,
    make_train,
    monitored_responses,
    run_models,
    train_of,
)
from .io import atomic_write_text
from .isolation import can_watch, run_watched
from .outdir import StagedFolder
from .progress import RunProgress
from .report.figures import plain_text
from .spec import Scenario

log = logging.getLogger(__name__)


@dataclass
class RunResult:
    """Outcome of one run (results object with status, like scipy's OdeResult)."""

    success: bool
    message: str
    history: PassageResult | None = None
    summary: dict[str, Any] = field(default_factory=dict)


def simulate(scenario: Scenario | Mapping[str, Any], method: str | None = None, progress=None,
             bridge=None, fmu_dir: Path | None = None, record_every: int = 1,
             models: RunModels | None = None) -> PassageResult:
    """Solve one passage by the scenario's (or the given) method.

    ``bridge`` is the scenario's linear bridge when the caller already built it (a study reuses
    it for every speed and method); ``models`` the run's structure, train and
    passage when the caller built them (:func:`run_scenario`, for its budget check);
    ``fmu_dir`` is the FMU build cache of the co-simulation methods; ``record_every`` keeps
    every k-th step of the histories (the extremes and the separation are still those of
    every step).

    Raises
    ------
    ScenarioError
        Bad input discovered while building the models.
    RunFailed
        The integration or the coupling failed (the message names step and time).
    """
    s = Scenario.of(scenario)
    train_of(s)
    method = method or s.solver.method
    if models is None:  # a study's bridge (built once per damping case) carries its structure
        models = run_models(s) if bridge is None else RunModels(bridge.structure, make_train(s), make_passage(s))
    if method != "coupled":
        from .cosim import run_cosimulation  # the FMI master (iterative / explicit)

        return _logged(run_cosimulation(s, method=method, progress=progress, fmu_dir=fmu_dir,
                                        record_every=record_every, models=models, bridge=bridge))
    if bridge is None:
        bridge, _ = make_bridge(s, structure=models.structure)
    irr = make_track(s, bridge)
    responses = monitored_responses(s, bridge)
    sv = s.solver
    opts = CoupledOptions(dt=sv.dt, integrator=sv.integrator, wilson_theta=sv.wilson_theta,
                          record_every=record_every, reduction=make_reduction(s.bridge), contact=sv.contact)
    try:
        return _logged(solve_coupled(bridge, models.train, irr, models.passage, responses, opts, progress=progress))
    except SolverDivergedError as exc:
        raise RunFailed(str(exc)) from None


def has_user_fmus(scenario: Scenario) -> bool:
    """Whether a run's FMUs include a user's (a vehicle FMU in the train, or ``[fmus] vehicles``)."""
    from .train_schema import is_fmu_vehicle

    vehicles = scenario.train.vehicles if scenario.train is not None and scenario.train.vehicles else ()
    return bool(scenario.fmus.vehicles.items) or any(is_fmu_vehicle(v.as_dict()) for v in vehicles)


def solve(scenario: Scenario, method: str, progress=None, fmu_dir: Path | None = None, record_every: int = 1,
          models: RunModels | None = None, bridge=None) -> PassageResult:
    """:func:`simulate`, in a child process under the watchdog (:func:`~.isolation.run_watched`)
    when the run steps a user's FMUs and this process may start one (then without progress)."""
    if method != "coupled" and has_user_fmus(scenario) and can_watch():  # foreign code: watched
        log.info("run: the FMUs run in a child process under a watchdog (%g s a step at most)",
                 scenario.fmus.step_timeout_s)
        return run_watched(watched_simulation, (scenario, method, fmu_dir, record_every, models),
                           scenario.fmus.step_timeout_s)
    return simulate(scenario, method, progress=progress, bridge=bridge, fmu_dir=fmu_dir, record_every=record_every,
                    models=models)


def watched_simulation(scenario: Scenario, method: str, fmu_dir: Path | None, record_every: int,
                       models: RunModels) -> PassageResult:
    """:func:`simulate` in the watched child process of :func:`~.isolation.run_watched` (no progress
    bar: it would be the child's)."""
    return simulate(scenario, method, fmu_dir=fmu_dir, record_every=record_every, models=models)


def _logged(result: PassageResult) -> PassageResult:
    sep = result.separation
    if sep.occurred and result.contact_events is not None:  # info, not warning: a study's progress line stays clean
        flights = result.contact_events.flights
        log.info("wheel lift-off at t = %.4f s, axle %d: %d flights in all (unilateral contact)",
                 flights[0].lift_off_s, flights[0].axle, len(flights))
    elif sep.occurred:
        log.info("wheel-rail separation at t = %.4f s, axle %d (run continues with bilateral contact)",
                 sep.first_time_s, sep.axle)
    return result


def timing(history: PassageResult, elapsed_s: float | None) -> dict[str, Any]:
    """The ``timing`` block of ``summary.json``: the time loop apart from the set-up, per step.

    ``elapsed_s`` is the wall time of the whole solve (models, FMUs and time loop), s.
    """
    n = max(int(history.n_steps), 1)
    out = {"steps": int(history.n_steps), "stepping_s": float(history.wall_time_s),
           "stepping_us_per_step": 1e6 * float(history.wall_time_s) / n,
           "stepping_cpu_s": float(history.cpu_time_s),
           "note": "stepping: the time loop alone (wall clock; cpu: this process's processor time, the "
                   "master and the FMUs it runs); setup: the bridge, train, FMUs and compiled code before it"}
    if elapsed_s is not None:
        out["setup_s"] = max(float(elapsed_s) - float(history.wall_time_s), 0.0)
    return out


def summarise(history: PassageResult, scenario: Scenario, elapsed_s: float | None = None) -> dict[str, Any]:
    """The ``summary.json`` content of a finished run (``"scenario"``: the resolved scenario;
    ``elapsed_s``: the wall time of the solve, s, for the ``timing`` block)."""
    responses = {}
    lo, hi = history.response_range  # over every step, whatever the history keeps
    for j, (key, unit) in enumerate(zip(history.response_keys, history.response_units)):
        responses[key] = {"min": float(lo[j]), "max": float(hi[j]), "unit": unit}
    F = history.contact_range
    out = {
        "status": "complete",
        "method": history.method,
        "responses": responses,
        "contact_force": {"min": None if F is None else F[0], "max": None if F is None else F[1], "unit": "N",
                          "note": "total wheel-rail force while on the bridge, compression positive"},
        "separation": history.separation.as_dict(),
        "steps": int(history.n_steps),
        "dt_s": float(scenario.solver.dt),
        "wall_time_s": float(history.wall_time_s),
        "timing": timing(history, elapsed_s),
        "scenario": scenario.as_dict(),
    }
    if history.coupling is not None:
        out["coupling"] = history.coupling.as_dict()
    if history.bridge_model is not None:
        out["bridge_model"] = history.bridge_model
    if history.deck_acceleration is not None:
        out["deck_acceleration"] = history.deck_acceleration.as_dict()
    if history.contact_events is not None:
        out["contact"] = history.contact_events.as_dict()
    if history.damping is not None:  # the modes up to the cutoff and the ratio each gets
        out["damping"] = history.damping
    return out


def history_csv(history: PassageResult, every: int = 1) -> str:
    """The ``history.csv`` text: ``t`` and one column per response and per axle contact force.

    ``every`` thins a history that holds every step; one recorded at every k-th step already
    (``history.extremes``) is written as it is.
    """
    if history.extremes is not None:
        every = 1
    names = ["t_s"] + [f"{k}[{u}]" for k, u in zip(history.response_keys, history.response_units)]
    names += [f"F{a + 1}[N]" for a in range(history.contact.shape[1])]
    cols = [history.t[:, None], history.responses, history.contact]
    for name, arr in history.columns.items():
        names.append(name)
        cols.append(np.asarray(arr, dtype=float)[:, None])
    data = np.hstack(cols)[::every]
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(names)  # quoted where a name holds a comma or a quote
    np.savetxt(buf, data, delimiter=",", fmt="%.10g")
    return buf.getvalue()


@plain_text
def plot_history(history: PassageResult, path: Path, title: str) -> None:
    """A PNG of the main time histories: deflections, moments, cable tensions, contact forces."""
    from .io import atomic_write_bytes
    from .report.figures import agg_figure, png_bytes

    groups = [("deflection", 1e3, "deflection (mm)"), ("moment", 1e-6, "bending moment (MN m)"),
              ("tension", 1e-6, "cable tension increment (MN)")]
    panels = [(q, s, lab) for q, s, lab in groups if any(k.startswith(q + ":") for k in history.response_keys)]
    fig = agg_figure((9, 2.4 * (len(panels) + 1)))
    axes = np.atleast_1d(fig.subplots(len(panels) + 1, 1, sharex=True))
    for ax, (q, scale, label) in zip(axes, panels):
        for j, k in enumerate(history.response_keys):
            if k.startswith(q + ":"):
                ax.plot(history.t, history.responses[:, j] * scale, lw=0.8, label=k.split(":", 1)[1])
        ax.set_ylabel(label)
        ax.legend(fontsize=7, ncol=6, loc="best")
        ax.grid(alpha=0.3)
    ax = axes[-1]
    F = history.contact / 1e3
    ax.fill_between(history.t, F.min(axis=1), F.max(axis=1), alpha=0.3, label="all axles (range)")
    ax.plot(history.t, F[:, 0], lw=0.8, label="axle 1")
    ax.set_ylabel("contact force (kN)")
    ax.set_xlabel("time (s)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    atomic_write_bytes(path, png_bytes(fig, dpi=110))


@plain_text
def plot_deck_acceleration(acc, path: Path, title: str) -> None:
    """A PNG of the largest vertical acceleration along the deck, with the EN 1990 A2 limits."""
    from trainbridge.models.solvers.deck_acceleration import LIMITS_M_S2

    from .io import atomic_write_bytes
    from .report.figures import agg_figure, png_bytes

    fig = agg_figure((9, 3.2))
    ax = fig.subplots()
    ax.plot(acc.x, acc.peak, lw=1.2, marker=".", ms=3, label=f"max |a|, modes up to {acc.cutoff_hz:.1f} Hz ({acc.modes})")
    for (name, limit), style in zip(LIMITS_M_S2.items(), ("--", ":")):
        ax.axhline(limit, color="k", ls=style, lw=0.8, label=f"{name.replace('_', ' ')} track: {limit:g} m/s²")
    ax.set_xlabel("x along the deck (m)")
    ax.set_ylabel("vertical acceleration (m/s²)")
    ax.set_ylim(0, max(1.1 * float(acc.peak.max()), 5.5))
    ax.legend(fontsize=7, loc="upper right")
    ax.grid(alpha=0.3)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    atomic_write_bytes(path, png_bytes(fig, dpi=110))


def run_scenario(scenario: Scenario | Mapping[str, Any], out: Path, method: str | None = None,
                 fmu_dir: Path | None = None, allow_large: bool = False) -> RunResult:
    """Run a scenario and write its output folder (see module docstring).

    The folder is checked and locked before the computation and replaced as a whole at the end
    (:class:`~trainbridge.orchestrator.outdir.StagedFolder`). Bad input raises
    :class:`ScenarioError` and leaves the folder as it was; a failed computation leaves
    ``summary.json`` with ``status = "failed"`` (and the steps computed, ``history.partial.csv``).
    """
    s = Scenario.of(scenario)
    method = method or s.solver.method
    budget.refuse(s)
    models = run_models(s)  # once: for the budget check and for the solver
    need = budget.estimate(s, models)
    budget.check(s, need, allow_large)  # before the folder is touched
    log.info("run: %s", budget.describe(need))
    t0 = time.perf_counter()
    with StagedFolder(Path(out)) as stage:
        progress = RunProgress(f"{s.name} ({method})")
        try:
            with warnings.catch_warnings():  # divergence is detected and reported as such
                warnings.simplefilter("ignore", RuntimeWarning)
                t_solve = time.perf_counter()
                history = solve(s, method, progress=progress, fmu_dir=fmu_dir, record_every=s.output.history_every,
                                models=models)
                elapsed = time.perf_counter() - t_solve
        except ScenarioError:
            raise
        except Exception as exc:  # the failure is recorded, then reported by the CLI
            code, message = classify(exc)
            if code == 2:
                raise
            partial = exc.partial if isinstance(exc, RunFailed) else None
            summary = {"status": "failed", "method": method, "message": message,
                       "wall_time_s": time.perf_counter() - t0, "scenario": s.as_dict(),
                       "computed_until_s": getattr(exc, "time_s", getattr(exc, "time", None))}
            atomic_write_text(stage.path / "summary.json", json.dumps(summary, indent=1, default=float))
            if partial is not None:
                atomic_write_text(stage.path / "history.partial.csv", history_csv(partial))
            stage.commit()
            raise RunFailed(message) from None
        finally:
            progress.close()
        summary = summarise(history, s, elapsed)
        atomic_write_text(stage.path / "history.csv", history_csv(history, s.output.history_every))
        if s.output.plot:
            try:
                title = f"{s.name}: {method}, {s.train.speed_kmh:g} km/h, dt = {s.solver.dt:g} s"
                plot_history(history, stage.path / "history.png", title)
                if history.deck_acceleration is not None:
                    plot_deck_acceleration(history.deck_acceleration, stage.path / "deck_acceleration.png", title)
            except Exception as exc:  # the numbers are good: keep them, say that the plot is missing
                log.warning("history.png or deck_acceleration.png not written: %s", exc)
                summary["plot"] = f"not written: {type(exc).__name__}: {exc}"
        atomic_write_text(stage.path / "summary.json", json.dumps(summary, indent=1, default=float))
        stage.commit()
    sep = summary["separation"]
    log.info("run complete: %d steps in %.2f s; separation: %s", summary["steps"], summary["wall_time_s"],
             f"yes, first at t = {sep['first_time_s']:.3f} s, axle {sep['axle']}" if sep["occurred"] else "none")
    return RunResult(True, "complete", history, summary)
