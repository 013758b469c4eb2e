"""The Eurocode helpers (eurocode/time_step, bridge/damping, eurocode/lm71) against their stated
definitions, worked out here: the check's time step to two significant digits, the cutoff of
EN 1991-2 §6.4.6.5(4), the Rayleigh fit at f1 and fc, the damping ratios of modal and Rayleigh
damping, LM71 and SW on influence lines whose worst placements are found by hand.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trainbridge.models.bridge import damping
from trainbridge.models.eurocode import lm71
from trainbridge.models.eurocode.time_step import (ERROR_COEFFICIENT, STEPS_PER_CUTOFF_PERIOD, code_time_step,
                                                   expected_acceleration_error)


def message(fn, *args, **kwargs) -> str:
    with pytest.raises(ValueError) as err:
        fn(*args, **kwargs)
    return str(err.value)


# -- the time step of a check --------------------------------------------------------------------

@pytest.mark.parametrize("fc, steps, dt", [
    (59.14, 60.0, 0.00028),  # 1 / 3548.4 = 2.818e-4 s
    (50.0, 60.0, 0.00033),  # 3.333e-4
    (1000.0 / 60.0, 60.0, 0.001),  # exactly 1 ms, not 0.99 ms by round-off
    (10.0, 7.0, 0.014),  # 1 / 70 = 0.0142857
    (0.5, 1.0, 2.0),  # steps of seconds and tens of seconds alike
    (0.3, 1.0, 3.3),
    (0.03, 1.0, 33.0),
    (3.0, 2.0, 0.16),  # 0.1666...
])
def test_the_check_steps_at_a_period_of_the_cutoff_over_the_steps_rounded_down_to_two_digits(fc, steps, dt):
    assert code_time_step(fc, steps) == dt
    assert STEPS_PER_CUTOFF_PERIOD == 60.0 and code_time_step(fc) == code_time_step(fc, 60.0)


@settings(max_examples=200, deadline=None)
@given(st.floats(min_value=1e-2, max_value=1e4), st.floats(min_value=1.0, max_value=500.0))
def test_the_rounded_step_keeps_two_significant_digits_and_never_exceeds_the_exact_one(fc, steps):
    exact = 1.0 / (steps * fc)
    dt = code_time_step(fc, steps)
    assert 0.9 * exact < dt <= exact * (1 + 1e-9)  # floor to two digits: less than one unit of 10
    digits = dt / 10.0 ** (math.floor(math.log10(dt)) - 1)
    assert 10 <= round(digits) <= 99 and abs(digits - round(digits)) < 1e-6


def test_the_expected_error_grows_as_the_square_of_the_step():
    assert ERROR_COEFFICIENT == 13.0
    assert expected_acceleration_error(1e-3, 59.1) == pytest.approx(13.0 * 0.0591 ** 2, rel=1e-12)
    assert expected_acceleration_error(5e-4, 59.1) == pytest.approx(expected_acceleration_error(1e-3, 59.1) / 4)


@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), float("inf"), True])
def test_the_time_step_refuses_what_is_not_positive_by_name(bad):
    assert message(code_time_step, bad) == f"cutoff_hz = {bad!r}: expected a positive value in Hz"
    assert message(code_time_step, 30.0, bad) == f"steps_per_period = {bad!r}: expected a positive value in steps"
    assert message(expected_acceleration_error, bad, 30.0) == f"dt = {bad!r}: expected a positive value in s"
    assert message(expected_acceleration_error, 1e-3, bad) == f"cutoff_hz = {bad!r}: expected a positive value in Hz"
    assert isinstance(code_time_step(np.float32(50.0)), float)


# -- damping of a code check ---------------------------------------------------------------------

def test_a_mode_moves_the_deck_when_its_deck_share_reaches_the_threshold():
    share = damping.VERTICAL_SHARE
    assert share == 1e-3
    shapes = np.array([  # rows 0, 1: the deck's vertical DOFs; columns: modes
        [1.0, 1e-4, 0.0, -share, 0.0, 0.5 * share],
        [0.5, -1e-4, 0.0, 0.0, 0.0, 0.0],
        [0.2, 1.0, 0.0, 1.0, 0.0, -1.0],
        [-2.0, 0.3, 0.0, 0.1, 0.0, 0.0],
    ])
    mask = damping.vertical_mask(shapes, np.array([0, 1]))
    # a deck mode; an axial one; a zero column (measured against 1); the share exactly; below it
    np.testing.assert_array_equal(mask, [True, False, False, True, False, False])
    assert mask.dtype == bool
    np.testing.assert_array_equal(damping.vertical_mask(shapes, np.array([2])), [True, True, False, True, False, True])
    # the share is of each mode's own largest displacement, whatever the scale of the shape
    for scale in (0.01, 0.5, 30.0):
        np.testing.assert_array_equal(damping.vertical_mask(scale * shapes, np.array([0, 1])), mask)
    scaled = shapes * np.array([1.0, 1.0, 1.0, 40.0, 1.0, 0.25])  # the share exactly, in other units
    np.testing.assert_array_equal(damping.vertical_mask(scaled, np.array([0, 1])), mask)


@pytest.mark.parametrize("freqs, fc", [
    ([5.0, 12.0, 20.0], 30.0),  # 30 Hz governs
    ([25.0, 40.0, 70.0], 70.0),  # f3
    ([70.0, 40.0, 25.0], 70.0),  # given in any order
    ([25.0, 30.0, 33.0, 90.0], 37.5),  # 1.5 f0 (f4 does not count)
    ([25.0], 37.5),  # one mode: f3 is the highest there is
    ([10.0, 50.0], 50.0),
])
def test_the_cutoff_is_the_greatest_of_30_hz_one_and_a_half_f0_and_f3(freqs, fc):
    assert damping.eurocode_cutoff_hz(np.array(freqs)) == fc
    assert isinstance(damping.eurocode_cutoff_hz(freqs), float)
    assert message(damping.eurocode_cutoff_hz, []) == "freqs_hz = []: expected the lowest natural frequencies of the bridge"


@pytest.mark.parametrize("ratio", [0.0, 0.01, 0.999])
def test_a_damping_ratio_from_0_to_1_is_kept(ratio):
    assert damping.check_ratio(np.float32(ratio)) == pytest.approx(ratio)
    assert type(damping.check_ratio(np.float32(ratio))) is float


@pytest.mark.parametrize("bad", [1.0, -0.01, float("nan"), float("inf"), True, False])
def test_a_damping_ratio_outside_0_to_1_is_refused_by_name(bad):
    assert message(damping.check_ratio, bad) == f"ratio = {bad!r}: expected a damping ratio from 0 to 1 (0.01 is 1 %)"


def test_rayleigh_damping_is_the_ratio_at_f1_and_at_the_cutoff_and_below_it_between():
    bending = np.array([48.0, 2.2, 9.0])  # sorted inside: f1 = 2.2 Hz, fc = max(30, 3.3, 48) = 48 Hz
    (alpha, beta), fc = damping.code_rayleigh(bending, 0.02)
    assert fc == 48.0
    w = 2 * np.pi * np.array([2.2, 48.0])
    # independent: the 2 x 2 system alpha / (2 w) + beta w / 2 = zeta at both
    expected = np.linalg.solve(np.column_stack([1 / (2 * w), w / 2]), [0.02, 0.02])
    np.testing.assert_allclose([alpha, beta], expected, rtol=1e-12)
    ratios = damping.rayleigh_ratios((alpha, beta), np.array([2.2, 9.0, 30.0, 48.0, 100.0]))
    np.testing.assert_allclose(ratios[[0, 3]], 0.02, rtol=1e-12)
    assert np.all(ratios[1:3] < 0.02) and ratios[4] > 0.02
    np.testing.assert_allclose(ratios, alpha / (2 * 2 * np.pi * np.array([2.2, 9.0, 30.0, 48.0, 100.0]))
                               + beta * 2 * np.pi * np.array([2.2, 9.0, 30.0, 48.0, 100.0]) / 2, rtol=1e-12)
    assert message(damping.code_rayleigh, np.array([]), 0.02) == (
        "the bridge has no mode that moves the deck vertically: no damping to fit")
    assert message(damping.code_rayleigh, bending, 1.5).startswith("ratio = 1.5")


def test_modal_damping_and_the_summary_table_give_each_mode_its_ratio():
    f = np.array([2.0, 5.0, 40.0])
    zeta = np.array([0.02, 0.015, 0.3])
    c = 2 * zeta * 2 * np.pi * f  # 2 zeta w, 1/s
    np.testing.assert_allclose(damping.modal_ratios(f, c), zeta, rtol=1e-12)
    table = damping.damping_table(f, np.array([True, False, True]), c, "modal")
    assert table["kind"] == "modal" and list(table) == ["kind", "modes"]
    assert [sorted(m) for m in table["modes"]] == [["bending", "hz", "ratio"]] * 3
    assert [m["hz"] for m in table["modes"]] == [2.0, 5.0, 40.0]
    assert [m["bending"] for m in table["modes"]] == [True, False, True]
    np.testing.assert_allclose([m["ratio"] for m in table["modes"]], zeta, rtol=1e-12)
    assert all(type(m["hz"]) is float and type(m["bending"]) is bool and type(m["ratio"]) is float
               for m in table["modes"])


def test_single_precision_frequencies_are_used_at_their_value_in_double_precision():
    """Frequencies handed in float32 (a model file's, say) count at their exact value: the cutoff,
    the Rayleigh fit and the modal ratios are those of the same values in float64, not products
    rounded to single precision (which differ from them by about 1e-8)."""
    f32 = np.array([25.1, 41.3, 70.7], dtype=np.float32)
    f64 = f32.astype(np.float64)
    assert np.float32(1.5) * f32[0] != 1.5 * f64[0]  # single precision would round 1.5 f0 ...
    assert damping.eurocode_cutoff_hz(f32[:1]) == 1.5 * f64[0]  # ... the cutoff of one mode
    assert damping.code_rayleigh(f32, 0.02) == damping.code_rayleigh(f64, 0.02)
    c = np.array([0.3, 0.5, 1.1])
    w32 = np.float32(2.0 * np.pi) * f32
    assert np.any(c / (2.0 * w32) != c / (4.0 * np.pi * f64))  # the ratio of a single-precision w differs
    np.testing.assert_array_equal(damping.modal_ratios(f32, c), c / (2.0 * (2.0 * np.pi * f64)))


# -- LM71 and SW on influence lines worked by hand -----------------------------------------------

def _triangle(L: float = 40.0, peak_at: float = 10.0, dx: float = 0.01):
    """The influence line of a simply supported span's moment at ``peak_at``: a triangle."""
    x = np.linspace(0.0, L, round(L / dx) + 1)
    a = peak_at
    il = np.where(x <= a, x * (L - a) / L, a * (L - x) / L)
    return x, il


def test_lm71_on_a_triangle_puts_an_axle_on_its_peak_and_the_load_outside_the_zone():
    """Triangle of height a (L - a) / L = 7.5 at 10 m of a 40 m span: slopes 0.75 and -0.25.
    The worst placement has an axle at the peak: with the second axle there (axles at 8.4, 10,
    11.6, 13.2 m; zone 7.6 to 14 m), the axle sum is 7.5 (4) - 0.75 (1.6) - 0.25 (1.6 + 3.2) and
    the distributed load covers the area outside the zone."""
    L, a = 40.0, 10.0
    x, il = _triangle(L, a)
    peak = a * (L - a) / L

    def effect(centre):  # by hand: axles on the line, q on the area outside the zone
        axles = centre + np.array([-2.4, -0.8, 0.8, 2.4])
        on = np.interp(axles, x, il).sum()
        lo, hi = centre - 3.2, centre + 3.2
        xs = np.linspace(lo, hi, 6401)
        ys = np.interp(xs, x, il)
        area = peak * L / 2 - np.sum(0.5 * (ys[1:] + ys[:-1]) * np.diff(xs))  # trapezoids, fine enough
        return 250e3 * on + 80e3 * area

    best = max(effect(a - p) for p in (-2.4, -0.8, 0.8, 2.4))
    e = lm71.lm71_effect(x, il)
    assert e.model == "LM71" and e.alpha == 1.0 and e.value > 0
    assert e.value == pytest.approx(best, rel=1e-6)
    assert e.position_m == pytest.approx(a + 0.8, abs=1e-9)  # the second axle on the peak
    e2 = lm71.lm71_effect(x, -il, alpha=1.33)  # the other sense, scaled: the same placement
    assert e2.value == pytest.approx(-1.33 * best, rel=1e-6) and e2.alpha == 1.33 and e2.model == "LM71"
    assert e2.position_m == e.position_m
    assert e.as_dict() == {"model": "LM71", "value": e.value, "position_m": e.position_m, "alpha": 1.0}


def test_lm71_takes_the_sense_of_larger_magnitude_of_a_line_of_both_signs():
    x = np.linspace(0.0, 30.0, 3001)
    il = np.where(x < 10.0, -0.1 * np.sin(np.pi * x / 10.0), np.sin(np.pi * (x - 10.0) / 20.0))
    e = lm71.lm71_effect(x, il)
    assert e.value > 0 and 10.0 < e.position_m < 30.0
    up = lm71._lm71_sense(x, il, lm71.LM71)[0]
    down = lm71._lm71_sense(x, -il, lm71.LM71)[0]
    assert up > down > 0 and e.value == up
    assert lm71.lm71_effect(x, -il).value == -up


def test_sw_loads_two_lengths_a_gap_apart_where_they_do_most():
    """A constant line of 1 over 60 m: each SW covers 2 a of it wholly (2 x 150 kN/m x 25 m for
    SW/2, 2 x 133 x 15 for SW/0, alpha on SW/0 only)."""
    x = np.linspace(0.0, 60.0, 601)
    il = np.ones_like(x)
    e2 = lm71.sw_effect(x, il, lm71.SW2, alpha=1.33)
    assert e2.value == pytest.approx(2 * 150e3 * 25.0, rel=1e-12) and e2.alpha == 1.0 and e2.model == "SW/2"
    assert 0.0 <= e2.position_m <= 60.0 - 57.0 + 1e-9
    e0 = lm71.sw_effect(x, -il, lm71.SW0, alpha=1.33)
    assert e0.value == pytest.approx(-1.33 * 2 * 133e3 * 15.0, rel=1e-12) and e0.alpha == 1.33
    assert e0.model == "SW/0" and 0.0 <= e0.position_m <= 60.0 - 35.3 + 1e-9  # the whole model on the line
    # a line of one loaded length's width: SW/0's best is one part on it, the other off
    x = np.linspace(0.0, 15.0, 1501)
    one = lm71.sw_effect(x, np.ones_like(x), lm71.SW0)
    assert one.value == pytest.approx(133e3 * 15.0, rel=1e-12)
    assert lm71.SEVER_WEIGHTS == {"SW/0": lm71.SW0, "SW/2": lm71.SW2}
    assert (lm71.SW0.q, lm71.SW0.a, lm71.SW0.c, lm71.SW2.q, lm71.SW2.a, lm71.SW2.c) == (
        133e3, 15.0, 5.3, 150e3, 25.0, 7.0)


def test_sw_0_with_its_gap_over_a_peak():
    """A narrow spike of area 1 at 20 m and a constant 0.01 elsewhere (0 to 60 m): SW/0 puts its
    gap nowhere near the spike: one loaded part over it."""
    x = np.linspace(0.0, 60.0, 6001)
    il = 0.01 + np.where(np.abs(x - 20.0) < 0.5, 1.0, 0.0)
    e = lm71.sw_effect(x, il, lm71.SW0)
    F = np.concatenate([[0.0], np.cumsum(0.5 * (il[1:] + il[:-1]) * np.diff(x))])

    def load(lo):
        return np.interp(lo + 15.0, x, F) - np.interp(lo, x, F)

    starts = np.linspace(-40.0, 60.0, 100001)
    brute = 133e3 * (load(starts) + load(starts + 20.3)).max()
    assert e.value == pytest.approx(brute, rel=1e-4)


@pytest.mark.parametrize("x, il, text", [
    ([0.0, 1.0], [0.0], "an influence line: expected positions ascending and one value per position"),
    ([0.0], [0.0], "an influence line: expected positions ascending and one value per position"),
    ([0.0, 0.0, 1.0], [0.0, 1.0, 0.0], "an influence line: expected positions ascending and one value per position"),
    ([[0.0, 1.0]], [[0.0, 1.0]], "an influence line: expected positions ascending and one value per position"),
    ([0.0, 1.0], [0.0, np.nan], "an influence line with non-finite values"),
])
def test_a_bad_influence_line_is_refused_in_full(x, il, text):
    assert message(lm71.lm71_effect, x, il) == text
    assert message(lm71.sw_effect, x, il, lm71.SW0) == text


def test_the_governing_effect_is_the_largest_in_magnitude_with_its_sign():
    a, b = lm71.StaticEffect("LM71", 3.0, 0.0, 1.0), lm71.StaticEffect("SW/0", -4.0, 1.0, 1.0)
    assert lm71.governing([a, b]) is b and lm71.governing(iter([a])) is a
    assert message(lm71.governing, []) == "governing of no effects"
    assert lm71.check_alpha(0.75) == 0.75 and lm71.check_alpha(1.46) == 1.46
    assert message(lm71.check_alpha, 1.47) == (
        "alpha = 1.47: expected a classification factor from 0.75 to 1.46 (EN 1991-2 6.3.2(3))")


def test_the_positive_part_of_a_line_adds_its_zero_crossings():
    """y = 2, -2, 1, 1 at x = 0, 2, 3, 7: it crosses zero at 1 and at 2 + 2/3."""
    x, y = np.array([0.0, 2.0, 3.0, 7.0]), np.array([2.0, -2.0, 1.0, 1.0])
    xp, yp = lm71._positive_part(x, y)
    np.testing.assert_allclose(xp, [0.0, 1.0, 2.0, 2.0 + 2.0 / 3.0, 3.0, 7.0], rtol=1e-15)
    np.testing.assert_array_equal(yp, [2.0, 0.0, 0.0, 0.0, 1.0, 1.0])
    np.testing.assert_allclose(lm71._cumulative(xp, yp)[-1], 1.0 + 1.0 / 6.0 + 4.0, rtol=1e-15)


def _brute_lm71(x, y, centres):
    """LM71's effect at each centre, by an integration of its own on a 1 mm grid."""
    fine = np.linspace(x[0], x[-1], round((x[-1] - x[0]) / 1e-3) + 1)  # F is constant off the line
    pos = np.maximum(np.interp(fine, x, y), 0.0)
    F = np.concatenate([[0.0], np.cumsum(0.5 * (pos[1:] + pos[:-1]) * np.diff(fine))])
    axles = np.interp(centres[:, None] + np.array([-2.4, -0.8, 0.8, 2.4]), x, y, left=0.0, right=0.0).sum(axis=1)
    inside = np.interp(centres + 3.2, fine, F) - np.interp(centres - 3.2, fine, F)
    return 250e3 * axles + 80e3 * (F[-1] - inside)


def _brute_sw(x, y, model, starts):
    fine = np.linspace(x[0], x[-1], round((x[-1] - x[0]) / 1e-3) + 1)
    on = np.interp(fine, x, y)
    F = np.concatenate([[0.0], np.cumsum(0.5 * np.diff(fine) * (on[1:] + on[:-1]))])

    def load(lo):
        return np.interp(lo + model.a, fine, F) - np.interp(lo, fine, F)

    return model.q * (load(starts) + load(starts + model.a + model.c))


@pytest.mark.parametrize("seed", range(4))
def test_the_worst_placements_are_those_of_a_scan_of_every_position(seed):
    """Lines of random sign, given on a 1 cm grid as the module asks (ending away from zero, as a
    cantilever's do): the governing effects are the largest of a scan of placements every 5 mm,
    integrated independently."""
    rng = np.random.default_rng(seed)
    knots = np.sort(np.concatenate([[0.0, 30.0], rng.uniform(0.0, 30.0, 7)]))
    x = np.linspace(0.0, 30.0, 3001)
    y = np.interp(x, knots, rng.standard_normal(len(knots)))
    centres = np.arange(-10.0, 40.0, 5e-3)
    for sign in (1.0, -1.0):
        brute = _brute_lm71(x, sign * y, centres).max()
        got = lm71._lm71_sense(x, sign * y, lm71.LM71)[0]
        assert got == pytest.approx(brute, rel=2e-4, abs=1e-3 * abs(brute))
    for model in (lm71.SW0, lm71.SW2):
        starts = np.arange(-70.0, 40.0, 5e-3)
        brute = _brute_sw(x, y, model, starts).max()
        got = lm71._sw_sense(x, y, model)[0]
        assert got == pytest.approx(brute, rel=2e-4, abs=1e-3 * abs(brute))


# -- HSLM trains as the FMUs run them ------------------------------------------------------------

def test_an_hslm_train_runs_as_point_vehicles_at_its_axles():
    from trainbridge.models.eurocode import hslm
    from trainbridge.models.vehicles.trains import train_from_vehicles

    for model in ("moving_force", "moving_mass"):
        v = hslm.hslm_vehicle("hslm_a3", model)
        if model == "moving_mass":  # P / g with g = 9.81 m/s^2 by default
            np.testing.assert_allclose(v.m_w, 180e3 / 9.81, rtol=1e-15)
        t = train_from_vehicles([v])
        assert hslm.is_point_train(t)
        points = hslm.point_train(t)
        assert points.n_vehicles == v.n_axles
        assert [p.name for p in points.vehicles[:2]] == ["HSLM-A3 axle 1", "HSLM-A3 axle 2"]
        assert points.vehicles[-1].name == f"HSLM-A3 axle {v.n_axles}"
        assert all(p.model == model and p.n_axles == 1 for p in points.vehicles)
        np.testing.assert_allclose(points.axle_offsets, t.axle_offsets, rtol=0, atol=1e-12)
        np.testing.assert_allclose([p.static_loads[0] for p in points.vehicles], 180e3, rtol=1e-12)
        np.testing.assert_allclose([p.m_w[0] for p in points.vehicles], v.m_w, rtol=1e-15)
    heavy = hslm.point_train(train_from_vehicles([hslm.hslm_vehicle("hslm_a3", "moving_mass", g=10.0)]), g=10.0)
    np.testing.assert_allclose(heavy.vehicles[0].static_loads, 180e3, rtol=1e-12)


def test_a_point_train_is_one_vehicle_of_several_point_axles():
    from trainbridge.models.eurocode import hslm
    from trainbridge.models.vehicles.external import axle_vehicle
    from trainbridge.models.vehicles.simple import moving_force, sprung_mass
    from trainbridge.models.vehicles.trains import train_from_vehicles

    two = axle_vehicle("two", "moving_force", [0.0, 3.0], [1e5, 1e5])
    assert hslm.is_point_train(train_from_vehicles([two]))
    assert not hslm.is_point_train(train_from_vehicles([two, two]))  # two vehicles
    assert not hslm.is_point_train(train_from_vehicles([moving_force(1e5)]))  # one axle
    assert not hslm.is_point_train(train_from_vehicles([axle_vehicle("e", "fmu", [0.0, 3.0], [1e5, 1e5])]))
    assert not hslm.is_point_train(train_from_vehicles([sprung_mass(1e3, 1e2, 1e6)]))
    with pytest.raises(ValueError) as err:
        hslm.point_train(train_from_vehicles([moving_force(1e5)]))
    assert str(err.value) == "point_train: expected one vehicle of point axles (moving forces or moving masses)"
