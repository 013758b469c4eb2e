"""The report counts every run of a study: each contact law and method, and the failed runs."""
from __future__ import annotations

import csv
import json
from collections import Counter
from pathlib import Path

import pytest

from trainbridge.orchestrator import scenario as sc
from trainbridge.orchestrator import study
from trainbridge.orchestrator.report.data import run_counts

DATA = Path(__file__).parent / "data"


def _scenario() -> dict:
    """The tiny study's beam: a 10-DOF car with both contact laws (2 + 2 runs) and a moving force
    with the bilateral one only (2 runs): 6 runs, 4 of them bilateral."""
    data = sc.tomllib.loads((DATA / "tiny_study.toml").read_text())
    data["study"]["groups"] = [
        {"name": "contact", "speeds_kmh": [0, 120], "damping_cases": [2], "trains": ["locomotive"],
         "models": ["car_10dof"], "contacts": ["bilateral", "unilateral"]},
        {"name": "force", "speeds_kmh": [0, 120], "damping_cases": [2], "trains": ["locomotive"],
         "models": ["moving_force_4axle"]},
    ]
    return sc.validate(data)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("counts") / "s"
    scenario = _scenario()
    assert study.run_study(scenario, out, workers=1) == 0
    return out, len(study.expand(scenario))


def test_the_page_counts_every_run_of_the_studys_csv(tiny):
    """Runs and runs per contact law on the page and in findings.json, against the distinct run
    ids of impact_factors.csv (before: the bilateral ones alone were counted)."""
    out, planned = tiny
    with open(out / "impact_factors.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    ids = {r["run_id"]: r["contact"] for r in rows}
    per_contact = Counter(ids.values())
    assert len(ids) == planned == 6 and per_contact == {"bilateral": 4, "unilateral": 2}
    page = (out / "report.html").read_text()
    assert f"<li><b>Runs:</b> {len(ids)} with results, 0 failed</li>" in page
    assert (f"<li><b>Runs by kind:</b> {per_contact['bilateral']} with bilateral contact (the tables, figures and "
            f"findings), {per_contact['unilateral']} with unilateral contact") in page
    doc = json.loads((out / "findings.json").read_text())
    assert doc["runs"]["total"] == doc["runs"]["with_results"] == planned
    assert {k: v["with_results"] for k, v in doc["runs"]["by_contact"].items()} == dict(per_contact)
    assert doc["n_runs"] == per_contact["bilateral"]  # the runs the findings rest on


def _rows(ids_contacts_methods, responses=("moment:q", "deflection:q")):
    """Long-format rows: one per run and response (what the report reads)."""
    return [{"run_id": rid, "contact": c, "method": m, "response": k}
            for rid, c, m in ids_contacts_methods for k in responses]


def test_failed_runs_are_counted_by_kind_and_a_stored_result_wins():
    rows = _rows([("a", "bilateral", "coupled"), ("b", None, "coupled"), ("c", "unilateral", "iterative")])
    failures = [{"run_id": "d", "contact": "unilateral", "method": "coupled", "message": "diverged"},
                {"run_id": "e", "method": "iterative", "message": "killed"},  # no contact key: bilateral
                {"run_id": "a", "method": "coupled", "message": "an old failure, since computed"}]
    c = run_counts(rows, failures)
    assert (c.with_results, c.failed, c.total) == (3, 2, 5)
    assert c.by_contact == (("bilateral", 2, 1), ("unilateral", 1, 1))
    assert c.by_method == (("coupled", 2, 1), ("iterative", 1, 1))


def test_the_kinds_line_names_failures_and_methods():
    from trainbridge.orchestrator.report.page import runs_by_kind

    rows = _rows([("a", "bilateral", "coupled"), ("b", "bilateral", "iterative"), ("c", "unilateral", "coupled")])
    text = runs_by_kind(run_counts(rows, [{"run_id": "d", "contact": "unilateral", "method": "coupled"}]), "bilateral")
    assert text == ("2 with bilateral contact (the tables, figures and findings), 2 with unilateral contact "
                    "(beside them: Table 4 with contact, the dashed curves) (1 failed); 3 by the coupled method (1 failed), "
                    "1 by the iterative method")
    assert runs_by_kind(run_counts(_rows([("a", None, "coupled")]), []), "bilateral") == "1 with bilateral contact"
