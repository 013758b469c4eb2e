"""Rail irregularities: exact sine, PSD profiles against the integral of the spectrum, files."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from scipy.integrate import quad

from trainbridge.models.contact.rail import rail_motion
from trainbridge.models.track.registry import SPECTRA, make_irregularity

X0, X1 = 0.0, 750.0


# ---------------------------------------------------------------------------------------------
# none / sine
# ---------------------------------------------------------------------------------------------


def test_none_is_zero():
    irr = make_irregularity({"kind": "none"}, X0, X1)
    r, r1, r2 = irr.evaluate(np.linspace(-5, 800, 11).reshape(11, 1))
    assert r.shape == (11, 1) and not r.any() and not r1.any() and not r2.any()
    assert make_irregularity(None, X0, X1).evaluate(3.0)[0] == 0.0


def test_sine_exact_values_and_derivatives():
    a, lam = 0.005, 11.5
    irr = make_irregularity({"kind": "sine", "amplitude": a, "wavelength": lam}, X0, X1)
    x = np.array([0.0, lam / 4, lam / 2, 3 * lam / 4, 100.0, 749.0])
    r, r1, r2 = irr.evaluate(x)
    k = 2 * math.pi / lam
    np.testing.assert_allclose(r, a * np.sin(k * x), atol=1e-17)
    np.testing.assert_allclose(r1, a * k * np.cos(k * x), atol=1e-17)
    np.testing.assert_allclose(r2, -a * k * k * np.sin(k * x), atol=1e-17)
    assert r[1] == pytest.approx(a) and r2[1] == pytest.approx(-a * k * k)
    # zero off the bridge, on both sides, any array shape
    off = np.array([[-0.001, -50.0], [750.001, 1e4]])
    for out in irr.evaluate(off):
        assert out.shape == (2, 2) and not out.any()
    # scalar input gives 0-d output
    assert np.shape(irr.evaluate(lam / 4)[0]) == ()


def test_bad_specs():
    with pytest.raises(ValueError, match="kind"):
        make_irregularity({"kind": "bumpy"}, X0, X1)
    with pytest.raises(ValueError, match="wavelength"):
        make_irregularity({"kind": "sine", "amplitude": 0.005}, X0, X1)
    with pytest.raises(ValueError, match="unknown parameters"):
        make_irregularity({"kind": "sine", "amplitude": 0.005, "wavelength": 11.5, "lambda": 3}, X0, X1)
    with pytest.raises(ValueError, match="wavelength"):
        make_irregularity({"kind": "sine", "amplitude": 0.005, "wavelength": -1.0}, X0, X1)
    with pytest.raises(ValueError, match="x_end"):
        make_irregularity({"kind": "none"}, 10.0, 5.0)
    with pytest.raises(ValueError, match="spectrum"):
        make_irregularity({"kind": "psd", "spectrum": "fra9", "seed": 1}, X0, X1)
    with pytest.raises(ValueError, match="seed"):
        make_irregularity({"kind": "psd", "spectrum": "fra6", "seed": -2}, X0, X1)
    with pytest.raises(ValueError, match="unknown parameters"):
        make_irregularity({"kind": "none", "taper": 40.0}, X0, X1)


# ---------------------------------------------------------------------------------------------
# PSD spectra
# ---------------------------------------------------------------------------------------------


def fra_reference(omega, A, o1=0.0233, o2=0.131):
    return A * o2**2 * (omega**2 + o1**2) / (omega**4 * (omega**2 + o2**2))


def german_reference(omega, A_v, oc=0.8246, orr=0.0206):
    return A_v * oc**2 / ((omega**2 + orr**2) * (omega**2 + oc**2))


def test_spectra_reference_forms():
    om = np.array([0.02, 0.1, 0.5])
    for i, a in enumerate([15.53, 8.85, 4.92, 2.75, 1.57, 0.98]):
        spec = SPECTRA[f"fra{i + 1}"]
        assert spec.unit == "cycles/m"
        np.testing.assert_allclose(spec(om), fra_reference(om, a * 1e-8), rtol=1e-14)
    assert SPECTRA["german_low"].unit == "rad/m"
    np.testing.assert_allclose(SPECTRA["german_low"](om), german_reference(om, 4.032e-7), rtol=1e-14)
    np.testing.assert_allclose(SPECTRA["german_high"](om), german_reference(om, 10.80e-7), rtol=1e-14)


@pytest.mark.parametrize(
    "name, reference, freq",
    [
        ("fra6", lambda w: fra_reference(w, 0.98e-8), lambda lam: 1.0 / lam),
        ("fra1", lambda w: fra_reference(w, 15.53e-8), lambda lam: 1.0 / lam),
        ("german_low", lambda w: german_reference(w, 4.032e-7), lambda lam: 2 * math.pi / lam),
    ],
)
def test_psd_variance_matches_band_integral(name, reference, freq):
    lam_min, lam_max, n = 1.0, 80.0, 400
    # A bridge exactly one period of the profile long: band (cycles/m) / n = 1 / period.
    band_cycles = 1.0 / lam_min - 1.0 / lam_max
    length = n / band_cycles
    irr = make_irregularity(
        {"kind": "psd", "spectrum": name, "seed": 3, "n_components": n,
         "wavelength_min": lam_min, "wavelength_max": lam_max},
        X0, length,
    )
    target, _ = quad(reference, freq(lam_max), freq(lam_min), limit=500, epsrel=1e-10)
    # spatial variance over one period (uniform samples, right end excluded)
    x = np.linspace(X0, length, 40001)[:-1]
    r = irr.evaluate(x)[0]
    assert np.mean(r**2) == pytest.approx(target, rel=0.02)
    assert abs(np.mean(r)) < 0.05 * math.sqrt(target)
    assert irr.variance == pytest.approx(target, rel=1e-3)


def test_psd_reproducible_and_seed_dependent():
    spec = {"kind": "psd", "spectrum": "german_high", "seed": 42, "n_components": 300}
    a = make_irregularity(spec, 0.0, 120.0)
    b = make_irregularity(spec, 0.0, 120.0)
    c = make_irregularity({**spec, "seed": 43}, 0.0, 120.0)
    x = np.linspace(-1.0, 121.0, 997)
    for ua, ub in zip(a.evaluate(x), b.evaluate(x)):
        np.testing.assert_array_equal(ua, ub)
    assert not np.array_equal(a.evaluate(x)[0], c.evaluate(x)[0])
    # zero off the bridge
    r, r1, r2 = a.evaluate(np.array([-0.5, 120.5]))
    assert not r.any() and not r1.any() and not r2.any()


def test_psd_interpolated_derivatives():
    irr = make_irregularity({"kind": "psd", "spectrum": "fra5", "seed": 9, "n_components": 500}, 0.0, 200.0)
    x = np.random.default_rng(1).uniform(5.0, 195.0, 300)
    r, r1, r2 = irr.evaluate(x)
    # against the direct sum of the components
    e0, e1, e2 = irr.exact(x)
    for got, ref in ((r, e0), (r1, e1), (r2, e2)):
        np.testing.assert_allclose(got, ref, atol=2e-3 * np.std(ref))
    # against central finite differences of r itself
    h = 1e-3
    rp, rm = irr.evaluate(x + h)[0], irr.evaluate(x - h)[0]
    np.testing.assert_allclose((rp - rm) / (2 * h), r1, atol=1e-4 * np.std(r1) + 1e-12)
    np.testing.assert_allclose((rp - 2 * r + rm) / h**2, r2, atol=2e-2 * np.std(r2))


def test_psd_evaluation_is_cheap_and_vectorised():
    irr = make_irregularity({"kind": "psd", "spectrum": "fra6", "seed": 1, "n_components": 256}, 0.0, 300.0)
    x = np.linspace(-20.0, 180.0, 32)
    irr.evaluate(x)
    n = 2000
    t0 = time.perf_counter()
    for _ in range(n):
        irr.evaluate(x)
    per_call = (time.perf_counter() - t0) / n
    assert per_call < 5e-4  # tens of microseconds expected; generous bound for busy machines
    grid = np.random.default_rng(0).uniform(-10, 310, (50, 32))
    r, r1, r2 = irr.evaluate(grid)
    assert r.shape == grid.shape
    np.testing.assert_array_equal(r[7], irr.evaluate(grid[7])[0])


# ---------------------------------------------------------------------------------------------
# Measured profile from a file
# ---------------------------------------------------------------------------------------------


def _smooth(x):
    return 0.002 * np.sin(2 * np.pi * x / 20.0)


def test_file_round_trip(tmp_path):
    x = np.arange(100.0, 300.0 + 1e-9, 0.25)
    path = tmp_path / "profile.csv"
    path.write_text("x_m, r_m\n" + "".join(f"{a:.17g}, {b:.17g}\n" for a, b in zip(x, _smooth(x))))
    irr = make_irregularity({"kind": "file", "path": str(path)}, X0, X1)
    r, r1, r2 = irr.evaluate(x)
    np.testing.assert_allclose(r, _smooth(x), rtol=0, atol=1e-15)  # interpolates the data
    xm = np.linspace(105.0, 295.0, 77)
    k = 2 * np.pi / 20.0
    r, r1, r2 = irr.evaluate(xm)
    np.testing.assert_allclose(r, _smooth(xm), atol=1e-9)
    np.testing.assert_allclose(r1, 0.002 * k * np.cos(k * xm), atol=1e-7)
    np.testing.assert_allclose(r2, -0.002 * k * k * np.sin(k * xm), atol=2e-3 * 0.002 * k * k)  # cubic spline: O((k h)^2) in r"
    # zero on the bridge outside the data and off the bridge
    for out in irr.evaluate(np.array([50.0, 99.9, 300.1, -1.0, 800.0])):
        assert not out.any()
    # whitespace separated, no header, comments and blank lines
    path2 = tmp_path / "profile.txt"
    path2.write_text("# measured\n\n" + "".join(f"{a:.17g}\t{b:.17g}\n" for a, b in zip(x, _smooth(x))))
    irr2 = make_irregularity({"kind": "file", "path": path2}, X0, X1)
    np.testing.assert_array_equal(irr2.evaluate(xm)[0], irr.evaluate(xm)[0])


@pytest.mark.parametrize(
    "content, pattern",
    [
        ("x, r\n0, 0\n1, abc\n2, 0\n", r"line 3, column 2: not a number \(expected columns x, r in m\)"),
        ("0 0\n1 0 5\n2 0\n", r"line 2: expected 2 columns"),
        ("0 0\n1 nan\n2 0\n", r"line 2, column 2: r = nan is not finite"),
        ("0 0\ninf 0\n", r"line 2, column 1: x = inf is not finite"),
        ("0 0\n2 0\n2 1\n", r"line 3, column 1: x = 2.0 m is not greater"),
        ("0 0\n3 0\n1 1\n", r"line 3, column 1: x = 1.0 m is not greater"),
        ("x r\n5 0.001\n", r"at least 2 data rows"),
        ("", r"at least 2 data rows"),
        ("0 0\n10 0.001\n", r"does not overlap the bridge"),
    ],
)
def test_file_errors(tmp_path, content, pattern):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    offset = 1000.0 if "overlap" in pattern else 0.0
    with pytest.raises(ValueError, match=pattern) as info:
        make_irregularity({"kind": "file", "path": str(path)}, offset, offset + 750.0)
    assert "bad.csv" in str(info.value)


def test_file_missing(tmp_path):
    with pytest.raises(ValueError, match="nothere.csv"):
        make_irregularity({"kind": "file", "path": str(tmp_path / "nothere.csv")}, X0, X1)


def test_irregularity_part_of_the_rail_motion():
    # on a motionless deck the wheel sees r, v r' and v^2 r'' (eqs. 17-19)
    irr = make_irregularity({"kind": "sine", "amplitude": 0.005, "wavelength": 11.5}, X0, X1)
    x, v = np.array([3.0, 40.0]), 27.8
    still = np.zeros((2, 4))
    r, rd, rdd = rail_motion(still, still, still, still, still, still, v, irr.evaluate(x))
    k = 2 * math.pi / 11.5
    np.testing.assert_allclose(r, 0.005 * np.sin(k * x))
    np.testing.assert_allclose(rd, v * 0.005 * k * np.cos(k * x))
    np.testing.assert_allclose(rdd, -v * v * 0.005 * k * k * np.sin(k * x))
