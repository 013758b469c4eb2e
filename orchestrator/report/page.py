"""``report.html``: one self-contained page (inline style, relative links) tying the report together."""
from __future__ import annotations

import html
from collections.abc import Mapping, Sequence
from typing import Any

from ..spec import Scenario
from .data import RunCounts, StudyData
from .figures import FigureOut
from .findings import Finding
from .layout import PAPER
from .tables import Table, describe_speeds, quick_note

CSS = """
body { font-family: sans-serif; max-width: 70em; margin: 1em auto; padding: 0 1em; color: #111; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.85em; }
caption { text-align: left; font-weight: bold; padding: 0.3em 0; }
th, td { border: 1px solid #999; padding: 0.2em 0.5em; text-align: right; }
td:first-child, th:first-child { text-align: left; }
ul.notes { font-size: 0.8em; color: #444; margin-top: 0; }
figure { display: inline-block; width: 47%; margin: 0.5em 1%; vertical-align: top; }
figure img { width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.8em; }
.quick { background: #fff4c2; border: 1px solid #d9b600; padding: 0.5em; }
.agrees { color: #135e13; font-weight: bold; }
.differs { color: #a31010; font-weight: bold; }
.insufficient { color: #666; font-weight: bold; }
li.finding { margin-bottom: 0.6em; }
"""


def _e(x: Any) -> str:
    """HTML-escaped text of any value."""
    return html.escape(str(x))


def runs_by_kind(counts: RunCounts, primary: str) -> str:
    """How many runs of each contact law (and method, when several), e.g. "112 with bilateral
    contact (the tables, figures and findings), 42 with unilateral contact"."""
    def part(kind: str, ok: int, bad: int, what: str) -> str:
        return f"{ok + bad} {what(kind)}" + (f" ({bad} failed)" if bad else "")

    several = len(counts.by_contact) > 1

    def contact_kind(k: str) -> str:
        if not several:
            return f"with {k} contact"
        return f"with {k} contact" + (" (the tables, figures and findings)" if k == primary else
                                      " (beside them: Table 4 with contact, the dashed curves)")

    contact = [part(k, ok, bad, contact_kind) for k, ok, bad in counts.by_contact]
    text = ", ".join(contact)
    if len(counts.by_method) > 1:
        text += "; " + ", ".join(part(k, ok, bad, lambda k: f"by the {k} method") for k, ok, bad in counts.by_method)
    return text


def html_run_summary(data: StudyData, scenario: Scenario, quick: bool, failures: Sequence[dict],
                     wall_time_s: float, counts: RunCounts | None = None) -> str:
    """The "what was run" section: the study's scenario, its runs (all of them, per contact law
    and method), step and groups; ``counts`` of :func:`~.data.run_counts` (default: the runs of
    ``data`` and the failures)."""
    n_sep, n_flags = data.all_separations()
    solver, study = scenario.solver, scenario.study
    dt = study.dt if study is not None and study.dt is not None else solver.dt  # s, the study's or the scenario's
    if counts is None:
        counts = RunCounts(data.n_runs, len(failures), ((data.contact, data.n_runs, len(failures)),), ())
    items = [
        ("Scenario", scenario.name),
        ("Runs", f"{counts.with_results} with results, {counts.failed} failed"),
        ("Runs by kind", runs_by_kind(counts, data.contact)),
        ("Speeds", describe_speeds(data.speeds)),
        ("Quick (--quick)", "yes: coarse speed grid" if quick else "no"),
        ("Methods", f"{', '.join(data.methods)} (tables and figures use {data.primary})" if data.primary else "none"),
        ("Time step", f"{dt} s, integrator {solver.integrator}"),
        ("Wall time", f"{wall_time_s:.1f} s ({hms(wall_time_s)})"),
        ("Wheel-rail separation", f"in {n_sep} of {n_flags} runs with {data.contact} contact"),
    ]
    out = ["<h2>What was run</h2>"]
    if quick:
        out.append(f'<p class="quick">{_e(quick_note(data.speeds))}</p>')
    out.append("<ul>" + "".join(f"<li><b>{_e(k)}:</b> {_e(v)}</li>" for k, v in items) + "</ul>")
    groups = study.groups if study is not None else ()
    if groups:
        out.append("<p>Groups:</p><ul>" + "".join(
            f"<li>{_e(g.name)}: damping cases {_e(_join(g.damping_cases))}; trains {_e(_join(g.trains))}; "
            f"models {_e(_join(g.models))}; methods {_e(_join(g.methods))}"
            + (f"; {len(g.seeds)} seeds of the random rail profile" if g.seeds else "") + "</li>"
            for g in groups) + "</ul>")
    out.append(html_failures(failures))
    return "\n".join(out)


def html_trains(trains: Mapping[str, Sequence[str]]) -> str:
    """The scenario's own trains (``[trains.<name>]``) with their vehicles; nothing without any."""
    if not trains:
        return ""
    return "<h3>The scenario's own trains</h3><ul>" + "".join(
        f"<li>{_e(name)}<ul>" + "".join(f"<li>{_e(line)}</li>" for line in lines) + "</ul></li>"
        for name, lines in trains.items()) + "</ul>"


def _join(xs: Any) -> str:
    """A list as comma-separated text; anything else as its text."""
    return ", ".join(str(x) for x in xs) if isinstance(xs, (list, tuple)) else str(xs)


def html_failures(failures: Sequence[dict]) -> str:
    """Table of the failed runs with their messages."""
    if not failures:
        return "<p>No run failed.</p>"
    cols = ("run_id", "speed_kmh", "damping_case", "train", "model", "method", "message")
    head = "".join(f"<th>{_e(c)}</th>" for c in cols)
    body = "".join("<tr>" + "".join(f"<td>{_e(f.get(c, ''))}</td>" for c in cols) + "</tr>" for f in failures)
    return f"<table><caption>Failed runs ({len(failures)})</caption><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def html_figures(figures: Sequence[FigureOut]) -> str:
    """The figures section: each drawn figure with its caption, then those not drawn and why."""
    parts = ["<h2>Figures</h2>"]
    for f in figures:
        if f.file:
            parts.append(f'<figure><a href="{_e(f.file)}"><img src="{_e(f.file)}" alt="{_e(f.file)}"></a>'
                         f"<figcaption>{_e(f.caption)}</figcaption></figure>")
    skipped = [f for f in figures if not f.file]
    if skipped:
        parts.append("<p>Not drawn (no data):</p><ul>" + "".join(
            f"<li>{_e(f.caption.split('.')[0])}: {_e(f.skipped)}</li>" for f in skipped) + "</ul>")
    return "\n".join(parts)


def html_findings(findings: Sequence[Finding]) -> str:
    """The findings section: verdict, our numbers, the paper's statement and the rule of each."""
    items = []
    for f in findings:
        cls = f.verdict.split()[0]
        items.append(f'<li class="finding"><span class="{cls}">{_e(f.verdict)}</span> ({_e(f.topic)}). '
                     f"<b>Ours:</b> {_e(f.ours)}<br><b>Paper:</b> “{_e(f.paper)}”<br>"
                     f"<small>Rule: {_e(f.rule)}.</small></li>")
    return ('<h2>Findings</h2><p>Computed from our numbers (also in <a href="findings.json">findings.json</a>).</p>'
            "<ul>" + "".join(items) + "</ul>")


def render_html(*, data: StudyData, scenario: Scenario, quick: bool, failures: Sequence[dict], wall_time_s: float,
                tables: Sequence[Table], figures: Sequence[FigureOut], findings: Sequence[Finding],
                extra_files: Sequence[str], trains: Mapping[str, Sequence[str]] | None = None,
                sections: Sequence[str] = (), counts: RunCounts | None = None) -> str:
    """The whole ``report.html`` (self-contained: inline style, relative links); ``sections`` are
    further HTML sections placed after the tables (e.g. the statistics of a seed study); ``counts``
    every run of the study (:func:`~.data.run_counts`)."""
    title = "Impact study of a cable-stayed bridge under railway traffic: reproduction of Au, Wang & Cheung (2001)"
    files = [f"{t.name}.md" for t in tables] + ["findings.json"] + list(extra_files)
    return "\n".join([
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">', f"<title>{_e(title)}</title>",
        f"<style>{CSS}</style></head><body>", f"<h1>{_e(title)}</h1>", f"<p>{_e(PAPER)}</p>",
        html_run_summary(data, scenario, quick, failures, wall_time_s, counts),
        html_trains(trains or {}),
        "<h2>Tables</h2>", *[t.html() for t in tables],
        *sections,
        html_figures(figures),
        html_findings(findings),
        "<h2>Files</h2><ul>" + "".join(f'<li><a href="{_e(f)}">{_e(f)}</a></li>' for f in files) + "</ul>",
        "</body></html>",
    ]) + "\n"


def hms(s: float) -> str:
    """A duration in seconds as ``0h02m05s`` (rounded to whole seconds, never negative)."""
    s = max(int(round(s)), 0)
    return f"{s // 3600}h{s % 3600 // 60:02d}m{s % 60:02d}s"

