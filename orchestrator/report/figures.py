"""The report's figures: the paper's Figures 5-17, the along-the-bridge chart and the methods figure.

Every figure is drawn on a matplotlib figure with its own Agg canvas (:func:`agg_figure`), never
through pyplot, so writing a report changes no process-wide matplotlib state. Speeds in km/h,
impact factors dimensionless.
"""
from __future__ import annotations

import functools
import io
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..io import atomic_write_bytes
from .data import PaperPoint, StudyData, paper_point
from .layout import (
    ALONG_FILE,
    DECK_ORDER,
    FIGURES,
    METHOD_MARKERS,
    METHODS_FILE,
    REFERENCE_MODEL,
    SYMBOLS,
    TOWER_SECTIONS,
    TRAIN_LABELS,
    FigureSpec,
    Series,
    describe,
)

if TYPE_CHECKING:  # matplotlib is imported when a figure is drawn, not with the report
    from matplotlib.figure import Figure

log = logging.getLogger(__name__)


# ----------------------------------------------------------------------------- canvas
def agg_figure(figsize: tuple[float, float] = (6.0, 4.2)) -> Figure:
    """A matplotlib figure on its own Agg canvas.

    Drawing on it needs neither pyplot nor ``matplotlib.use``, so plotting leaves the process-wide
    backend and pyplot's figure registry alone (no figure to close afterwards).

    Parameters
    ----------
    figsize : (float, float)
        Width and height, inches.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def plain_text(draw):
    """Decorator: text drawn by ``draw`` is shown as written, never parsed as mathtext.

    Names come from the user's scenario: a ``$`` in one would otherwise be parsed as TeX and
    can make the figure fail to draw.
    """
    @functools.wraps(draw)
    def plain(*args, **kwargs):
        import matplotlib

        with matplotlib.rc_context({"text.parse_math": False}):
            return draw(*args, **kwargs)

    return plain


def png_bytes(fig: Figure, dpi: float = 120) -> bytes:
    """The PNG file of a figure.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        A figure with a canvas, e.g. from :func:`agg_figure`.
    dpi : float
        Resolution, dots per inch.

    Returns
    -------
    bytes
    """
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


# ----------------------------------------------------------------------------- paper figures
def _style_axes(ax, title: str) -> None:
    """Axis labels, title, inward ticks on all sides and a light grid, as in the paper's figures."""
    ax.set_xlabel("Speed (km/h)")
    ax.set_ylabel("Impact factor")
    ax.set_title(title, fontsize=9)
    ax.tick_params(direction="in", top=True, right=True)
    ax.grid(alpha=0.2)


#: A curve whose peak exceeds this many times the peaks of others gets those others a second panel
#: of their own scale (the undamped case's resonance, I ~ 40, flattens the damped curves, I ~ 1,
#: into the bottom eighth of the axes; a curve of a fifth of the axes still reads well).
DOMINANCE = 8.0
#: Colour of the paper's published points (our curves are black).
PAPER_COLOR = "tab:red"


def _peak(i: np.ndarray) -> float:
    """Largest finite value of a curve (-inf when it has none)."""
    ok = np.isfinite(i)
    return float(np.max(i[ok])) if ok.any() else -np.inf


def zoomed(curves: Sequence[tuple]) -> list[int]:
    """Indices of the curves a dominant curve would flatten: those whose peak is at most
    1/:data:`DOMINANCE` of the largest peak, when they are more than half of the curves (else
    empty: nothing to zoom on).

    Parameters
    ----------
    curves : sequence of (label, marker, speeds, impact factors, ...)

    Returns
    -------
    list of int
    """
    peaks = [_peak(np.asarray(c[3], dtype=float)) for c in curves]
    top = max(peaks, default=-np.inf)
    if not np.isfinite(top) or top <= 0:
        return []
    small = [j for j, p in enumerate(peaks) if p * DOMINANCE <= top]
    # only when a few curves flatten most of the others: a lone curve near zero (the moving force
    # model's) is a finding in its own right, read well enough beside the rest
    return small if 2 * len(small) > len(curves) else []


def _names(curves: Sequence[tuple]) -> str:
    """The labels of some curves as text ("damping case 3" or "a, b and c")."""
    labels = [c[0] for c in curves]
    return labels[0] if len(labels) == 1 else ", ".join(labels[:-1]) + " and " + labels[-1]


def _draw_lines(ax, curves: Sequence[tuple]) -> None:
    """Black lines with the paper's markers, non-finite points left out."""
    for label, marker, v, i, *style in curves:
        ok = np.isfinite(i)
        ax.plot(v[ok], i[ok], color="black", lw=0.9, marker=marker, ms=5, mfc="white", mec="black",
                label=f"{label}", ls=style[0] if style else "-")


def _draw_paper(ax, paper: Sequence[tuple]) -> None:
    """The paper's maxima as filled red markers of the series' symbol (one legend entry); a bound
    (``< 0.01``) as a downward triangle at the bound."""
    sources = " and ".join(dict.fromkeys(p.source for _, _, p in paper))
    for j, (label, marker, p) in enumerate(paper):
        ax.scatter([p.speed], [p.I], s=42, marker="v" if p.upper else marker, color=PAPER_COLOR, zorder=5,
                   edgecolors=PAPER_COLOR, label=f"paper's maxima ({sources})" if j == 0 else "_nolegend_")


@plain_text
def plot_curves(curves: Sequence[tuple[str, str, np.ndarray, np.ndarray]], title: str,
                paper: Sequence[tuple] = ()) -> bytes:
    """PNG of :func:`draw_curves` (the text still shown as written when it is rasterised).

    Returns
    -------
    bytes
        The PNG file.
    """
    return png_bytes(draw_curves(curves, title, paper))


@plain_text
def draw_curves(curves: Sequence[tuple[str, str, np.ndarray, np.ndarray]], title: str,
                paper: Sequence[tuple] = ()) -> Figure:
    """Impact factor against speed, black lines with the paper's markers, the paper's maxima in red.

    Parameters
    ----------
    curves : sequence of (label, marker, speeds, impact factors[, line style])
        Speeds in km/h, impact factors dimensionless. Non-finite points are left out (the line
        joins its neighbours); the line is solid unless a fifth entry says otherwise (``"--"``:
        unilateral contact).
    title : str
    paper : sequence of (label, marker, PaperPoint)
        The paper's maximum of a curve (label as the curve's), drawn as a filled red marker.

    Returns
    -------
    matplotlib.figure.Figure
        The first axes holds every curve, one line each in the order given, labelled as the curve.
        When one curve dominates (see :func:`zoomed`), a second axes below holds the curves it
        would flatten, on their own scale, with their paper points.
    """
    small = zoomed(curves)
    fig = agg_figure((6.0, 7.4) if small else (6.0, 4.2))
    axes = fig.subplots(2, 1, sharex=True) if small else [fig.add_subplot()]
    panels = [(axes[0], list(curves), title)]
    if small:
        kept = [curves[j] for j in small]
        panels.append((axes[1], kept, f"Without {_names([c for j, c in enumerate(curves) if j not in small])}, "
                                      "on their own scale"))
    for ax, shown, text in panels:
        _draw_lines(ax, shown)
        labels = {c[0] for c in shown}
        _draw_paper(ax, [p for p in paper if p[0] in labels])
        _style_axes(ax, text)
        if all(np.nanmin(c[2]) >= 0 for c in shown if len(c[2])):
            ax.set_xlim(left=0)
        ax.legend(frameon=False, fontsize=8)
    fig.tight_layout()
    return fig


@dataclass
class FigureOut:
    """A figure written (file) or skipped (file None) and its caption."""

    file: str | None
    caption: str
    skipped: str = ""


def figure_caption(spec: FigureSpec, method: str | None, quick: bool) -> str:
    """The paper's caption of a figure, then what our curves are."""
    legend = "; ".join(f"—{SYMBOLS[s.marker]}—, {s.label}" for s in spec.series)
    text = f"Figure {spec.number}. {spec.prefix}Impact factors based on {describe(spec.response)}: {legend}."
    text += f" Ours: {spec.setting}; method: {method}."
    return text + (" Quick run: coarse speed grid." if quick else "")


def write_paper_figure(spec: FigureSpec, data: StudyData, method: str | None, quick: bool, out: Path,
                       unilateral: StudyData | None = None) -> FigureOut:
    """One of Figures 5-17, or a skip (logged) when none of its curves has data; with the runs of
    ``unilateral`` contact, their curves dashed beside the bilateral ones."""
    caption = figure_caption(spec, method, quick)
    curves = []
    for s in spec.series:
        v, i = data.curve(spec.response, s, method)
        if np.isfinite(i).any():
            curves.append((s.label, s.marker, v, i))
    extra = []
    for s in spec.series if unilateral is not None else ():
        v, i = unilateral.curve(spec.response, s, method)
        if np.isfinite(i).any():
            extra.append((f"{s.label}, unilateral", s.marker, v, i, "--"))
    if extra and curves:
        caption += " Dashed: the same with unilateral contact (the wheels free to leave the rail)."
        curves += extra
    if not curves:
        log.info("report: figure %d skipped: no data for %s", spec.number, spec.response)
        remove_stale(out / spec.file)
        return FigureOut(None, caption, f"no data for {spec.response} ({spec.setting})")
    missing = [s.label for s in spec.series if s.label not in {c[0] for c in curves}]
    if missing:
        log.info("report: figure %d: no data for %s", spec.number, ", ".join(missing))
        caption += f" No data for: {', '.join(missing)}."
    paper = paper_points(spec, {c[0] for c in curves})
    if paper:
        sources = " and ".join(dict.fromkeys(p.source for _, _, p in paper))
        caption += f" Filled red markers: the paper's maxima and their speeds ({sources})."
    small = zoomed(curves)
    if small:
        caption += (f" Lower panel: the curves without {_names([c for j, c in enumerate(curves) if j not in small])}"
                    f" on their own scale (the largest peak, {max(_peak(c[3]) for c in curves):.3g}, flattens them above).")
    title = f"Figure {spec.number}: {describe(spec.response)}"
    atomic_write_bytes(out / spec.file, plot_curves(curves, title, paper))
    return FigureOut(spec.file, caption)


def paper_points(spec: FigureSpec, labels: set[str]) -> list[tuple[str, str, PaperPoint]]:
    """The paper's maxima of a figure's series that are drawn (``labels``), as
    (label, marker, point), where Table 4 or 5 gives them."""
    # the train-length figures (9-12) come with Table 5; its train column repeats Table 4's case 2
    tables = ("Table 5", "Table 4") if any(s.train == "locomotive" for s in spec.series) else ("Table 4", "Table 5")
    out = []
    for s in spec.series:
        p = paper_point(spec.response, s, tables)
        if p is not None and s.label in labels:
            out.append((s.label, s.marker, p))
    return out


def remove_stale(path: Path) -> None:
    """Delete a figure or table of an earlier report that this report does not produce.

    Parameters
    ----------
    path : Path
        File of the output folder; nothing happens when it does not exist.
    """
    if path.exists():
        log.info("report: removing stale %s", path.name)
        path.unlink()


def _along_config(data: StudyData, method: str | None) -> Series | None:
    """Configuration of the along-the-bridge chart: case 2, train, 10-DOF model preferred."""
    cands = [c for c in data.configs if c[3] == method]
    if not cands:
        return None
    case, train, model, _ = min(cands, key=lambda c: (c[0] != 2, c[1] != "paper", c[2] != REFERENCE_MODEL, c[:3]))
    return Series(f"damping case {case}, {TRAIN_LABELS.get(train, train)}, {model}", "o", case, train, model)


def _along_group(key: str) -> tuple[int, str, tuple]:
    """Group (rank, label) and in-group order of a response for the along-the-bridge chart."""
    q, _, loc = key.partition(":")
    if q == "tension":
        n = loc[len("cable"):]
        return 3, "cable tension", (int(n) if n.isdigit() else 10**6, loc)
    if loc in TOWER_SECTIONS:
        return 2, "tower C bending moment", (list(TOWER_SECTIONS).index(loc), loc)
    order = (DECK_ORDER.index(loc) if loc in DECK_ORDER else len(DECK_ORDER), loc)
    return (0, "deck bending moment", order) if q == "moment" else (1, f"deck {q}", order)


def _along_label(key: str) -> str:
    """Tick label of a response in the along-the-bridge chart, e.g. ``cable 22`` or ``R (tower)``."""
    q, _, loc = key.partition(":")
    if q == "tension":
        return loc.replace("cable", "cable ")
    if loc in TOWER_SECTIONS:
        return f"{TOWER_SECTIONS[loc]} (tower)"
    return loc if q == "moment" else f"{loc} ({q[:5]}.)"


def along_values(data: StudyData, s: Series, method: str | None) -> list[tuple[str, str, float]]:
    """(response, group label, max I) of every response with data, in order along the bridge."""
    keys = sorted(data.responses, key=lambda k: (_along_group(k)[0], _along_group(k)[2]))
    out = []
    for k in keys:
        p = data.peak(k, s, method)
        if p.ok:
            out.append((k, _along_group(k)[1], p.I))
    return out


@plain_text
def plot_along(values: Sequence[tuple[str, str, float]], title: str, code: tuple[float, float] | None = None,
               paper: Sequence[PaperPoint | None] = ()) -> bytes:
    """PNG of :func:`draw_along` (the text still shown as written when it is rasterised)."""
    return png_bytes(draw_along(values, title, code, paper))


@plain_text
def draw_along(values: Sequence[tuple[str, str, float]], title: str, code: tuple[float, float] | None = None,
               paper: Sequence[PaperPoint | None] = ()) -> Figure:
    """Bar chart of max impact factor per section and cable, grouped and shaded by kind.

    Parameters
    ----------
    values : sequence of (response, group label, max I)
        One bar each, in the order given (impact factor dimensionless).
    title : str
    code : (float, float), optional
        EN 1991-2's ``Phi_2`` and ``Phi_3``, drawn as the lines ``Phi - 1`` (dashed and dotted).
    paper : sequence of PaperPoint or None
        The paper's maximum of each bar (None where it gives none), drawn as a red bar-wide tick
        (a downward triangle for a bound such as ``< 0.01``).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    shades = ["0.15", "0.55", "0.35", "1.0", "0.8", "0.7"]
    groups = list(dict.fromkeys(g for _, g, _ in values))
    fig = agg_figure((max(6.0, 0.45 * len(values) + 2.0), 4.2))
    ax = fig.add_subplot()
    x = np.arange(len(values))
    colors = [shades[groups.index(g) % len(shades)] for _, g, _ in values]
    heights = [i for _, _, i in values]
    ax.bar(x, heights, color=colors, edgecolor="black", lw=0.6)
    for xi, h in zip(x, heights):
        ax.annotate(f"{h:.2f}", (xi, h), ha="center", va="bottom" if h >= 0 else "top", fontsize=7,
                    xytext=(0, 2 if h >= 0 else -2), textcoords="offset points")
    ax.set_xticks(x, [_along_label(k) for k, _, _ in values], rotation=45, ha="right", fontsize=8)
    ax.set_ylabel("Maximum impact factor")
    ax.set_title(title, fontsize=9)
    ax.axhline(0, color="black", lw=0.6)
    handles = [Patch(facecolor=shades[j % len(shades)], edgecolor="black", label=g) for j, g in enumerate(groups)]
    if code is not None:  # EN 1991-2 6.4.5.2 as an impact factor, Phi - 1
        for phi, name, style in zip(code, ("Φ2 − 1 (careful maintenance)", "Φ3 − 1 (standard)"), ("--", ":")):
            handles.append(ax.axhline(phi - 1.0, color="black", ls=style, lw=0.9, label=f"{name}: {phi - 1:.3f}"))
    marks = [(xi, p) for xi, p in zip(x, paper) if p is not None]
    if marks:
        sources = " and ".join(dict.fromkeys(p.source for _, p in marks))
        ax.scatter([xi for xi, _ in marks], [p.I for _, p in marks], marker="_", s=220, linewidths=2.0,
                   color=PAPER_COLOR, zorder=5)
        bounds = [(xi, p) for xi, p in marks if p.upper]
        if bounds:
            ax.scatter([xi for xi, _ in bounds], [p.I for _, p in bounds], marker="v", s=30, color=PAPER_COLOR, zorder=5)
        handles.append(Line2D([], [], color=PAPER_COLOR, marker="_", ls="none", ms=14, mew=2.0,
                              label=f"paper's maximum ({sources})"))
    ax.legend(handles=handles, frameon=False, fontsize=8)
    fig.tight_layout()
    return fig


def write_along(data: StudyData, method: str | None, quick: bool, out: Path) -> FigureOut:
    """``impact_along_deck.png``: where impact is high or low along deck, towers and cables."""
    s = _along_config(data, method)
    values = along_values(data, s, method) if s else []
    caption = ("Maximum impact factor over the speeds run for every monitored section and cable"
               + (f" ({s.label}; method: {method})" if s else "") + "." + (" Quick run: coarse speed grid." if quick else ""))
    if not values:
        log.info("report: %s skipped: no data", ALONG_FILE)
        remove_stale(out / ALONG_FILE)
        return FigureOut(None, caption, "no data")
    codes = [c for (cfg, _), c in data.code.items() if cfg == (s.case, s.train, s.model, method)]
    code = (codes[0][0], codes[0][1]) if codes and np.isfinite(codes[0][:2]).all() else None
    paper = [paper_point(k, s) for k, _, _ in values]
    if any(p is not None for p in paper):
        caption += " Red ticks: the paper's maxima of the same configuration (▼: the paper gives a bound, < 0.01)."
    atomic_write_bytes(out / ALONG_FILE, plot_along(values, f"Maximum impact factor along the bridge ({s.label})", code,
                                                    paper))
    return FigureOut(ALONG_FILE, caption)


def write_methods_figure(data: StudyData, quick: bool, out: Path, response: str = "moment:G") -> FigureOut | None:
    """``fig_methods.png``: I against speed per method for one response (None with a single method)."""
    if len(data.methods) < 2:
        remove_stale(out / METHODS_FILE)
        return None
    cfgs = {c[:3] for c in data.configs if c[3] != data.primary}
    cfgs &= {c[:3] for c in data.configs if c[3] == data.primary}
    caption = f"Impact factors based on {describe(response)} computed by each solution method"
    if not cfgs:
        remove_stale(out / METHODS_FILE)
        return FigureOut(None, caption + ".", "no configuration run with several methods")
    case, train, model = min(cfgs, key=lambda c: (c[0] != 2, c[1] != "paper", c[2] != REFERENCE_MODEL, c))
    curves = []
    for m in data.methods:
        v, i = data.curve(response, Series(m, "o", case, train, model), m)
        if np.isfinite(i).any():
            curves.append((m, METHOD_MARKERS.get(m, "o"), v, i))
    caption += f" (damping case {case}, {train}, {model})." + (" Quick run: coarse speed grid." if quick else "")
    if len(curves) < 2:
        remove_stale(out / METHODS_FILE)
        return FigureOut(None, caption, f"{response} not computed by several methods")
    atomic_write_bytes(out / METHODS_FILE, plot_curves(curves, f"Solution methods: {describe(response)}"))
    return FigureOut(METHODS_FILE, caption)


def write_figures(data: StudyData, quick: bool, out: Path, unilateral: StudyData | None = None) -> list[FigureOut]:
    """Figures 5-17 (with ``unilateral`` contact's curves dashed beside), the along-the-bridge
    chart and (several methods) the methods figure."""
    m = data.primary
    figs = [write_paper_figure(spec, data, m, quick, out, unilateral) for spec in FIGURES]
    figs.append(write_along(data, m, quick, out))
    fm = write_methods_figure(data, quick, out)
    return figs + ([fm] if fm is not None else [])

