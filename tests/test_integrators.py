"""The one-step integrators against closed-form solutions of damped oscillators.

Two kinds of check, both independent of the code under test:

* order of accuracy: on a damped single-DOF oscillator under a harmonic load (closed form:
  steady state plus decaying transient) and on a two-DOF chain (closed form by its modes), the
  largest error over the run falls by 4x per halving of the step for the second-order schemes;
* exactness: each scheme assumes a shape of the acceleration over a step (constant average for
  the trapezoidal rule, linear for Wilson's theta and Newmark's linear-acceleration method), so
  a forced motion whose acceleration has exactly that shape is reproduced to round-off.
"""
from __future__ import annotations

import numpy as np
import pytest

from trainbridge.models.integrators import (
    INTEGRATORS,
    Newmark,
    WilsonTheta,
    integrate_linear,
    make_integrator,
)

# SDOF: 1 Hz, 5 % damping, harmonic load at 0.6 of the natural frequency, nonzero initial state
M1, W1, ZETA = 2.0, 2.0 * np.pi, 0.05
K1, C1 = M1 * W1**2, 2.0 * ZETA * W1 * M1
P0, OMEGA = 3.0, 0.6 * W1
D0, V0 = 0.01, -0.02
T_END = 3.0


def sdof_exact(t: np.ndarray) -> np.ndarray:
    """Displacement of ``m x'' + c x' + k x = p0 sin(Omega t)`` from ``(d0, v0)`` (m)."""
    kk = K1 - M1 * OMEGA**2
    # steady state A sin + B cos: (k - m W^2) A - c W B = p0, c W A + (k - m W^2) B = 0
    den = kk**2 + (C1 * OMEGA) ** 2
    A, B = P0 * kk / den, -P0 * C1 * OMEGA / den
    wd = W1 * np.sqrt(1.0 - ZETA**2)
    c1 = D0 - B
    c2 = (V0 - A * OMEGA + ZETA * W1 * c1) / wd
    return A * np.sin(OMEGA * t) + B * np.cos(OMEGA * t) + np.exp(-ZETA * W1 * t) * (c1 * np.cos(wd * t) + c2 * np.sin(wd * t))


def sdof_errors(scheme, steps=(60, 120, 240, 480)) -> np.ndarray:
    """Largest displacement error over ``[0, T_END]`` for each number of steps."""
    errs = []
    for n in steps:
        t, d = integrate_linear(M1, C1, K1, lambda tt: np.array([P0 * np.sin(OMEGA * tt)]), [D0], [V0], T_END / n, n, scheme)
        errs.append(np.abs(d[:, 0] - sdof_exact(t)).max())
    return np.array(errs)


def test_closed_form_satisfies_the_equation_of_motion():
    """The reference itself: residual of the ODE by finite differences, and the initial state."""
    t = np.linspace(0.0, T_END, 30001)
    x = sdof_exact(t)
    h = t[1] - t[0]
    xd = np.gradient(x, h, edge_order=2)
    xdd = np.gradient(xd, h, edge_order=2)
    res = M1 * xdd + C1 * xd + K1 * x - P0 * np.sin(OMEGA * t)
    assert np.abs(res[5:-5]).max() < 1e-5 * P0
    assert x[0] == pytest.approx(D0, abs=1e-15)
    assert xd[0] == pytest.approx(V0, abs=1e-6)


@pytest.mark.parametrize("scheme", ["newmark", "wilson", WilsonTheta(theta=2.0), Newmark(beta=1.0 / 6.0)], ids=str)
def test_second_order_on_a_damped_harmonic_oscillator(scheme):
    errs = sdof_errors(scheme)
    ratios = errs[:-1] / errs[1:]
    assert np.all((ratios > 3.6) & (ratios < 4.4)), ratios
    # and it converges to the closed form: at 480 steps per 3 s the error is small against the amplitude
    assert errs[-1] < 5e-3 * np.abs(sdof_exact(np.linspace(0, T_END, 2001))).max()


def test_wilson_error_grows_with_theta():
    """Extrapolating further (larger theta) adds period elongation: the error grows with theta."""
    e14 = sdof_errors(WilsonTheta(theta=1.4))
    e20 = sdof_errors(WilsonTheta(theta=2.0))
    assert np.all(e20 > e14)


def test_gamma_other_than_half_is_first_order():
    """Newmark with gamma != 1/2 adds numerical damping and drops to first order: the order test discriminates."""
    errs = sdof_errors(Newmark(beta=0.3025, gamma=0.6), steps=(240, 480, 960))
    ratios = errs[:-1] / errs[1:]
    assert np.all((ratios > 1.7) & (ratios < 2.3)), ratios


def mdof_exact(t, M, K, d0):
    """Free vibration of an undamped MDOF system from rest at ``d0``, by its modes (closed form)."""
    from scipy.linalg import eigh

    w2, phi = eigh(K, M)
    q0 = phi.T @ M @ d0  # mass-normalised modes
    return (phi @ (q0[:, None] * np.cos(np.sqrt(w2)[:, None] * t[None, :]))).T


@pytest.mark.parametrize("scheme", ["newmark", "wilson"])
def test_second_order_on_a_two_dof_chain(scheme):
    M = np.diag([1.0, 2.0])
    K = np.array([[300.0, -100.0], [-100.0, 100.0]])
    d0 = np.array([0.02, -0.01])
    errs = []
    for n in (200, 400, 800):
        h = 2.0 / n
        t, d = integrate_linear(M, np.zeros((2, 2)), K, lambda tt: np.zeros(2), d0, [0.0, 0.0], h, n, scheme)
        errs.append(np.abs(d - mdof_exact(t, M, K, d0)).max())
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all((ratios > 3.6) & (ratios < 4.4)), ratios


def polynomial_motion(coeffs):
    """``x(t) = sum c_i t^i`` and its derivatives (a motion prescribed by the test)."""
    p = np.polynomial.Polynomial(coeffs)
    return p, p.deriv(1), p.deriv(2)


# An MDOF system with damping; the load is whatever makes the prescribed motion exact.
MM = np.array([[2.0, 0.3], [0.3, 1.0]])
CC = np.array([[0.8, -0.2], [-0.2, 0.5]])
KK = np.array([[400.0, -150.0], [-150.0, 250.0]])


def exactness_error(scheme, coeffs_each_dof, h=0.05, n=40):
    polys = [polynomial_motion(c) for c in coeffs_each_dof]

    def load(tt):
        x = np.array([p(tt) for p, _, _ in polys])
        v = np.array([dp(tt) for _, dp, _ in polys])
        a = np.array([ddp(tt) for _, _, ddp in polys])
        return MM @ a + CC @ v + KK @ x

    d0 = [p(0.0) for p, _, _ in polys]
    v0 = [dp(0.0) for _, dp, _ in polys]
    if scheme is None:  # the default scheme
        t, d = integrate_linear(MM, CC, KK, load, d0, v0, h, n)
    else:
        t, d = integrate_linear(MM, CC, KK, load, d0, v0, h, n, scheme)
    exact = np.array([[p(tt) for p, _, _ in polys] for tt in t])
    return np.abs(d - exact).max() / np.abs(exact).max()


CUBIC = [[0.01, -0.02, 0.3, -0.4], [-0.02, 0.05, -0.1, 0.25]]
QUADRATIC = [[0.01, -0.02, 0.3], [-0.02, 0.05, -0.1]]


@pytest.mark.parametrize("scheme", [WilsonTheta(), WilsonTheta(theta=1.8), Newmark(beta=1.0 / 6.0)], ids=str)
def test_linear_acceleration_schemes_are_exact_for_cubic_motion(scheme):
    assert exactness_error(scheme, CUBIC) < 1e-11


def test_average_acceleration_is_exact_for_quadratic_motion_only():
    """The trapezoidal rule (also the default scheme) assumes a constant acceleration over a step."""
    assert exactness_error("newmark", QUADRATIC) < 1e-12
    assert exactness_error(None, QUADRATIC) < 1e-12
    assert exactness_error("newmark", CUBIC) > 1e-6  # a linear acceleration is not a constant one


def test_wilson_steps_match_the_linear_acceleration_formulas():
    """One Wilson step by hand on an SDOF: extrapolate to t + theta h, solve, interpolate back."""
    m, c, k, th, h = 1.5, 0.4, 90.0, 1.4, 0.02
    d, v = 0.01, 0.3
    a = (0.0 - c * v - k * d) / m  # free vibration
    tt = th * h
    # linear acceleration over tt: d(tt) = d + tt v + tt^2 (2 a + a_tt) / 6, v(tt) = v + tt (a + a_tt) / 2
    lhs = m + c * tt / 2 + k * tt**2 / 6
    a_tt = (-c * (v + tt * a / 2) - k * (d + tt * v + tt**2 * a / 3)) / lhs
    a1 = a + (a_tt - a) / th
    v1 = v + h * (a + a1) / 2
    d1 = d + h * v + h**2 * (2 * a + a1) / 6
    _, out = integrate_linear(m, c, k, lambda t_: np.array([0.0]), [d], [v], h, 1, WilsonTheta(theta=th))
    assert out[1, 0] == pytest.approx(d1, rel=1e-12)
    s = WilsonTheta(theta=th)
    ca, cv = s.coefficients(h)
    hv, ha = s.history(np.array([d]), np.array([v]), np.array([a]), h)
    d_tt = d + tt * v + tt**2 * (2 * a + a_tt) / 6
    assert ca * d_tt + ha[0] == pytest.approx(a_tt, rel=1e-10)
    assert cv * d_tt + hv[0] == pytest.approx(v + tt * (a + a_tt) / 2, rel=1e-10)
    assert s.finish(d, v, a, d_tt, 0.0, a_tt, h) == pytest.approx((d1, v1, a1), rel=1e-12)


def test_newmark_history_and_finish():
    """Newmark's relations a1 = ca d1 + ha, v1 = cv d1 + hv against the textbook update."""
    beta, gamma, h = 0.3, 0.55, 0.01
    s = Newmark(beta=beta, gamma=gamma)
    d, v, a, d1 = 0.02, -0.4, 3.0, 0.0171
    ca, cv = s.coefficients(h)
    hv, ha = s.history(d, v, a, h)
    a1 = (d1 - d - h * v - h * h * (0.5 - beta) * a) / (beta * h * h)
    assert ca * d1 + ha == pytest.approx(a1, rel=1e-12)
    assert cv * d1 + hv == pytest.approx(v + h * ((1 - gamma) * a + gamma * a1), rel=1e-12)
    assert s.tau == 1.0
    assert s.finish(d, v, a, d1, 1.0, 2.0, h) == (d1, 1.0, 2.0)


def test_registry_and_validation():
    assert set(INTEGRATORS) == {"newmark", "wilson"}
    assert make_integrator("newmark") == Newmark()
    assert make_integrator("wilson", theta=1.5) == WilsonTheta(theta=1.5)
    assert make_integrator(WilsonTheta, theta=1.6).theta == 1.6
    inst = Newmark(beta=1 / 6)
    assert make_integrator(inst) is inst
    assert WilsonTheta().tau == 1.4 and WilsonTheta(theta=1.37).tau == 1.37
    assert Newmark().name == "newmark" and WilsonTheta().name == "wilson"
    with pytest.raises(ValueError, match="unknown integrator 'rk4'"):
        make_integrator("rk4")
    with pytest.raises(ValueError, match="theta must be >= 1.37"):
        WilsonTheta(theta=1.2)
    with pytest.raises(ValueError):
        WilsonTheta(theta=float("nan"))
