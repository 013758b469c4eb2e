"""The seed axis of a study: its schema, its runs, ``statistics.csv`` against numpy, the report's section."""
from __future__ import annotations

import copy
import csv
import math
import tomllib
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from trainbridge.orchestrator.cli import main
from trainbridge.orchestrator.errors import ScenarioError
from trainbridge.orchestrator.scenario import validate
from trainbridge.orchestrator.spec import Scenario
from trainbridge.orchestrator.study_plan import expand, run_scenario_of
from trainbridge.orchestrator.study_rows import rows_of, write_csv
from trainbridge.orchestrator.study_statistics import (
    convergence,
    curve_points,
    linear_quantile,
    order_ranks,
    statistics_of,
    statistics_rows,
    write_statistics,
)

DATA = Path(__file__).parent / "data"
SEED_STUDY = DATA / "seed_study.toml"


def seed_scenario() -> dict:
    return tomllib.loads(SEED_STUDY.read_text())


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


# ----------------------------------------------------------------------------- schema
@pytest.mark.parametrize("seeds, key, expected", [
    (0, "study.groups[0].seeds", "a number of seeds in [1, 10000]"),
    (10_001, "study.groups[0].seeds", "a number of seeds in [1, 10000]"),
    (True, "study.groups[0].seeds", "a number of seeds N in [1, 10000] or a non-empty list"),
    ("5", "study.groups[0].seeds", "a number of seeds N in [1, 10000] or a non-empty list"),
    ([], "study.groups[0].seeds", "a number of seeds N in [1, 10000] or a non-empty list"),
    (list(range(10_001)), "study.groups[0].seeds", "at most 10000 distinct integers"),
    ([3, -1], "study.groups[0].seeds[1]", "a seed: an integer >= 0"),
    ([3, 1.5], "study.groups[0].seeds[1]", "a seed: an integer >= 0"),
    ([3, 4, 3], "study.groups[0].seeds[2]", "a seed not already in the list (seeds[0] = 3)"),
])
def test_bad_seeds_are_refused_naming_key_value_and_expectation(seeds, key, expected):
    data = seed_scenario()
    data["study"]["groups"][0]["seeds"] = seeds
    with pytest.raises(ScenarioError) as err:
        validate(data)
    assert err.value.path == key and expected in err.value.expected, str(err.value)
    assert str(err.value).startswith(f"scenario key '{key}': got ")


@pytest.mark.parametrize("kind", [{"kind": "none"}, {"kind": "sine"}])
def test_seeds_need_a_random_profile(kind):
    data = seed_scenario()
    data["track"]["irregularity"] = kind
    with pytest.raises(ScenarioError) as err:
        validate(data)
    assert err.value.path == "study.groups[0].seeds" and err.value.value == 8
    assert f"kind = {kind['kind']!r}" in err.value.expected and "'psd'" in err.value.expected


@pytest.mark.parametrize("fractile", [0.0, 1.0, -0.5, 2])
def test_fractile_is_a_probability(fractile):
    data = seed_scenario()
    data["study"]["fractile"] = fractile
    with pytest.raises(ScenarioError) as err:
        validate(data)
    assert err.value.path == "study.fractile" and err.value.value == fractile
    assert err.value.expected == "a probability p with 0 < p < 1 (e.g. 0.95)"


def test_fractile_without_seeds_is_refused_and_defaults_to_095():
    data = seed_scenario()
    del data["study"]["groups"][0]["seeds"]
    with pytest.raises(ScenarioError, match="no group of this study has seeds") as err:
        validate(data)
    assert err.value.path == "study.fractile"
    del data["study"]["fractile"]
    assert "fractile" not in validate(data)["study"]  # a study without seeds: its table as it was
    data["study"]["groups"][0]["seeds"] = [7, 2]
    resolved = validate(data)
    assert resolved["study"]["fractile"] == 0.95 and resolved["study"]["groups"][0]["seeds"] == [7, 2]
    assert Scenario.of(resolved).as_dict() == resolved


def test_bad_seeds_exit_2_with_one_message(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(SEED_STUDY.read_text().replace("seeds = 8", "seeds = [1, 1]"))
    out = tmp_path / "out"
    assert main(["study", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "'study.groups[0].seeds[1]': got 1" in err and "Traceback" not in err
    assert not out.exists()


# ----------------------------------------------------------------------------- plan
def test_each_seed_is_an_independent_run_with_its_profile():
    s = Scenario.of(validate(seed_scenario()))
    runs = expand(s)
    assert len(runs) == 2 * 8 and len({r["run_id"] for r in runs}) == 16
    assert sorted((r["speed_kmh"], r["seed"]) for r in runs) == [(v, k) for v in (80.0, 140.0) for k in range(8)]
    for r in runs:
        assert run_scenario_of(s, r).irregularity["seed"] == r["seed"]
    quick = expand(s, quick=True)  # --quick: the quick speeds, each with every seed
    assert sorted(r["seed"] for r in quick) == sorted(list(range(8)) * len({r["speed_kmh"] for r in quick}))

    from trainbridge.orchestrator.factory import make_bridge, make_track

    bridge, _ = make_bridge(run_scenario_of(s, runs[0]))
    x = np.linspace(0.5, 19.5, 40)
    r0, r1, r0_again = (make_track(run_scenario_of(s, runs[k]), bridge) for k in (0, 1, 0))
    assert np.array_equal(r0.evaluate(x)[0], r0_again.evaluate(x)[0])
    assert not np.allclose(r0.evaluate(x)[0], r1.evaluate(x)[0])


def test_a_listed_seed_keeps_its_run_id():
    """Seeds [5, 2] and seeds = 6 share the runs of seeds 2 and 5: a study resumes seed by seed."""
    data = seed_scenario()
    data["study"]["groups"][0]["seeds"] = [5, 2]
    listed = {(r["speed_kmh"], r["seed"]): r["run_id"] for r in expand(Scenario.of(validate(data)))}
    data["study"]["groups"][0]["seeds"] = 6
    counted = {(r["speed_kmh"], r["seed"]): r["run_id"] for r in expand(Scenario.of(validate(data)))}
    assert listed and all(counted[k] == rid for k, rid in listed.items())


def test_rows_without_seeds_keep_the_columns(tmp_path):
    """A run without a seed has an empty cell in a study with seeds, and no column in one without."""
    res = {"run_id": "a", "groups": ["g"], "speed_kmh": 80.0, "damping_case": 2, "train": "paper", "model": "m",
           "method": "coupled", "dt_s": 0.005, "results": {"moment:mid": {"R_d": 1.1, "R_s": 1.0, "I": 0.1}},
           "units": {"moment:mid": "N m"}, "separation": False, "wall_time_s": 1.0}
    seeded = {**res, "run_id": "b", "seed": 3, "results": {"moment:mid": {"R_d": 1.2, "R_s": 1.0, "I": 0.2}}}
    write_csv(rows_of([res]), tmp_path / "plain.csv")
    write_csv(rows_of([res, seeded]), tmp_path / "mixed.csv")
    plain, mixed = read_csv(tmp_path / "plain.csv"), read_csv(tmp_path / "mixed.csv")
    assert "seed" not in plain[0] and [r["seed"] for r in mixed] == ["", "3"]
    cols = list(mixed[0])
    assert cols[cols.index("dt_s") + 1] == "seed" and [c for c in cols if c != "seed"] == list(plain[0])
    stats = statistics_rows(mixed, 0.95)  # the run without a seed belongs to no sample
    assert len(stats) == 1 and stats[0]["n"] == 1 and stats[0]["I_fractile"] == 0.2


# ----------------------------------------------------------------------------- estimators
def _binom_cdfs(n: int, p: Fraction) -> list[Fraction]:
    """F(0) .. F(n) of B(n, p), exactly."""
    out, total = [], Fraction(0)
    for j in range(n + 1):
        total += math.comb(n, j) * p**j * (1 - p) ** (n - j)
        out.append(total)
    return out


@pytest.mark.parametrize("n, p", [(8, 0.5), (20, 0.9), (71, 0.95), (72, 0.95), (200, 0.95), (50, 0.05)])
def test_order_ranks_are_the_equal_tailed_interval_of_their_definition(n, p):
    """l: the largest rank with F(l-1) <= 0.025; u: the smallest with F(u-1) >= 0.975 (exact arithmetic)."""
    F = _binom_cdfs(n, Fraction(str(p)))  # p as the decimal it is written as
    lo, hi = order_ranks(n, p, 0.95)
    a = Fraction(1, 40)
    ok_lo = [r for r in range(1, n + 1) if F[r - 1] <= a]
    ok_hi = [r for r in range(1, n + 1) if F[r - 1] >= 1 - a]
    assert lo == (max(ok_lo) if ok_lo else None) and hi == (min(ok_hi) if ok_hi else None)
    if lo and hi:  # coverage P(x_(l) <= xi_p <= x_(u)) = F(u-1) - F(l-1)
        assert F[hi - 1] - F[lo - 1] >= Fraction(95, 100)
    if (n, p) == (71, 0.95):
        assert hi is None  # 0.95 ** 71 > 0.025: 71 seeds cannot bound the 95 % fractile from above
    if (n, p) == (72, 0.95):
        assert hi == 72


def test_estimators_match_numpy():
    rng = np.random.default_rng(4)
    for n in (1, 2, 3, 10, 57):
        x = rng.normal(0.2, 0.05, n)
        s = statistics_of(list(x), 0.95)
        assert s.value == pytest.approx(np.quantile(x, 0.95), rel=1e-12, abs=1e-15)
        assert s.mean == pytest.approx(np.mean(x), rel=1e-12)
        if n > 1:
            assert s.std == pytest.approx(np.std(x, ddof=1), rel=1e-10)
        else:
            assert math.isnan(s.std)
        for p in (0.0, 0.3, 0.5, 1.0):
            assert linear_quantile(np.sort(x), p) == pytest.approx(np.quantile(x, p), rel=1e-12, abs=1e-15)


def test_convergence_curve_ends_at_the_whole_sample():
    x = list(np.random.default_rng(1).gamma(2.0, 0.05, 120))
    c = convergence(x, 0.95)
    assert c.shape == (4, 120) and list(c[0]) == list(range(1, 121))
    assert c[1, -1] == pytest.approx(np.quantile(x, 0.95))
    assert np.isnan(c[3, :71]).all() and np.isfinite(c[3, 71:]).all()  # the upper bound from n = 72
    pts = curve_points(10_000)
    assert len(pts) <= 500 and pts[0] == 1 and pts[-1] == 10_000 and pts == sorted(set(pts))


# ----------------------------------------------------------------------------- the study
@pytest.fixture(scope="module")
def seed_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("seeds") / "s"
    assert main(["study", str(SEED_STUDY), "--out", str(out), "--workers", "2"]) == 0
    return out


def test_statistics_csv_matches_numpy_on_the_stored_rows(seed_study):
    rows = read_csv(seed_study / "impact_factors.csv")
    assert len({r["run_id"] for r in rows}) == 16 and {r["seed"] for r in rows} == {str(k) for k in range(8)}
    stats = read_csv(seed_study / "statistics.csv")
    assert len(stats) == 2 * 2  # 2 responses x 2 speeds
    for s in stats:
        mine = [r for r in rows if r["response"] == s["response"] and r["speed_kmh"] == s["speed_kmh"]]
        x = np.array([float(r["I"]) for r in mine])
        p = float(s["fractile"])
        assert int(s["n"]) == len(x) == 8 and p == 0.5 and float(s["confidence"]) == 0.95
        assert float(s["I_mean"]) == pytest.approx(np.mean(x), rel=1e-12)
        assert float(s["I_std"]) == pytest.approx(np.std(x, ddof=1), rel=1e-10)
        assert float(s["I_fractile"]) == pytest.approx(np.quantile(x, p), rel=1e-12, abs=1e-15)
        lo, hi = int(s["rank_low"]), int(s["rank_high"])
        assert (lo, hi) == order_ranks(8, 0.5, 0.95) == (1, 8)
        assert float(s["I_fractile_low"]) == np.sort(x)[lo - 1] and float(s["I_fractile_high"]) == np.sort(x)[hi - 1]
        assert s["groups"] == "seeds" and s["model"] == "sprung_2axle" and s["unit"] == mine[0]["unit"]


def test_report_has_the_seed_section_and_figure(seed_study):
    page = (seed_study / "report.html").read_text()
    assert '<h2 id="seeds">Statistics over the seeds</h2>' in page and '<table id="statistics">' in page
    assert '<img src="seed_convergence_1.png"' in page and '<a href="statistics.csv">statistics.csv</a>' in page
    assert "; 8 seeds of the random rail profile</li>" in page
    assert (seed_study / "seed_convergence_1.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not (seed_study / "seed_convergence_2.png").exists()


def test_resumed_seed_study_is_identical(seed_study, tmp_path):
    first = {f: (seed_study / f).read_bytes() for f in ("impact_factors.csv", "statistics.csv")}
    assert main(["study", str(SEED_STUDY), "--out", str(seed_study)]) == 0  # every seed already stored
    assert {f: (seed_study / f).read_bytes() for f in first} == first


def test_a_study_without_seeds_writes_no_statistics(tmp_path):
    stale = tmp_path / "statistics.csv"
    stale.write_text("old")
    rows = [{"I": 0.1, "response": "moment:mid", "speed_kmh": 80.0}]
    assert write_statistics(rows, tmp_path, None) is None and not stale.exists()
    data = copy.deepcopy(seed_scenario())
    del data["study"]["groups"][0]["seeds"], data["study"]["fractile"]
    assert all("seed" not in r for r in expand(Scenario.of(validate(data))))
