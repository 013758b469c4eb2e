"""EN 1991-2 dynamic factors against values worked by hand from the formulas.

Sources: Phi_2, Phi_3 — EN 1991-2 §6.4.5.2(3), eqs. (6.4), (6.5); phi', phi'' — EN 1991-2
Annex C, eqs. (C.1)-(C.3). Each expected value below is the formula evaluated by hand (steps in
the comments), not by the code under test.
"""
from __future__ import annotations

import numpy as np
import pytest

from trainbridge.models.eurocode import code_factors as cf


@pytest.mark.parametrize("L, expected2, expected3", [
    (20.0, 1.157068, 1.235602),  # sqrt(20) - 0.2 = 4.272136: 1.44/4.272136 + 0.82; 2.16/4.272136 + 0.73
    (4.0, 1.62, 1.93),           # sqrt(4) - 0.2 = 1.8: 0.8 + 0.82; 1.2 + 0.73
    (3.6, 1.668373, 2.0),        # 1.44/1.697367 + 0.82; Phi_3 = 2.0026 capped at 2.00
    (2.0, 1.67, 2.0),            # both capped: 2.006 and 2.509
    (100.0, 1.0, 1.0),           # both floored: 0.967 and 0.950
])
def test_phi2_and_phi3(L, expected2, expected3):
    assert cf.phi2(L) == pytest.approx(expected2, abs=1e-6)
    assert cf.phi3(L) == pytest.approx(expected3, abs=1e-6)


@pytest.mark.parametrize("v, L, n0, expected_prime, expected_double", [
    # L = 20 m, n0 = 4 Hz: K = v / 160; exp(-4) = 0.0183156, L n0 / 80 - 1 = 0
    (50.0, 20.0, 4.0, 0.448326, 0.0102567),   # K = 0.3125: 0.3125 / (0.6875 + 0.0095367)
    (11.0, 20.0, 4.0, 0.0738237, 0.0051284),  # K = 0.06875; alpha = 11/22 = 0.5
    # L = 10 m, n0 = 12 Hz: K = v / 240; exp(-1) = 0.367879, exp(-0.25) = 0.778801, L n0 / 80 - 1 = 0.5
    (30.0, 10.0, 12.0, 0.142817, 0.400713),   # K = 0.125: 0.125 / (0.875 + 0.000244); (20.60124 + 19.47002) / 100
    (200.0, 10.0, 12.0, 1.325, 0.400713),     # K = 0.833 >= 0.76: phi' = 1.325; alpha = 1
    # either side of the branch point K = 0.76 (L = 10 m, n0 = 12 Hz, so v = 240 K)
    (180.0, 10.0, 12.0, 1.324138, 0.400713),  # K = 0.75 < 0.76: 0.75 / (0.25 + 0.31640625) = 0.75 / 0.56640625
    (187.2, 10.0, 12.0, 1.325, 0.400713),     # K = 0.78 >= 0.76: 1.325, not 0.78 / (0.22 + 0.37015056) = 1.321697
])
def test_annex_c_real_train_factors(v, L, n0, expected_prime, expected_double):
    assert cf.phi_prime(v, L, n0) == pytest.approx(expected_prime, rel=2e-5)
    assert cf.phi_double_prime(v, L, n0) == pytest.approx(expected_double, rel=2e-5)
    assert cf.real_train_factor(v, L, n0) == pytest.approx(1 + expected_prime + 0.5 * expected_double, rel=2e-5)
    assert cf.real_train_factor(v, L, n0, "standard") == pytest.approx(1 + expected_prime + expected_double, rel=2e-5)


def test_phi_double_prime_is_never_negative():
    # a long, low-frequency span: L n0 / 80 - 1 < 0 makes the bracket negative
    assert cf.phi_double_prime(50.0, 15.0, 2.0) == pytest.approx(
        max(0.0, (56 * np.exp(-2.25) + 50 * (15 * 2 / 80 - 1) * np.exp(-0.5625)) / 100))
    assert cf.phi_double_prime(50.0, 15.0, 2.0) == 0.0


@pytest.mark.parametrize("call, message", [
    (lambda: cf.phi2(-1.0), "L_phi = -1.0: expected a positive value in m"),
    (lambda: cf.phi_prime(-5.0, 10.0, 5.0), "expected a speed >= 0 m/s"),
    (lambda: cf.phi_prime(10.0, 10.0, 0.0), "n0 = 0.0: expected a positive value in Hz"),
    (lambda: cf.real_train_factor(10.0, 10.0, 5.0, "poor"), "track = 'poor'"),
])
def test_bad_arguments_are_named(call, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        call()


def test_determinant_length_of_table_6_2():
    assert cf.determinant_length([25.0]) == 25.0  # one span: the span
    assert cf.determinant_length([20.0, 20.0]) == pytest.approx(24.0)  # 1.2 x 20
    assert cf.determinant_length([30.0, 40.0, 30.0]) == pytest.approx(43.333333)  # 1.3 x 33.33 > 40
    assert cf.determinant_length([10.0, 50.0, 10.0]) == 50.0  # 1.3 x 23.3 = 30.3 < the longest span
    assert cf.determinant_length([80.0, 80.0, 430.0, 80.0, 80.0]) == 430.0  # the paper bridge: 1.5 x 150 < 430
    assert cf.determinant_length([20.0, 20.0, 20.0, 20.0]) == pytest.approx(28.0)  # four spans: 1.4 x 20
    assert cf.determinant_length([20.0] * 5) == pytest.approx(30.0)  # five spans: 1.5 x 20
    assert cf.determinant_length([20.0] * 7) == pytest.approx(30.0)  # more than five: still 1.5 x 20
    assert cf.determinant_length([10.0, 30.0, 30.0, 10.0]) == pytest.approx(30.0)  # 1.4 x 20 = 28 < 30, the longest


@pytest.mark.parametrize("call, message", [
    # every argument of every factor is named, with its unit, and its value shown
    (lambda: cf.phi3(0.0), "L_phi = 0.0: expected a positive value in m"),
    (lambda: cf.phi_prime(10.0, -2.0, 5.0), "L_phi = -2.0: expected a positive value in m"),
    (lambda: cf.phi_double_prime(10.0, float("inf"), 5.0), "L_phi = inf: expected a positive value in m"),
    (lambda: cf.phi_double_prime(10.0, 10.0, -1.0), "n0 = -1.0: expected a positive value in Hz"),
    (lambda: cf.phi_double_prime(-1.0, 10.0, 5.0), "expected a speed >= 0 m/s"),
    (lambda: cf.phi_prime(float("nan"), 10.0, 5.0), "expected a speed >= 0 m/s"),
    (lambda: cf.phi_double_prime(float("nan"), 10.0, 5.0), "expected a speed >= 0 m/s"),
    (lambda: cf.determinant_length([20.0, -5.0]), r"spans = \[20.0, -5.0\]: expected a positive value in m"),
])
def test_every_bad_argument_is_named_with_its_unit(call, message):
    with pytest.raises(ValueError, match=message):
        call()


@pytest.mark.parametrize("v", [0.0, 0.5])
def test_slow_and_standing_trains_are_valid_speeds(v):
    """v = 0 is a standing train (no enhancement at all); speeds below 1 m/s are speeds too."""
    # K = v / (2 x 10 x 5) = v / 100; phi' = K / (1 - K + K^4); alpha = v / 22
    K = v / 100.0
    assert cf.phi_prime(v, 10.0, 5.0) == pytest.approx(K / (1.0 - K + K ** 4), abs=1e-15)
    bracket = 56.0 * np.exp(-1.0) + 50.0 * (10.0 * 5.0 / 80.0 - 1.0) * np.exp(-0.25)  # 20.601 - 14.603
    assert cf.phi_double_prime(v, 10.0, 5.0) == pytest.approx(v / 22.0 / 100.0 * bracket, abs=1e-15)


def test_values_below_one_are_valid_and_the_branch_point_belongs_to_the_plateau():
    """n0 below 1 Hz is a long span's (the paper bridge: 0.52 Hz) and L_phi below 1 m a short
    element's; at K = 0.76 exactly Annex C gives phi' = 1.325 (the formula holds for K < 0.76)."""
    # L = 400 m, n0 = 0.5 Hz, v = 50 m/s: K = 50 / 400 = 0.125; 0.125 / (0.875 + 0.000244)
    assert cf.phi_prime(50.0, 400.0, 0.5) == pytest.approx(0.142817, rel=2e-5)
    assert cf.phi2(0.5) == pytest.approx(1.67)  # 1.44 / (0.7071 - 0.2) + 0.82 = 3.66, capped
    assert cf.phi_prime(76.0, 10.0, 5.0) == 1.325  # K = 76 / 100 = 0.76
