"""The lean coupling loop (orchestrator/coupling/lean.py): its compiled algebra against numpy and
LAPACK, its loop against the general engine and against the fixed point solved directly."""
from __future__ import annotations

import logging

import numpy as np
import pytest

from trainbridge.models import jit
from trainbridge.orchestrator.coupling import CouplingConfig, CouplingDivergedError, CouplingEngine, extrapolate
from trainbridge.orchestrator.coupling import lean_kernels as lk
from trainbridge.orchestrator.coupling.lean import LeanCoupling, supports

needs_numba = pytest.mark.skipif(not jit.available(), reason="numba missing: the lean loop is not used")
#: The compiled kernel and its Python source: both must compute the same algebra.
KERNELS = [pytest.param(lk.iteration, id="compiled"),
           pytest.param(getattr(lk.iteration, "py_func", lk.iteration), id="python")]


def coupled_problem(K=6, cars=3, seed=0):
    """A block-diagonal vehicle Jacobian Jv (K, 2K), a dense bridge Jacobian Jb (2K, K), of the
    sizes and scales of the train on the bridge (forces 1e5 N, motions 1e-3 m)."""
    rng = np.random.default_rng(seed)
    na = K // cars
    Jv = np.zeros((K, 2 * K))
    for c in range(cars):
        s = slice(c * na, (c + 1) * na)
        Jv[s, s] = rng.normal(size=(na, na)) * 1e6
        Jv[s, K + c * na : K + (c + 1) * na] = rng.normal(size=(na, na)) * 1e4
    Jb = rng.normal(size=(2 * K, K)) * 2e-7
    return Jv, Jb


def work(K):
    return np.zeros(1, dtype=np.int64), np.zeros(K), np.zeros((K, K)), np.zeros(K, dtype=np.int64), np.zeros(K), \
        np.zeros(2)


@pytest.mark.parametrize("kernel", KERNELS)
def test_newton_update_is_the_lapack_solution(kernel):
    K = 6
    Jv, Jb = coupled_problem(K)
    rng = np.random.default_rng(1)
    x, Ft = rng.normal(size=K) * 1e5, rng.normal(size=K) * 1e5
    state, r, M, piv, d, out = work(K)
    opts = lk.options(1e-8, None, 1e-12, 1, 10, False, False, True)
    x1 = x.copy()
    assert kernel(1, state, x1, Ft, r, Jv, Jb, M, piv, d, opts, out) == lk.NEEDS_JACOBIAN
    assert np.array_equal(x1, x)  # nothing updated before the Jacobian is there
    state[0] = lk.FRESH_JACOBIAN
    assert kernel(1, state, x1, Ft, r, Jv, Jb, M, piv, d, opts, out) == lk.UPDATED
    expected = x + np.linalg.solve(np.eye(K) - Jv @ Jb, Ft - x)
    assert np.abs(x1 - expected).max() <= 1e-12 * np.abs(expected).max()
    assert out[0] == pytest.approx(np.linalg.norm(Ft - x), rel=1e-14)
    assert state[0] == lk.FACTORISED
    # the factors are kept: a second update without reading J again gives the same correction
    x2 = x.copy()
    assert kernel(2, state, x2, Ft, r, Jv, Jb, M, piv, d, opts, out) == lk.UPDATED
    assert np.array_equal(x2, x1)


@pytest.mark.parametrize("kernel", KERNELS)
def test_piecewise_asks_for_the_jacobian_before_every_update(kernel):
    K = 4
    Jv, Jb = coupled_problem(K, cars=2)
    x, Ft = np.zeros(K), np.ones(K)
    state, r, M, piv, d, out = work(K)
    opts = lk.options(1e-8, None, 1e-12, 1, 10, False, True, True)
    state[0] = lk.FRESH_JACOBIAN
    assert kernel(1, state, x.copy(), Ft, r, Jv, Jb, M, piv, d, opts, out) == lk.UPDATED
    assert state[0] == lk.NO_JACOBIAN
    assert kernel(2, state, x.copy(), Ft, r, Jv, Jb, M, piv, d, opts, out) == lk.NEEDS_JACOBIAN


@pytest.mark.parametrize("kernel", KERNELS)
def test_convergence_codes(kernel):
    K = 3
    Jv, Jb = coupled_problem(K, cars=1)
    state, r, M, piv, d, out = work(K)
    Ft = np.array([1e5, 2e5, -1e5])
    near = Ft * (1 + 1e-9)  # residual 1e-9 of |x~|: within 1e-8, beyond 1e-10
    args = (r, Jv, Jb, M, piv, d)
    assert kernel(1, state, near.copy(), Ft, *args, lk.options(1e-8, None, 1e-12, 1, 5, False, False, True), out) \
        == lk.CONVERGED
    assert out[1] == pytest.approx(np.linalg.norm(Ft))
    assert kernel(1, state, near.copy(), Ft, *args, lk.options(1e-10, None, 1e-12, 1, 5, False, False, True), out) \
        == lk.NEEDS_JACOBIAN
    # the absolute test must hold too: |r| = 2.4e-4 N
    assert kernel(1, state, near.copy(), Ft, *args, lk.options(1e-8, 1e-4, 1e-12, 1, 5, False, False, True), out) \
        == lk.NEEDS_JACOBIAN
    # the max-norm: |r|_max = 2e-4 N, |r|_2 = 2.45e-4 N
    assert kernel(1, state, near.copy(), Ft, *args, lk.options(None, 2.1e-4, 1e-12, 1, 5, True, False, True), out) \
        == lk.CONVERGED
    assert kernel(1, state, near.copy(), Ft, *args, lk.options(None, 2.1e-4, 1e-12, 1, 5, False, False, True), out) \
        == lk.NEEDS_JACOBIAN
    assert kernel(1, state, Ft.copy(), Ft, *args, lk.options(1e-8, None, 1e-12, 2, 5, False, False, True), out) \
        == lk.NEEDS_JACOBIAN  # min_iterations 2
    assert kernel(5, state, near.copy(), Ft, *args, lk.options(1e-10, None, 1e-12, 1, 5, False, False, True), out) \
        == lk.AT_LIMIT
    x = near.copy()
    assert kernel(1, state, x, Ft, *args, lk.options(1e-10, None, 1e-12, 1, 5, False, False, False), out) \
        == lk.UPDATED
    assert np.array_equal(x, Ft)  # no acceleration: the answer is the next iterate
    bad = Ft.copy()
    bad[1] = np.nan
    assert kernel(1, state, near.copy(), bad, *args, lk.options(1e-8, None, 1e-12, 1, 5, False, False, True), out) \
        == lk.NON_FINITE
    state[0] = lk.FRESH_JACOBIAN
    singular = np.eye(K)  # Jv Jb = I: I - J = 0
    Jv1 = np.hstack([singular, np.zeros((K, K))])
    assert kernel(1, state, near.copy(), Ft, r, Jv1, np.vstack([singular, singular]), M, piv, d,
                  lk.options(1e-10, None, 1e-12, 1, 5, False, False, True), out) == lk.SINGULAR


@pytest.mark.parametrize("order", [0, 1, 2])
def test_prediction_is_the_extrapolation_bit_for_bit(order):
    rng = np.random.default_rng(order)
    K = 5
    hist, x, state = np.zeros((3, K)), np.zeros(K), np.ones(1, dtype=np.int64)
    past, n = [], 0
    for _ in range(5):
        F = rng.normal(size=K) * 1e5
        past.append(F)
        n = lk.accept_and_predict(hist, n, order, F, x, state)
        assert np.array_equal(x, extrapolate(past[-3:], order=order))
        assert state[0] == lk.NO_JACOBIAN
    assert n == 3


class Affine:
    """Two affine subsystems: y = B x + b (the bridge), x~ = V y + c (the vehicles), with their
    Jacobians; the fixed point solves (I - V B) x = V b + c."""

    def __init__(self, K=6, seed=3):
        self.Jv, self.Jb = coupled_problem(K, seed=seed)
        rng = np.random.default_rng(seed + 10)
        self.b, self.c = rng.normal(size=2 * K) * 1e-3, rng.normal(size=K) * 1e5
        self.K, self.jacobian_reads = K, 0

    def first(self, x):
        return self.Jb @ x + self.b

    def second(self, y):
        return self.Jv @ y + self.c

    def fixed_point(self):
        return np.linalg.solve(np.eye(self.K) - self.Jv @ self.Jb, self.Jv @ self.b + self.c)

    def read_jb(self, out):
        self.jacobian_reads += 1
        out[:] = self.Jb.ravel()


NEWTON = CouplingConfig(acceleration="newton", relative_tolerance=1e-10)


@needs_numba
def test_lean_newton_lands_on_the_fixed_point_in_two_iterations():
    p = Affine()
    lean = LeanCoupling(NEWTON, p.K, 1, p.read_jb, lambda: p.Jv)
    lean.start(np.zeros(p.K))
    x, it, ok = lean.step(p.first, p.second, 1, 0.0)
    exact = p.fixed_point()
    assert ok and it == 2 and p.jacobian_reads == 1
    assert np.abs(x - exact).max() <= 1e-10 * np.abs(exact).max()
    engine = CouplingEngine(NEWTON)
    engine.acceleration.jacobian_source = lambda: p.Jv @ p.Jb
    res = engine.step(p.first, p.second, np.zeros(p.K), step_index=1, time=0.0)
    assert res.iterations == it
    assert np.abs(res.x - x).max() <= 1e-12 * np.abs(exact).max()
    assert np.allclose(lean.x, 2 * x, rtol=1e-15)  # the next prediction, linear from zero


@needs_numba
def test_lean_without_acceleration_is_the_engines_fixed_point_iteration():
    p = Affine()
    p.Jv *= 0.05  # a contraction: plain Gauss-Seidel converges
    cfg = CouplingConfig(acceleration="none", relative_tolerance=1e-10, max_iterations=60)
    lean = LeanCoupling(cfg, p.K, 0)
    lean.start(np.zeros(p.K))
    x, it, ok = lean.step(p.first, p.second, 1, 0.0)
    res = CouplingEngine(cfg).step(p.first, p.second, np.zeros(p.K), step_index=1, time=0.0)
    assert ok and res.converged and it == res.iterations > 2
    assert np.array_equal(x, res.x)


@needs_numba
def test_lean_nonconvergence_fails_or_warns(caplog):
    p = Affine()
    cfg = CouplingConfig(acceleration="none", relative_tolerance=1e-10, max_iterations=3)
    lean = LeanCoupling(cfg, p.K, 0)
    lean.start(np.zeros(p.K))
    with pytest.raises(CouplingDivergedError, match="step 7 .* did not converge after 3 iteration"):
        lean.step(p.first, p.second, 7, 0.1)
    lean = LeanCoupling(CouplingConfig(acceleration="none", relative_tolerance=1e-10, max_iterations=3,
                                       on_nonconvergence="accept"), p.K, 0)
    lean.start(np.zeros(p.K))
    with caplog.at_level(logging.WARNING):
        _, it, ok = lean.step(p.first, p.second, 7, 0.1)
    assert not ok and it == 3 and "did not converge in 3 iterations" in caplog.text
    p.c[0] = np.inf
    with pytest.raises(CouplingDivergedError, match="non-finite residual"):
        LeanCoupling(NEWTON, p.K, 0, p.read_jb, lambda: p.Jv).step(p.first, p.second, 1, 0.0)


def test_supports_only_what_it_computes():
    has_numba = jit.available()
    assert supports(NEWTON, True) is has_numba
    assert not supports(NEWTON, False)  # Newton without Jacobians: the engine's fallback
    assert supports(CouplingConfig(scheme="explicit", acceleration="none", max_iterations=1), False) is has_numba
    assert not supports(CouplingConfig(acceleration="iqn-ils"), True)
    assert not supports(CouplingConfig(scheme="jacobi", acceleration="none"), True)
    assert not supports(CouplingConfig(acceleration="newton", y_absolute_tolerance=1e-9), True)


@needs_numba
@pytest.mark.integration
@pytest.mark.parametrize("method", ["iterative", "explicit"])
def test_master_lean_loop_is_the_engines(method, fmu_cache, monkeypatch):
    """The FMI master on real FMUs (paper locomotive on a beam, Newton on the FMUs' Jacobians):
    the lean loop gives the general engine's forces and iterations."""
    import functools
    from pathlib import Path

    from trainbridge.orchestrator import cosim, master
    from trainbridge.orchestrator import scenario as sc
    from trainbridge.orchestrator.cosim import run_cosimulation

    s = sc.load(Path(__file__).parent / "data" / "master" / "locomotive_beam.toml").with_solver(acceleration="newton")
    # the lean loop in Python (the compiled steps are held to it in tests/test_compiled_master.py)
    monkeypatch.setattr(cosim, "MasterOptions", functools.partial(master.MasterOptions, compiled=False))
    calls = []
    step = LeanCoupling.step
    monkeypatch.setattr(LeanCoupling, "step", lambda self, *a: calls.append(1) or step(self, *a))
    lean = run_cosimulation(s, method, fmu_dir=fmu_cache)
    assert len(calls) == len(lean.t) - 1
    monkeypatch.setattr(master, "supports", lambda *a: False)
    ref = run_cosimulation(s, method, fmu_dir=fmu_cache)
    assert len(calls) == len(lean.t) - 1  # the engine this time
    assert np.abs(lean.contact - ref.contact).max() <= 1e-12 * np.abs(ref.contact).max()
    assert np.abs(lean.responses - ref.responses).max() <= 1e-12 * np.abs(ref.responses).max()
    assert lean.coupling.as_dict()["iterations_mean"] == ref.coupling.as_dict()["iterations_mean"]
