"""Coupled solver vs the iterative and explicit FMI masters on one scenario."""
from __future__ import annotations

import json
import logging
import math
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

    ``comparison.md`` names each method's coupling scheme and acceleration and its iterations per
    step (mean, max), the peak of every response and of axle 1's contact force with its unit and
    time, and the largest differences from the reference (the first method); ``comparison.png``
    draws a deflection, a moment and axle 1's force of every method (left) and their differences
    from the reference (right), in mm, MN m and kN.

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
        entry["peaks"] = peaks(h)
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


#: Units of the table and the figure: SI unit -> (factor from SI, unit shown).
DISPLAY_UNITS = {"m": (1e3, "mm"), "N": (1e-3, "kN"), "N m": (1e-6, "MN m"), "rad": (1e3, "mrad")}
#: The contact force's entry of :func:`peaks` (the forces are in N).
CONTACT_KEY = "contact_force:axle1"


def display_unit(unit: str) -> tuple[float, str]:
    """Factor and name of the unit a quantity in ``unit`` (SI) is shown in, e.g. ``"m" -> (1e3, "mm")``;
    a unit not in :data:`DISPLAY_UNITS` is shown as it is."""
    return DISPLAY_UNITS.get(unit, (1.0, unit))


def peak_of(t: np.ndarray, x: np.ndarray) -> tuple[float, float]:
    """The value of largest magnitude of a history (its sign kept) and its time, s; NaN, NaN for an
    empty or all-NaN history."""
    x = np.asarray(x, dtype=float)
    if not np.isfinite(x).any():
        return math.nan, math.nan
    k = int(np.nanargmax(np.abs(x)))
    return float(x[k]), float(t[k])


def peaks(h) -> dict[str, dict[str, Any]]:
    """Peak of every response and of axle 1's contact force: ``{key: {value, unit, time_s}}`` in SI units."""
    out = {}
    for j, (key, unit) in enumerate(zip(h.response_keys, h.response_units)):
        v, t = peak_of(h.t, h.responses[:, j])
        out[key] = {"value": v, "unit": unit, "time_s": t}
    v, t = peak_of(h.t, h.contact[:, 0])
    out[CONTACT_KEY] = {"value": v, "unit": "N", "time_s": t}
    return out


def _coupling_cells(m: str, e: dict[str, Any]) -> list[str]:
    """Scheme, acceleration, mean and max iterations per step, non-converged steps of one method."""
    c = e.get("coupling")
    if c is None:  # the coupled solver: one system per step, no coupling iteration
        return ["one system (no coupling)", "—", "—", "—", "—"]
    return [str(c.get("scheme", "—")), str(c.get("acceleration", "—")), f"{c['iterations_mean']:.2f}",
            str(c["iterations_max"]), str(c["nonconverged_steps"])]


def _markdown(r: dict[str, Any]) -> str:
    """``comparison.md``: what each method ran, the peaks (with units) and the differences."""
    ref = r["reference"]
    methods = list(r["methods"])
    lines = [f"# Coupled vs iterative: {r['scenario']}", ""] + ([r["note"], ""] if r.get("note") else []) + [
             "| method | coupling scheme | acceleration | iterations per step, mean | iterations per step, max | "
             f"non-converged steps | wall time (s) | ratio to {ref} |", "|---|---|---|---|---|---|---|---|"]
    for m, e in r["methods"].items():
        lines.append(f"| {m} | " + " | ".join(_coupling_cells(m, e)) +
                     f" | {e['wall_time_s']:.2f} | {e['wall_time_ratio_to_reference']:.2f} |")
    lines += ["", "Peaks over the passage (the value of largest magnitude, its sign kept, and its time; in "
              f"parentheses how much larger (+) or smaller (−) in magnitude than the {ref} peak):", "",
              "| response | " + " | ".join(methods) + " |", "|---|" + "---|" * len(methods)]
    for key, p in r["methods"][ref].get("peaks", {}).items():
        scale, unit = display_unit(p["unit"])
        cells = []
        for m in methods:
            q = r["methods"][m].get("peaks", {}).get(key)
            if q is None:
                cells.append("—")
                continue
            text = f"{q['value'] * scale:.4g} at {q['time_s']:.3g} s"
            if m != ref and p["value"] != 0 and math.isfinite(p["value"]):
                text += f" ({100 * (abs(q['value']) - abs(p['value'])) / abs(p['value']):+.2g} %)"
            cells.append(text)
        lines.append(f"| {key} ({unit}) | " + " | ".join(cells) + " |")
    keys = sorted({k for e in r["methods"].values() for k in e.get("max_rel_diff", {})})
    others = [m for m in methods if m != ref]
    lines += ["", f"Max difference from the {ref} solution over the passage, relative to its range:", "",
              "| response | " + " | ".join(others) + " |", "|---|" + "---|" * len(others)]
    for k in keys:
        lines.append(f"| {k} | " + " | ".join(f"{r['methods'][m]['max_rel_diff'].get(k, float('nan')):.2e}" for m in others) + " |")
    return "\n".join(lines) + "\n"


#: Line style of each method in ``comparison.png``.
STYLES = {"coupled": dict(color="k", lw=1.6), "iterative": dict(color="tab:red", lw=0.9, ls="--"),
          "explicit": dict(color="tab:blue", lw=0.8, ls=":")}


def plotted(ref) -> list[tuple[str, str, float, str]]:
    """What ``comparison.png`` shows, a row each: (key, label, factor from SI, unit) of the first
    deflection, the first moment and axle 1's contact force."""
    rows = []
    for q in ("deflection:", "moment:"):
        j = next((j for j, k in enumerate(ref.response_keys) if k.startswith(q)), None)
        if j is not None:
            scale, unit = display_unit(ref.response_units[j])
            rows.append((ref.response_keys[j], ref.response_keys[j], scale, unit))
    return rows + [(CONTACT_KEY, "contact force, axle 1", 1e-3, "kN")]


def _series(h, key: str) -> np.ndarray:
    """A history of one plotted key, SI units."""
    return h.contact[:, 0] if key == CONTACT_KEY else h.responses[:, h.response_keys.index(key)]


@plain_text
def _plot(runs, path: Path) -> None:
    """PNG of each method's history (left) and its difference from the reference (right, the
    first method), against time; axes in the units of :func:`display_unit`."""
    names = list(runs)
    ref_name, ref = names[0], runs[names[0]]
    rows = plotted(ref)
    fig = agg_figure((12, 2.6 * len(rows)))
    axes = np.asarray(fig.subplots(len(rows), 2, sharex=True)).reshape(len(rows), 2)
    for (key, label, scale, unit), (ax, dax) in zip(rows, axes):
        r = _series(ref, key)
        for m, h in runs.items():
            x = _series(h, key)
            ax.plot(h.t, x * scale, label=m, **STYLES.get(m, {}))
            if m != ref_name:
                n = min(len(h.t), len(ref.t))
                dax.plot(h.t[:n], (x[:n] - r[:n]) * scale, label=f"{m} − {ref_name}", **STYLES.get(m, {}))
        ax.set_ylabel(f"{label} ({unit})")
        dax.set_ylabel(f"difference ({unit})")
        dax.axhline(0.0, color="0.6", lw=0.6)
        for a in (ax, dax):
            a.grid(alpha=0.3)
            if a.get_lines():
                a.legend(fontsize=8)
    axes[0, 0].set_title("each method", fontsize=9)
    axes[0, 1].set_title(f"difference from {ref_name}", fontsize=9)
    for a in axes[-1]:
        a.set_xlabel("time (s)")
    fig.tight_layout()
    atomic_write_bytes(path, png_bytes(fig, dpi=110))
