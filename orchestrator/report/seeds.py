"""The report's section of a seed study: the statistics of I over the seeds and their convergence.

For a study with a seed axis (:mod:`..study_seeds`) the section gives the table of
``statistics.csv`` (:mod:`..study_statistics`) and, for each configuration of damping case,
train, model, method and contact law, one figure ``seed_convergence_<k>.png``: the fractile of
I of the first n seeds (n = 1 .. N) with its confidence interval, one panel per response shown,
one curve per speed. A study without seeds has no such section (and no such files).
"""
from __future__ import annotations

import html
import logging
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..io import atomic_write_bytes
from ..study_statistics import (
    CONFIDENCE,
    SeedSample,
    convergence,
    seed_samples,
    statistics_rows,
)
from .figures import FigureOut, agg_figure, plain_text, png_bytes, remove_stale
from .layout import FIGURES, describe

log = logging.getLogger(__name__)

#: Most responses a convergence figure shows (one panel each).
MAX_PANELS = 6
#: Most configurations drawn (each its own figure; all are in ``statistics.csv``).
MAX_FIGURES = 4
#: Most rows of the statistics table in the page (beyond, the rows of the responses drawn).
MAX_TABLE_ROWS = 60
_SETTING = ("damping_case", "train", "model", "method", "contact")


def figure_file(k: int) -> str:
    """File name of the k-th convergence figure (k from 1)."""
    return f"seed_convergence_{k}.png"


def shown_responses(samples: Sequence[SeedSample], p: float) -> list[str]:
    """The responses drawn: all when few; else those of the paper's figures present; else the
    governing ones (largest fractile of I over the speeds), at most :data:`MAX_PANELS`."""
    responses = list(dict.fromkeys(s.column("response") for s in samples))
    if len(responses) <= MAX_PANELS:
        return responses
    paper = [r for r in dict.fromkeys(f.response for f in FIGURES) if r in responses]
    if paper:
        return paper[:MAX_PANELS]
    top: dict[str, float] = {}
    for s in samples:
        q = float(np.quantile(s.values, p))
        top[s.column("response")] = max(top.get(s.column("response"), -math.inf), q)
    return sorted(responses, key=lambda r: -top[r])[:MAX_PANELS]


def settings(samples: Sequence[SeedSample]) -> list[tuple]:
    """The configurations (damping case, train, model, method, contact) present, in order."""
    return list(dict.fromkeys(tuple(s.column(c) for c in _SETTING) for s in samples))


def setting_label(setting: tuple) -> str:
    """A configuration in words, e.g. ``case 2, paper, car_10dof, coupled, bilateral``."""
    return "case " + ", ".join(str(x) for x in setting)


@plain_text
def plot_convergence(panels: Mapping[str, Sequence[tuple[float, np.ndarray]]], p: float, title: str) -> bytes:
    """PNG: the p-fractile of I against the number of seeds, its interval shaded, per response and speed.

    Parameters
    ----------
    panels : mapping
        Response key -> list of (speed in km/h, :func:`..study_statistics.convergence` array).
    p : float
        Probability of the fractile.
    title : str
        Figure title.
    """
    cols = 2 if len(panels) > 1 else 1
    rows = math.ceil(len(panels) / cols)
    fig = agg_figure((6.0 * cols, 3.2 * rows + 0.6))
    for k, (response, curves) in enumerate(panels.items()):
        ax = fig.add_subplot(rows, cols, k + 1)
        for speed, c in curves:
            line, = ax.plot(c[0], c[1], lw=1.2, label=f"{speed:g} km/h")
            both = np.isfinite(c[2]) & np.isfinite(c[3])
            ax.fill_between(c[0], c[2], c[3], where=both, color=line.get_color(), alpha=0.18, lw=0)
            for bound in (c[2], c[3]):
                ax.plot(c[0], bound, lw=0.6, ls="--", color=line.get_color())
        ax.set_title(describe(response, capital=True), fontsize=9)
        ax.set_xlabel("Number of seeds n")
        ax.set_ylabel(f"{100 * p:g} % fractile of I")
        ax.tick_params(direction="in", top=True, right=True)
        ax.grid(alpha=0.2)
        ax.legend(frameon=False, fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return png_bytes(fig)


def write_convergence(samples: Sequence[SeedSample], p: float, out: Path) -> list[FigureOut]:
    """The convergence figures, one per configuration (at most :data:`MAX_FIGURES`)."""
    shown = shown_responses(samples, p)
    figures = []
    for k, setting in enumerate(settings(samples)[:MAX_FIGURES], start=1):
        mine = [s for s in samples if tuple(s.column(c) for c in _SETTING) == setting]
        panels = {r: [(float(s.column("speed_kmh")), convergence(s.values, p)) for s in mine
                      if s.column("response") == r] for r in shown}
        panels = {r: c for r, c in panels.items() if c}
        n = max(len(s.values) for s in mine)
        label = setting_label(setting)
        caption = (f"Convergence of the {100 * p:g} % fractile of I with the number of seeds n (the first n of "
                   f"{n}), {label}: the empirical fractile, and shaded between dashed lines its distribution-free "
                   f"{100 * CONFIDENCE:g} % confidence interval (order statistics; a bound is drawn once n seeds "
                   "give it).")
        atomic_write_bytes(out / figure_file(k), plot_convergence(panels, p, f"Seed convergence: {label}"))
        figures.append(FigureOut(figure_file(k), caption))
    for k in range(len(figures) + 1, MAX_FIGURES + 1):
        remove_stale(out / figure_file(k))
    return figures


def _fmt(x: float) -> str:
    return "—" if not math.isfinite(x) else f"{x:.4f}"


def statistics_table(stats: Sequence[Mapping], shown: Sequence[str]) -> str:
    """The statistics as an HTML table (all rows, or those of the responses drawn when many)."""
    rows = stats if len(stats) <= MAX_TABLE_ROWS else [r for r in stats if r["response"] in shown]
    head = ("response", "speed (km/h)", "configuration", "n", "mean I", "std I", "fractile of I", "interval")
    cells = [(r["response"], f"{float(r['speed_kmh']):g}", setting_label(tuple(r[c] for c in _SETTING)), str(r["n"]),
              _fmt(r["I_mean"]), _fmt(r["I_std"]), _fmt(r["I_fractile"]),
              f"[{_fmt(r['I_fractile_low'])}, {_fmt(r['I_fractile_high'])}]") for r in rows]
    e = html.escape
    body = "".join("<tr>" + "".join(f"<td>{e(c)}</td>" for c in row) + "</tr>" for row in cells)
    note = "" if len(rows) == len(stats) else f" ({len(rows)} of {len(stats)} rows: the responses drawn)"
    return (f'<table id="statistics"><caption>Impact factor over the seeds{e(note)} '
            f'(<a href="statistics.csv">statistics.csv</a>)</caption><thead><tr>'
            + "".join(f"<th>{e(h)}</th>" for h in head) + f"</tr></thead><tbody>{body}</tbody></table>")


def seed_section(rows: Sequence[Mapping], out: Path, fractile: float | None) -> str:
    """The HTML section of a seed study (its figures written into ``out``); "" without seeds.

    Parameters
    ----------
    rows : sequence of dict
        The study's rows (:func:`..study_rows.rows_of`).
    out : Path
        The report's folder.
    fractile : float or None
        ``[study] fractile``; None: the study has no seeds.
    """
    samples = seed_samples(rows) if fractile is not None else []
    samples = [s for s in samples if s.values]
    if not samples:
        for k in range(1, MAX_FIGURES + 1):
            remove_stale(out / figure_file(k))
        return ""
    p = fractile
    stats = statistics_rows(rows, p)
    figures = write_convergence(samples, p, out)
    log.info("report: seed section, %d samples, %d convergence figures", len(samples), len(figures))
    n = sorted({len(s.values) for s in samples})
    e = html.escape
    intro = (f"Each configuration was run with {n[0] if len(n) == 1 else f'{n[0]} to {n[-1]}'} seeds of the random "
             f"rail profile. Per response and speed: the mean and standard deviation (ddof = 1) of I, its "
             f"{100 * p:g} % fractile (empirical quantile, linear interpolation as numpy's default) and the "
             f"distribution-free {100 * CONFIDENCE:g} % confidence interval of that fractile from order "
             "statistics (— where too few seeds bound it). The tables and figures above show one seed per "
             "speed (the first run of each).")
    figs = "".join(f'<figure><a href="{e(f.file)}"><img src="{e(f.file)}" alt="{e(f.file)}"></a>'
                   f"<figcaption>{e(f.caption)}</figcaption></figure>" for f in figures)
    extra = len(settings(samples)) - len(figures)
    more = f"<p>{extra} more configuration(s) in statistics.csv, not drawn.</p>" if extra > 0 else ""
    return ('<h2 id="seeds">Statistics over the seeds</h2>' f"<p>{e(intro)}</p>"
            + statistics_table(stats, shown_responses(samples, p)) + figs + more)
