"""The report's figures: the paper's published maxima drawn on them, and a second panel where
one curve (the undamped resonance) would flatten the others."""
from __future__ import annotations

import math

import numpy as np
import pytest

from trainbridge.models.presets.paper import TABLE4_MAX_IMPACT, TABLE5_MAX_IMPACT
from trainbridge.orchestrator import scenario as sc
from trainbridge.orchestrator.report import write_report
from trainbridge.orchestrator.report.data import paper_point
from trainbridge.orchestrator.report.figures import DOMINANCE, zoomed
from trainbridge.orchestrator.report.layout import FIGURES, REFERENCE_MODEL, Series, describe
from trainbridge.orchestrator.spec import Scenario
from trainbridge.orchestrator.study_rows import rows_of

SPEEDS = [float(v) for v in range(0, 201, 10)]
PNG = b"\x89PNG\r\n\x1a\nstub"
SCENARIO = Scenario.of(sc.validate({
    "name": "figures", "bridge": {"preset": "paper"}, "solver": {"dt": 0.005},
    "study": {"groups": [{"name": "g", "speeds_kmh": SPEEDS, "damping_cases": [1, 2, 3], "trains": ["paper"],
                          "models": ["car_10dof"]}]}}))
MODELS = ("car_10dof", "moving_force_4axle", "moving_mass_4axle", "sprung_4axle", "sprung_2axle")


def curves(amp) -> list[dict]:
    """Rows of runs whose I of each (case, train, model) is ``amp(case, train, model) * shape(v)``,
    the shape peaking (1.0) at 110 km/h."""
    results = {}
    configs = [(c, "paper", "car_10dof") for c in (1, 2, 3)] + [(2, "locomotive", "car_10dof")]
    configs += [(2, "paper", m) for m in MODELS[1:]]
    for case, train, model in configs:
        for v in SPEEDS:
            res = results.setdefault((case, train, model, v), {
                "run_id": f"{case}-{train}-{model}-{v:g}", "groups": ["g"], "speed_kmh": v, "damping_case": case,
                "train": train, "model": model, "method": "coupled", "dt_s": 0.005, "results": {}, "units": {},
                "separation": False, "wall_time_s": 0.1})
            for key in ("moment:G", "moment:H", "moment:R", "tension:cable22", "tension:cable23", "deflection:M"):
                i = amp(case, train, model) * math.exp(-(((v - 110.0) / 15.0) ** 2))
                res["results"][key] = {"R_s": 1.0, "R_d": 1.0 + i, "I": i}
                res["units"][key] = "N"
    return rows_of(results.values())


@pytest.fixture
def drawn(monkeypatch):
    """The figures a report draws, by the title of their first axes (files become PNG stubs)."""
    from trainbridge.orchestrator.report import figures

    kept = {}

    def keep(fig, dpi=120):
        kept[fig.axes[0].get_title()] = fig
        return PNG

    monkeypatch.setattr(figures, "png_bytes", keep)
    return kept


def scattered(ax) -> set[tuple[float, float]]:
    """(speed, I) of every marker drawn apart from the lines (the paper's points)."""
    return {(float(x), float(y)) for c in ax.collections for x, y in c.get_offsets()}


def figure(drawn, number):
    spec = next(f for f in FIGURES if f.number == number)
    return drawn[f"Figure {number}: {describe(spec.response)}"]


def test_the_papers_maxima_are_on_its_figures(tmp_path, drawn):
    """Figures 5-7 carry Table 4 (cases 1-3), Figures 9-11 Table 5 (train and locomotive), Figures
    14-17 the train model's Table 4 case 2 only; the deflection figures (no table) carry none."""
    write_report(curves(lambda c, t, m: 1.0), tmp_path, scenario=SCENARIO, quick=False, failures=[],
                 wall_time_s=1.0)
    # the published cells of the responses drawn (none of them is a bound "< 0.01")
    t4 = {k: [(float(v), float(i)) for i, v in TABLE4_MAX_IMPACT[k]] for k in ("moment:G", "moment:H", "moment:R",
                                                                             "tension:cable22")}
    t5 = {k: [(float(v), float(i)) for i, v in TABLE5_MAX_IMPACT[k]] for k in ("moment:H", "moment:R",
                                                                             "tension:cable23")}
    assert scattered(figure(drawn, 5).axes[0]) == set(t4["moment:G"]) == {(100.0, 0.67), (100.0, 0.93), (100.0, 1.40)}
    assert scattered(figure(drawn, 6).axes[0]) == set(t4["moment:R"])
    assert scattered(figure(drawn, 7).axes[0]) == set(t4["tension:cable22"])
    assert scattered(figure(drawn, 9).axes[0]) == set(t5["moment:H"]) == {(100.0, 1.10), (100.0, 1.03)}
    assert scattered(figure(drawn, 10).axes[0]) == set(t5["moment:R"])
    assert scattered(figure(drawn, 11).axes[0]) == set(t5["tension:cable23"])
    for n, key in ((14, "moment:G"), (15, "moment:H"), (16, "moment:R"), (17, "tension:cable22")):
        assert scattered(figure(drawn, n).axes[0]) == {t4[key][1]}, n
    for n in (8, 12):
        assert scattered(figure(drawn, n).axes[0]) == set(), n
    legend = [t.get_text() for t in figure(drawn, 9).axes[0].get_legend().get_texts()]
    assert legend[-1] == "paper's maxima (Table 5)"


def test_an_undamped_peak_gets_the_damped_curves_a_panel_of_their_own(tmp_path, drawn):
    """Case 3 forty times case 1 (as the quick study: 42.7 beside ~1): the first panel holds all
    three curves, the second cases 1 and 2 alone, scaled to them, with their paper points."""
    rows = curves(lambda c, t, m: {1: 0.9, 2: 1.5, 3: 40.0}[c])
    write_report(rows, tmp_path, scenario=SCENARIO, quick=False, failures=[], wall_time_s=1.0)
    fig = figure(drawn, 5)
    assert len(fig.axes) == 2
    top, zoom = fig.axes
    assert [ln.get_label() for ln in top.get_lines()] == ["damping case 1", "damping case 2", "damping case 3"]
    assert [ln.get_label() for ln in zoom.get_lines()] == ["damping case 1", "damping case 2"]
    assert max(zoom.get_lines()[1].get_ydata()) == pytest.approx(1.5)
    assert 1.5 < zoom.get_ylim()[1] < 2.0 and top.get_ylim()[1] > 40.0
    assert scattered(zoom) == {(100.0, 0.67), (100.0, 0.93)}  # case 3's point (1.40) is not zoomed on
    page = (tmp_path / "report.html").read_text()
    assert "Lower panel: the curves without damping case 3 on their own scale" in page
    # the same ratio between the train and the locomotive (two curves): one is not "most of the others"
    assert len(figure(drawn, 9).axes) == 1


def test_curves_of_like_size_keep_one_panel(tmp_path, drawn):
    write_report(curves(lambda c, t, m: {1: 0.9, 2: 1.5, 3: 0.9 * DOMINANCE * 0.99}[c]), tmp_path,
                 scenario=SCENARIO, quick=False, failures=[], wall_time_s=1.0)
    assert len(figure(drawn, 5).axes) == 1


def _c(label, i):
    i = np.asarray(i, dtype=float)
    return (label, "o", np.arange(len(i), dtype=float), i)


def test_zoomed_takes_the_flattened_majority_only():
    assert zoomed([_c("a", [0, 1]), _c("b", [0, 2]), _c("c", [0, 2 * DOMINANCE])]) == [0, 1]
    assert zoomed([_c("a", [0, 1]), _c("b", [0, 2.1]), _c("c", [0, 2 * DOMINANCE])]) == []  # b reads well: a alone
    assert zoomed([_c("a", [0, 1]), _c("b", [0, 1]), _c("c", [0, DOMINANCE])]) == [0, 1]
    assert zoomed([_c("a", [0, 1]), _c("b", [0, DOMINANCE * 1.01])]) == []  # one of two is not a majority
    assert zoomed([_c("a", [np.nan, np.nan]), _c("b", [0, 0]), _c("c", [0, 0])]) == []  # no positive peak
    assert zoomed([_c("a", [np.nan, 0.1]), _c("b", [0.1, np.nan]), _c("c", [0, 5.0])]) == [0, 1]
    assert zoomed([]) == []


def test_paper_point_reads_the_tables_and_their_bounds():
    p = paper_point("tension:cable1", Series("damping case 1", "s", 1, "paper", REFERENCE_MODEL))
    assert (p.I, p.speed, p.upper, p.source) == (0.01, 75.0, True, "Table 4")  # "< 0.01"
    p = paper_point("moment:M", Series("solitary locomotive", "o", 2, "locomotive", REFERENCE_MODEL))
    assert (p.I, p.speed, p.upper, p.source) == (1.15, 100.0, False, "Table 5")
    train = Series("train", "^", 2, "paper", REFERENCE_MODEL)
    assert paper_point("moment:R", train).source == "Table 4"
    assert paper_point("moment:R", train, ("Table 5", "Table 4")).source == "Table 5"
    assert paper_point("moment:G", Series("x", "o", 2, "paper", "sprung_4axle")) is None
    assert paper_point("deflection:M", train) is None
    assert paper_point("moment:G", Series("x", "o", 3, "locomotive", REFERENCE_MODEL)) is None


def test_the_along_the_bridge_bars_carry_the_papers_table_4(tmp_path, drawn):
    """Case 2 of the whole train, 10-DOF car: a red tick per bar at Table 4's value, on the bar
    of its response; no tick on the deflection (no published value)."""
    write_report(curves(lambda c, t, m: 1.0), tmp_path, scenario=SCENARIO, quick=False, failures=[],
                 wall_time_s=1.0)
    ax = drawn["Maximum impact factor along the bridge (damping case 2, locomotive + 7 carriages, car_10dof)"].axes[0]
    ticks = [lab.get_text() for lab in ax.get_xticklabels()]
    marks = {ticks[int(round(x))]: y for x, y in scattered(ax)}
    case2 = {k: float(cells[1][0]) for k, cells in TABLE4_MAX_IMPACT.items()}
    assert marks == {"G": case2["moment:G"], "H": case2["moment:H"], "R (tower)": case2["moment:R"],
                     "cable 22": case2["tension:cable22"], "cable 23": case2["tension:cable23"]}
    assert "M (defle.)" in ticks  # drawn, without a tick
    assert "Red ticks: the paper&#x27;s maxima" in (tmp_path / "report.html").read_text()
