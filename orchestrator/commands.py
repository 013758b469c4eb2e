"""Library functions behind the CLI commands (each importable and testable on its own)."""
from __future__ import annotations

import json
import logging
import os
import sys
import zipfile
from dataclasses import replace
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from . import scenario as sc
from .errors import ScenarioError
from .factory import make_bridge
from .io import atomic_write_text
from .outdir import check_writable
from .spec import Scenario

log = logging.getLogger(__name__)


def bridge_summary(scenario: Scenario | Mapping[str, Any], count: int = 10) -> dict[str, Any]:
    """Dead-load state summary and the lowest ``count`` natural frequencies (Hz)."""
    if not isinstance(count, int) or count < 1 or count > 500:
        raise sc.ScenarioError("--count", count, "an integer in [1, 500]")
    bridge, state = make_bridge(scenario, n_modes=max(count, 2))
    s = bridge.structure
    out: dict[str, Any] = {"bridge": s.name, "dofs": bridge.n, "frequencies_hz": bridge.frequencies_hz[:count].tolist(),
                           "rayleigh": list(bridge.rayleigh)}
    if state is not None:
        u = state.displacement.reshape(-1, 3)
        deck_nodes = np.unique(s.conn[s.deck_elements].ravel())
        T = np.array(list(state.cable_tension(s).values()))
        out.update(
            max_deck_deflection_m=float(np.abs(u[deck_nodes, 1]).max()),
            cable_tension_min_N=float(T.min()) if len(T) else None,
            cable_tension_max_N=float(T.max()) if len(T) else None,
            newton_iterations=state.iterations,
            newton_residual=state.residual,
        )
    return out


def modes(source: str, count: int = 10) -> int:
    """``trainbridge modes``: print the dead-load summary and frequencies."""
    scenario = sc.load(source)
    s = bridge_summary(scenario, count)
    lines = [f"bridge {s['bridge']}: {s['dofs']} DOFs after constraints"]
    if "max_deck_deflection_m" in s:
        lines.append(f"dead load: Newton-Raphson converged in {s['newton_iterations']} iterations "
                     f"(relative residual {s['newton_residual']:.1e})")
        lines.append(f"  max deck deflection  {s['max_deck_deflection_m'] * 1000:.1f} mm")
        if s["cable_tension_min_N"] is not None:
            lines.append(f"  cable tensions       {s['cable_tension_min_N'] / 1e6:.2f} .. {s['cable_tension_max_N'] / 1e6:.2f} MN")
    lines.append(f"Rayleigh damping: alpha = {s['rayleigh'][0]:.4g} 1/s, beta = {s['rayleigh'][1]:.4g} s")
    lines.append("mode  frequency (Hz)  period (s)")
    for k, f in enumerate(s["frequencies_hz"], 1):
        lines.append(f"{k:4d}  {f:14.4f}  {1 / f:10.3f}")
    sys.stdout.write("\n".join(lines) + "\n")
    return 0


def bridge_as_data(scenario: Scenario | Mapping[str, Any]) -> dict[str, Any]:
    """The bridge model in the bridge file schema (``bridge export``; :mod:`.bridge_file`): read back by
    ``[bridge] file = ...`` as the same model, with its cables' dead-load pretensions and its damping as
    Rayleigh constants; what was computed (frequencies, the dead-load state) under ``"results"``."""
    from .bridge_file import bridge_data

    bridge, state = make_bridge(scenario, n_modes=20)
    s = bridge.structure
    results: dict[str, Any] = {"frequencies_hz": bridge.frequencies_hz[:20].tolist()}
    if state is not None:
        u = state.displacement.reshape(-1, 3)
        results["dead_load"] = {
            "axial_force": {str(e): float(state.axial_force[e]) for e in range(s.n_elements)},
            "cable_tension": {str(k): v for k, v in state.cable_tension(s).items()},
            "displacement": {str(n): [float(v) for v in u[n]] for n in range(s.n_nodes)},
        }
    damping = {"rayleigh_alpha": float(bridge.rayleigh[0]), "rayleigh_beta": float(bridge.rayleigh[1])}
    return bridge_data(s, None if state is None else state.pretension, damping, results)


def export_bridge(source: str, out: Path) -> int:
    """``trainbridge bridge export``: write the model as JSON (atomically)."""
    out = Path(out)
    if out.is_dir():
        raise sc.ScenarioError("--out", str(out), "the path of a JSON file (this is a folder)")
    if not out.parent.is_dir():
        raise sc.ScenarioError("--out", str(out), "a file in an existing folder")
    check_writable(out.parent, "--out", str(out))
    scenario = sc.load(source)
    data = bridge_as_data(scenario)
    atomic_write_text(Path(out), json.dumps(data, indent=1))
    log.info("wrote %s", out)
    return 0


def fmu_cache() -> Path | None:
    """The FMU build cache named by ``TRAINBRIDGE_FMU_CACHE``, if set (the one place it is read)."""
    root = os.environ.get("TRAINBRIDGE_FMU_CACHE")
    return Path(root) if root else None


def run(source: str, out: Path, method: str | None = None, allow_large: bool = False,
        reduction: str | None = None, contact: str | None = None) -> int:
    from .outdir import check_out
    from .run import run_scenario

    check_out(out)  # before the scenario is even read: a bad --out costs nothing
    loaded = sc.load(source, method=method)
    scenario = single_run(loaded)
    if method is not None:
        scenario = replace(scenario, solver=replace(scenario.solver, method=method))
    if reduction is not None:
        scenario = sc.set_reduction(scenario, reduction)
    if contact is not None:
        scenario = sc.set_contact(scenario, contact)
    result = run_scenario(scenario, Path(out), fmu_dir=fmu_cache(), allow_large=allow_large)
    s = result.summary
    if loaded.study is not None and loaded.study.kind == "en1991":  # the static load models beside the run
        from .en1991 import add_static_summary

        add_static_summary(loaded, Path(out) / "summary.json")
    sep = s["separation"]
    if "contact" in s:  # unilateral: the wheels' flights
        n = len(s["contact"]["flights"])
        sep_text = "lift-off: " + (f"{n} flights, first at t = {sep['first_time_s']:.3f} s (axle {sep['axle']})" if n
                                   else "none")
    else:
        sep_text = "separation: " + (f"yes, first at t = {sep['first_time_s']:.3f} s (axle {sep['axle']})"
                                     if sep["occurred"] else "none")
    sys.stdout.write(
        f"{s['method']} run: {s['steps']} steps in {s['wall_time_s']:.2f} s; {sep_text}"
        + f"; wrote {out}/summary.json, history.csv" + (", history.png" if scenario.output.plot else "")
        + (", deck_acceleration.png" if (Path(out) / "deck_acceleration.png").is_file() else "") + "\n"
    )
    return 0 if result.success else 1


def single_run(scenario: Scenario) -> Scenario:
    """A scenario as one run: itself, or a study scenario's first run (:func:`.study_plan.first_run_of`),
    said on stdout (its [train] holds a speed only: as it stands it would run the default train)."""
    if scenario.study is None:
        return scenario
    from .study_plan import first_run_of

    run = first_run_of(scenario)
    t = run.train
    sys.stdout.write(f"study scenario {scenario.name}: its first run, train {t.preset or 'of its own'} "
                     f"({t.model or 'as listed'}) at {t.speed_kmh:g} km/h, {run.solver.method}, dt = {run.solver.dt:g} s\n")
    return run


def compare(source: str, out: Path, allow_large: bool = False) -> int:
    from .compare import compare_methods
    from .outdir import StagedFolder, check_out

    check_out(out)
    scenario = sc.load(source)
    with StagedFolder(Path(out)) as stage:
        compare_methods(scenario, stage.path, fmu_dir=fmu_cache(), allow_large=allow_large)
        stage.commit()
    return 0


#: Limits of a study without ``--allow-large``: the runs its groups ask for (before identical runs
#: are merged) and the time steps of all its runs together (some hours on one core).
STUDY_LIMITS = {"runs": 100_000, "steps": 200_000_000}


def requested_runs(scenario: Scenario, quick: bool = False) -> int:
    """The runs a study's groups ask for, counted from the grid's axes (identical runs not merged),
    without building them."""
    study = scenario.study
    total = 0
    for g in study.groups:
        speeds = len(set(study.quick_speeds_kmh) | ({0.0} if 0.0 in g.speeds_kmh else set())) if quick \
            else len(g.speeds_kmh)
        per_train = [1 if t in scenario.trains else len(g.models) for t in g.trains]
        seeds = len(getattr(g, "seeds", None) or (None,))
        total += speeds * len(g.damping_cases) * sum(per_train) * len(g.methods) * len(g.contacts) * seeds
    return total


def check_study_budget(scenario: Scenario, quick: bool = False, allow_large: bool = False) -> None:
    """A study within :data:`STUDY_LIMITS` and every distinct run within the limits of :mod:`.budget`,
    checked before any worker starts (and before the runs are even built)."""
    from . import budget
    from .study import expand, run_scenario_of

    if allow_large:
        return
    hint = "; or --allow-large to run it anyway"
    n = requested_runs(scenario, quick)
    if n > STUDY_LIMITS["runs"]:
        raise ScenarioError("study.groups", f"{n:,} runs", f"a study of at most {STUDY_LIMITS['runs']:,} runs{hint}")
    seen: dict[tuple, int] = {}
    total = 0
    for spec in expand(scenario, quick=quick):
        key = (spec["speed_kmh"], spec["train"], spec["model"], spec["dt_s"])
        if spec["speed_kmh"] == 0.0:  # zero speed: quasi-static, no time stepping
            continue
        if key not in seen:
            run = run_scenario_of(scenario, spec)
            try:
                need = budget.estimate(run)
                budget.check(run, need)
            except ScenarioError as exc:
                raise ScenarioError(f"study run at {spec['speed_kmh']:g} km/h ({spec['train']}, {spec['model']}): "
                                    f"{exc.path}", exc.value, exc.expected) from None
            seen[key] = need.steps
        total += seen[key]
    if total > STUDY_LIMITS["steps"]:
        raise ScenarioError("study.groups", f"{total:,} steps", f"a study of at most {STUDY_LIMITS['steps']:,} time "
                                                                f"steps in all its runs{hint}")


def study(source: str, out: Path, *, quick: bool = False, workers: int | None = None, scheduler: str | None = None,
          allow_large: bool = False, reduction: str | None = None, contact: str | None = None) -> int:
    """``trainbridge study``: input checked, then the folder checked and locked, then resumed in place."""
    from .outdir import FolderLock, check_out, mark
    from .study import check_workers, resolve_study, run_study

    folder = check_out(out)
    check_workers(workers)
    scenario = resolve_study(source)
    if reduction is not None:
        scenario = sc.set_reduction(scenario, reduction)
    if contact is not None:
        scenario = sc.set_contact(scenario, contact)
    check_study_budget(scenario, quick=quick, allow_large=allow_large)  # bad input: nothing written
    with FolderLock(folder):
        folder.mkdir(parents=True, exist_ok=True)
        mark(folder)
        return run_study(scenario, folder, quick=quick, workers=workers, scheduler=scheduler, fmu_dir=fmu_cache())


def build_fmus(source: str, out: Path, jacobians: bool = False) -> int:
    """``trainbridge fmus build``: the system's FMUs (with the step Jacobian outputs if ``jacobians``)
    and its SSP in ``out``."""
    from trainbridge.fmus.build import build_system

    from .fmu_system import scenario_system

    if Path(out).exists() and not Path(out).is_dir():
        raise sc.ScenarioError("--out", str(out), "a folder for the FMUs and the SSP (this is an existing file)")
    check_writable(Path(out), "--out", str(out))
    ssp = build_system(scenario_system(single_run(sc.load(source))), Path(out), jacobians=jacobians)
    with zipfile.ZipFile(ssp) as zf:  # the folder may hold other builds too
        fmus = sorted(Path(n).name for n in zf.namelist() if n.endswith(".fmu"))
    sys.stdout.write(f"wrote {ssp} and {len(fmus)} FMUs: {', '.join(fmus)}\n")
    return 0
