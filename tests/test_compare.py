"""`trainbridge compare`: the table (what each method ran, its iterations, the peaks with units)
and comparison.png (units on the axes, a difference panel), checked against the history CSVs."""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from trainbridge.orchestrator import compare
from trainbridge.orchestrator import scenario as sc

DATA = Path(__file__).parent / "data" / "master"


def test_peak_keeps_the_sign_of_the_largest_magnitude():
    t = np.array([0.0, 0.1, 0.2, 0.3])
    assert compare.peak_of(t, np.array([1.0, -3.0, 2.0, np.nan])) == (-3.0, 0.1)
    assert compare.peak_of(t, np.array([0.5, 4.0, -3.9, 0.0])) == (4.0, 0.1)
    v, at = compare.peak_of(t, np.full(4, np.nan))
    assert math.isnan(v) and math.isnan(at)


def test_display_units():
    assert compare.display_unit("m") == (1e3, "mm")
    assert compare.display_unit("N m") == (1e-6, "MN m")
    assert compare.display_unit("N") == (1e-3, "kN")
    assert compare.display_unit("m/s2") == (1.0, "m/s2")  # shown as it is


def _columns(path: Path) -> dict[str, np.ndarray]:
    with open(path) as fh:
        names = fh.readline().strip().split(",")
    return dict(zip(names, np.loadtxt(path, delimiter=",", skiprows=1).T))


@pytest.mark.integration
def test_compare_states_what_ran_the_peaks_and_draws_the_differences(tmp_path, monkeypatch, fmu_cache):
    """The sprung mass on a beam by the three methods: the table names each method's scheme and
    acceleration, its iterations per step (mean and max, as in comparison.json) and each peak with
    its unit, as the history CSVs give it; the figure's axes carry units and its right column is
    each method's history minus the coupled one, both as the CSVs give them."""
    drawn = []
    encode = compare.png_bytes
    monkeypatch.setattr(compare, "png_bytes", lambda fig, dpi=120: drawn.append(fig) or encode(fig, dpi))
    out = tmp_path / "cmp"
    rep = compare.compare_methods(sc.load(str(DATA / "sprung.toml")), out, fmu_dir=fmu_cache)
    assert list(rep["methods"]) == ["coupled", "iterative", "explicit"]
    md = (out / "comparison.md").read_text()
    rows = {ln.split(" | ")[0].strip("| "): [c.strip() for c in ln.strip().strip("|").split(" | ")]
            for ln in md.splitlines() if ln.startswith("| ")}
    for m in ("iterative", "explicit"):
        c = rep["methods"][m]["coupling"]
        assert rows[m][1:6] == [c["scheme"], c["acceleration"], f"{c['iterations_mean']:.2f}", str(c["iterations_max"]),
                                str(c["nonconverged_steps"])]
    assert rows["iterative"][1:3] == ["gauss-seidel", "newton"] and rows["explicit"][1] == "explicit"
    assert rep["methods"]["iterative"]["coupling"]["iterations_max"] >= 2  # it did iterate
    assert rows["coupled"][1] == "one system (no coupling)"
    histories = {m: _columns(out / f"history_{m}.csv") for m in rep["methods"]}
    for key, column, unit, scale in (("deflection:mid", "deflection:mid[m]", "mm", 1e3),
                                     ("moment:mid", "moment:mid[N m]", "MN m", 1e-6),
                                     ("contact_force:axle1", "F1[N]", "kN", 1e-3)):
        cells = rows[f"{key} ({unit})"]
        for m, cell in zip(rep["methods"], cells[1:]):
            h = histories[m]
            k = int(np.argmax(np.abs(h[column])))
            value, at = re.match(r"(\S+) at (\S+) s", cell).groups()
            assert float(value) == pytest.approx(h[column][k] * scale, rel=1e-3), (key, m)
            assert float(at) == pytest.approx(h["t_s"][k], rel=1e-2), (key, m)
    assert json.loads((out / "comparison.json").read_text())["methods"]["explicit"]["peaks"]["moment:mid"]["unit"] == "N m"

    (fig,) = drawn
    axes = np.array(fig.axes).reshape(3, 2)
    assert [ax.get_ylabel() for ax in axes[:, 0]] == ["deflection:mid (mm)", "moment:mid (MN m)",
                                                      "contact force, axle 1 (kN)"]
    assert [ax.get_ylabel() for ax in axes[:, 1]] == ["difference (mm)", "difference (MN m)", "difference (kN)"]
    assert axes[-1, 0].get_xlabel() == axes[-1, 1].get_xlabel() == "time (s)"
    ref = histories["coupled"]
    for (ax, dax), column, scale in zip(axes, ("deflection:mid[m]", "moment:mid[N m]", "F1[N]"), (1e3, 1e-6, 1e-3)):
        lines = {ln.get_label(): ln for ln in ax.get_lines()}
        diffs = {ln.get_label(): ln for ln in dax.get_lines() if not ln.get_label().startswith("_")}  # not the zero line
        assert set(diffs) >= {"iterative − coupled", "explicit − coupled"}
        for m, h in histories.items():
            np.testing.assert_allclose(lines[m].get_ydata(), h[column] * scale, rtol=1e-8,
                                       atol=1e-10 * np.abs(h[column] * scale).max())
            np.testing.assert_allclose(lines[m].get_xdata(), h["t_s"], rtol=1e-9)
            if m != "coupled":
                d = (h[column] - ref[column]) * scale
                np.testing.assert_allclose(diffs[f"{m} − coupled"].get_ydata(), d, rtol=1e-6,
                                           atol=1e-9 * np.abs(ref[column] * scale).max())
        assert lines["coupled"].get_linestyle() == "-" and lines["iterative"].get_linestyle() == "--"
    # the explicit pass lags one step: its difference is seen, the iterated one's is not
    deflection = {ln.get_label(): np.abs(ln.get_ydata()).max() for ln in axes[0, 1].get_lines()}
    assert deflection["explicit − coupled"] > 100 * deflection["iterative − coupled"]
