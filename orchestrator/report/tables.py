"""The report's tables: the paper's Tables 4 and 5 beside ours, the train-model and methods tables.

Each :class:`Table` renders as a Markdown file and as an HTML fragment and keeps its content as
records for ``findings.json``. Impact factors are dimensionless, speeds in km/h.
"""
from __future__ import annotations

import html
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .data import Peak, StudyData, peak_ratio
from .layout import (
    CASE_SERIES,
    CASES,
    METHODS_TABLE,
    MISSING,
    MODEL_RESPONSES,
    MODEL_SERIES,
    SEPARATION_MARK,
    TABLE4_PAPER,
    TABLE5_PAPER,
    TRAIN_SERIES,
    Series,
    describe,
)


# ----------------------------------------------------------------------------- formatting
def fmt_I(p: Peak) -> str:
    """Impact factor of a peak, 3 decimals, † when that run separated."""
    return f"{p.I:.3f}{SEPARATION_MARK if p.separation else ''}" if p.ok else MISSING


def fmt_v(p: Peak) -> str:
    """Speed of a peak (km/h)."""
    return f"{p.speed:g}" if p.ok else MISSING


def describe_speeds(speeds: Sequence[float]) -> str:
    """Short description of a speed grid, e.g. "0-200 km/h in steps of 5 km/h (41 speeds)"."""
    if not speeds:
        return "none"
    d = np.diff(speeds)
    if len(speeds) >= 3 and np.allclose(d, d[0], rtol=0, atol=1e-9):
        return f"{speeds[0]:g}-{speeds[-1]:g} km/h in steps of {d[0]:g} km/h ({len(speeds)} speeds)"
    return f"{', '.join(f'{v:g}' for v in speeds)} km/h ({len(speeds)} speeds)"


def quick_note(speeds: Sequence[float]) -> str:
    """The caveat of a ``--quick`` study."""
    return (f"Quick run (--quick): coarse speed grid, {describe_speeds(speeds)}. Maxima and their speeds are "
            f"only resolved to this grid and may miss the peaks of the full study.")


def method_note(method: str | None) -> str:
    """The footnote naming the solution method of a table."""
    return f"Method: {method}." if method else "No results."


# ----------------------------------------------------------------------------- tables
@dataclass
class Table:
    """A table rendered both as Markdown (``<name>.md``) and as HTML.

    Attributes
    ----------
    name : str
        File stem.
    title : str
    header : list of str
    rows : list of list of str
    notes : list of str
        Footnotes (method, quick grid, separation).
    records : list of dict
        The same content as data, for ``findings.json``.
    """

    name: str
    title: str
    header: list[str]
    rows: list[list[str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    records: list[dict] = field(default_factory=list)

    def markdown(self) -> str:
        """The table as a Markdown document."""
        def line(cells):
            return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"

        out = [f"# {self.title}", "", line(self.header), "|" + "---|" * len(self.header)]
        out += [line(r) for r in self.rows]
        if self.notes:
            out += [""] + [f"- {n}" for n in self.notes]
        return "\n".join(out) + "\n"

    def html(self) -> str:
        """The table as an HTML fragment (caption, table, notes)."""
        e = html.escape
        head = "".join(f"<th>{e(c)}</th>" for c in self.header)
        body = "".join("<tr>" + "".join(f"<td>{e(c)}</td>" for c in r) + "</tr>" for r in self.rows)
        notes = "".join(f"<li>{e(n)}</li>" for n in self.notes)
        return (f'<table id="{e(self.name)}"><caption>{e(self.title)} '
                f'(<a href="{e(self.name)}.md">{e(self.name)}.md</a>)</caption>'
                f"<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"
                + (f'<ul class="notes">{notes}</ul>' if notes else ""))


def separation_notes(data: StudyData, series: Sequence[Series], method: str | None) -> list[str]:
    """Footnotes on wheel-rail separation in the runs of a table's configurations."""
    notes, total = [], 0
    for s in series:
        n, runs, speeds = data.separation(s, method)
        total += runs
        if n:
            notes.append(f"Wheel-rail separation in {n} of {runs} runs of {s.label} "
                         f"(speeds {', '.join(f'{v:g}' for v in speeds)} km/h).")
    if notes:
        notes.append(f"{SEPARATION_MARK} the maximum occurs in a run with wheel-rail separation.")
    elif total:
        notes.append("No wheel-rail separation in any run of this table.")
    return notes


def _common_notes(data: StudyData, method: str | None, quick: bool) -> list[str]:
    """Footnotes of every paper table: the method, what "ours" is and (quick run) the coarse grid."""
    notes = [f"{method_note(method)} Ours: maximum over the speeds run; {MISSING}: no data."]
    if data.contact != "bilateral":
        notes.append(f"Contact: {data.contact} (the wheels free to leave the rail; {SEPARATION_MARK}: lift-off).")
    return notes + ([quick_note(data.speeds)] if quick else [])


def _paper_table(data: StudyData, method: str | None, quick: bool, name: str, title: str, series, labels,
                 paper_values, extra_notes=()) -> Table:
    """A table of our maximum I and its speed per series, beside the paper's values."""
    header = ["Load effect"]
    for label in labels:
        header += [f"{label}: I", f"{label}: speed (km/h)", f"{label}: paper I", f"{label}: paper speed (km/h)"]
    t = Table(name, title, header)
    for key, paper in paper_values.items():
        row = [describe(key, capital=True)]
        for s, (pI, pv) in zip(series, paper):
            p = data.peak(key, s, method)
            row += [fmt_I(p), fmt_v(p), pI, f"{pv:g}"]
            t.records.append(_record(key, p, damping_case=s.case, train=s.train, paper_I=pI, paper_speed_kmh=pv))
        t.rows.append(row)
    t.notes = _common_notes(data, method, quick) + list(extra_notes) + separation_notes(data, series, method)
    return t


def table4(data: StudyData, method: str | None, quick: bool) -> Table:
    """Table 4: effect of damping (train, 10-DOF car model, damping cases 1-3)."""
    return _paper_table(data, method, quick, "table4", "Effect of damping: maximum impact factors and associated speed",
                        CASE_SERIES, [f"Case {c}" for c in CASES], TABLE4_PAPER)


def table4_contact(data: StudyData, unilateral: StudyData, method: str | None, quick: bool) -> Table:
    """Table 4 with unilateral contact beside the bilateral (the paper's) one.

    Parameters
    ----------
    data, unilateral : StudyData
        The rows of bilateral and of unilateral contact.
    method : str or None
        The solution method of both columns.
    quick : bool
        The study ran on the coarse speed grid.
    """
    header = ["Load effect"]
    for c in CASES:
        header += [f"Case {c}: I bilateral", f"Case {c}: I unilateral", f"Case {c}: speeds (km/h)"]
    t = Table("table4_contact", "Effect of damping with the wheels free to leave the rail: maximum impact factors, "
              "bilateral and unilateral contact", header)
    for key in TABLE4_PAPER:
        row = [describe(key, capital=True)]
        for s in CASE_SERIES:
            b, u = data.peak(key, s, method), unilateral.peak(key, s, method)
            row += [fmt_I(b), fmt_I(u), f"{fmt_v(b)} / {fmt_v(u)}"]
            t.records.append(_record(key, b, damping_case=s.case, contact="bilateral"))
            t.records.append(_record(key, u, damping_case=s.case, contact="unilateral"))
        t.rows.append(row)
    notes = _common_notes(data, method, quick)
    notes.append("Bilateral: the wheels always follow the rail, as in the paper (a tensile contact force is kept; "
                 f"{SEPARATION_MARK}: the maximum occurs in a run where it turned tensile). Unilateral: a wheel whose "
                 f"force would turn tensile leaves the rail and lands again ({SEPARATION_MARK}: in a run with lift-off); "
                 "speeds: bilateral / unilateral.")
    notes.append("Without suspension damping (case 3) the unilateral runs do not converge in the time step: the "
                 "wheels bounce with nothing to damp them, and I changes by 0.2-0.6 per halving of dt near 115 km/h "
                 "(benchmarks/dt_convergence.py --contact unilateral); read that column as an order of magnitude. "
                 "Cases 1 and 2 converge (|dI| < 0.006 per halving).")
    for s in CASE_SERIES:
        n, runs, speeds = unilateral.separation(s, method)
        if runs:
            land = [f for (cfg, v), f in unilateral.landing.items() if cfg == (s.case, s.train, s.model, method)]
            notes.append(f"Unilateral, {s.label}: lift-off in {n} of {runs} runs"
                         + (f" ({', '.join(f'{v:g}' for v in speeds)} km/h); largest landing impulse "
                            f"{max(land):.2f} kN s (m_w times the landing speed; rigid contact: its force is this "
                            "impulse over one step)" if n and land else "") + ".")
    t.notes = notes
    return t


def table5(data: StudyData, method: str | None, quick: bool) -> Table:
    """Table 5: effect of length of train (damping case 2, train vs solitary locomotive)."""
    return _paper_table(data, method, quick, "table5", "Effect of length of train: maximum impact factors and associated speed",
                        TRAIN_SERIES, [s.label.capitalize() for s in TRAIN_SERIES], TABLE5_PAPER,
                        ["Damping case 2, 10-DOF car model."])


def table_models(data: StudyData, method: str | None, quick: bool) -> Table:
    """Effect of train model (damping case 2, locomotive + 7 carriages), Figures 14-17 responses."""
    t = Table("table_models", "Effect of train model: maximum impact factors and associated speed",
              ["Load effect", "Model", "I", "Speed (km/h)", "ratio to car_10dof"])
    for key in MODEL_RESPONSES:
        ref = data.peak(key, MODEL_SERIES[0], method)
        for s in MODEL_SERIES:
            p = data.peak(key, s, method)
            r = peak_ratio(p, ref)
            t.rows.append([describe(key, capital=True), f"{s.label} ({s.model})", fmt_I(p), fmt_v(p),
                           f"{r:.2f}" if math.isfinite(r) else MISSING])
            t.records.append(_record(key, p, model=s.model, ratio_to_car_10dof=r))
    t.notes = (_common_notes(data, method, quick) + ["Damping case 2, locomotive + 7 carriages; "
               "the paper gives these results as Figures 14-17 only (no table)."]
               + separation_notes(data, MODEL_SERIES, method))
    return t


def table_methods(data: StudyData, quick: bool) -> Table | None:
    """Largest |I_primary - I_other| per response over matched runs (None with a single method)."""
    if len(data.methods) < 2:
        return None
    m1 = data.primary
    t = Table(METHODS_TABLE, f"Solution methods: largest difference of impact factor from the {m1} method",
              ["Load effect", "Methods", "max |ΔI|", "where", "matched runs"])
    for key in data.responses:
        for m2 in data.methods[1:]:
            d = [(abs(a - b), cfg, v) for cfg, v, a, b in data.pairs(key, m1, m2) if math.isfinite(a - b)]
            if not d:
                continue
            dm, (case, train, model), v = max(d, key=lambda x: x[0])
            t.rows.append([describe(key, capital=True), f"{m1} vs {m2}", f"{dm:.3g}",
                           f"{v:g} km/h, case {case}, {train}, {model}", str(len(d))])
            t.records.append({"response": key, "methods": [m1, m2], "max_abs_dI": dm, "speed_kmh": v,
                              "damping_case": case, "train": train, "model": model, "matched_runs": len(d)})
    t.notes = ["Matched runs: same speed, damping case, train and model."] + ([quick_note(data.speeds)] if quick else [])
    return t


def _record(key: str, p: Peak, **extra: Any) -> dict:
    """A table cell group as data for ``findings.json``: response, its wording, max I, speed, separation."""
    return {"response": key, "load_effect": describe(key, capital=True), "I": p.I, "speed_kmh": p.speed,
            "separation": p.separation, **extra}


def table_code(data: StudyData, method: str | None, quick: bool) -> Table:
    """Per configuration: the largest 1 + I beside EN 1991-2's factors, and the deck acceleration."""
    from trainbridge.models.solvers.deck_acceleration import LIMITS_M_S2

    t = Table("en1991_check", "Computed dynamic factors beside EN 1991-2, and the deck acceleration",
              ["configuration", "largest 1 + I (response @ km/h)", "Phi_2", "Phi_3", "1 + phi' + 0.5 phi'' there",
               "max deck acceleration (m/s2) @ km/h", "ballasted 3.5 / direct 5 m/s2"])
    for cfg in sorted(c for c in data.configs if c[3] == method):
        s = Series(f"case {cfg[0]}, {cfg[1]}, {cfg[2]}", "o", *cfg[:3])
        peaks = [(data.peak(k, s, method), k) for k in data.responses]
        peaks = [(p, k) for p, k in peaks if p.ok]
        code = {v: c for (c_, v), c in data.code.items() if c_ == cfg and np.isfinite(c).any()}
        if not peaks or not code:
            continue
        p, k = max(peaks, key=lambda pk: pk[0].I)
        phi2, phi3, annex, _ = code.get(p.speed, (math.nan,) * 4)
        v_acc, acc = max(((v, c[3]) for v, c in code.items()), key=lambda va: -1.0 if math.isnan(va[1]) else va[1])
        ok = "/".join("ok" if acc <= lim else "exceeded" for lim in LIMITS_M_S2.values()) if math.isfinite(acc) else MISSING
        t.rows.append([s.label, f"{1 + p.I:.3f} ({k} @ {p.speed:g})", f"{phi2:.3f}", f"{phi3:.3f}", f"{annex:.3f}",
                       f"{acc:.2f} @ {v_acc:g}" if math.isfinite(acc) else MISSING, ok])
        t.records.append({"case": cfg[0], "train": cfg[1], "model": cfg[2], "response": k, "speed_kmh": p.speed,
                          "one_plus_I": 1 + p.I, "phi2": phi2, "phi3": phi3, "annex_c": annex,
                          "deck_acc_m_s2": acc, "deck_acc_speed_kmh": v_acc})
    t.notes = ["Phi_2, Phi_3: EN 1991-2 6.4.5.2 of the determinant length ([study] determinant_length_m, by "
               "default Table 6.2's rule for main girders over the bridge's spans); 1 + phi' + 0.5 phi'': Annex C, "
               "carefully maintained track, at the speed of the largest 1 + I and the bridge's first frequency.",
               "Deck acceleration: the largest vertical acceleration of any deck node, modes up to the greatest of "
               "30 Hz, 1.5 f0 and f3 (EN 1990 A2.4.4.2.1).",
               "A screening, not the code check itself: EN 1991-2 6.4.6.5 compares the dynamic effect of the "
               "real trains or HSLM, (1 + phi'_dyn + phi''/2) times their static effect, with Phi times LM71 "
               "(alpha-classified); Annex C applies up to 200 km/h.", method_note(method)]
    if quick:
        t.notes.append(quick_note(data.speeds))
    return t


def _hslm_order(name: str) -> int:
    """HSLM-A1 ... A10, then HSLM-B."""
    return int(name[len("hslm_a"):]) if name.startswith("hslm_a") else 99


def table_hslm(data: StudyData, method: str | None, quick: bool) -> Table:
    """The HSLM envelope: per response, the largest I over every HSLM train and speed run."""
    t = Table("hslm_envelope", "Envelope of the HSLM trains (EN 1991-2 Annex E)",
              ["response", "damping case", "max I", "train @ km/h", "1 + I"])
    cfgs = sorted((c for c in data.configs if c[3] == method and c[1].startswith("hslm_")),
                  key=lambda c: (c[0], _hslm_order(c[1]), c[2]))
    for case in sorted({c[0] for c in cfgs}):
        for k in data.responses:
            best = None
            for cfg in (c for c in cfgs if c[0] == case):
                p = data.peak(k, Series(cfg[1], "o", *cfg[:3]), method)
                if p.ok and (best is None or p.I > best[0].I):
                    best = (p, cfg)
            if best is None:
                continue
            p, cfg = best
            t.rows.append([describe(k), str(case), fmt_I(p), f"{cfg[1].upper().replace('_', '-')} ({cfg[2]}) @ {p.speed:g}",
                           f"{1 + p.I:.3f}"])
            t.records.append({"response": k, "case": case, "I": p.I, "train": cfg[1], "model": cfg[2],
                              "speed_kmh": p.speed})
    t.notes = [f"Trains: {', '.join(sorted({c[1] for c in cfgs}, key=_hslm_order))}; speeds "
               f"{describe_speeds(data.speeds)}.", method_note(method)]
    return t


def build_tables(data: StudyData, quick: bool, unilateral: StudyData | None = None) -> list[Table]:
    """Tables 4, 5, the train-model table, the EN 1991-2 check and (several methods) the methods table;
    with runs of unilateral contact (``unilateral``), Table 4 of both contact laws beside it."""
    m = data.primary
    tables = [table4(data, m, quick)]
    if unilateral is not None:
        mu = m if m in unilateral.methods else unilateral.primary
        if any(unilateral.separation(s, mu)[1] for s in CASE_SERIES):  # Table 4's configurations were run
            tables.append(table4_contact(data, unilateral, mu, quick))
    tables += [table5(data, m, quick), table_models(data, m, quick)]
    extra = [table_code(data, m, quick), table_hslm(data, m, quick)]
    t = table_methods(data, quick)
    return tables + [x for x in extra if x.rows] + ([t] if t is not None and t.rows else [])

