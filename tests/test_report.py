"""The study report: tables, figures, findings and the HTML page, from synthetic rows."""
from __future__ import annotations

import json
import math
import re

import pytest

from trainbridge.orchestrator import scenario as sc
from trainbridge.orchestrator.report import MODEL_RESPONSES, TABLE4_PAPER, TABLE5_PAPER, write_report
from trainbridge.orchestrator.spec import Scenario
from trainbridge.orchestrator.study import rows_of

SPEEDS = [float(v) for v in range(0, 201, 5)]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PAPER_FINDINGS = ("side_spans_high", "tower_moderate", "short_cables", "deflection_small", "damping_reduces",
                  "peak_speed", "separation", "locomotive_higher", "train_higher_at_H", "force_mass_lower",
                  "two_axle_higher", "four_axle_closest")
PAPER_FIGS = [f"fig{n:02d}.png" for n in (5, 6, 7, 8, 9, 10, 11, 12, 14, 15, 16, 17)]
MODEL_FACTORS = {"car_10dof": 1.0, "moving_force_4axle": 0.4, "moving_mass_4axle": 0.5, "sprung_4axle": 0.9,
                 "sprung_2axle": 1.3}
SCENARIO = Scenario.of(sc.validate({
    "name": "synthetic", "bridge": {"preset": "paper"}, "solver": {"dt": 0.005, "integrator": "newmark"},
    "study": {"groups": [{"name": "g", "speeds_kmh": SPEEDS, "damping_cases": [1, 2, 3], "trains": ["paper"],
                          "models": ["car_10dof"], "methods": ["coupled"]}]}}))


def bump(a: float, v: float, peak: float, width: float = 15.0) -> float:
    """Impact factor curve with its maximum ``a`` exactly at ``peak`` km/h."""
    return a * math.exp(-(((v - peak) / width) ** 2))


def paper_value(text: str) -> float:
    return 0.005 if text.startswith("<") else float(text)


def baseline() -> dict[tuple, tuple[float, float]]:
    """(case, train, model, response) -> (max I, speed of the max), shaped like the paper's results."""
    amp = {}
    for key, cases in TABLE4_PAPER.items():
        for c, (i, v) in zip((1, 2, 3), cases):
            amp[(c, "paper", "car_10dof", key)] = (paper_value(i), v)
    for c in (1, 2, 3):
        amp[(c, "paper", "car_10dof", "deflection:M")] = (0.01 * c, 100.0)
    for key, ((_, _), (i, v)) in TABLE5_PAPER.items():
        amp[(2, "locomotive", "car_10dof", key)] = (paper_value(i), v)
    amp[(2, "locomotive", "car_10dof", "deflection:M")] = (0.03, 100.0)
    for model, f in MODEL_FACTORS.items():
        for key in MODEL_RESPONSES:
            a, v = amp[(2, "paper", "car_10dof", key)]
            amp[(2, "paper", model, key)] = (a * f, v)
    return amp


def make_rows(amp: dict, *, method: str = "coupled", speeds=SPEEDS, separation=lambda cfg, v: False,
              offset: float = 0.0) -> list[dict]:
    """Long-format rows (as study.rows_of makes them) of synthetic runs."""
    results: dict[tuple, dict] = {}
    for (case, train, model, key), (a, peak) in amp.items():
        for v in speeds:
            cfg = (case, train, model, method, v)
            res = results.setdefault(cfg, {
                "run_id": f"{case}-{train}-{model}-{method}-{v:g}", "groups": ["g"], "speed_kmh": v,
                "damping_case": case, "train": train, "model": model, "method": method, "dt_s": 0.005,
                "results": {}, "units": {}, "separation": separation(cfg, v), "wall_time_s": 0.1})
            i = bump(a, v, peak) + offset
            res["results"][key] = {"R_s": 1.0, "R_d": 1.0 + i, "I": i}
            res["units"][key] = "N m" if key.startswith("moment") else ("m" if key.startswith("deflection") else "N")
    return rows_of(results.values())


def report(tmp_path, rows, quick=False, failures=()):
    write_report(rows, tmp_path, scenario=SCENARIO, quick=quick, failures=list(failures), wall_time_s=12.5)
    return tmp_path


def md_rows(path) -> dict[str, list[str]]:
    """Table rows of a Markdown table keyed by their first cell."""
    out = {}
    for line in path.read_text().splitlines():
        if line.startswith("| ") and not line.startswith("|---"):
            cells = [c.strip() for c in line.strip().strip("|").split(" | ")]
            out[cells[0]] = cells
    return out


def findings(out) -> dict[str, str]:
    doc = json.loads((out / "findings.json").read_text(), parse_constant=lambda c: pytest.fail(f"{c} in JSON"))
    return {f["id"]: f["verdict"] for f in doc["findings"]}


@pytest.fixture
def fast_png(monkeypatch):
    """Skip the rasterisation (tests of tables and findings only): figures become PNG stubs."""
    from trainbridge.orchestrator.report import figures

    monkeypatch.setattr(figures, "png_bytes", lambda fig: PNG_SIGNATURE + b"stub")


@pytest.fixture
def drawn(monkeypatch):
    """The figures a report draws, by the title of their axes, kept instead of rasterised (each
    file becomes a PNG stub)."""
    from trainbridge.orchestrator.report import figures

    kept = {}

    def keep(fig, dpi=120):
        kept[fig.axes[0].get_title()] = fig
        return PNG_SIGNATURE + b"stub"

    monkeypatch.setattr(figures, "png_bytes", keep)
    return kept


def curve_of_rows(rows, response, case, train, model, contact="bilateral"):
    """Speeds (km/h, ascending) and I of one series, straight from the study's rows."""
    wanted = (response, case, train, model, contact)
    pts = sorted((r["speed_kmh"], r["I"]) for r in rows
                 if (r["response"], r["damping_case"], r["train"], r["model"], r.get("contact", "bilateral")) == wanted)
    return [v for v, _ in pts], [i for _, i in pts]


def lines_by_label(fig):
    return {ln.get_label(): ln for ln in fig.axes[0].get_lines()}


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    return report(tmp_path_factory.mktemp("full"), make_rows(baseline()))


# ----------------------------------------------------------------------------- tables
def test_table4_max_and_speed_exact(full):
    rows = md_rows(full / "table4.md")
    g = rows["Bending moment at Section G of deck"]
    assert g[1:5] == ["0.670", "100", "0.67", "100"]
    assert g[9:13] == ["1.400", "100", "1.40", "100"]
    r = rows["Bending moment at Section R of Tower C"]
    assert r[9:11] == ["0.320", "90"]
    c1 = rows["Tension in Cable 1"]
    assert c1[1:5] == ["0.005", "75", "< 0.01", "75"]
    assert rows["Bending moment at Section S of Tower C"][9:11] == ["0.180", "90"]
    assert "Method: coupled." in (full / "table4.md").read_text()


def test_table5_and_models(full):
    t5 = md_rows(full / "table5.md")
    assert t5["Bending moment at Section M of deck"][1:2] == ["0.090"]
    assert t5["Bending moment at Section M of deck"][5:9] == ["1.150", "100", "1.15", "100"]
    assert t5["Tension in Cable 44"][5:7] == ["0.080", "90"]
    text = (full / "table_models.md").read_text()
    line = next(ln for ln in text.splitlines() if "2-axle" in ln and "Section G" in ln)
    assert "1.30" in line.split("|")[-2]  # ratio to car_10dof
    assert "ratio to car_10dof" in text


def test_no_methods_table_with_one_method(full):
    assert not (full / "table_methods.md").exists()
    assert not (full / "fig_methods.png").exists()


# ----------------------------------------------------------------------------- figures and page
def test_figures_are_png(full):
    for name in PAPER_FIGS + ["impact_along_deck.png"]:
        data = (full / name).read_bytes()
        assert data[:8] == PNG_SIGNATURE and len(data) > 1000, name


# Figures 5, 9 and 14 as the paper draws them: a response, and a curve per damping case, train or model
PLOTTED = {5: ("moment:G", {"damping case 1": (1, "paper", "car_10dof"), "damping case 2": (2, "paper", "car_10dof"),
                            "damping case 3": (3, "paper", "car_10dof")}),
           9: ("moment:H", {"train": (2, "paper", "car_10dof"), "solitary locomotive": (2, "locomotive", "car_10dof")}),
           14: ("moment:G", {"train": (2, "paper", "car_10dof"),
                             "4-axle moving force": (2, "paper", "moving_force_4axle"),
                             "4-axle moving mass": (2, "paper", "moving_mass_4axle"),
                             "4-axle 2-d.o.f. vehicles": (2, "paper", "sprung_4axle"),
                             "2-axle 2-d.o.f. vehicles": (2, "paper", "sprung_2axle")})}


def test_figures_plot_the_rows_of_the_study(tmp_path, drawn):
    """Each curve of Figures 5-17 is the I of its series' rows against their speeds, solid; the
    along-the-bridge bars are the largest I of each response (case 2, the paper's train, 10-DOF car)."""
    from trainbridge.orchestrator.report.layout import FIGURES, describe

    rows = make_rows(baseline())
    report(tmp_path, rows)
    by_number = {spec.number: spec for spec in FIGURES}
    for n, (response, series) in PLOTTED.items():
        spec = by_number[n]
        assert spec.response == response
        assert {s.label: (s.case, s.train, s.model) for s in spec.series} == series
    for spec in FIGURES:
        lines = lines_by_label(drawn[f"Figure {spec.number}: {describe(spec.response)}"])
        assert len(lines) == len(spec.series)
        for s in spec.series:
            v, i = curve_of_rows(rows, spec.response, s.case, s.train, s.model)
            assert len(v) == len(SPEEDS)
            line = lines[s.label]
            assert list(line.get_xdata()) == v and list(line.get_ydata()) == i, (spec.number, s.label)
            assert line.get_linestyle() == "-"
    along = drawn["Maximum impact factor along the bridge (damping case 2, locomotive + 7 carriages, car_10dof)"]
    bars = [p.get_height() for p in along.axes[0].patches]
    expected = {key: max(curve_of_rows(rows, key, 2, "paper", "car_10dof")[1]) for key in {r["response"] for r in rows}}
    assert sorted(bars) == sorted(expected.values())


def test_unilateral_runs_are_dashed_beside_the_bilateral_solid(tmp_path, drawn):
    """Figure 5 with runs of both contact laws: the bilateral curves solid, the unilateral dashed,
    each drawing its own rows (they differ here by 0.05 in every run)."""
    from trainbridge.orchestrator.report.data import StudyData
    from trainbridge.orchestrator.report.figures import write_paper_figure
    from trainbridge.orchestrator.report.layout import FIGURES

    rows = []
    for contact, extra in (("bilateral", 0.0), ("unilateral", 0.05)):
        for r in make_rows({k: a for k, a in baseline().items() if k[1] == "paper" and k[2] == "car_10dof"}):
            rows.append({**r, "contact": contact, "I": r["I"] + extra, "run_id": contact + r["run_id"]})
    spec = next(f for f in FIGURES if f.number == 5)
    out = write_paper_figure(spec, StudyData(rows), "coupled", False, tmp_path, StudyData(rows, contact="unilateral"))
    assert out.file == "fig05.png" and "Dashed: the same with unilateral contact" in out.caption
    lines = lines_by_label(drawn["Figure 5: bending moment at Section G of deck"])
    assert len(lines) == 6
    for case in (1, 2, 3):
        for label, contact, style in ((f"damping case {case}", "bilateral", "-"),
                                      (f"damping case {case}, unilateral", "unilateral", "--")):
            v, i = curve_of_rows(rows, "moment:G", case, "paper", "car_10dof", contact)
            assert list(lines[label].get_xdata()) == v and list(lines[label].get_ydata()) == i, label
            assert lines[label].get_linestyle() == style, label


def test_html_links_every_png_and_tables(full):
    page = (full / "report.html").read_text()
    pngs = sorted(p.name for p in full.glob("*.png"))
    assert len(pngs) == 13
    for name in pngs:
        assert f'src="{name}"' in page, name
    for t in ("table4", "table5", "table_models"):
        assert f'<table id="{t}">' in page and f'href="{t}.md"' in page
    assert "Findings" in page and "agrees" in page
    assert "No run failed." in page
    # what was run, from the study's scenario
    assert "<li><b>Scenario:</b> synthetic</li>" in page
    assert "<li><b>Time step:</b> 0.005 s, integrator newmark</li>" in page
    assert ("<li>g: damping cases 1, 2, 3; trains paper; models car_10dof; methods coupled</li>") in page


def test_baseline_findings_agree(full):
    """The paper's own Table 4 and 5 values meet the paper's statements (the rules read the paper as
    it reads itself); the rules' edges are tested on numbers of their own below."""
    v = findings(full)
    for fid in ("side_spans_high", "tower_moderate", "short_cables", "deflection_small", "damping_reduces",
                "peak_speed", "locomotive_higher", "train_higher_at_H", "force_mass_lower", "two_axle_higher",
                "four_axle_closest"):
        assert v[fid] == "agrees", fid
    assert v["separation"] == "differs"  # no separation in the synthetic case-3 runs
    doc = json.loads((full / "findings.json").read_text())
    assert doc["method"] == "coupled" and doc["n_runs"] > 0
    assert {"table4", "table5", "table_models"} <= set(doc["tables"])


# ----------------------------------------------------------------------------- findings flip
def test_damping_raising_impact_differs(tmp_path, fast_png):
    amp = baseline()
    for key in TABLE4_PAPER:
        a1, a3 = amp[(1, "paper", "car_10dof", key)], amp[(3, "paper", "car_10dof", key)]
        amp[(1, "paper", "car_10dof", key)], amp[(3, "paper", "car_10dof", key)] = a3, a1
    assert findings(report(tmp_path, make_rows(amp)))["damping_reduces"] == "differs"


def test_main_span_higher_differs(tmp_path, fast_png):
    amp = baseline()
    for c in (1, 2, 3):
        for key in ("moment:S", "moment:M"):
            amp[(c, "paper", "car_10dof", key)] = (3.0, 100.0)
    v = findings(report(tmp_path, make_rows(amp)))
    assert v["side_spans_high"] == "differs" and v["tower_moderate"] == "differs"


def test_model_findings_flip(tmp_path, fast_png):
    amp = baseline()
    for key in MODEL_RESPONSES:
        a, v = amp[(2, "paper", "car_10dof", key)]
        amp[(2, "paper", "moving_mass_4axle", key)] = (1.2 * a, v)
        amp[(2, "paper", "sprung_2axle", key)] = (0.98 * a, v)
    f = findings(report(tmp_path, make_rows(amp)))
    assert f["force_mass_lower"] == "differs"
    assert f["two_axle_higher"] == "differs"
    assert f["four_axle_closest"] == "differs"


def test_separation_footnote_and_finding(tmp_path, fast_png):
    rows = make_rows(baseline(), separation=lambda cfg, v: cfg[0] == 3 and v in (90.0, 100.0))
    out = report(tmp_path, rows)
    text = (out / "table4.md").read_text()
    assert "Wheel-rail separation in 2 of 41 runs of damping case 3" in text
    assert md_rows(out / "table4.md")["Bending moment at Section G of deck"][9] == "1.400†"
    assert findings(out)["separation"] == "agrees"


# ----------------------------------------------------------------------------- missing data, NaN, quick
def test_missing_data_skips_figures(tmp_path, fast_png):
    amp = {k: a for k, a in baseline().items() if k[3] != "moment:G" and k[1] != "locomotive"}
    out = report(tmp_path, make_rows(amp))
    assert not (out / "fig05.png").exists() and not (out / "fig14.png").exists()
    assert (out / "fig06.png").exists() and (out / "fig09.png").exists()  # fig09: train only
    assert md_rows(out / "table4.md")["Bending moment at Section G of deck"][1] == "—"
    assert findings(out)["locomotive_higher"] == "insufficient data"
    assert "fig05" not in (out / "report.html").read_text().split("Not drawn")[0].split("<h2>Figures</h2>")[1]


def test_stale_figures_removed(tmp_path, fast_png):
    report(tmp_path, make_rows(baseline()))
    amp = {k: a for k, a in baseline().items() if k[3] != "moment:G"}
    out = report(tmp_path, make_rows(amp))
    assert not (out / "fig05.png").exists()
    page = (out / "report.html").read_text()
    for p in out.glob("*.png"):
        assert f'src="{p.name}"' in page


def test_empty_study(tmp_path):
    out = report(tmp_path, [], failures=[{"run_id": "abc", "speed_kmh": 100.0, "damping_case": 2, "train": "paper",
                                          "model": "car_10dof", "method": "coupled", "message": "solver diverged"}])
    assert not list(out.glob("*.png"))
    assert set(findings(out).values()) == {"insufficient data"}
    page = (out / "report.html").read_text()
    assert "solver diverged" in page and "Failed runs (1)" in page


def test_other_bridge_responses(tmp_path):
    amp = {(2, "locomotive", "car_10dof", "moment:mid"): (0.2, 60.0),
           (2, "locomotive", "car_10dof", "deflection:q"): (0.1, 60.0)}
    out = report(tmp_path, make_rows(amp, speeds=[0.0, 60.0, 120.0]))
    assert (out / "impact_along_deck.png").read_bytes()[:8] == PNG_SIGNATURE
    assert not any((out / f).exists() for f in PAPER_FIGS)


def test_nan_values(tmp_path, fast_png):
    rows = make_rows(baseline())
    for r in rows:
        if r["response"] == "moment:G" and r["damping_case"] == 1 and r["speed_kmh"] == 100.0:
            r["I"] = float("nan")
        if r["response"] == "tension:cable7":
            r["I"] = float("nan")
    out = report(tmp_path, rows)
    rows4 = md_rows(out / "table4.md")
    g1 = rows4["Bending moment at Section G of deck"]
    assert g1[2] in ("95", "105") and float(g1[1]) == pytest.approx(bump(0.67, 95.0, 100.0), abs=5e-4)
    assert rows4["Tension in Cable 7"][1] == "—"
    findings(out)  # strict JSON, no NaN
    assert (out / "fig05.png").exists()


def test_quick_is_said(tmp_path, fast_png):
    out = report(tmp_path, make_rows(baseline(), speeds=[0.0, 60.0, 90.0, 100.0, 140.0, 200.0]), quick=True)
    assert "Quick run (--quick): coarse speed grid" in (out / "table4.md").read_text()
    page = (out / "report.html").read_text()
    assert 'class="quick"' in page and "Quick run" in page
    assert json.loads((out / "findings.json").read_text())["quick"] is True


def test_methods_comparison(tmp_path, fast_png):
    rows = make_rows(baseline()) + make_rows(
        {k: a for k, a in baseline().items() if k[:3] == (2, "paper", "car_10dof")}, method="iterative", offset=0.01)
    out = report(tmp_path, rows)
    assert (out / "fig_methods.png").read_bytes()[:8] == PNG_SIGNATURE
    t = md_rows(out / "table_methods.md")
    g = t["Bending moment at Section G of deck"]
    assert g[1] == "coupled vs iterative" and float(g[2]) == pytest.approx(0.01)
    page = (out / "report.html").read_text()
    assert 'src="fig_methods.png"' in page and '<table id="table_methods">' in page
    # tables still use the coupled method
    assert md_rows(out / "table4.md")["Bending moment at Section G of deck"][5] == "0.930"


def test_iterative_only_is_used_and_named(tmp_path, fast_png):
    out = report(tmp_path, make_rows(baseline(), method="iterative"))
    assert "Method: iterative." in (out / "table4.md").read_text()
    assert re.search(r"method: iterative", (out / "report.html").read_text())


def test_en1991_check_states_each_verdict_against_the_limits(tmp_path, fast_png):
    """The deck acceleration against EN 1990 A2.4.4.2.1's 3.5 m/s2 (ballasted) and 5 m/s2 (direct
    fastening): below both, between them, above both; equal to a limit is within it. Phi_2 and Phi_3
    of a 20 m span by hand: 1.44 / (sqrt(20) - 0.2) + 0.82 = 1.157068, 2.16 / 4.272136 + 0.73 = 1.235602."""
    peak_acc = {1: 3.0, 2: 4.2, 3: 5.5, 4: 3.5}  # damping case -> largest deck acceleration, m/s2
    amp = {(c, "hslm_a1", "moving_force", "moment:mid"): (0.1 * c, 200.0) for c in peak_acc}
    rows = make_rows(amp, speeds=[100.0, 200.0, 300.0])
    for r in rows:
        acc = peak_acc[r["damping_case"]] * (1.0 if r["speed_kmh"] == 300.0 else 0.5)
        r.update(phi2=1.157068, phi3=1.235602, annex_c=1.2, deck_acc_m_s2=acc)
    out = report(tmp_path, rows)
    table = md_rows(out / "en1991_check.md")
    verdicts = {c: table[f"case {c}, hslm_a1, moving_force"] for c in peak_acc}
    assert [verdicts[c][6] for c in (1, 2, 3, 4)] == ["ok/ok", "exceeded/ok", "exceeded/exceeded", "ok/ok"]
    assert [verdicts[c][5] for c in (1, 2, 3, 4)] == ["3.00 @ 300", "4.20 @ 300", "5.50 @ 300", "3.50 @ 300"]
    for c in peak_acc:  # the largest 1 + I at the speed of its peak, and the code's factors beside it
        assert verdicts[c][1] == f"{1 + 0.1 * c:.3f} (moment:mid @ 200)"
        assert verdicts[c][2:5] == ["1.157", "1.236", "1.200"]


# ----------------------------------------------------------------------------- findings at their edges
CASE_FACTOR = {1: 0.5, 2: 0.75, 3: 1.0}  # full, half and no damping
CASE3 = {"moment:G": 0.60, "moment:B": 0.60, "moment:H": 0.60, "moment:S": 0.20, "moment:M": 0.20,
         "moment:R": 0.40, "moment:S_tower": 0.40, "tension:cable22": 0.30, "tension:cable23": 0.30,
         "tension:cable1": 0.29, "tension:cable7": 0.29, "tension:cable33": 0.29, "tension:cable44": 0.29,
         "deflection:M": 0.099}
# case 2 of the train is 0.75 x CASE3: M, S 0.15; R 0.30; cable23 0.225; cable33, cable44 0.2175; H 0.45
LOCOMOTIVE = {"moment:M": 0.16, "moment:S": 0.16, "moment:R": 0.31, "tension:cable23": 0.23,
              "tension:cable33": 0.20, "tension:cable44": 0.20, "moment:H": CASE3["moment:H"] * CASE_FACTOR[2],
              "moment:G": 0.45, "deflection:M": 0.05}  # H: equal to the train's
# the 10-DOF car's case 2: G 0.45, H 0.45, R 0.30, cable22 0.225
MODELS = {"moving_force_4axle": (0.44, 0.44, 0.29, 0.30), "moving_mass_4axle": (0.44, 0.44, 0.29, 0.30),
          "sprung_2axle": (0.50, 0.50, 0.35, 0.20), "sprung_4axle": (0.46, 0.44, 0.31, 0.235)}


def edge_amplitudes() -> dict[tuple, tuple[float, float]]:
    """(case, train, model, response) -> (max I, its speed), hand-set so that every rule of the
    findings holds by the smallest margin the values allow: all maxima at 95 km/h."""
    amp = {(c, "paper", "car_10dof", k): (f * a, 95.0) for c, f in CASE_FACTOR.items() for k, a in CASE3.items()}
    amp.update({(2, "locomotive", "car_10dof", k): (a, 95.0) for k, a in LOCOMOTIVE.items()})
    for model, values in MODELS.items():
        amp.update({(2, "paper", model, k): (a, 95.0) for k, a in zip(MODEL_RESPONSES, values)})
    return amp


def test_findings_at_the_edges_of_their_rules(tmp_path, fast_png):
    """Numbers of our own, each finding worked by hand at the edge of its rule:

    * side spans 0.60 f vs main span 0.20 f, tower 0.40 f between them (f = 0.5, 0.75, 1 by case);
    * cables 22, 23 at 0.30 f above the others at 0.29 f; deflection 0.099 < 0.1;
    * mean over Table 4 decreasing with damping; every maximum at 95 km/h, within 90-100;
    * separation in one case-3 run, none in case 2;
    * the locomotive above the train in 4 of the 6 Table 5 responses other than H (more than half),
      equal to it at H (the train 'at least' the locomotive);
    * moving force and mass below the 10-DOF car in 3 of 4 responses, the 2-axle model above it in 3
      of 4; mean |difference| 0.01 for the 4-axle model against 0.02625 and 0.04375 for the others.

    Then each rule is crossed at its edge (equal where the rule is strict, half where it asks for
    more than half): every verdict turns to 'differs'."""
    sep = lambda cfg, v: cfg[0] == 3 and v == 95.0  # noqa: E731
    agree = findings(report(tmp_path / "agree", make_rows(edge_amplitudes(), separation=sep)))
    assert agree == dict.fromkeys(PAPER_FINDINGS, "agrees")

    amp = edge_amplitudes()
    train = lambda c, k, a, v=95.0: amp.__setitem__((c, "paper", "car_10dof", k), (a, v))  # noqa: E731
    for c in (1, 2, 3):  # the main span as high as the side spans, the tower at the side spans
        for k in ("moment:S", "moment:M", "moment:R", "moment:S_tower"):
            train(c, k, 0.60 * CASE_FACTOR[c])
    for k in CASE3:  # case 2 damps no more than case 3: the mean no longer strictly decreases
        train(2, k, amp[(3, "paper", "car_10dof", k)][0])
    for c in (2, 3):
        train(c, "tension:cable7", 0.30)  # another cable as high as cables 22 and 23
        train(c, "deflection:M", 0.1)  # no longer below 0.1
    del amp[(1, "paper", "car_10dof", "tension:cable1")]  # 38 Table 4 maxima left
    for c in (1, 2, 3):  # 19 of them moved to 105 km/h: 19 within 90-100, half, not more than half
        for k in [k for k in CASE3 if k.startswith("tension:")] + (["moment:B"] if c < 3 else []):
            if (c, "paper", "car_10dof", k) in amp:
                train(c, k, amp[(c, "paper", "car_10dof", k)][0], 105.0)
    # the train's case 2 is now M, S, R 0.60, cable23 0.30, cable33 and cable44 0.29, H 0.60
    amp.update({(2, "locomotive", "car_10dof", k): (a, 95.0) for k, a in {
        "moment:M": 0.61, "moment:S": 0.61, "moment:R": 0.61, "tension:cable23": 0.30, "tension:cable33": 0.29,
        "tension:cable44": 0.29, "moment:H": 0.601}.items()})  # higher in 3 of 6 (half), and at H
    # the 10-DOF car's case 2 is now G, H 0.60, R 0.60, cable22 0.30
    car = {k: amp[(2, "paper", "car_10dof", k)][0] for k in MODEL_RESPONSES}
    for model, (g, h) in {"moving_force_4axle": (0.59, 0.59), "moving_mass_4axle": (0.59, 0.59),
                          "sprung_2axle": (0.61, 0.61), "sprung_4axle": (0.62, 0.58)}.items():
        amp.update({(2, "paper", model, k): (a, 95.0) for k, a in {**car, "moment:G": g, "moment:H": h}.items()})
    # below / above in 2 of 4 (half); mean |difference| 0.01 for the 4-axle model, 0.005 for the others
    differ = findings(report(tmp_path / "differ", make_rows(amp, separation=lambda cfg, v: cfg[0] in (2, 3))))
    assert differ == dict.fromkeys(PAPER_FINDINGS, "differs")
