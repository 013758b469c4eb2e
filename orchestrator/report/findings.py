"""Findings: the paper's statements of section 5, each checked against our numbers, and ``findings.json``.

Each finder returns a :class:`Finding` whose verdict (``agrees``, ``differs`` or ``insufficient
data``) follows a stated rule from the maximum impact factors (dimensionless) and their speeds (km/h).
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .data import Peak, StudyData, peak_ratio
from .layout import (
    CASE_SERIES,
    CASES,
    MAIN_SPAN,
    MODEL_RESPONSES,
    MODEL_SERIES,
    PAPER,
    SHORT_CABLES,
    SIDE_SPAN,
    TABLE4_PAPER,
    TABLE5_PAPER,
    TOWER,
    TRAIN_SERIES,
    Series,
)

if TYPE_CHECKING:
    from .tables import Table

PAPER_STATEMENTS = {
    "side_spans_high": "The impact effects based on the bending of deck are generally high at the side spans "
                       "(i.e., sections G, B and H) but are much lower around the main span (i.e., Sections S and M).",
    "tower_moderate": "At the tower, the impact effects are moderate (i.e., Sections R and S).",
    "short_cables": "Most of the cables are subject to a very small impact effects. Exceptions are the short "
                    "cables (e.g., Cables 22 and 23) which exhibit small to moderate impact effects.",
    "deflection_small": "The impact effects based on deflection are normally close to zero, as shown in "
                        "Figure 8 for Section M of the deck.",
    "damping_reduces": "Damping is generally effective to reduce the amount of impact.",
    "peak_speed": "It is observed that the maximum impact factors are mostly concentrated in the speed range "
                  "of 90-100 km/h.",
    "separation": "When no damping is assumed (i.e., damping Case 3), separation between the train and the "
                  "bridge is detected. [...] damping Case 2 [...] does not give rise to any separation.",
    "locomotive_higher": "With the exception of the impact factor based on bending at Section H of deck, the "
                         "impact effects of a solitary locomotive are more significant than those of an entire train.",
    "train_higher_at_H": "[...] with the exception of the impact factor based on bending at Section H of deck "
                         "(Table 5: train 1.10, solitary locomotive 1.03).",
    "force_mass_lower": "The moving force and moving mass models far underestimate the impact effects.",
    "two_axle_higher": "The model with 2 axles of 2-d.o.f. moving vehicles tends to overestimate the impact effects.",
    "four_axle_closest": "The model with 4 axles of 2-d.o.f. moving vehicles tends to give fairly close "
                         "prediction of impact effects.",
}


# ----------------------------------------------------------------------------- findings
@dataclass
class Finding:
    """One statement of the paper checked against our numbers.

    Attributes
    ----------
    id : str
    topic : str
    ours : str
        What our numbers show.
    paper : str
        The paper's statement.
    verdict : str
        ``agrees``, ``differs`` or ``insufficient data``.
    rule : str
        How the verdict is decided from the numbers.
    data : dict
        The numbers behind it.
    """

    id: str
    topic: str
    ours: str
    paper: str
    verdict: str
    rule: str
    data: dict = field(default_factory=dict)


def _finding(fid: str, topic: str, ok: bool | None, ours: str, rule: str, data: dict) -> Finding:
    """A :class:`Finding` with the paper's statement ``fid`` and the verdict of ``ok`` (None: no data)."""
    verdict = "insufficient data" if ok is None else ("agrees" if ok else "differs")
    return Finding(fid, topic, ours, PAPER_STATEMENTS[fid], verdict, rule, data)


def _mean(xs: Sequence[float]) -> float:
    """Mean of a sequence, NaN when it is empty."""
    return float(np.mean(xs)) if len(xs) else math.nan


def _case_peaks(data: StudyData, method: str | None, keys: Iterable[str], case: int) -> dict[str, float]:
    """Finite max I of the given responses for one damping case (train, 10-DOF model)."""
    s = CASE_SERIES[case - 1]
    peaks = {k: data.peak(k, s, method) for k in keys}
    return {k: p.I for k, p in peaks.items() if p.ok}


def find_side_spans(data: StudyData, method: str | None) -> Finding:
    """Deck bending: side spans (G, B, H) above the main span (S, M) in every damping case."""
    per_case, parts = {}, []
    for c in CASES:
        side, main = _case_peaks(data, method, SIDE_SPAN, c), _case_peaks(data, method, MAIN_SPAN, c)
        if side and main:
            per_case[c] = {"side_span_mean": _mean(list(side.values())), "main_span_mean": _mean(list(main.values()))}
            parts.append(f"case {c}: {per_case[c]['side_span_mean']:.3f} vs {per_case[c]['main_span_mean']:.3f}")
    ok = None if not per_case else all(d["side_span_mean"] > d["main_span_mean"] for d in per_case.values())
    n = sum(d["side_span_mean"] > d["main_span_mean"] for d in per_case.values())
    ours = ("Mean max I of deck bending at side-span sections G, B, H vs main-span sections S, M: "
            + "; ".join(parts) + f"; side spans higher in {n} of {len(per_case)} damping cases." if per_case
            else "No deck bending results at both side-span and main-span sections.")
    return _finding("side_spans_high", "effect of damping (Table 4)", ok, ours,
                    "agrees if the side-span mean exceeds the main-span mean in every damping case run", per_case)


def find_tower_moderate(data: StudyData, method: str | None) -> Finding:
    """Tower bending (R, S): between the main-span and side-span deck values."""
    per_case, parts = {}, []
    for c in CASES:
        side, main = _case_peaks(data, method, SIDE_SPAN, c), _case_peaks(data, method, MAIN_SPAN, c)
        tower = _case_peaks(data, method, TOWER, c)
        if side and main and tower:
            d = {"side_span_mean": _mean(list(side.values())), "main_span_mean": _mean(list(main.values())),
                 "tower_mean": _mean(list(tower.values()))}
            per_case[c] = d
            parts.append(f"case {c}: tower {d['tower_mean']:.3f} (deck main span {d['main_span_mean']:.3f}, "
                         f"side spans {d['side_span_mean']:.3f})")
    between = [d["main_span_mean"] < d["tower_mean"] < d["side_span_mean"] for d in per_case.values()]
    ok = all(between) if per_case else None
    ours = ("Mean max I at tower sections R, S: " + "; ".join(parts)
            + f"; between main and side spans in {sum(between)} of {len(per_case)} cases." if per_case
            else "No tower and deck bending results to compare.")
    return _finding("tower_moderate", "effect of damping (Table 4)", ok, ours,
                    "'moderate' = tower mean between the main-span and side-span deck means, in every damping case run",
                    per_case)


def find_short_cables(data: StudyData, method: str | None) -> Finding:
    """Short cables 22 and 23 above every other monitored cable."""
    cables = [k for k in TABLE4_PAPER if k.startswith("tension:")]
    per_case, parts = {}, []
    for c in CASES:
        peaks = _case_peaks(data, method, cables, c)
        short = [peaks[k] for k in SHORT_CABLES if k in peaks]
        other = [v for k, v in peaks.items() if k not in SHORT_CABLES]
        if short and other:
            per_case[c] = {"short_cables_min": min(short), "other_cables_max": max(other), "peaks": peaks}
            parts.append(f"case {c}: cables 22/23 at least {min(short):.3f}, other cables at most {max(other):.3f}")
    ok = all(d["short_cables_min"] > d["other_cables_max"] for d in per_case.values()) if per_case else None
    ours = "; ".join(parts) + "." if per_case else "No results for cables 22/23 and other cables."
    return _finding("short_cables", "effect of damping (Table 4)", ok, ours,
                    "agrees if both cables 22 and 23 exceed every other monitored cable, in every damping case run",
                    per_case)


def find_deflection_small(data: StudyData, method: str | None, threshold: float = 0.1) -> Finding:
    """Deflection at Section M: impact factor close to zero (below ``threshold``)."""
    peaks = {c: _case_peaks(data, method, ["deflection:M"], c).get("deflection:M") for c in CASES}
    peaks = {c: v for c, v in peaks.items() if v is not None}
    ok = all(v < threshold for v in peaks.values()) if peaks else None
    ours = ("Max I based on deflection at Section M of deck: "
            + "; ".join(f"case {c}: {v:.3f}" for c, v in peaks.items()) + "." if peaks
            else "No deflection results at Section M.")
    return _finding("deflection_small", "effect of damping (Figure 8)", ok, ours,
                    f"'close to zero' = max I below {threshold} in every damping case run", {"max_I": peaks})


def find_damping(data: StudyData, method: str | None) -> Finding:
    """Mean max impact factor of the Table 4 responses decreases as damping increases."""
    peaks = {c: _case_peaks(data, method, TABLE4_PAPER, c) for c in CASES}
    cases = [c for c in CASES if peaks[c]]
    common = [k for k in TABLE4_PAPER if all(k in peaks[c] for c in cases)]
    if len(cases) < 2 or not common:
        return _finding("damping_reduces", "effect of damping (Table 4)", None,
                        "Fewer than two damping cases with common results.",
                        "mean over Table 4 responses of max I must decrease from case 3 to case 1", {})
    means = {c: _mean([peaks[c][k] for k in common]) for c in cases}
    ok = all(means[a] < means[b] for a, b in zip(cases, cases[1:]))
    monotone = sum(all(peaks[a][k] <= peaks[b][k] for a, b in zip(cases, cases[1:])) for k in common)
    ours = ("Mean over " + f"{len(common)} Table 4 responses of max I: "
            + "; ".join(f"case {c}: {means[c]:.3f}" for c in cases)
            + f" (case 1 full damping, 2 half, 3 none); max I does not increase with damping in "
              f"{monotone} of {len(common)} responses.")
    return _finding("damping_reduces", "effect of damping (Table 4)", ok, ours,
                    "agrees if the mean max I strictly decreases from case 3 (no damping) to case 1 (full damping)",
                    {"mean_max_I": means, "responses": common, "monotone_responses": monotone})


def find_peak_speed(data: StudyData, method: str | None, lo: float = 90.0, hi: float = 100.0) -> Finding:
    """Most Table 4 maxima lie between ``lo`` and ``hi`` km/h."""
    speeds = [data.peak(k, s, method) for k in TABLE4_PAPER for s in CASE_SERIES]
    speeds = [p.speed for p in speeds if p.ok]
    n_in = sum(lo <= v <= hi for v in speeds)
    ok = n_in > len(speeds) / 2 if speeds else None
    ours = (f"{n_in} of {len(speeds)} Table 4 maxima occur between {lo:g} and {hi:g} km/h." if speeds
            else "No Table 4 results.")
    return _finding("peak_speed", "effect of damping (Table 4)", ok, ours,
                    f"agrees if more than half of the Table 4 maxima lie in [{lo:g}, {hi:g}] km/h",
                    {"peak_speeds_kmh": speeds, "in_range": n_in})


def find_separation(data: StudyData, method: str | None) -> Finding:
    """Wheel-rail separation in some damping case 3 run and in no case 2 run."""
    sep = {}
    for c in CASES:
        series = [s for s in CASE_SERIES + TRAIN_SERIES if s.case == c]
        counts = [data.separation(s, method) for s in series]
        n, runs = sum(x[0] for x in counts), sum(x[1] for x in counts)
        if runs:
            sep[c] = {"runs_with_separation": n, "runs": runs}
    if 2 not in sep or 3 not in sep:
        return _finding("separation", "effect of length of train (section 5.2)", None,
                        "Damping cases 2 and 3 were not both run.",
                        "agrees if separation occurs in case 3 and never in case 2", sep)
    ok = sep[3]["runs_with_separation"] > 0 and sep[2]["runs_with_separation"] == 0
    ours = "; ".join(f"case {c}: separation in {d['runs_with_separation']} of {d['runs']} runs" for c, d in sep.items()) + "."
    return _finding("separation", "effect of length of train (section 5.2)", ok, ours,
                    "agrees if separation occurs in some case-3 run and in no case-2 run (train and locomotive)", sep)


def _train_peaks(data: StudyData, method: str | None, key: str) -> tuple[Peak, Peak]:
    """Max impact factor of one response for the train and for the solitary locomotive."""
    return data.peak(key, TRAIN_SERIES[0], method), data.peak(key, TRAIN_SERIES[1], method)


def find_locomotive(data: StudyData, method: str | None) -> Finding:
    """Solitary locomotive above the train in most Table 5 responses other than moment H."""
    pairs = {k: _train_peaks(data, method, k) for k in TABLE5_PAPER if k != "moment:H"}
    pairs = {k: (t.I, l.I) for k, (t, l) in pairs.items() if t.ok and l.ok}
    n = sum(l > t for t, l in pairs.values())
    ok = n > len(pairs) / 2 if pairs else None
    ours = (f"The solitary locomotive gives a higher max I than the train in {n} of {len(pairs)} Table 5 "
            "responses other than moment H." if pairs else "No train and locomotive results to compare.")
    return _finding("locomotive_higher", "effect of length of train (Table 5)", ok, ours,
                    "agrees if the locomotive is higher in more than half of the Table 5 responses other than moment H",
                    {"train_vs_locomotive_max_I": pairs, "locomotive_higher": n})


def find_train_at_H(data: StudyData, method: str | None) -> Finding:
    """At Section H of deck the train's max impact factor is at least the locomotive's."""
    t, l = _train_peaks(data, method, "moment:H")
    ok = (t.I >= l.I) if t.ok and l.ok else None
    ours = (f"Max I of bending at Section H of deck: train {t.I:.3f}, solitary locomotive {l.I:.3f}."
            if ok is not None else "No train and locomotive results at Section H.")
    return _finding("train_higher_at_H", "effect of length of train (Table 5)", ok, ours,
                    "agrees if the train's max I at Section H is at least the locomotive's",
                    {"train": t.I, "locomotive": l.I})


def _model_ratios(data: StudyData, method: str | None, s: Series) -> dict[str, dict[str, float]]:
    """Per Figure 14-17 response: max I of a model and of the 10-DOF train model."""
    out = {}
    for key in MODEL_RESPONSES:
        p, ref = data.peak(key, s, method), data.peak(key, MODEL_SERIES[0], method)
        if p.ok and ref.ok:
            out[key] = {"model": p.I, "car_10dof": ref.I, "ratio": peak_ratio(p, ref)}
    return out


def _model_series(model: str) -> Series:
    """The :data:`MODEL_SERIES` entry of a train model."""
    return next(s for s in MODEL_SERIES if s.model == model)


def _compare_models(data: StudyData, method: str | None, models: Sequence[str], higher: bool) -> tuple[bool | None, str, dict]:
    """Whether each model is below (or above) the 10-DOF model in most responses."""
    verdicts, parts, record = [], [], {}
    for m in models:
        r = _model_ratios(data, method, _model_series(m))
        if not r:
            continue
        n = sum((d["model"] > d["car_10dof"]) if higher else (d["model"] < d["car_10dof"]) for d in r.values())
        verdicts.append(n > len(r) / 2)
        ratios = [d["ratio"] for d in r.values() if math.isfinite(d["ratio"])]
        parts.append(f"{_model_series(m).label}: {'higher' if higher else 'lower'} in {n} of {len(r)} responses"
                     + (f" (mean ratio {_mean(ratios):.2f})" if ratios else ""))
        record[m] = {"responses": r, "count": n}
    ok = all(verdicts) if len(verdicts) == len(models) else None
    return ok, "; ".join(parts), record


def find_force_mass(data: StudyData, method: str | None) -> Finding:
    """Moving force and moving mass models below the 10-DOF train model."""
    ok, text, rec = _compare_models(data, method, ("moving_force_4axle", "moving_mass_4axle"), higher=False)
    ours = (f"Max I relative to the 10-DOF train model (Figures 14-17 responses): {text}." if text
            else "No moving force / moving mass results with the 10-DOF reference.")
    return _finding("force_mass_lower", "effect of train model (Figures 14-17)", ok, ours,
                    "agrees if each of the two models is below car_10dof in more than half of the responses", rec)


def find_two_axle(data: StudyData, method: str | None) -> Finding:
    """2-axle 2-d.o.f. model above the 10-DOF train model."""
    ok, text, rec = _compare_models(data, method, ("sprung_2axle",), higher=True)
    ours = (f"Max I relative to the 10-DOF train model (Figures 14-17 responses): {text}." if text
            else "No 2-axle 2-d.o.f. results with the 10-DOF reference.")
    return _finding("two_axle_higher", "effect of train model (Figures 14-17)", ok, ours,
                    "agrees if sprung_2axle is above car_10dof in more than half of the responses", rec)


def find_four_axle(data: StudyData, method: str | None) -> Finding:
    """4-axle 2-d.o.f. model closest to the 10-DOF train model of the simplified models."""
    dev = {}
    for s in MODEL_SERIES[1:]:
        r = _model_ratios(data, method, s)
        if r:
            dev[s.model] = {k: abs(d["model"] - d["car_10dof"]) for k, d in r.items()}
    common = set.intersection(*(set(d) for d in dev.values())) if dev else set()
    means = {m: _mean([d[k] for k in sorted(common)]) for m, d in dev.items()} if common else {}
    if "sprung_4axle" not in means or len(means) < 2:
        return _finding("four_axle_closest", "effect of train model (Figures 14-17)", None,
                        "The 4-axle 2-d.o.f. model and at least one other simplified model are needed.",
                        "agrees if sprung_4axle has the smallest mean |max I - max I of car_10dof|", {"mean_abs_dev": means})
    best = min(means, key=means.get)
    ours = ("Mean |max I - max I of the 10-DOF train model| over " + f"{len(common)} responses: "
            + "; ".join(f"{_model_series(m).label}: {v:.3f}" for m, v in means.items())
            + f"; closest: {_model_series(best).label}.")
    return _finding("four_axle_closest", "effect of train model (Figures 14-17)", best == "sprung_4axle", ours,
                    "agrees if sprung_4axle has the smallest mean |max I - max I of car_10dof| among the simplified models",
                    {"mean_abs_dev": means, "closest": best, "responses": sorted(common)})


FINDERS = (find_side_spans, find_tower_moderate, find_short_cables, find_deflection_small, find_damping,
           find_peak_speed, find_separation, find_locomotive, find_train_at_H, find_force_mass, find_two_axle,
           find_four_axle)


def compute_findings(data: StudyData, method: str | None) -> list[Finding]:
    """Every finding of :data:`FINDERS`, computed from the numbers."""
    return [f(data, method) for f in FINDERS]


# ----------------------------------------------------------------------------- JSON
def json_safe(x: Any) -> Any:
    """Plain JSON data: NaN and inf become None, tuples lists, non-string keys strings."""
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def findings_document(findings: Sequence[Finding], tables: Sequence[Table], data: StudyData, *, quick: bool,
                      failures: Sequence[dict]) -> dict:
    """The content of ``findings.json``."""
    summary = {v: sum(f.verdict == v for f in findings) for v in ("agrees", "differs", "insufficient data")}
    return json_safe({
        "paper": PAPER,
        "method": data.primary,
        "methods": data.methods,
        "quick": quick,
        "speeds_kmh": data.speeds,
        "n_runs": data.n_runs,
        "n_failures": len(failures),
        "summary": summary,
        "findings": [asdict(f) for f in findings],
        "tables": {t.name: t.records for t in tables},
    })

