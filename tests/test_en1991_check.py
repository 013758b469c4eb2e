"""The EN 1991-2 dynamic check as a study kind: its report, its time step, its input.

The report is checked against numbers worked here from the study's own ``impact_factors.csv``
(the envelope, the governing train and speed) and against the closed form of LM71 on the span;
the time step by a run at a quarter of it.
"""
from __future__ import annotations

import csv
import json
import math
import tomllib
from dataclasses import replace

import pytest
from trainbridge.models.eurocode.code_factors import phi2, phi_double_prime
from trainbridge.orchestrator.cli import main
from trainbridge.orchestrator.en1991 import check_time_step, natural_key
from trainbridge.orchestrator.errors import ScenarioError
from trainbridge.orchestrator.run import simulate
from trainbridge.orchestrator.scenario import load, validate
from trainbridge.orchestrator.spec import TrainSpec

SHIPPED = load("en1991_hslm")
SPAN = 20.0


def _study_file(tmp_path, trains=("hslm_a10", "hslm_a2", "hslm_a5"), speeds=(250, 260, 265)):
    """The shipped check with fewer trains and speeds (a test of seconds), as a scenario file."""
    text = (SHIPPED_TEXT.replace('quick_speeds_kmh = [150, 200, 250, 260, 300, 360]', 'quick_speeds_kmh = [260]')
            .split("[[study.groups]]")[0])
    text += ("[[study.groups]]\nname = \"HSLM-A\"\nspeeds_kmh = " + json.dumps(list(speeds)) + "\ntrains = "
             + json.dumps(list(trains)) + "\n")
    path = tmp_path / "check.toml"
    path.write_text(text)
    return path


def _shipped_text() -> str:
    from importlib.resources import files

    return (files("trainbridge.orchestrator") / "scenarios" / "en1991_hslm.toml").read_text()


SHIPPED_TEXT = _shipped_text()


def lm71_midspan_moment(L: float) -> float:
    """LM71's midspan moment of a simple span, N m (a middle axle at midspan; see test_en1991_lm71)."""
    return 1e3 * (250.0 * (L - 3.2) + 80.0 * (L ** 2 / 8.0 - (1.6 * L - 5.44)))


def test_the_study_writes_the_en_report(tmp_path):
    out = tmp_path / "out"
    assert main(["study", str(_study_file(tmp_path)), "--workers", "2", "--out", str(out)]) == 0
    page = (out / "report.html").read_text()
    assert "<h1>EN 1991-2 dynamic check: en1991_hslm</h1>" in page
    for paper in ("Au, Wang", "Table 4", "findings", "case 1", "insufficient data"):
        assert paper not in page
    assert not (out / "table4.md").exists() and not (out / "findings.json").exists()
    for fig in ("en_factor_moment_mid.png", "en_factor_deflection_mid.png", "en_deck_acceleration.png",
                "en_envelope_along_deck.png"):
        assert (out / fig).stat().st_size > 1000 and fig in page
    rows = list(csv.DictReader((out / "impact_factors.csv").open()))
    check = json.loads((out / "en1991.json").read_text())
    n0, L_phi = check["n0_hz"], check["L_phi_m"]
    assert L_phi == SPAN
    assert check["Phi"] == pytest.approx(1.44 / (math.sqrt(SPAN) - 0.2) + 0.82)
    table = (out / "en1991_check.md").read_text()
    for response in ("deflection:mid", "moment:mid"):
        mine = [r for r in rows if r["response"] == response]
        top = max(mine, key=lambda r: float(r["I"]))  # the envelope of phi'_dyn, worked here
        design = max((1 + float(r["I"]) + 0.5 * float(phi_double_prime(float(r["speed_kmh"]) / 3.6, L_phi, n0)))
                     * float(r["R_s"]) for r in mine)
        entry = next(c for c in check["responses"] if c["key"] == response)
        assert entry["phi_dyn"]["value"] == pytest.approx(float(top["I"]))
        assert (entry["phi_dyn"]["train"], entry["phi_dyn"]["speed_kmh"]) == (top["train"], float(top["speed_kmh"]))
        assert entry["design_dynamic"]["value"] == pytest.approx(design)
        line = next(x for x in table.splitlines() if x.startswith(f"| {response} |"))
        assert top["train"] == "hslm_a5"  # its resonance governs
        assert f"{float(top['I']):.3f} (HSLM-A5 @ {float(top['speed_kmh']):g} km/h)" in line
        static = entry["design_static"]
        assert entry["governing_value"] == pytest.approx(max(static, design))
    moment = next(c for c in check["responses"] if c["key"] == "moment:mid")
    assert moment["static"]["LM71"]["value"] == pytest.approx(lm71_midspan_moment(SPAN), rel=1e-3)
    assert "SW/0" not in moment["static"]  # a simple span: LM71 alone (EN 1991-2 6.3.3(3))
    assert moment["design_static"] == pytest.approx(float(phi2(SPAN)) * lm71_midspan_moment(SPAN), rel=1e-3)
    # the deck acceleration against its limit, with the train and speed of the largest
    acc = check["deck_acceleration"]
    runs = {(r["train"], r["speed_kmh"]): float(r["deck_acc_m_s2"]) for r in rows}
    assert acc["value"] == pytest.approx(max(runs.values()))
    assert acc["limit_m_s2"] == 3.5 and acc["ok"] is False
    # natural order of the trains; HSLM-A5's second-order resonance n0 D / 2 listed
    trains = (out / "en1991_trains.md").read_text()
    assert trains.index("HSLM-A2 ") < trains.index("HSLM-A5 ") < trains.index("HSLM-A10 ")
    assert check["resonances_kmh"]["hslm_a5"] == [round(3.6 * n0 * 22.0 / 2, 1)]


def test_natural_order_of_train_names():
    names = ["hslm_a10", "hslm_a1", "hslm_a2", "hslm_b"]
    assert sorted(names, key=natural_key) == ["hslm_a1", "hslm_a2", "hslm_a10", "hslm_b"]


def test_the_shipped_check_steps_at_sixty_steps_per_period_of_its_cutoff():
    assert check_time_step(SHIPPED) == pytest.approx(0.00028)  # 1 / (60 x 59.14 Hz) = 0.2818 ms


def _peak_acceleration(train: str, speed: float, dt: float) -> float:
    run = replace(SHIPPED, study=None, solver=replace(SHIPPED.solver, dt=dt),
                  train=TrainSpec(speed_kmh=speed, damping_case=1, start_x=0.0, preset=train, model="moving_force"))
    return float(simulate(run).deck_acceleration.peak.max())


#: Every HSLM-A train at its resonance v = n0 d / 2 on the shipped span (n0 = 6.57 Hz, coach length
#: d = 17 + i m for HSLM-Ai), km/h; HSLM-A8 also at 300 km/h, where the higher modes carry much of
#: the acceleration and the old step of 1 ms is off by more than 2 %.
_RESONANT = [(f"hslm_a{i}", round(3.6 * 6.57 * (17 + i) / 2, 1), False) for i in range(1, 11)]


@pytest.mark.parametrize("train, speed, off_at_1ms", [*_RESONANT, ("hslm_a8", 300.0, True)])
def test_the_shipped_checks_deck_acceleration_is_converged_in_the_time_step(train, speed, off_at_1ms):
    dt = check_time_step(SHIPPED)
    a, a4 = _peak_acceleration(train, speed, dt), _peak_acceleration(train, speed, dt / 4)
    assert a == pytest.approx(a4, rel=5e-3)
    if off_at_1ms:  # the old step (1 ms) was not converged: the test can tell
        assert abs(_peak_acceleration(train, speed, 0.001) / a4 - 1) > 0.02


def test_a_coarse_given_step_is_used_with_a_warning_of_the_expected_error(caplog):
    coarse = replace(SHIPPED, study=replace(SHIPPED.study, dt=0.001))
    with caplog.at_level("WARNING"):
        assert check_time_step(coarse) == 0.001
    text = caplog.text
    assert "[study] dt = 0.001 s is 16.9 steps per period of the cutoff 59.1 Hz" in text
    assert "off by about 4.5 %" in text


@pytest.mark.parametrize("change, path", [
    ({"kind": "eurocode"}, "study.kind"),
    ({"en1991": {"alpha": 2.0}}, "study.en1991.alpha"),
    ({"en1991": {"track": "poor"}}, "study.en1991.track"),
    ({"en1991": {"static_models": ["LM72"]}}, "study.en1991.static_models"),
    ({"en1991": {"speed": 1}}, "study.en1991.speed"),
    ({"kind": "paper", "en1991": {"alpha": 1.0}}, "study.en1991"),
])
def test_bad_check_input_is_named(change, path):
    data = tomllib.loads(SHIPPED_TEXT)
    data["study"].update(change)
    with pytest.raises(ScenarioError) as info:
        validate(data)
    assert info.value.path == path


def test_run_of_the_check_runs_its_first_train_with_the_static_load_models(tmp_path, capsys):
    from cli_runs import run_summary  # tests/cli_runs.py

    summary = run_summary(_study_file(tmp_path, trains=("hslm_a8",), speeds=(300,)), tmp_path / "run")
    assert "its first run, train hslm_a8 (moving_force) at 300 km/h" in capsys.readouterr().out
    train = summary["scenario"]["train"]
    assert (train["preset"], train["model"]) == ("hslm_a8", "moving_force")  # not the paper's train
    assert summary["dt_s"] == pytest.approx(check_time_step(SHIPPED))
    lm = summary["en1991"]["static"]["moment:mid"]["LM71"]
    assert lm["value"] == pytest.approx(lm71_midspan_moment(SPAN), rel=1e-3)
    assert lm["design"] == pytest.approx(summary["en1991"]["Phi2"] * lm["value"])
    # the modes and the ratio each gets
    modes = summary["damping"]["modes"]
    bending = [m for m in modes if m["bending"]]
    assert summary["damping"]["kind"] == "rayleigh" and len(bending) == 3
    assert all(m["ratio"] <= 0.01 * (1 + 1e-6) for m in bending)


def test_a_study_scenario_as_one_run_is_its_first_train_not_the_paper_train(capsys):
    from trainbridge.orchestrator.commands import single_run

    run = single_run(SHIPPED)
    assert (run.train.preset, run.train.model, run.solver.method) == ("hslm_a1", "moving_force", "coupled")
    assert run.study is None and run.solver.dt == pytest.approx(0.00028)
    assert "its first run, train hslm_a1" in capsys.readouterr().out
