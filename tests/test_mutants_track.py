"""Rail irregularities (track/*) against definitions worked out here: each refusal in full, the
mask at the ends of the active range, the quintic Hermite pieces on a polynomial they must
reproduce, the spectral representation's bins, phases and period, and the profile files'
refusals and interpolations.
"""
from __future__ import annotations

import itertools
import logging
import math

import numpy as np
import pytest
from scipy.integrate import quad

from trainbridge.models.track import psd as psd_module
from trainbridge.models.track.irregularity import (
    END_TOLERANCE,
    NoIrregularity,
    SineIrregularity,
    _Piecewise,
    _quintic_hermite,
)
from trainbridge.models.track.measured import FileIrregularity, read_profile
from trainbridge.models.track.psd import SPECTRA, PSDIrregularity, TrackSpectrum, fra_psd
from trainbridge.models.track.registry import make_irregularity


def message(fn, *args, **kwargs) -> str:
    """The text of the ValueError that ``fn(*args, **kwargs)`` raises."""
    with pytest.raises(ValueError) as err:
        fn(*args, **kwargs)
    return str(err.value)


def test_the_registry_refuses_by_kind_and_parameter_in_full():
    assert message(make_irregularity, [1], 0.0, 10.0) == "irregularity spec = [1]: expected a mapping with a 'kind' key"
    assert message(make_irregularity, {"kind": "bumpy"}, 0.0, 10.0) == (
        "irregularity kind = 'bumpy': expected one of ['file', 'none', 'psd', 'sine']")
    assert message(make_irregularity, {"amplitude": 1.0}, 0.0, 10.0) == (
        "irregularity kind = None: expected one of ['file', 'none', 'psd', 'sine']")
    assert message(make_irregularity, {"kind": "sine", "amplitude": 1.0, "lam": 2.0, "b": 1}, 0.0, 10.0) == (
        "irregularity 'sine': unknown parameters ['b', 'lam']; expected ['amplitude', 'phase', 'wavelength']")
    assert message(make_irregularity, {"kind": "psd", "n_components": 4}, 0.0, 10.0) == (
        "irregularity 'psd': missing parameters ['seed', 'spectrum']")
    sine = make_irregularity({"kind": "sine", "amplitude": 0.01, "wavelength": 4.0}, 1.0, 9.0)
    assert isinstance(sine, SineIrregularity) and (sine.x_start, sine.x_end, sine.phase) == (1.0, 9.0, 0.0)
    assert isinstance(make_irregularity(None, 0.0, 1.0), NoIrregularity)


def test_the_range_and_the_sine_parameters_are_refused_by_name():
    assert message(NoIrregularity, 5.0, 5.0) == "x_end = 5.0: expected x_end > x_start = 5.0 m"
    flat = NoIrregularity(np.int64(2), "7")
    assert (flat.x_start, flat.x_end, flat._lo, flat._hi) == (2.0, 7.0, 2.0, 7.0) and type(flat.x_end) is float
    for out in flat._raw(np.array([3.0, 4.0])):
        assert out.shape == (2,) and not out.any()
    assert message(NoIrregularity, "a", 5.0) == "x_start = 'a': expected a finite real number"
    assert message(SineIrregularity, 0.01, 0.0, 0.0, 1.0) == "wavelength = 0.0: expected a number > 0"
    assert message(SineIrregularity, 0.01, 2.0, 0.0, 1.0, float("nan")) == "phase = nan: expected a finite real number"
    assert message(SineIrregularity, None, 2.0, 0.0, 1.0) == "amplitude = None: expected a finite real number"


def test_the_sine_with_a_phase_and_the_mask_at_the_ends():
    a, lam, ph = -0.004, 8.0, 0.3
    irr = SineIrregularity(a, lam, 2.0, 30.0, ph)
    k = 2 * math.pi / lam
    x = np.array([2.0 - 0.5 * END_TOLERANCE, 2.0 - 2 * END_TOLERANCE, 10.0, 30.0 + 0.5 * END_TOLERANCE,
                  30.0 + 2 * END_TOLERANCE])
    inside = np.array([True, False, True, True, False])
    r, r1, r2 = irr.evaluate(x)
    np.testing.assert_allclose(r, np.where(inside, a * np.sin(k * x + ph), 0.0), rtol=1e-13, atol=0)
    np.testing.assert_allclose(r1, np.where(inside, a * k * np.cos(k * x + ph), 0.0), rtol=1e-13, atol=0)
    np.testing.assert_allclose(r2, np.where(inside, -a * k * k * np.sin(k * x + ph), 0.0), rtol=1e-13, atol=0)
    for out in irr.evaluate(np.zeros((0, 3))):
        assert out.shape == (0, 3)
    for out in irr.evaluate(np.full((2, 2), 50.0)):  # all off: zeros of the input's shape
        assert out.shape == (2, 2) and not out.any()
    r, _, _ = irr.evaluate(np.array([[10.0, 40.0], [3.0, 1.0]]))
    np.testing.assert_allclose(r, [[a * np.sin(k * 10 + ph), 0.0], [a * np.sin(k * 3 + ph), 0.0]], rtol=1e-13)
    assert irr.evaluate(np.array([10.0]))[0].shape == (1,)


@pytest.mark.parametrize("uniform", [True, False])
def test_the_quintic_pieces_reproduce_a_quintic_and_its_derivatives(uniform):
    p = np.poly1d([0.3, -1.1, 0.5, 2.0, -0.7, 0.25])  # degree 5
    nodes = np.linspace(-1.0, 2.0, 7) if uniform else np.array([-1.0, -0.6, 0.1, 0.2, 1.1, 1.5, 2.0])
    pw = _Piecewise(nodes, _quintic_hermite(nodes, p(nodes), p.deriv()(nodes), p.deriv(2)(nodes)), uniform=uniform)
    x = np.array([-1.0, -0.95, -0.3, 0.15, 0.2, 0.77, 1.49, 1.999, 2.0, 2.0 + 1e-9, -1.0 - 1e-9])
    r, r1, r2 = pw(x)
    np.testing.assert_allclose(r, p(x), rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(r1, p.deriv()(x), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(r2, p.deriv(2)(x), rtol=1e-9, atol=1e-9)


def test_track_spectra_state_their_units():
    assert message(TrackSpectrum, "x", "Hz", fra_psd) == "unit = 'Hz': expected 'cycles/m' or 'rad/m'"
    assert TrackSpectrum("c", "cycles/m", fra_psd).unit == "cycles/m" and TrackSpectrum("r", "rad/m", fra_psd).unit == "rad/m"
    fra, ger = SPECTRA["fra3"], SPECTRA["german_low"]
    np.testing.assert_allclose(fra.frequency([2.0, 4.0]), [0.5, 0.25], rtol=1e-15)
    np.testing.assert_allclose(ger.frequency(2.0), math.pi, rtol=1e-15)
    assert fra.to_rad_per_m == 2 * math.pi and ger.to_rad_per_m == 1.0
    assert fra(np.array([0.1])).dtype == float and fra([1, 2]).dtype == float


KNOWN = "['fra1', 'fra2', 'fra3', 'fra4', 'fra5', 'fra6', 'german_high', 'german_low']"


def psd(**kw) -> PSDIrregularity:
    """A PSD profile of ``fra5`` on 0..50 m with the given changes."""
    base = {"spectrum": "fra5", "seed": 4, "x_start": 0.0, "x_end": 50.0, "n_components": 64}
    return PSDIrregularity(**{**base, **kw})


@pytest.mark.parametrize("change, text", [
    ({"spectrum": "fra7"}, f"spectrum = 'fra7': expected one of {KNOWN} or a TrackSpectrum"),
    ({"spectrum": 3}, f"spectrum = 3: expected one of {KNOWN} or a TrackSpectrum"),
    ({"seed": True}, "seed = True: expected an integer >= 0"),
    ({"seed": 1.0}, "seed = 1.0: expected an integer >= 0"),
    ({"seed": -1}, "seed = -1: expected an integer >= 0"),
    ({"wavelength_min": 0.0}, "wavelength_min = 0.0: expected a number > 0"),
    ({"wavelength_max": -3.0}, "wavelength_max = -3.0: expected a number > 0"),
    ({"wavelength_max": 1.0}, "wavelength_max = 1.0: expected > wavelength_min = 1.0 m"),
    ({"points_per_wavelength": 2}, "points_per_wavelength = 2: expected an integer >= 3"),
    ({"points_per_wavelength": True}, "points_per_wavelength = True: expected an integer >= 3"),
    ({"points_per_wavelength": 4.0}, "points_per_wavelength = 4.0: expected an integer >= 3"),
    ({"n_components": 0}, "n_components = 0: expected an integer >= 1"),
    ({"n_components": True}, "n_components = True: expected an integer >= 1"),
    ({"n_components": 8.0}, "n_components = 8.0: expected an integer >= 1"),
    ({"spectrum": TrackSpectrum("bad", "rad/m", lambda w: -np.ones_like(w))},
     "spectrum 'bad': PSD is not finite and >= 0 over the band"),
    ({"spectrum": TrackSpectrum("nan", "rad/m", lambda w: np.full_like(w, np.nan))},
     "spectrum 'nan': PSD is not finite and >= 0 over the band"),
])
def test_a_psd_profile_refuses_its_parameters_in_full(change, text):
    assert message(psd, **change) == text


def test_the_spectral_representation_bins_phases_and_nodes():
    irr = psd(wavelength_min=2.0, wavelength_max=40.0, seed=np.int64(11), points_per_wavelength=np.int64(5))
    spec = SPECTRA["fra5"]
    lo, hi, n = 1 / 40.0, 1 / 2.0, 64
    edges = np.linspace(lo, hi, n + 1)
    power = np.array([quad(spec, a, b, epsrel=1e-12)[0] for a, b in itertools.pairwise(edges)])
    np.testing.assert_allclose(irr.amplitudes, np.sqrt(2 * power), rtol=2e-3)  # Simpson per bin
    np.testing.assert_allclose(irr.wavenumbers, 2 * np.pi * 0.5 * (edges[:-1] + edges[1:]), rtol=1e-14)
    np.testing.assert_array_equal(irr.phases, np.random.default_rng(11).uniform(0.0, 2 * np.pi, n))
    assert irr.variance == pytest.approx(0.5 * np.sum(irr.amplitudes**2), rel=1e-15)
    assert not irr.amplitudes.flags.writeable and not irr.phases.flags.writeable
    assert not irr.wavenumbers.flags.writeable
    x = np.linspace(0.3, 49.7, 23)
    ref = [irr.amplitudes @ np.cos(np.outer(irr.wavenumbers, x) + irr.phases[:, None]),
           -(irr.amplitudes * irr.wavenumbers) @ np.sin(np.outer(irr.wavenumbers, x) + irr.phases[:, None]),
           -(irr.amplitudes * irr.wavenumbers**2) @ np.cos(np.outer(irr.wavenumbers, x) + irr.phases[:, None])]
    for got, want in zip(irr.exact(x), ref):
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12 * np.abs(want).max())
    # nodes every 2 m / 5 at most: the quintic pieces are exact at them
    nodes = np.linspace(0.0, 50.0, math.ceil(50.0 * 5 / 2.0) + 1)
    for got, want in zip(irr.evaluate(nodes), irr.exact(nodes)):
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


def test_the_default_component_count_keeps_the_profile_from_repeating_on_the_bridge(caplog):
    band = 1.0 / 20.0 - 1.0 / 80.0  # cycles/m
    long = psd(n_components=None, x_end=20000.0, wavelength_min=20.0)
    assert long.n_components == math.ceil(2 * band * 20000.0)
    assert psd(n_components=None).n_components == 1024  # at least
    german = psd(spectrum="german_low", n_components=None, x_end=16010.0, wavelength_min=20.0)
    assert german.n_components == math.ceil(2 * 16010.0 * (2 * np.pi * band) / (2 * np.pi))
    with caplog.at_level(logging.WARNING, logger=psd_module.__name__):
        psd(n_components=10)  # bins of (1 - 1/80) / 10 cycles/m: a period of 10.13 m on 50 m
    period = 2 * np.pi / ((1 - 1 / 80) / 10 * 2 * np.pi)
    assert caplog.messages == [(f"psd irregularity: n_components = 10 makes the profile repeat every {period:.1f} m, "
                                "shorter than the bridge (50.0 m)")]
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger=psd_module.__name__):
        psd(n_components=40, x_end=40 / (1 - 1 / 80))  # exactly one period: no warning
    assert caplog.messages == []


def test_a_long_evaluation_of_the_exact_sum_is_chunked_alike():
    irr = psd(n_components=2500)
    x = np.linspace(0.0, 50.0, 801)  # 801 x 2500 > 2e6 products: more than one chunk
    whole = irr.exact(x)
    parts = [np.concatenate(p) for p in zip(irr.exact(x[:400]), irr.exact(x[400:]))]
    for a, b in zip(whole, parts):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15)
    assert irr.exact(np.array([[1.0, 2.0]]))[0].shape == (1, 2)


def write(tmp_path, text: str, name: str = "p.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_profile_files_are_refused_with_the_file_line_and_column(tmp_path):
    p = write(tmp_path, "x r\n0 0\n1 2 3\n")
    assert message(read_profile, p) == f"irregularity file {str(p)!r}, line 3: expected 2 columns (x in m, r in m), got 3"
    p = write(tmp_path, "0, 0\n1, x\n")
    assert message(read_profile, p) == (f"irregularity file {str(p)!r}, line 2, column 2: not a number "
                                        "(expected columns x, r in m)")
    p = write(tmp_path, "0 0\n1 inf\n")
    assert message(read_profile, p) == f"irregularity file {str(p)!r}, line 2, column 2: r = inf is not finite"
    p = write(tmp_path, "# c\n\n0 0 # a\n-1 0\n")
    assert message(read_profile, p) == (f"irregularity file {str(p)!r}, line 4, column 1: x = -1.0 m is not greater "
                                        "than the previous x = 0.0 m (x must be strictly increasing)")
    p = write(tmp_path, "x r\n3 0\n")
    assert message(read_profile, p) == f"irregularity file {str(p)!r}: expected at least 2 data rows (x, r), got 1"
    p = tmp_path / "bin.csv"
    p.write_bytes(b"\xff\xfe0 0\n")
    assert message(read_profile, p) == f"irregularity file {str(p)!r}: not a UTF-8 text file"
    assert message(read_profile, tmp_path) == f"irregularity file {str(tmp_path)!r}: not a regular file"
    gone = tmp_path / "gone.csv"
    assert message(read_profile, gone) == f"irregularity file {str(gone)!r}: cannot be read (No such file or directory)"


def test_a_profile_file_is_read_with_a_header_comments_and_either_separator(tmp_path):
    x, r = read_profile(write(tmp_path, "\n# measured\nx_m, r_m\n0, 1e-3\n\n2.5, -2e-3  # dip\n4, 0\n"))
    np.testing.assert_array_equal(x, [0.0, 2.5, 4.0])
    np.testing.assert_array_equal(r, [1e-3, -2e-3, 0.0])
    x, r = read_profile(write(tmp_path, "0\t1\n1 2\n", "t.txt"))
    assert x.tolist() == [0.0, 1.0] and r.tolist() == [1.0, 2.0]


def test_a_file_profile_acts_where_the_file_overlaps_the_bridge(tmp_path):
    p = write(tmp_path, "".join(f"{x} {0.001 * x * x}\n" for x in np.arange(-5.0, 21.0)))
    lin = FileIrregularity(p, 0.0, 30.0, interpolation="linear")
    r, r1, r2 = lin.evaluate(np.array([-1.0, 0.0, 2.5, 20.0, 20.5]))
    np.testing.assert_allclose(r, [0.0, 0.0, 0.001 * 6.5, 0.4, 0.0], rtol=1e-13, atol=1e-18)
    np.testing.assert_allclose(r1, [0.0, 0.001, 0.005, 0.039, 0.0], rtol=1e-12, atol=1e-18)
    assert not r2.any()
    cubic = FileIrregularity(p, 0.0, 30.0)  # a not-a-knot spline reproduces the parabola
    r, r1, r2 = cubic.evaluate(np.array([0.5, 7.25, 19.9]))
    np.testing.assert_allclose(r, 0.001 * np.array([0.5, 7.25, 19.9]) ** 2, rtol=1e-10)
    np.testing.assert_allclose(r1, 0.002 * np.array([0.5, 7.25, 19.9]), rtol=1e-9)
    np.testing.assert_allclose(r2, 0.002, rtol=1e-8)
    assert message(FileIrregularity, p, 0.0, 30.0, "quadratic") == (
        "interpolation = 'quadratic': expected one of ['cubic', 'linear']")
    assert message(FileIrregularity, p, 20.0, 30.0) == (
        f"irregularity file {str(p)!r}: x range [-5.0, 20.0] m does not overlap the bridge [20.0, 30.0] m")
    assert message(FileIrregularity, p, 30.0, 20.0) == "x_end = 20.0: expected x_end > x_start = 30.0 m"


def test_uniform_and_searched_pieces_agree_on_data_that_is_no_polynomial():
    nodes = np.linspace(-1.0, 2.0, 13)
    y = np.sin(3.0 * nodes)
    coef = _quintic_hermite(nodes, y, 3.0 * np.cos(3.0 * nodes), -9.0 * y)
    x = np.linspace(-1.0, 2.0, 41)
    for a, b in zip(_Piecewise(nodes, coef, uniform=True)(x), _Piecewise(nodes, coef, uniform=False)(x)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(_Piecewise(nodes, coef, uniform=True)(x)[0], np.sin(3.0 * x), atol=1e-4)


def test_numbers_given_as_text_or_integers_are_stored_as_floats():
    irr = SineIrregularity("0.004", 8, 2, np.float32(30.0), np.int64(1))
    assert (irr.amplitude, irr.wavelength, irr.x_start, irr.x_end, irr.phase) == (0.004, 8.0, 2.0, 30.0, 1.0)
    assert all(type(v) is float for v in (irr.amplitude, irr.wavelength, irr.x_start, irr.x_end, irr.phase))
    r, _, _ = irr.evaluate(np.array([2.0 - END_TOLERANCE, 40.0]))  # exactly the tolerance: inside
    assert r[0] == pytest.approx(0.004 * math.sin(2 * math.pi * 2.0 / 8 + 1.0), rel=1e-6) and r[1] == 0.0


def test_a_profile_file_sampled_unevenly_from_inside_the_bridge(tmp_path):
    x = np.array([3.0, 3.5, 5.0, 8.0, 8.25])
    p = write(tmp_path, "".join(f"{a} {b}\n" for a, b in zip(x, [0.0, 0.002, -0.001, 0.003, 0.0])))
    lin = FileIrregularity(p, 0.0, 20.0, "linear")
    assert (lin.x_start, lin.x_end, lin._lo, lin._hi) == (0.0, 20.0, 3.0, 8.25)
    r, r1, _ = lin.evaluate(np.array([2.9, 3.25, 4.0, 6.5, 8.125, 8.3]))
    np.testing.assert_allclose(r, [0.0, 0.001, 0.002 - 0.003 / 1.5 * 0.5, 0.001, 0.0015, 0.0], atol=1e-15)
    np.testing.assert_allclose(r1, [0.0, 0.004, -0.002, 0.004 / 3.0, -0.012, 0.0], rtol=1e-12, atol=1e-15)


def test_a_profile_file_over_the_size_or_row_limits_is_refused(tmp_path, monkeypatch):
    from trainbridge.models.track import measured

    p = write(tmp_path, "0 0\n1 0\n2 0\n")
    monkeypatch.setattr(measured, "MAX_PROFILE_ROWS", 3)
    assert read_profile(p)[0].size == 3  # as many rows as allowed
    monkeypatch.setattr(measured, "MAX_PROFILE_ROWS", 2)
    assert message(read_profile, p) == f"irregularity file {str(p)!r}: more than 2 rows"
    monkeypatch.setattr(measured, "MAX_PROFILE_BYTES", 2_000_000)
    big = write(tmp_path, "0 0\n" + " " * 2_000_000, "big.csv")
    assert message(read_profile, big) == f"irregularity file {str(big)!r}: larger than 2 MB"


def test_a_psd_profile_keeps_its_parameters_as_given_and_takes_the_smallest_allowed(caplog):
    irr = psd(seed=0, points_per_wavelength=3, x_start=100.0, x_end=150.0, n_components=None,
              wavelength_min=np.float64(2.0), wavelength_max=40)
    assert irr.spectrum is SPECTRA["fra5"] and (irr.seed, irr.points_per_wavelength) == (0, 3)
    assert (irr.x_start, irr.x_end, irr.wavelength_min, irr.wavelength_max) == (100.0, 150.0, 2.0, 40.0)
    assert type(irr.wavelength_max) is float and irr.n_components == 1024
    x = np.array([[101.0, 120.0, 149.0]])
    for got, want in zip(irr.evaluate(x), irr.exact(x)):
        assert got.shape == want.shape == (1, 3)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-2 * np.abs(want).max())
    # 25 bins over (1/40, 1/2) cycles/m repeat every 52.6 m: longer than the bridge's 50 m, no
    # warning (the bridge is x_end - x_start long)
    with caplog.at_level(logging.WARNING, logger=psd_module.__name__):
        psd(n_components=25, x_start=100.0, x_end=150.0, wavelength_min=2.0, wavelength_max=40.0)
    assert caplog.messages == []
