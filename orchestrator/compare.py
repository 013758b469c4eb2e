"""Coupled solver vs the iterative and explicit FMI masters on one scenario."""
from __future__ import annotations

import json
import logging
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from . import budget
from .factory import run_models
from .io import atomic_write_bytes, atomic_write_text
from .progress import RunProgress
from .report.figures import agg_figure, plain_text, png_bytes
from .run import history_csv, simulate
from .spec import Scenario
from .train_schema import is_fmu_vehicle

log = logging.getLogger(__name__)


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    """Max |a - b| over time, relative to the max |b| (the reference's range)."""
    scale = float(np.max(np.abs(b)))
    return float(np.max(np.abs(a - b))) / scale if scale > 0 else float(np.max(np.abs(a - b)))


def compare_methods(scenario: Scenario | dict[str, Any], out: Path, methods=("coupled", "iterative", "explicit"),
                    fmu_dir: Path | None = None, allow_large: bool = False) -> dict[str, Any]:
    """Run ``scenario`` by each method; write ``comparison.json``, ``comparison.md`` and ``comparison.png``.

    ``fmu_dir`` is the FMU build cache of the co-simulation methods; ``allow_large`` lifts the
    limits of :mod:`.budget`, checked before the first run.
    """
    out = Path(out)
    base = Scenario.of(scenario)
    coupled, note = coupled_equivalent(base)
    methods = tuple(m for m in methods if m != "coupled" or coupled is not None)
    models = run_models(base)  # once: the same structure and train for every method
    by_method = {m: replace(coupled if m == "coupled" else base, solver=replace(base.solver, method=m)) for m in methods}
    for m, s in by_method.items():  # every method's run checked before the first starts
        budget.check(s, budget.estimate(s, models if s is not coupled else run_models(s)), allow_large)
    runs = {}
    for m, s in by_method.items():
        log.info("compare: running %s", m)
        progress = RunProgress(f"{base.name} ({m})")
        try:
            runs[m] = simulate(s, m, progress=progress, fmu_dir=fmu_dir, models=models if m != "coupled" else None)
        finally:
            progress.close()
    reference = methods[0]
    ref_h = runs[reference]
    report: dict[str, Any] = {"scenario": base.name, "reference": reference, "methods": {}, "note": note}
    for m, h in runs.items():
        entry: dict[str, Any] = {"wall_time_s": h.wall_time_s,
                                 "wall_time_ratio_to_reference": h.wall_time_s / ref_h.wall_time_s}
        if m != reference:
            n = min(len(h.t), len(ref_h.t))
            entry["max_rel_diff"] = {k: _rel(h.responses[:n, j], ref_h.responses[:n, j]) for j, k in enumerate(h.response_keys)}
            entry["max_rel_diff"]["contact_force"] = _rel(h.contact[:n], ref_h.contact[:n])
        if h.coupling is not None:
            entry["coupling"] = h.coupling.as_dict()
        report["methods"][m] = entry
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "comparison.json", json.dumps(report, indent=1, default=float))
    atomic_write_text(out / "comparison.md", _markdown(report))
    _plot(runs, out / "comparison.png")
    for m, h in runs.items():
        atomic_write_text(out / f"history_{m}.csv", history_csv(h, 1))
    sys.stdout.write(_markdown(report))
    return report


def coupled_equivalent(base: Scenario) -> tuple[Scenario | None, str]:
    """The scenario the coupled solver runs for a comparison, and a note on it.

    A train of built-in vehicles runs as it is. A vehicle FMU is a black box the coupled solver
    cannot take: if every one of the train's FMUs names an equivalent built-in vehicle
    (``compare_with``), the coupled solver runs the train with those in their place (the way to
    verify a new FMU); otherwise there is no coupled run and the iterative master is the reference.
    """
    vehicles = base.train.vehicles if base.train is not None else None
    fmus = [k for k, v in enumerate(vehicles or ()) if is_fmu_vehicle(v)]
    if not fmus:
        return base, ""
    missing = [k for k in fmus if vehicles[k]["compare_with"] is None]
    if missing:
        return None, (f"coupled: not run. train.vehicles[{missing[0]}] is a vehicle FMU, a black box the coupled solver "
                      "cannot take; give it compare_with = { model = ... } (an equivalent built-in vehicle) to compare "
                      "the FMU with the coupled solution.")
    swapped = tuple(v["compare_with"] if is_fmu_vehicle(v) else v for v in vehicles)
    names = ", ".join(f"train.vehicles[{k}] by its compare_with ({vehicles[k]['compare_with']['model']})" for k in fmus)
    return replace(base, train=replace(base.train, vehicles=swapped)), f"coupled: the train with {names}."


def _markdown(r: dict[str, Any]) -> str:
    ref = r["reference"]
    lines = [f"# Coupled vs iterative: {r['scenario']}", ""] + ([r["note"], ""] if r.get("note") else []) + [
             f"| method | wall time (s) | ratio to {ref} | mean iterations/step | max iterations | non-converged steps |",
             "|---|---|---|---|---|---|"]
    for m, e in r["methods"].items():
        c = e.get("coupling", {})
        lines.append(f"| {m} | {e['wall_time_s']:.2f} | {e['wall_time_ratio_to_reference']:.2f} | "
                     f"{c.get('iterations_mean', 1.0 if m == 'coupled' else float('nan')):.2f} | {c.get('iterations_max', '-')} | "
                     f"{c.get('nonconverged_steps', 0)} |")
    keys = sorted({k for e in r["methods"].values() for k in e.get("max_rel_diff", {})})
    others = [m for m in r["methods"] if m != ref]
    lines += ["", f"Max difference from the {ref} solution over the passage, relative to its range:", "",
              "| response | " + " | ".join(others) + " |", "|---|" + "---|" * len(others)]
    for k in keys:
        lines.append(f"| {k} | " + " | ".join(f"{r['methods'][m]['max_rel_diff'].get(k, float('nan')):.2e}" for m in others) + " |")
    return "\n".join(lines) + "\n"


@plain_text
def _plot(runs, path: Path) -> None:
    """PNG of the first deflection, first moment and axle-1 contact force of every method against time."""
    ref = next(iter(runs.values()))
    keys = [k for k in ref.response_keys if k.startswith("deflection:")][:1] + [k for k in ref.response_keys if k.startswith("moment:")][:1]
    fig = agg_figure((9, 2.6 * (len(keys) + 1)))
    axes = fig.subplots(len(keys) + 1, 1, sharex=True)
    styles = {"coupled": dict(color="k", lw=1.6), "iterative": dict(color="tab:red", lw=0.9, ls="--"),
              "explicit": dict(color="tab:blue", lw=0.8, ls=":")}
    for ax, key in zip(axes, keys):
        for m, h in runs.items():
            j = h.response_keys.index(key)
            ax.plot(h.t, h.responses[:, j], label=m, **styles.get(m, {}))
        ax.set_ylabel(key)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    for m, h in runs.items():
        axes[-1].plot(h.t, h.contact[:, 0] / 1e3, label=m, **styles.get(m, {}))
    axes[-1].set_ylabel("F axle 1 (kN)")
    axes[-1].set_xlabel("time (s)")
    axes[-1].grid(alpha=0.3)
    fig.tight_layout()
    atomic_write_bytes(path, png_bytes(fig, dpi=110))
