"""Entry point of the report: :func:`write_report` writes tables, figures, findings and the page."""
from __future__ import annotations

import json
import logging
from collections.abc import Mapping, Sequence
from pathlib import Path

from ..io import atomic_write_text
from ..spec import Scenario
from .data import RunCounts, StudyData, run_counts
from .figures import remove_stale, write_figures
from .findings import compute_findings, findings_document
from .layout import METHODS_TABLE
from .page import render_html
from .seeds import seed_section
from .tables import build_tables

log = logging.getLogger(__name__)


def write_report(rows: list[dict], out: Path, *, scenario: Scenario, quick: bool, failures: list[dict],
                 wall_time_s: float, trains: Mapping[str, Sequence[str]] | None = None) -> None:
    """Write the tables, figures, findings and ``report.html`` of a study into ``out``.

    Parameters
    ----------
    rows : list of dict
        Long-format rows of :func:`study_rows.rows_of` (one per run and response).
    out : Path
        Output folder (created if needed).
    scenario : Scenario
        The study's scenario (its name, step, integrator and groups are named in the page).
    quick : bool
        The study ran on the coarse ``--quick`` speed grid (said in the page and tables).
    failures : list of dict
        Failed runs (their spec and ``message``).
    wall_time_s : float
        Wall time of the study, s.
    trains : mapping, optional
        The scenario's own trains (``[trains.<name>]``), each as lines naming its vehicles.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    data = StudyData(rows)
    unilateral = StudyData(rows, contact="unilateral")
    if not data.n_runs and unilateral.n_runs:  # a study of unilateral contact only: its report is of those runs
        data, unilateral = unilateral, None
    counts = run_counts(rows, failures)
    log.info("report: %d rows, %d runs with results (%s), %d failed, methods %s", len(rows), counts.with_results,
             ", ".join(f"{k} {ok}" for k, ok, _ in counts.by_contact), counts.failed, data.methods)
    tables = build_tables(data, quick, unilateral)
    for t in tables:
        atomic_write_text(out / f"{t.name}.md", t.markdown())
    if METHODS_TABLE not in {t.name for t in tables}:
        remove_stale(out / f"{METHODS_TABLE}.md")
    figures = write_figures(data, quick, out, unilateral)
    seeds = seed_section(rows, out, scenario.study.fractile if scenario.study is not None else None)
    findings = compute_findings(data, data.primary)
    doc = findings_document(findings, tables, data, quick=quick, failures=failures)
    doc["runs"] = runs_document(counts)
    atomic_write_text(out / "findings.json", json.dumps(doc, indent=2, allow_nan=False) + "\n")
    extra = [f for f in ("impact_factors.csv", "statistics.csv") if (out / f).is_file()]
    page = render_html(data=data, scenario=scenario, quick=quick, failures=failures, wall_time_s=wall_time_s,
                       tables=tables, figures=figures, findings=findings, extra_files=extra, trains=trains or {},
                       sections=[seeds] if seeds else [], counts=counts)
    atomic_write_text(out / "report.html", page)
    log.info("report: wrote %s (%d figures, %d findings: %s)", out / "report.html",
             sum(f.file is not None for f in figures), len(findings), doc["summary"])


def runs_document(counts: RunCounts) -> dict:
    """Every run of the study for ``findings.json`` (its ``n_runs`` counts the runs the findings
    rest on: one contact law)."""
    return {"with_results": counts.with_results, "failed": counts.failed, "total": counts.total,
            "by_contact": {k: {"with_results": ok, "failed": bad} for k, ok, bad in counts.by_contact},
            "by_method": {k: {"with_results": ok, "failed": bad} for k, ok, bad in counts.by_method}}
