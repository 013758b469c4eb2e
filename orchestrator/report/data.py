"""The rows of a study indexed for the report: curves of impact factor against speed and their maxima."""
from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .layout import METHOD_ORDER, REFERENCE_MODEL, TABLE4_PAPER, TABLE5_PAPER, Series

log = logging.getLogger(__name__)


def _num(x: Any) -> float:
    """A float, NaN for anything that is not a number."""
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def _flag(x: Any) -> bool:
    """A boolean from a bool or its text form (rows read back from CSV)."""
    return x if isinstance(x, bool) else str(x).strip().lower() in ("true", "1", "yes")


@dataclass(frozen=True)
class Peak:
    """Maximum impact factor of one curve.

    Attributes
    ----------
    I : float
        Largest finite impact factor over the speeds (NaN when there is none).
    speed : float
        First speed (km/h) where it occurs (NaN when there is none).
    separation : bool
        Wheel-rail separation occurred in the run of that speed.
    """

    I: float
    speed: float
    separation: bool = False

    @property
    def ok(self) -> bool:
        """The curve has a finite maximum."""
        return math.isfinite(self.I)


NO_PEAK = Peak(math.nan, math.nan)


class StudyData:
    """Index of the rows of a study by response, configuration, method and speed.

    Parameters
    ----------
    rows : iterable of dict
        Long-format rows of :data:`study_rows.CSV_COLUMNS`.
    contact : str
        The rows of this contact law only (``"bilateral"``, the paper's, by default; rows without
        a ``contact`` are bilateral).
    """

    def __init__(self, rows: Iterable[dict], contact: str = "bilateral"):
        self.contact = contact
        self.landing: dict[tuple, float] = {}  # (cfg, speed) -> largest landing impulse, kN s
        self._points: dict[tuple, dict[float, float]] = {}
        self._runs: dict[tuple, dict[float, bool]] = {}
        self._run_ids: set[str] = set()
        self.code: dict[tuple, tuple[float, ...]] = {}  # (cfg, speed) -> (phi2, phi3, annex_c, deck acc)
        self.responses: list[str] = []
        seen_methods: list[str] = []
        for r in rows:
            if str(r.get("contact") or "bilateral") != contact:
                continue
            self._add(r)
            if r["method"] not in seen_methods:
                seen_methods.append(r["method"])
        self.methods = [m for m in METHOD_ORDER if m in seen_methods] + [m for m in seen_methods if m not in METHOD_ORDER]
        self.primary: str | None = self.methods[0] if self.methods else None

    def _add(self, r: dict) -> None:
        """Index one row; a second row of the same response, configuration and speed is ignored."""
        cfg = (int(r["damping_case"]), str(r["train"]), str(r["model"]), str(r["method"]))
        v = _num(r["speed_kmh"])
        curve = self._points.setdefault((str(r["response"]),) + cfg, {})
        if v in curve:
            log.debug("report: duplicate row %s %s at %g km/h ignored", r["response"], cfg, v)
            return
        curve[v] = _num(r["I"])
        runs = self._runs.setdefault(cfg, {})
        runs[v] = runs.get(v, False) or _flag(r.get("separation", False))
        if math.isfinite(_num(r.get("landing_kNs"))):
            self.landing[(cfg, v)] = _num(r["landing_kNs"])
        if "phi2" in r:  # the EN 1991-2 factors and the deck acceleration of the run
            self.code[(cfg, v)] = tuple(_num(r[k]) for k in ("phi2", "phi3", "annex_c", "deck_acc_m_s2"))
        self._run_ids.add(str(r.get("run_id", (cfg, v))))
        if r["response"] not in self.responses:
            self.responses.append(str(r["response"]))

    @property
    def n_runs(self) -> int:
        """Number of distinct runs with results."""
        return len(self._run_ids)

    @property
    def speeds(self) -> list[float]:
        """All speeds run (km/h), sorted."""
        return sorted({v for runs in self._runs.values() for v in runs})

    @property
    def configs(self) -> list[tuple[int, str, str, str]]:
        """Configurations ``(case, train, model, method)`` present."""
        return list(self._runs)

    def curve(self, response: str, s: Series, method: str | None) -> tuple[np.ndarray, np.ndarray]:
        """Speeds (sorted) and impact factors of one response and series (empty when absent)."""
        pts = self._points.get((response, s.case, s.train, s.model, method), {})
        v = np.array(sorted(pts), dtype=float)
        return v, np.array([pts[x] for x in v], dtype=float)

    def peak(self, response: str, s: Series, method: str | None) -> Peak:
        """Maximum impact factor over speeds, its speed and whether that run separated."""
        v, i = self.curve(response, s, method)
        ok = np.isfinite(i)
        if not ok.any():
            return NO_PEAK
        k = int(np.flatnonzero(ok)[np.argmax(i[ok])])
        sep = self._runs[(s.case, s.train, s.model, method)].get(float(v[k]), False)
        return Peak(float(i[k]), float(v[k]), sep)

    def separation(self, s: Series, method: str | None) -> tuple[int, int, list[float]]:
        """Runs of one configuration with wheel-rail separation: (count, runs, their speeds)."""
        runs = self._runs.get((s.case, s.train, s.model, method), {})
        speeds = sorted(v for v, sep in runs.items() if sep)
        return len(speeds), len(runs), speeds

    def all_separations(self) -> tuple[int, int]:
        """Runs with separation and runs in total, over the whole study."""
        flags = [sep for runs in self._runs.values() for sep in runs.values()]
        return sum(flags), len(flags)

    def pairs(self, response: str, m1: str, m2: str) -> list[tuple[tuple, float, float, float]]:
        """Matched runs of two methods: ``((case, train, model), speed, I_m1, I_m2)``."""
        out = []
        for key, pts in self._points.items():
            if key[0] != response or key[4] != m1:
                continue
            other = self._points.get(key[:4] + (m2,), {})
            out += [(key[1:4], v, pts[v], other[v]) for v in sorted(pts) if v in other]
        return out


def peak_ratio(p: Peak, ref: Peak) -> float:
    """Ratio of two maximum impact factors, NaN when either is missing or ``ref`` is not positive."""
    return p.I / ref.I if p.ok and ref.ok and ref.I > 0 else math.nan


# ----------------------------------------------------------------------------- counts of runs
@dataclass(frozen=True)
class RunCounts:
    """Every run of a study, whatever its contact law or method (the page's "what was run").

    Attributes
    ----------
    with_results : int
        Distinct runs with results (rows of any contact law).
    failed : int
        Failed runs.
    by_contact : tuple of (str, int, int)
        Contact law, runs with results, failed runs; in the order first seen.
    by_method : tuple of (str, int, int)
        The same per solution method.
    """

    with_results: int
    failed: int
    by_contact: tuple[tuple[str, int, int], ...]
    by_method: tuple[tuple[str, int, int], ...]

    @property
    def total(self) -> int:
        """Runs of the study: with results and failed."""
        return self.with_results + self.failed


def _tally(ok: dict[str, str], bad: dict[str, str]) -> tuple[tuple[str, int, int], ...]:
    """(kind, runs with results, failed runs) per kind, from run id -> kind of each."""
    kinds = list(dict.fromkeys(list(ok.values()) + list(bad.values())))
    return tuple((k, sum(v == k for v in ok.values()), sum(v == k for v in bad.values())) for k in kinds)


def run_counts(rows: Iterable[dict], failures: Iterable[dict]) -> RunCounts:
    """Count the runs of a study by their ids: the rows (one per run and response) of every
    contact law and method, and the failed runs (their specs).

    A run without ``contact`` is bilateral (the paper's contact law, whose run ids predate the key).
    """
    contact, method = {}, {}
    for r in rows:
        rid = str(r.get("run_id"))
        contact[rid] = str(r.get("contact") or "bilateral")
        method[rid] = str(r.get("method"))
    f_contact, f_method = {}, {}
    for f in failures:
        rid = str(f.get("run_id"))
        if rid in contact:  # a stored result wins over a stale failure record of the same run
            continue
        f_contact[rid] = str(f.get("contact") or "bilateral")
        f_method[rid] = str(f.get("method"))
    return RunCounts(len(contact), len(f_contact), _tally(contact, f_contact), _tally(method, f_method))


# ----------------------------------------------------------------------------- the paper's points
@dataclass(frozen=True)
class PaperPoint:
    """The paper's maximum impact factor of one curve and its speed (Tables 4 and 5).

    Attributes
    ----------
    I : float
        Maximum impact factor as published (dimensionless); an upper bound when ``upper``.
    speed : float
        Its speed, km/h.
    upper : bool
        The paper gives only a bound (``< 0.01``).
    source : str
        ``"Table 4"`` or ``"Table 5"``.
    """

    I: float
    speed: float
    upper: bool
    source: str


def _point(text: str, speed: float, source: str) -> PaperPoint:
    """A published cell (``"0.93"`` or ``"< 0.01"``) as a point."""
    bound = text.strip().startswith("<")
    return PaperPoint(float(text.strip().lstrip("<").strip()), float(speed), bound, source)


def paper_point(response: str, s: Series, tables: Sequence[str] = ("Table 4", "Table 5")) -> PaperPoint | None:
    """The paper's maximum of one response and series, where Table 4 or 5 gives it.

    Table 4 gives damping cases 1-3 of the whole train, Table 5 the whole train and the solitary
    locomotive in damping case 2 (the train's values equal Table 4's case 2), both for the 10-DOF
    car model; other series (the simplified train models, a deflection) have no published value.

    Parameters
    ----------
    response : str
        Response key, e.g. ``moment:G``.
    s : Series
        The curve's configuration.
    tables : sequence of str
        The tables to look in, first match wins.

    Returns
    -------
    PaperPoint or None
    """
    if s.model != REFERENCE_MODEL:
        return None
    for table in tables:
        if table == "Table 4" and s.train == "paper" and response in TABLE4_PAPER and s.case in (1, 2, 3):
            return _point(*TABLE4_PAPER[response][s.case - 1], "Table 4")
        if table == "Table 5" and s.case == 2 and response in TABLE5_PAPER and s.train in ("paper", "locomotive"):
            return _point(*TABLE5_PAPER[response][0 if s.train == "paper" else 1], "Table 5")
    return None
