"""Statistics of the impact factor over the seeds of a random rail profile, and ``statistics.csv``.

The runs of a seed axis (:mod:`.study_seeds`) that share everything but the seed form one
sample of I per response: its *configuration* is every column of ``impact_factors.csv``
except ``run_id``, ``groups``, ``seed`` and the result columns (:data:`CONFIGURATION_COLUMNS`).
Of each sample, taken in the order of its rows (the group's seeds in the order given), this
module gives:

* ``n``, the number of seeds with a finite I; the mean and the sample standard deviation
  (``ddof = 1``) of I;
* the p-fractile of I by the empirical quantile with linear interpolation between order
  statistics, numpy's default (``numpy.quantile(x, p)``; Hyndman & Fan's definition 7):
  ``h = (n - 1) p``, ``Q = x_(j) + (h - j) (x_(j+1) - x_(j))`` with ``j = floor(h)``
  (0-based sorted sample);
* a distribution-free confidence interval for the true p-fractile ``xi_p`` from order statistics:
  ``[x_(l), x_(u)]`` (1-based ranks), the equal-tailed pair with ``F(l - 1) <= alpha / 2`` for the
  largest such ``l`` and ``F(u - 1) >= 1 - alpha / 2`` for the smallest such ``u``, where F is the
  CDF of the binomial distribution B(n, p) and ``alpha = 1 - confidence``. Since
  ``P(x_(l) <= xi_p) = 1 - F(l - 1)`` and ``P(x_(u) >= xi_p) = F(u - 1)`` for any continuous
  distribution of I, the interval covers ``xi_p`` with probability at least ``confidence``. With
  too few seeds a bound has no rank (for p = 0.95 at 95 % confidence the upper one needs
  n >= 72): it is then NaN, "not yet bounded".

Every function but :func:`write_statistics` is pure. I is dimensionless; speeds in km/h, steps in s.
"""
from __future__ import annotations

import csv
import functools
import io
import logging
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .io import atomic_write_text

log = logging.getLogger(__name__)

#: The columns of a row that, with the seed left out, say which sample it belongs to.
CONFIGURATION_COLUMNS = ("speed_kmh", "damping_case", "train", "model", "method", "contact", "dt_s", "response",
                         "quantity", "location", "unit")

#: Confidence of the interval of the fractile.
CONFIDENCE = 0.95

#: ``statistics.csv``: the groups and the configuration of a sample, then its statistics: ``n``
#: (seeds with a finite I), ``I_mean``, ``I_std`` (ddof = 1), ``fractile`` (the probability p),
#: ``I_fractile`` (the p-fractile of I), ``confidence`` and the interval ``I_fractile_low`` ..
#: ``I_fractile_high`` with the ranks of its order statistics ``rank_low``, ``rank_high`` (1-based;
#: empty and NaN where too few seeds bound it). I and its statistics are dimensionless.
STATISTICS_COLUMNS = ("groups",) + CONFIGURATION_COLUMNS + (
    "n", "I_mean", "I_std", "fractile", "I_fractile", "confidence", "I_fractile_low", "I_fractile_high",
    "rank_low", "rank_high")

#: Most points of a convergence curve (beyond, the numbers of seeds are spaced geometrically).
MAX_CURVE_POINTS = 500

STATISTICS_FILE = "statistics.csv"


@dataclass(frozen=True)
class SeedSample:
    """The impact factors of one configuration over its seeds.

    Attributes
    ----------
    configuration : tuple
        The row's values of :data:`CONFIGURATION_COLUMNS`.
    groups : tuple of str
        The study groups of its runs (in order of first appearance).
    seeds : tuple of int
        The seeds with a finite I, in the order of the rows.
    values : tuple of float
        I of those seeds (dimensionless), in the same order.
    """

    configuration: tuple
    groups: tuple[str, ...]
    seeds: tuple[int, ...]
    values: tuple[float, ...]

    def column(self, name: str) -> Any:
        """The value of one of :data:`CONFIGURATION_COLUMNS`."""
        return self.configuration[CONFIGURATION_COLUMNS.index(name)]


@dataclass(frozen=True)
class SeedStatistics:
    """Mean, standard deviation and fractile of I over ``n`` seeds, with the fractile's interval.

    Attributes
    ----------
    n : int
        Number of seeds.
    mean, std : float
        Mean and sample standard deviation (ddof = 1; NaN for n < 2) of I.
    fractile : float
        The probability p of the fractile.
    value : float
        The p-fractile of I (empirical, linear interpolation: numpy's default).
    confidence : float
        Confidence of the interval.
    low, high : float
        The interval's bounds, order statistics ``x_(rank_low)``, ``x_(rank_high)`` (NaN when unbounded).
    rank_low, rank_high : int or None
        Their 1-based ranks (None when too few seeds give one).
    """

    n: int
    mean: float
    std: float
    fractile: float
    value: float
    confidence: float
    low: float
    high: float
    rank_low: int | None
    rank_high: int | None


# ----------------------------------------------------------------------------- estimators
def linear_quantile(sorted_values: Sequence[float], p: float) -> float:
    """The p-quantile of a sorted sample, interpolated linearly between order statistics.

    numpy's default (``method="linear"``): ``h = (n - 1) p``, ``x_(j) + (h - j)(x_(j+1) - x_(j))``.

    Parameters
    ----------
    sorted_values : sequence of float
        The sample, sorted ascending (n >= 1).
    p : float
        Probability, 0 <= p <= 1.
    """
    x = sorted_values
    h = (len(x) - 1) * p
    j = min(math.floor(h), len(x) - 1)
    return float(x[j]) if j + 1 >= len(x) else float(x[j] + (h - j) * (x[j + 1] - x[j]))


def mean_std(values: Sequence[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof = 1; NaN for fewer than two values), compensated sums."""
    n = len(values)
    mean = math.fsum(values) / n
    std = math.sqrt(math.fsum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else math.nan
    return mean, std


@functools.lru_cache(maxsize=4096)
def order_ranks(n: int, p: float, confidence: float = CONFIDENCE) -> tuple[int | None, int | None]:
    """1-based ranks (l, u) of the distribution-free equal-tailed interval of the p-fractile.

    ``l`` is the largest rank with ``F(l - 1) <= alpha / 2``, ``u`` the smallest with
    ``F(u - 1) >= 1 - alpha / 2`` (F the CDF of B(n, p), ``alpha = 1 - confidence``); None where
    no rank of 1 .. n qualifies. The ranks depend on n, p and the confidence alone.
    """
    from scipy.stats import binom

    a = (1.0 - confidence) / 2.0
    cdf = binom.cdf(np.arange(n), n, p)  # F(r - 1) for r = 1 .. n
    low = np.flatnonzero(cdf <= a)
    high = np.flatnonzero(cdf >= 1.0 - a)
    return (int(low[-1]) + 1 if low.size else None, int(high[0]) + 1 if high.size else None)


def statistics_of(values: Sequence[float], p: float, confidence: float = CONFIDENCE) -> SeedStatistics:
    """The :class:`SeedStatistics` of a sample of I (n >= 1 finite values, in any order)."""
    x = np.sort(np.asarray(values, dtype=float))
    mean, std = mean_std(list(values))
    lo, hi = order_ranks(len(x), p, confidence)
    return SeedStatistics(n=len(x), mean=mean, std=std, fractile=p, value=linear_quantile(x, p),
                          confidence=confidence, low=float(x[lo - 1]) if lo else math.nan,
                          high=float(x[hi - 1]) if hi else math.nan, rank_low=lo, rank_high=hi)


def curve_points(n: int, most: int = MAX_CURVE_POINTS) -> list[int]:
    """The numbers of seeds 1 .. n of a convergence curve: all of them, or ``most`` spaced geometrically."""
    if n <= most:
        return list(range(1, n + 1))
    return sorted({round(float(k)) for k in np.geomspace(1, n, most)} | {n})


def convergence(values: Sequence[float], p: float, confidence: float = CONFIDENCE) -> np.ndarray:
    """The fractile of the first n values and its interval, for the n of :func:`curve_points`.

    Returns
    -------
    ndarray, shape (4, m)
        Rows: n, the p-fractile of I, the interval's lower and upper bound (NaN where unbounded).
    """
    out = []
    for n in curve_points(len(values)):
        s = statistics_of(values[:n], p, confidence)
        out.append((n, s.value, s.low, s.high))
    return np.array(out, dtype=float).T.reshape(4, -1)


# ----------------------------------------------------------------------------- rows
def _finite(x: Any) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def seed_samples(rows: Iterable[Mapping[str, Any]]) -> list[SeedSample]:
    """The samples of the rows that have a seed, by configuration, in order of first appearance.

    A row without a seed (empty or absent) is of a run without a seed axis and belongs to no
    sample; a row whose I is not finite is left out of its sample's values (and of ``n``).
    """
    found: dict[tuple, dict] = {}
    for r in rows:
        if r.get("seed") in (None, ""):
            continue
        key = tuple(r.get(c, "") for c in CONFIGURATION_COLUMNS)
        s = found.setdefault(key, {"groups": [], "seeds": [], "values": []})
        for g in str(r.get("groups", "")).split(";"):
            if g and g not in s["groups"]:
                s["groups"].append(g)
        v = _finite(r["I"])
        if v is not None:
            s["seeds"].append(int(r["seed"]))
            s["values"].append(v)
    return [SeedSample(k, tuple(s["groups"]), tuple(s["seeds"]), tuple(s["values"])) for k, s in found.items()]


def statistics_rows(rows: Iterable[Mapping[str, Any]], p: float, confidence: float = CONFIDENCE) -> list[dict]:
    """The rows of ``statistics.csv`` (:data:`STATISTICS_COLUMNS`), one per sample with a finite I."""
    out = []
    for s in seed_samples(rows):
        if not s.values:
            log.warning("statistics: no finite I for %s; left out", dict(zip(CONFIGURATION_COLUMNS, s.configuration)))
            continue
        st = statistics_of(s.values, p, confidence)
        out.append({"groups": ";".join(s.groups), **dict(zip(CONFIGURATION_COLUMNS, s.configuration)), "n": st.n,
                    "I_mean": st.mean, "I_std": st.std, "fractile": p, "I_fractile": st.value,
                    "confidence": confidence, "I_fractile_low": st.low, "I_fractile_high": st.high,
                    "rank_low": "" if st.rank_low is None else st.rank_low,
                    "rank_high": "" if st.rank_high is None else st.rank_high})
    return out


def statistics_csv(stats: Sequence[Mapping[str, Any]]) -> str:
    """The text of ``statistics.csv`` (floats as ``repr``, as in ``impact_factors.csv``)."""
    buf = io.StringIO()
    out = csv.writer(buf, lineterminator="\n")
    out.writerow(STATISTICS_COLUMNS)
    for r in stats:
        out.writerow([repr(r[c]) if isinstance(r[c], float) else str(r[c]) for c in STATISTICS_COLUMNS])
    return buf.getvalue()


def write_statistics(rows: Sequence[Mapping[str, Any]], out: Path, fractile: float | None) -> Path | None:
    """Write ``out/statistics.csv`` (atomically) when some row has a seed; else remove a stale one.

    Parameters
    ----------
    rows : sequence of dict
        The rows of :func:`.study_rows.rows_of`.
    out : Path
        The study folder.
    fractile : float or None
        The probability of the fractile (``[study] fractile``); None: the study has no seeds.

    Returns
    -------
    Path or None
        The file written, or None.
    """
    path = Path(out) / STATISTICS_FILE
    stats = statistics_rows(rows, fractile) if fractile is not None else []
    if not stats:
        if path.exists():
            log.info("statistics: removing stale %s (this study has no seeds)", path)
            path.unlink()
        return None
    atomic_write_text(path, statistics_csv(stats))
    log.info("statistics: wrote %s (%d samples, %g-fractile)", path, len(stats), fractile)
    return path
