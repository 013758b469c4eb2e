"""Unilateral contact through the scenario, the CLI, the summary and the study with its report."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from cli_runs import run_summary

from trainbridge.orchestrator import scenario as sc
from trainbridge.orchestrator import study
from trainbridge.orchestrator.cli import main
from trainbridge.orchestrator.run import simulate

DATA = Path(__file__).parent / "data"
HOP = DATA / "hop.toml"


def test_a_run_reports_each_axles_flights_and_landings(tmp_path):
    s = run_summary(HOP, tmp_path / "u")
    c = s["contact"]
    assert c["law"] == "unilateral" and c["lift_off"] and c["units"] == {"time": "s", "force": "kN", "impulse": "kN s"}
    flights, (axle,) = c["flights"], c["axles"]
    assert axle["flights"] == len(flights) >= 3
    assert axle["time_in_air_s"] == pytest.approx(sum(f["duration_s"] for f in flights if f["duration_s"]))
    assert axle["first_lift_off_s"] == flights[0]["lift_off_s"] == s["separation"]["first_time_s"]
    assert axle["largest_landing_force_kN"] == max(f["landing_force_kN"] for f in flights if f["landing_force_kN"])
    assert c["landing_impulse_measure"] == "m_w dv: the impact alone"  # the coupled solver reports it
    for f, fdt in zip(flights, c["landing_force_x_dt_kNs"], strict=True):
        assert f["landing_s"] is None or f["landing_s"] > f["lift_off_s"]
        if f["landing_force_kN"] is not None:
            assert fdt == pytest.approx(f["landing_force_kN"] * c["dt_s"])
            # the impact alone: less than the step's force x dt, which holds its ordinary contact force too
            assert 0.0 < f["landing_impulse_kNs"] < fdt
    assert s["contact_force"]["min"] == 0.0  # never tensile
    # the same scenario with the paper's contact: no flights, and the rail pulls the wheel down
    b = run_summary(HOP, tmp_path / "b", "--contact", "bilateral")
    assert "contact" not in b and b["separation"]["occurred"] and b["contact_force"]["min"] < 0
    assert "contact" not in b["scenario"]["solver"]


def test_the_summary_holds_the_solvers_flights(tmp_path):
    events = simulate(sc.load(str(HOP))).contact_events
    summary = run_summary(HOP, tmp_path / "u")["contact"]
    assert summary == json.loads(json.dumps(events.as_dict()))
    assert [f["lift_off_s"] for f in summary["flights"]] == [f.lift_off_s for f in events.flights]


def test_contact_is_checked_with_one_message():
    base = sc.tomllib.loads(HOP.read_text())
    for solver, key, expected in [({"contact": "sticky"}, "solver.contact", "one of ['bilateral', 'unilateral']"),
                                  ({"contact": "unilateral", "integrator": "wilson"}, "solver.integrator", "'newmark'")]:
        data = {**base, "solver": {"dt": 0.001, **solver}}
        with pytest.raises(sc.ScenarioError) as e:
            sc.validate(data)
        assert f"scenario key '{key}'" in str(e.value) and expected in str(e.value)
    with pytest.raises(sc.ScenarioError, match="--contact"):
        sc.set_contact(sc.validate(base), "glued")


def test_cli_contact_flag_is_checked(capsys):
    with pytest.raises(SystemExit) as e:
        main(["run", str(HOP), "--contact", "glued", "--out", "x"])
    assert e.value.code == 2 and "invalid choice: 'glued'" in capsys.readouterr().err


def _study_scenario(contacts):
    data = sc.tomllib.loads((DATA / "small_study.toml").read_text())
    data["train"] = {"speed_kmh": 100.0}
    data["track"] = {"irregularity": {"kind": "sine", "amplitude": 0.01, "wavelength": 1.5}}
    g = {"name": "damping", "speeds_kmh": [0, 150], "damping_cases": [1, 2, 3], "trains": ["paper"],
         "models": ["car_10dof"]}
    if contacts is not None:
        g["contacts"] = contacts
    data["study"]["groups"] = [g]
    return sc.validate(data)


#: The ids of ``_study_scenario(None)``'s runs as the version before contact laws gave them.
BILATERAL_IDS = ["12fe606299048db5", "be2fe97054400cc2", "50bc486b6324ac6e", "a3fc03500c376a07", "87f5cd8ad1a91741",
                 "eaab222ac9bf0736"]


def test_bilateral_study_runs_keep_their_ids():
    both = study.expand(_study_scenario(["bilateral", "unilateral"]))
    alone = study.expand(_study_scenario(None))
    assert [r["run_id"] for r in alone] == BILATERAL_IDS
    assert len(both) == 2 * len(alone)
    assert [r for r in both if "contact" not in r] == alone  # same ids: stored bilateral runs are reused
    assert {r["contact"] for r in both if "contact" in r} == {"unilateral"}


def test_a_study_of_both_contacts_puts_table_4_side_by_side(tmp_path):
    out = tmp_path / "s"
    scenario = _study_scenario(["bilateral", "unilateral"])
    assert study.run_study(scenario, out, workers=1) == 0
    with open(out / "impact_factors.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {r["contact"] for r in rows} == {"bilateral", "unilateral"}
    uni = [r for r in rows if r["contact"] == "unilateral" and float(r["speed_kmh"]) > 0]
    assert any(r["separation"] == "True" for r in uni)  # the short, deep wave lifts the wheels at 150 km/h
    assert all(np.isnan(float(r["landing_kNs"])) for r in rows if r["contact"] == "bilateral")
    assert all(float(r["landing_kNs"]) > 0 for r in uni if r["separation"] == "True")
    text = (out / "table4_contact.md").read_text()
    assert "I bilateral" in text and "I unilateral" in text and "lift-off in" in text
    assert "table4_contact" in json.loads((out / "findings.json").read_text())["tables"]


def test_table_4_of_both_contacts_holds_each_contacts_maxima():
    from trainbridge.orchestrator.report import TABLE4_PAPER
    from trainbridge.orchestrator.report.data import StudyData
    from trainbridge.orchestrator.report.tables import build_tables

    rng = np.random.default_rng(7)
    rows = []
    for contact in ("bilateral", "unilateral", None):  # None: a row of an older study, bilateral
        for case in (1, 2, 3):
            for v in (50.0, 100.0, 150.0):
                for key in TABLE4_PAPER:
                    rows.append({"response": key, "damping_case": case, "train": "paper", "model": "car_10dof",
                                 "method": "coupled", "speed_kmh": v, "I": float(rng.uniform(0, 1)),
                                 "separation": contact == "unilateral" and v == 150.0, "run_id": f"{contact}{case}{v}",
                                 "landing_kNs": 4.5 if contact == "unilateral" and v == 150.0 else float("nan"),
                                 **({} if contact is None else {"contact": contact})})
    data, uni = StudyData(rows), StudyData(rows, contact="unilateral")
    table = next(t for t in build_tables(data, False, uni) if t.name == "table4_contact")
    for rec in table.records:  # each cell: the largest I over the speeds of its contact's rows (the first row
        first = {}                 # of a speed counts: an explicit and an older bilateral row share speeds)
        for r in rows:
            if (r["response"], r["damping_case"], r.get("contact") or "bilateral") == \
                    (rec["response"], rec["damping_case"], rec["contact"]):
                first.setdefault(r["speed_kmh"], r["I"])
        assert rec["I"] == max(first.values()), rec
    assert len(table.records) == 2 * 3 * len(TABLE4_PAPER)
    assert any("lift-off in 1 of 3 runs (150 km/h); largest landing impulse 4.50 kN s" in n for n in table.notes)
    assert [t.name for t in build_tables(data, False, StudyData([], contact="unilateral"))].count("table4_contact") == 0



def test_figures_5_to_7_draw_unilateral_contact_dashed_beside(tmp_path):
    from trainbridge.orchestrator.report import TABLE4_PAPER
    from trainbridge.orchestrator.report.data import StudyData
    from trainbridge.orchestrator.report.figures import write_figures

    rows = [{"response": key, "damping_case": case, "train": "paper", "model": "car_10dof", "method": "coupled",
             "speed_kmh": v, "I": 0.1 * case + 0.001 * v, "separation": False, "run_id": f"{contact}{case}{v}",
             "contact": contact}
            for contact in ("bilateral", "unilateral") for case in (1, 2, 3) for v in (50.0, 100.0)
            for key in TABLE4_PAPER]
    both = {f.file: f.caption for f in write_figures(StudyData(rows), False, tmp_path,
                                                     StudyData(rows, contact="unilateral")) if f.file}
    assert "Dashed: the same with unilateral contact" in both["fig05.png"]  # moment at G
    alone = {f.file: f.caption for f in write_figures(StudyData(rows), False, tmp_path / "b") if f.file}
    assert "Dashed" not in alone["fig05.png"] and (tmp_path / "b" / "fig05.png").stat().st_size > 0
