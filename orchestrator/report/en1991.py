"""The report of an EN 1991-2 dynamic check (``[study] kind = "en1991"``): tables, figures, one page.

:func:`write_en_report` writes, from an :class:`~trainbridge.orchestrator.en1991.EnCheck` and the
study's rows:

* ``en1991_check.md``: per monitored response, the envelope over all trains and speeds of the
  dynamic effect, ``phi'_dyn``, ``1 + phi'_dyn + phi''/2`` against ``Phi``, the static load
  models' effects times ``Phi``, and the governing value with the train and speed that give it;
* ``en1991_trains.md``: per train, its largest factor, its largest deck acceleration and its
  resonance speeds; ``en1991_static.md``: LM71 and SW effects and where they stand;
* ``en_factor_<response>.png`` (``1 + phi'_dyn`` against speed, one line per train, ``Phi``
  drawn, resonance speeds marked), ``en_deck_acceleration.png`` (against speed, with the limits),
  ``en_envelope_along_deck.png`` (the envelope of every response beside ``Phi``);
* ``en1991.json`` (every number) and ``report.html``.
"""
from __future__ import annotations

import html
import json
import logging
import math
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..en1991 import EnCheck, ResponseCheck, Where, natural_key, train_label
from ..io import atomic_write_bytes, atomic_write_text
from ..spec import Scenario
from .data import run_counts
from .figures import agg_figure, plain_text, png_bytes
from .page import CSS, hms
from .tables import Table, describe_speeds, quick_note

log = logging.getLogger(__name__)

#: Display unit of each SI unit: (label, scale).
DISPLAY = {"N m": ("kN m", 1e-3), "N": ("kN", 1e-3), "m": ("mm", 1e3)}


def _fmt(value: float, unit: str) -> str:
    """A value in its display unit (kN m, kN, mm), 4 significant digits."""
    label, scale = DISPLAY.get(unit, (unit, 1.0))
    return f"{value * scale:.4g} {label}" if math.isfinite(value) else "no value"


def _at(w: Where) -> str:
    return f"{train_label(w.train)} @ {w.speed_kmh:g} km/h" if w.train else "no run"


def _phi_name(check: EnCheck) -> str:
    return "Φ2" if check.options.track == "careful" else "Φ3"


def _pp_name(check: EnCheck) -> str:
    return "φ''/2" if check.options.track == "careful" else "φ''"


def check_table(check: EnCheck, quick: bool) -> Table:
    """``en1991_check.md``: one row per monitored response, each the envelope over the study."""
    phi, pp = _phi_name(check), _pp_name(check)
    models = list(check.context.models)
    header = ["response", "max |y_dyn| (train @ speed)", "max φ'dyn (train @ speed)",
              f"max 1 + φ'dyn + {pp} (train @ speed)", phi, *[f"{m} static" for m in models],
              f"{phi} × static", f"(1 + φ'dyn + {pp}) × y_stat (train @ speed)", "governing"]
    t = Table("en1991_check", "EN 1991-2 6.4.6.5: the dynamic check, envelope over all trains and speeds", header)
    for r in check.responses:
        dyn = r.design_dynamic
        t.rows.append([
            r.key, f"{_fmt(r.dynamic.value, r.unit)} ({_at(r.dynamic)})", f"{r.phi_dyn.value:.3f} ({_at(r.phi_dyn)})",
            f"{r.factor.value:.3f} ({_at(r.factor)})", f"{r.Phi:.3f}",
            *[_fmt(abs(r.static[m].value), r.unit) if m in r.static else "no value" for m in models],
            f"{_fmt(r.design_static, r.unit)} ({r.static_model})",
            f"{_fmt(dyn.value, r.unit)} ({_at(dyn)})",
            f"{_fmt(r.governing_value, r.unit)}: "
            + (f"dynamic, {_at(dyn)}" if r.governing == "dynamic" else f"{phi} × {r.governing}")])
        t.records.append(r.as_dict())
    t.notes = _notes(check, quick)
    return t


def _notes(check: EnCheck, quick: bool) -> list[str]:
    c, o = check.context, check.options
    notes = [(f"n0 = {c.n0_hz:.3f} Hz, L_Φ = {c.L_phi_m:g} m, Φ2 = {check.Phi2:.3f}, Φ3 = {check.Phi3:.3f}; "
              f"{'carefully maintained' if o.track == 'careful' else 'standard'} track: {_phi_name(check)} and "
              f"{_pp_name(check)} (Annex C, of each run's speed)."),
             (f"Static load models {', '.join(c.models)} with α = {o.alpha:g} (LM71 and SW/0; SW/2 without α), "
              "worst placement on each response's influence line; magnitudes."),
             f"Time step {check.dt_s:g} s; modes up to {c.cutoff_hz:.1f} Hz (EN 1991-2 6.4.6.5(4))."]
    if quick:
        notes.append(quick_note(list(check.speeds_kmh)))
    return notes


def trains_table(check: EnCheck, rows: Sequence[dict]) -> Table:
    """``en1991_trains.md``: per train its largest factor, deck acceleration and resonance speeds."""
    pp = _pp_name(check)
    t = Table("en1991_trains", "Per train: largest 1 + φ'dyn, deck acceleration, resonance speeds",
              ["train", "largest 1 + φ'dyn (response @ speed)", "max deck acceleration (m/s²) @ speed",
               f"limit {check.limit_m_s2:g} m/s²", "resonance speeds v = n0 λ / i (km/h)"])
    best: dict[str, tuple[float, str, float]] = {}
    for r in rows:
        I = float(r["I"])
        if math.isfinite(I) and (r["train"] not in best or I > best[r["train"]][0]):
            best[r["train"]] = (I, str(r["response"]), float(r["speed_kmh"]))
    for train in check.trains:
        I, key, v = best.get(train, (math.nan, "", math.nan))
        acc = check.acceleration_by_train[train]
        ok = "no value" if not math.isfinite(acc.value) else ("ok" if acc.value <= check.limit_m_s2 else "exceeded")
        res = ", ".join(f"{s:g}" for s in check.resonances_kmh.get(train, ())) or "none in the speeds run"
        t.rows.append([train_label(train), f"{1 + I:.3f} ({key} @ {v:g} km/h)",
                       f"{acc.value:.3g} @ {acc.speed_kmh:g} km/h", ok, res])
        t.records.append({"train": train, "factor": 1 + I, "response": key, "speed_kmh": v,
                          "deck_acceleration": acc.as_dict(), "resonances_kmh": list(check.resonances_kmh.get(train, ()))})
    t.notes = [(f"{pp} is not included in this column; EN 1990 A2.4.4.2.1: 3.5 m/s² ballasted, 5 m/s² direct "
                f"fastening ({'ballasted' if check.options.ballasted else 'direct fastening'} here).")]
    return t


def static_table(check: EnCheck) -> Table:
    """``en1991_static.md``: each static load model's effect and where it stands."""
    t = Table("en1991_static", "Static load models (EN 1991-2 6.3) on the influence lines",
              ["response", "model", "α", "effect (signed)", "position (m)"])
    for r in check.responses:
        for m, e in r.static.items():
            t.rows.append([r.key, m, f"{e.alpha:g}", _fmt(e.value, r.unit), f"{e.position_m:.2f}"])
            t.records.append({"response": r.key, **e.as_dict()})
    t.notes = ["LM71: position of the centre of its four axles; SW: start of its first loaded length."]
    return t


# ----------------------------------------------------------------------------- figures
def _curves(rows: Sequence[dict], response: str, column: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per train (natural order), speeds and values of a column for one response."""
    pts: dict[str, dict[float, float]] = {}
    for r in rows:
        if r["response"] == response:
            pts.setdefault(str(r["train"]), {})[float(r["speed_kmh"])] = float(r[column])
    out = {}
    for train in sorted(pts, key=natural_key):
        v = np.array(sorted(pts[train]))
        out[train] = (v, np.array([pts[train][x] for x in v]))
    return out


def _colours(n: int):
    import matplotlib

    cmap = matplotlib.colormaps["tab10" if n <= 10 else "tab20"]
    return [cmap(k % cmap.N) for k in range(n)]


@plain_text
def plot_factor(check: EnCheck, rows: Sequence[dict], r: ResponseCheck) -> bytes:
    """1 + phi'_dyn of one response against speed, one line per train, Phi and the resonances."""
    fig = agg_figure((8.0, 4.6))
    ax = fig.subplots()
    curves = _curves(rows, r.key, "I")
    for (train, (v, I)), colour in zip(curves.items(), _colours(len(curves))):
        ax.plot(v, 1.0 + I, lw=1.2, color=colour, label=train_label(train))
        for s in check.resonances_kmh.get(train, ()):
            ax.axvline(s, color=colour, lw=0.6, ls=":", alpha=0.8)
    ax.axhline(r.Phi, color="k", lw=1.4, ls="--", label=f"{_phi_name(check)} = {r.Phi:.3f}")
    ax.set_xlabel("speed (km/h)")
    ax.set_ylabel("1 + φ'dyn")
    ax.set_title(f"{check.name}: {r.key} (dotted: resonance speeds n0 λ / i)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    return png_bytes(fig, dpi=110)


@plain_text
def plot_acceleration(check: EnCheck, rows: Sequence[dict]) -> bytes:
    """The largest deck acceleration of each run against speed, one line per train, with the limits."""
    from trainbridge.models.solvers.deck_acceleration import LIMITS_M_S2

    fig = agg_figure((8.0, 4.6))
    ax = fig.subplots()
    first = rows[0]["response"] if rows else ""
    curves = _curves(rows, first, "deck_acc_m_s2")
    for (train, (v, a)), colour in zip(curves.items(), _colours(len(curves))):
        ax.plot(v, a, lw=1.2, color=colour, label=train_label(train))
    for (name, limit), style in zip(LIMITS_M_S2.items(), ("--", ":")):
        ax.axhline(limit, color="k", ls=style, lw=1.0, label=f"{name.replace('_', ' ')}: {limit:g} m/s²")
    ax.set_xlabel("speed (km/h)")
    ax.set_ylabel("max vertical deck acceleration (m/s²)")
    ax.set_title(f"{check.name}: deck acceleration (EN 1990 A2.4.4.2.1)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    return png_bytes(fig, dpi=110)


@plain_text
def plot_envelope(check: EnCheck) -> bytes:
    """The envelope of 1 + phi'_dyn of every response (bars, in the order along the deck) beside Phi."""
    fig = agg_figure((8.0, 4.2))
    ax = fig.subplots()
    names = [r.key for r in check.responses]
    values = [1.0 + r.phi_dyn.value for r in check.responses]
    ax.bar(range(len(names)), values, color="tab:blue", label="envelope of 1 + φ'dyn over all trains and speeds")
    for k, r in enumerate(check.responses):
        ax.annotate(train_label(r.phi_dyn.train), (k, values[k]), ha="center", va="bottom", fontsize=7)
    ax.axhline(check.Phi, color="k", ls="--", lw=1.2, label=f"{_phi_name(check)} = {check.Phi:.3f}")
    ax.set_xticks(range(len(names)))
    ax.set_xticklabels(names, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("1 + φ'dyn")
    ax.set_ylim(0, max(values + [check.Phi]) * 1.2)
    ax.set_title(f"{check.name}: envelope along the deck", fontsize=9)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.3), ncol=2)
    fig.tight_layout()
    return png_bytes(fig, dpi=110)


def figure_name(key: str) -> str:
    """``moment:mid`` -> ``en_factor_moment_mid.png`` (a safe file name)."""
    return "en_factor_" + re.sub(r"[^A-Za-z0-9]+", "_", key).strip("_") + ".png"


def write_en_figures(check: EnCheck, rows: Sequence[dict], out: Path) -> list[tuple[str, str]]:
    """Every figure of the check: ``(file, caption)``; a figure that fails is logged and left out."""
    jobs = [(figure_name(r.key), f"1 + φ'dyn of {r.key} against speed, one line per train, with {_phi_name(check)}",
             lambda r=r: plot_factor(check, rows, r)) for r in check.responses]
    jobs += [("en_deck_acceleration.png", "Largest deck acceleration against speed, with the limits",
              lambda: plot_acceleration(check, rows)),
             ("en_envelope_along_deck.png", "Envelope of 1 + φ'dyn of every response (the train giving it)",
              lambda: plot_envelope(check))]
    done = []
    for name, caption, draw in jobs:
        try:
            atomic_write_bytes(out / name, draw())
            done.append((name, caption))
        except Exception as exc:  # the numbers are written: say which figure is missing
            log.warning("report: %s not drawn: %s: %s", name, type(exc).__name__, exc)
    return done


# ----------------------------------------------------------------------------- page
def verdicts(check: EnCheck) -> list[str]:
    """The check's conclusions, one sentence each."""
    out = []
    for r in check.responses:
        how = (f"the dynamic result, {_at(r.design_dynamic)}" if r.governing == "dynamic"
               else f"{_phi_name(check)} × {r.governing}")
        out.append(f"{r.key}: {_fmt(r.governing_value, r.unit)}, governed by {how}; "
                   f"1 + φ'dyn up to {1 + r.phi_dyn.value:.3f} ({_at(r.phi_dyn)}) against {_phi_name(check)} = {r.Phi:.3f}.")
    a = check.acceleration
    if math.isfinite(a.value):
        state = "within" if a.value <= check.limit_m_s2 else "exceeds"
        out.append(f"Deck acceleration: {a.value:.3g} m/s² ({_at(a)}) {state} the limit of {check.limit_m_s2:g} m/s² "
                   f"({'ballasted' if check.options.ballasted else 'direct fastening'}).")
    else:
        out.append("Deck acceleration: not computed (no run has one).")
    return out


def render_page(check: EnCheck, scenario: Scenario, tables: Sequence[Table], figures: Sequence[tuple[str, str]],
                quick: bool, failures: Sequence[dict], wall_time_s: float, n_runs: int) -> str:
    """The whole ``report.html`` of the check (``n_runs``: the runs with results)."""
    e = html.escape
    title = f"EN 1991-2 dynamic check: {check.name}"
    c = check.context
    model = "the modal bridge" if scenario.bridge.reduction is not None else "the full FE model"
    facts = [("Bridge", (f"{scenario.bridge.preset}, {model}; n0 = {c.n0_hz:.3f} Hz, L_Φ = {c.L_phi_m:g} m, modes "
                         f"up to {c.cutoff_hz:.1f} Hz; damping {dict(scenario.bridge.damping.items)}")),
             ("Trains", ", ".join(train_label(t) for t in check.trains)),
             ("Speeds", describe_speeds(list(check.speeds_kmh))),
             ("Time step", f"{check.dt_s:g} s"),
             ("Runs", f"{n_runs} with results, {len(failures)} failed"),
             ("Wall time", f"{wall_time_s:.1f} s ({hms(wall_time_s)})")]
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">', f"<title>{e(title)}</title>",
             f"<style>{CSS}</style></head><body>", f"<h1>{e(title)}</h1>"]
    if quick:
        parts.append(f'<p class="quick">{e(quick_note(list(check.speeds_kmh)))}</p>')
    parts.append("<ul>" + "".join(f"<li><b>{e(k)}:</b> {e(v)}</li>" for k, v in facts) + "</ul>")
    parts.append("<h2>Conclusions</h2><ul>" + "".join(f"<li>{e(v)}</li>" for v in verdicts(check)) + "</ul>")
    parts += ["<h2>Tables</h2>", *[t.html() for t in tables], "<h2>Figures</h2>"]
    parts += [f'<figure><a href="{e(f)}"><img src="{e(f)}" alt="{e(f)}"></a><figcaption>{e(cap)}</figcaption></figure>'
              for f, cap in figures]
    files = [f"{t.name}.md" for t in tables] + ["en1991.json", "impact_factors.csv"]
    parts.append("<h2>Files</h2><ul>" + "".join(f'<li><a href="{e(f)}">{e(f)}</a></li>' for f in files) + "</ul>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def write_en_report(check: EnCheck, rows: list[dict], out: Path, *, scenario: Scenario, quick: bool,
                    failures: list[dict], wall_time_s: float) -> None:
    """Write the check's tables, figures, ``en1991.json`` and ``report.html`` into ``out``.

    Parameters
    ----------
    check : EnCheck
    rows : list of dict
        The study's long-format rows (:func:`..study_rows.rows_of`).
    out : Path
    scenario : Scenario
    quick : bool
        The coarse ``--quick`` speed grid was run.
    failures : list of dict
        Failed runs.
    wall_time_s : float
        The study's wall time, s.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tables = [check_table(check, quick), trains_table(check, rows), static_table(check)]
    for t in tables:
        atomic_write_text(out / f"{t.name}.md", t.markdown())
    figures = write_en_figures(check, rows, out)
    atomic_write_text(out / "en1991.json", json.dumps(_finite(check.as_dict()), indent=1, allow_nan=False) + "\n")
    n_runs = run_counts(rows, failures).with_results  # by run id: every damping case, contact and method
    atomic_write_text(out / "report.html", render_page(check, scenario, tables, figures, quick, failures, wall_time_s,
                                                       n_runs))
    log.info("report: wrote %s (EN 1991-2 check, %d figures)", out / "report.html", len(figures))


def _finite(x):
    """``x`` with its NaN and infinite floats as None (JSON has no NaN)."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
