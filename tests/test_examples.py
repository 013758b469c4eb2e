"""Every example in ``examples/`` runs as its README says, with the output it states.

An example is a folder of ``examples/`` with a README.md; its command blocks run in order in a
scratch copy of the folder (as a fresh clone has it: no builds, no results), each checked
against the expected output written after it (``tests/test_readme.py`` reads the blocks). A
folder without a README, or a README without a command, fails: an example cannot be added
untested. Beside running, a few of the printed numbers are checked against physics computed
here.
"""
from __future__ import annotations

import csv
import shutil
from pathlib import Path

import pytest

from test_readme import ROOT, commands, run_block

EXAMPLES = ROOT / "examples"
FOLDERS = sorted(p for p in EXAMPLES.iterdir() if p.is_dir() and not p.name.startswith(("_", ".")))
G = 9.81  # m/s2, the scenarios' gravity
SLOW = {"vehicle_fmu"}  # FMU builds and a study on the FMUs: about 30 s of CPU


def run_example(folder: Path, tmp: Path) -> Path:
    """Run every command block of ``folder``'s README in a scratch copy; the copy's path."""
    work = tmp / folder.name
    shutil.copytree(folder, work, ignore=shutil.ignore_patterns("results", "build", "fmus", "__pycache__"))
    blocks = commands([folder / "README.md"])
    assert blocks, f"{folder.name}/README.md has no command block"
    for block in blocks:
        run_block(block, work)
    return work


def _param(folder: Path):
    marks = [pytest.mark.slow] if folder.name in SLOW else []
    return pytest.param(folder, id=folder.name, marks=marks)


def test_every_example_has_a_readme():
    assert FOLDERS, "no examples"
    missing = [p.name for p in FOLDERS if not (p / "README.md").is_file()]
    assert not missing, f"examples without a README.md: {missing}"
    assert SLOW <= {p.name for p in FOLDERS}


@pytest.mark.parametrize("folder", [_param(p) for p in FOLDERS if p.name != "impact_study"])
def test_example_runs_as_written(folder, tmp_path):
    run_example(folder, tmp_path)


def _midspan_moment_envelope(loads: list[float], offsets: list[float], span: float) -> float:
    """Largest static midspan moment (N m) of axle loads ``loads`` (N) at ``offsets`` (m behind
    the leading axle) crossing a simply supported span of ``span`` (m). The influence line of the
    midspan moment is x/2 up to midspan and (L - x)/2 beyond: piecewise linear in the train's
    position, so its largest value is reached with one axle at midspan."""
    best = 0.0
    for at_mid in offsets:
        moment = 0.0
        for load, offset in zip(loads, offsets):
            x = span / 2.0 + at_mid - offset
            if 0.0 <= x <= span:
                moment += load * min(x, span - x) / 2.0
        best = max(best, moment)
    return best


def test_impact_study_runs_and_its_static_moment_is_the_influence_lines(tmp_path):
    """The study example as written, and its R_s of the midspan moment against the influence
    line of a simple span under the locomotive's static axle loads (eq. 2 of the paper, Table 2's
    data), stepped by the study's 0.1 m: within the stepping's error, never above."""
    work = run_example(EXAMPLES / "impact_study", tmp_path)
    with (work / "results" / "study" / "impact_factors.csv").open(newline="") as handle:
        rows = [r for r in csv.DictReader(handle) if r["response"] == "moment:mid" and float(r["speed_kmh"]) > 0]
    from trainbridge.models.presets.paper import locomotive  # Table 2 in SI: data only

    car = locomotive(damping_case=2)
    load = car["m_v"] * G / 4.0 + car["m_f"] * G / 2.0 + car["m_w"] * G  # N per axle, eq. (2)
    l1, l2 = car["l_1"], car["l_2"]  # m: bogie centres, axles of a bogie
    exact = _midspan_moment_envelope([load] * 4, [0.0, l2, l1, l1 + l2], span=30.0)
    assert len(rows) == 12
    for row in rows:
        r_s = float(row["R_s"])
        assert exact * (1 - 2e-3) <= r_s <= exact * (1 + 1e-9), (row, exact)
