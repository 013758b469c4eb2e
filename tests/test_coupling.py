"""Tests of the partitioned coupling engine against in-process linear mock subsystems.

``first(x) = A x + a`` and ``second(y) = B y + b``: the coupled fixed point
``x* = B (A x* + a) + b`` is known in closed form, and the iteration matrix
``M = B A`` (Gauss-Seidel) or ``J = [[0, B], [A, 0]]`` (Jacobi) gives the
error of a converged step exactly in terms of its residual, so the accuracy
checks are scaled by the tolerance instead of using a fixed threshold.
"""

from __future__ import annotations

import logging
import pickle

import numpy as np
import pytest

from trainbridge.orchestrator.coupling import (
    ACCELERATIONS,
    IQNILS,
    IQNIMVJ,
    SCHEMES,
    AbsoluteConvergence,
    AllOf,
    ConstantRelaxation,
    CouplingConfig,
    CouplingDivergedError,
    CouplingEngine,
    GaussSeidelScheme,
    IterationData,
    MinIterations,
    RelativeConvergence,
    extrapolate,
)

IMPLICIT_SCHEMES = ["gauss-seidel", "jacobi"]


# --------------------------------------------------------------------------- mocks


class LinearSubsystem:
    """``u -> K u + k``; returns the same internal buffer on every call (like an
    FMU wrapper with preallocated outputs) and counts its calls."""

    def __init__(self, K: np.ndarray, k: np.ndarray) -> None:
        self.K = K
        self.k = k
        self.calls = 0
        self._out = np.empty(K.shape[0])

    def __call__(self, u: np.ndarray) -> np.ndarray:
        self.calls += 1
        np.add(self.K @ u, self.k, out=self._out)
        return self._out


class LinearProblem:
    """Two linear subsystems with a prescribed spectrum of ``M = B A``.

    Forces are of order ``force_scale`` and kinematics of order
    ``1 / force_scale`` times the force, to mimic N and m.
    """

    def __init__(self, eigenvalues, n_y: int, rng: np.random.Generator,
                 force_scale: float = 1e5, compliance: float = 1e-8) -> None:
        eigenvalues = np.asarray(eigenvalues, dtype=float)
        n = eigenvalues.size
        basis = np.linalg.qr(rng.standard_normal((n, n)))[0] + 0.3 * rng.standard_normal((n, n))
        M = basis @ np.diag(eigenvalues) @ np.linalg.inv(basis)
        self.A = compliance * rng.standard_normal((n_y, n))
        self.B = M @ np.linalg.pinv(self.A)
        self.a = 1e-3 * rng.standard_normal(n_y)
        self.b = force_scale * (1.0 + rng.random(n))
        self.n_x, self.n_y = n, n_y

    @property
    def M(self) -> np.ndarray:
        return self.B @ self.A

    def subsystems(self) -> tuple[LinearSubsystem, LinearSubsystem]:
        return LinearSubsystem(self.A, self.a), LinearSubsystem(self.B, self.b)

    def fixed_point(self) -> tuple[np.ndarray, np.ndarray]:
        x = np.linalg.solve(np.eye(self.n_x) - self.M, self.B @ self.a + self.b)
        return x, self.A @ x + self.a

    def error_bound(self, scheme: str, result, tol: float) -> float:
        """Largest ``||x - x*||`` compatible with a relative tolerance ``tol``.

        Gauss-Seidel: ``x~ - x* = M (M - I)^-1 r``; Jacobi:
        ``x~ - x* = [J (J - I)^-1 r]_x`` with ``r`` the residual of ``[x; y]``.
        """
        if scheme == "gauss-seidel":
            K = self.M @ np.linalg.inv(self.M - np.eye(self.n_x))
            r_bound = tol * np.linalg.norm(result.x)
        else:
            n = self.n_x + self.n_y
            J = np.zeros((n, n))
            J[: self.n_x, self.n_x:] = self.B
            J[self.n_x:, : self.n_x] = self.A
            K = (J @ np.linalg.inv(J - np.eye(n)))[: self.n_x]
            r_bound = tol * np.hypot(np.linalg.norm(result.x), np.linalg.norm(result.y))
        return 1.001 * np.linalg.norm(K, 2) * r_bound


def run_step(problem: LinearProblem, config: CouplingConfig, x0=None, engine=None, **kw):
    first, second = problem.subsystems()
    engine = CouplingEngine(config) if engine is None else engine
    x0 = np.zeros(problem.n_x) if x0 is None else x0
    return engine.step(first, second, x0, step_index=kw.pop("step_index", 0),
                       time=kw.pop("time", 0.0), **kw)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240611)


@pytest.fixture
def contracting(rng) -> LinearProblem:
    """Spectral radius of B A is 0.6 (plain iteration converges)."""
    return LinearProblem(np.r_[0.6, -0.6, rng.uniform(-0.5, 0.5, 4)], n_y=9, rng=rng)


@pytest.fixture
def strongly_coupled(rng) -> LinearProblem:
    """Added-mass-like: one eigenvalue -3 (plain Gauss-Seidel diverges)."""
    return LinearProblem(np.r_[-3.0, rng.uniform(-0.4, 0.4, 5)], n_y=9, rng=rng)


def jacobi_scale(problem: LinearProblem) -> np.ndarray:
    """Per-component scale of [x; y]: forces ~1e5 N, kinematics ~1e-3 m."""
    return np.r_[np.full(problem.n_x, 1e5), np.full(problem.n_y, 1e-3)]


# --------------------------------------------------------------------------- convergence of every combination


def engine_with_jacobian(problem: LinearProblem, config: CouplingConfig) -> CouplingEngine:
    """An engine whose Newton acceleration (if any) sees the problem's exact ``d x~ / d x = B A``."""
    engine = CouplingEngine(config)
    if config.acceleration_name == "newton":
        engine.acceleration.jacobian_source = lambda: problem.M
    return engine


@pytest.mark.parametrize("acceleration", list(ACCELERATIONS))
@pytest.mark.parametrize("scheme", IMPLICIT_SCHEMES)
def test_every_scheme_and_acceleration_reaches_the_fixed_point(contracting, scheme, acceleration):
    tol = 1e-9
    if acceleration == "newton" and scheme == "jacobi":
        with pytest.raises(ValueError, match="needs scheme 'gauss-seidel'"):
            CouplingConfig(scheme=scheme, acceleration=acceleration)
        return
    config = CouplingConfig(scheme=scheme, acceleration=acceleration,
                            relative_tolerance=tol, max_iterations=400)
    result = run_step(contracting, config, engine=engine_with_jacobian(contracting, config))
    x_star, _ = contracting.fixed_point()
    assert result.converged
    assert 1 <= result.iterations < 400
    assert np.linalg.norm(result.x - x_star) <= contracting.error_bound(scheme, result, tol)
    assert result.residual_norm <= tol * np.linalg.norm(result.x) * 1.0000001


@pytest.mark.parametrize("acceleration", list(ACCELERATIONS))
def test_explicit_is_one_gauss_seidel_pass(contracting, acceleration):
    x0 = np.full(contracting.n_x, 1e5)
    result = run_step(contracting, CouplingConfig(scheme="explicit", acceleration=acceleration),
                      x0=x0)
    y = contracting.A @ x0 + contracting.a
    assert result.converged and result.iterations == 1
    np.testing.assert_allclose(result.y, y, rtol=1e-12)
    np.testing.assert_allclose(result.x, contracting.B @ y + contracting.b, rtol=1e-12)
    assert result.residual_norm == pytest.approx(np.linalg.norm(result.x - x0), rel=1e-12)


@pytest.mark.parametrize("case", ["contracting", "strongly_coupled"])
def test_newton_with_the_exact_jacobian_lands_on_the_fixed_point_and_confirms_it(case, request):
    """Affine subsystems: one Newton step is exact, the second evaluation only confirms it (even
    where plain Gauss-Seidel diverges)."""
    problem = request.getfixturevalue(case)
    config = CouplingConfig(acceleration="newton", relative_tolerance=1e-10)
    result = run_step(problem, config, engine=engine_with_jacobian(problem, config))
    x_star, _ = problem.fixed_point()
    assert result.converged and result.iterations == 2
    np.testing.assert_allclose(result.x, x_star, rtol=1e-9)


def test_newton_with_an_inexact_jacobian_still_converges_as_a_chord_method(strongly_coupled):
    problem = strongly_coupled
    config = CouplingConfig(acceleration="newton", relative_tolerance=1e-10, max_iterations=60)
    engine = CouplingEngine(config)
    engine.acceleration.jacobian_source = lambda: 0.9 * problem.M  # 10 % off
    result = run_step(problem, config, engine=engine)
    assert result.converged and 3 <= result.iterations < 60
    np.testing.assert_allclose(result.x, problem.fixed_point()[0], rtol=1e-8)


def test_newton_without_a_jacobian_or_with_a_bad_one_says_so(contracting):
    config = CouplingConfig(acceleration="newton")
    with pytest.raises(ValueError, match="needs the interface Jacobian"):
        run_step(contracting, config)
    engine = CouplingEngine(config)
    engine.acceleration.jacobian_source = lambda: np.zeros((2, 2))
    with pytest.raises(ValueError, match=r"finite \(6, 6\) array"):
        run_step(contracting, config, engine=engine)


def test_results_are_copies_not_the_subsystems_buffers(contracting):
    first, second = contracting.subsystems()
    result = CouplingEngine().step(first, second, np.zeros(contracting.n_x),
                                   step_index=0, time=0.0)
    assert not np.shares_memory(result.x, second._out)
    assert not np.shares_memory(result.y, first._out)
    assert first.calls == second.calls == result.iterations


# --------------------------------------------------------------------------- strong coupling


def test_plain_gauss_seidel_diverges_when_strongly_coupled(strongly_coupled):
    assert np.min(np.linalg.eigvals(strongly_coupled.M).real) == pytest.approx(-3.0)
    config = CouplingConfig(acceleration="none", max_iterations=30, on_nonconvergence="accept")
    result = run_step(strongly_coupled, config, x0=strongly_coupled.fixed_point()[0] * 0.99)
    assert not result.converged
    initial = np.linalg.norm(strongly_coupled.fixed_point()[0]) * 0.01
    assert result.residual_norm > 1e6 * initial  # grows like 3^k


@pytest.mark.parametrize("acceleration", ["aitken", "iqn-ils", "iqn-imvj"])
def test_aitken_and_iqn_ils_converge_when_strongly_coupled(strongly_coupled, acceleration):
    tol = 1e-9
    config = CouplingConfig(acceleration=acceleration, relative_tolerance=tol, max_iterations=100)
    result = run_step(strongly_coupled, config)
    x_star, _ = strongly_coupled.fixed_point()
    assert result.converged
    assert np.linalg.norm(result.x - x_star) <= strongly_coupled.error_bound(
        "gauss-seidel", result, tol)


def test_aitken_factor_is_clipped_and_bounded_below(rng):
    slow = LinearProblem([0.9], n_y=2, rng=rng)  # optimum omega = 1 / (1 - 0.9) = 10
    clipped = CouplingEngine(CouplingConfig(acceleration="aitken", max_iterations=300))
    assert run_step(slow, clipped.config, engine=clipped).converged
    assert clipped.acceleration.omega == 1.0
    free = CouplingConfig(acceleration="aitken", acceleration_options={"max_omega": 20.0})
    assert run_step(slow, free).iterations <= 4  # secant step is exact in 1-D

    unstable = LinearProblem([2.0], n_y=2, rng=rng)  # needs omega = -1
    signed = CouplingConfig(acceleration="aitken", acceleration_options={"min_omega": None})
    result = run_step(unstable, signed)
    assert result.converged
    np.testing.assert_allclose(result.x, unstable.fixed_point()[0], rtol=1e-7)
    positive = CouplingConfig(acceleration="aitken", max_iterations=40)
    with pytest.raises(CouplingDivergedError):
        run_step(unstable, positive)


@pytest.mark.parametrize("n", [2, 3, 6, 12])
@pytest.mark.parametrize("coupling", ["contracting", "strong"])
def test_iqn_ils_converges_in_about_n_plus_2_iterations(rng, n, coupling):
    spread = rng.uniform(-0.8, 0.8, n) if coupling == "contracting" else \
        np.r_[-3.0, rng.uniform(-0.5, 0.5, n - 1)]
    problem = LinearProblem(spread, n_y=n + 3, rng=rng)
    exact = run_step(problem, CouplingConfig(
        acceleration="iqn-ils", acceleration_options={"filter_tolerance": 1e-12},
        relative_tolerance=1e-10))
    default = run_step(problem, CouplingConfig(acceleration="iqn-ils", relative_tolerance=1e-10))
    assert exact.converged and exact.iterations <= n + 2
    assert default.converged and default.iterations <= n + 4


def test_iqn_ils_never_keeps_more_columns_than_the_interface_size(rng):
    problem = LinearProblem(np.r_[-3.0, 0.2, -0.1], n_y=5, rng=rng)
    engine = CouplingEngine(CouplingConfig(acceleration="iqn-ils", acceleration_options={"reuse": 8},
                                           relative_tolerance=1e-13))
    for k in range(6):
        run_step(problem, engine.config, engine=engine, step_index=k)
        assert engine.acceleration.n_columns <= problem.n_x
        assert engine.acceleration.columns_used <= problem.n_x


def slowly_changing_problems(rng, n: int, steps: int):
    base = LinearProblem(np.r_[-3.0, rng.uniform(-0.5, 0.5, n - 1)], n_y=n + 3, rng=rng)
    drift = rng.standard_normal((n, n)) / np.sqrt(n)
    for k in range(steps):
        p = LinearProblem.__new__(LinearProblem)
        p.n_x, p.n_y = base.n_x, base.n_y
        p.A, p.a = base.A, base.a * (1.0 + 0.01 * k)
        p.B = (base.M + 2e-3 * k * drift) @ np.linalg.pinv(base.A)
        p.b = base.b * (1.0 + 0.01 * k)
        yield p


@pytest.mark.parametrize("force_initial_relaxation", [True, False])
def test_iqn_ils_reuse_reduces_iterations_on_slowly_changing_problems(force_initial_relaxation):
    totals = {}
    for reuse in (0, 3):
        engine = CouplingEngine(CouplingConfig(
            acceleration="iqn-ils", relative_tolerance=1e-10,
            acceleration_options={"reuse": reuse,
                                  "force_initial_relaxation": force_initial_relaxation}))
        history, total = [], 0
        for k, problem in enumerate(slowly_changing_problems(np.random.default_rng(7), 24, 20)):
            x0 = extrapolate(history, order=1) if history else np.zeros(problem.n_x)
            result = run_step(problem, engine.config, x0=x0, engine=engine,
                              step_index=k, time=0.01 * k)
            x_star, _ = problem.fixed_point()
            assert result.converged
            assert np.linalg.norm(result.x - x_star) <= problem.error_bound(
                "gauss-seidel", result, 1e-10)
            history.append(result.x)
            total += result.iterations
        totals[reuse] = total
    assert totals[3] < 0.8 * totals[0]


@pytest.mark.parametrize("coupling", ["contracting", "strong"])
def test_iqn_imvj_reaches_the_fixed_point_over_several_steps(rng, coupling):
    """The Jacobian carried from step to step keeps converging to the fixed point."""
    spread = rng.uniform(-0.8, 0.8, 6) if coupling == "contracting" else \
        np.r_[-3.0, rng.uniform(-0.5, 0.5, 5)]
    problem = LinearProblem(spread, n_y=9, rng=rng)
    tol = 1e-10
    engine = CouplingEngine(CouplingConfig(acceleration="iqn-imvj", relative_tolerance=tol))
    x_star, _ = problem.fixed_point()
    iterations = []
    for k in range(6):
        x0 = x_star * (1.0 + 0.05 * rng.standard_normal(problem.n_x))
        result = run_step(problem, engine.config, x0=x0, engine=engine, step_index=k)
        assert result.converged
        assert np.linalg.norm(result.x - x_star) <= problem.error_bound("gauss-seidel", result, tol)
        iterations.append(result.iterations)
    assert iterations[-1] <= 3  # the learned Jacobian is (nearly) the exact one
    assert engine.acceleration.columns_used <= problem.n_x


def test_iqn_imvj_learns_the_jacobian_of_a_fixed_linear_problem(rng):
    problem = LinearProblem(np.r_[-3.0, rng.uniform(-0.5, 0.5, 3)], n_y=6, rng=rng)
    engine = CouplingEngine(CouplingConfig(acceleration="iqn-imvj", relative_tolerance=1e-12,
                                           acceleration_options={"reuse": 0}))
    x_star, _ = problem.fixed_point()
    for k in range(8):
        run_step(problem, engine.config, x0=x_star + rng.standard_normal(problem.n_x) * 1e3,
                 engine=engine, step_index=k)
    M = problem.M  # x~ = M x + const, so dx~ = M (M - I)^-1 dr
    exact = M @ np.linalg.inv(M - np.eye(problem.n_x))
    np.testing.assert_allclose(engine.acceleration.jacobian, exact, atol=1e-6 * np.abs(exact).max())


def test_iqn_imvj_needs_about_two_iterations_on_slowly_varying_problems(rng):
    """A train moving a few cm per step: each step's affine map changes a little, the
    fixed point moves smoothly and the master predicts it by linear extrapolation."""
    n, steps = 16, 200
    A0 = rng.standard_normal((n, n)) * 1e-4
    A1 = rng.standard_normal((n, n)) * 1e-4
    b0, b1 = rng.uniform(0.5, 1.5, n) * 1e5, rng.standard_normal(n) * 1e4
    totals = {}
    for acceleration in ("none", "iqn-imvj"):
        engine = CouplingEngine(CouplingConfig(acceleration=acceleration, relative_tolerance=1e-8,
                                               absolute_tolerance=1e-6))
        history, its = [], []
        for k in range(steps):
            s = 0.01 * k  # the slow parameter (e.g. position, m)
            Ak, bk = A0 + A1 * np.sin(s), b0 + b1 * np.sin(1.3 * s)
            x_star = np.linalg.solve(np.eye(n) - Ak, bk)
            x0 = extrapolate(history[-3:], order=1) if history else bk
            result = engine.step(lambda x: x.copy(), lambda y, Ak=Ak, bk=bk: Ak @ y + bk, x0,
                                 step_index=k, time=0.0)
            assert result.converged
            assert np.abs(result.x - x_star).max() <= 1e-6
            history.append(result.x)
            its.append(result.iterations)
        totals[acceleration] = np.mean(its[10:])
    assert totals["none"] >= 3.0
    assert totals["iqn-imvj"] <= 2.2


def test_iqn_imvj_restart_and_failure_return_to_the_initial_jacobian(strongly_coupled):
    engine = CouplingEngine(CouplingConfig(acceleration="iqn-imvj", relative_tolerance=1e-10,
                                           acceleration_options={"restart": "reset",
                                                                 "restart_interval": 2,
                                                                 "initial_omega": 0.25}))
    initial = 0.75 * np.eye(strongly_coupled.n_x)
    run_step(strongly_coupled, engine.config, engine=engine)
    assert not np.allclose(engine.acceleration.jacobian, initial)
    run_step(strongly_coupled, engine.config, engine=engine)
    np.testing.assert_array_equal(engine.acceleration.jacobian, initial)  # reset after 2 steps
    failing = CouplingEngine(CouplingConfig(acceleration="iqn-imvj", max_iterations=2,
                                            relative_tolerance=1e-14, on_nonconvergence="accept"))
    run_step(strongly_coupled, failing.config, engine=failing)
    np.testing.assert_array_equal(failing.acceleration.jacobian, 0.5 * np.eye(strongly_coupled.n_x))
    assert failing.acceleration.n_columns == 0
    failing.reset()
    assert failing.acceleration.jacobian is None


@pytest.mark.parametrize("options, message", [
    ({"initial_omega": 0.0}, "'initial_omega' must be a finite number > 0"),
    ({"reuse": -1}, "'reuse' must be an integer >= 0"),
    ({"restart": "slide"}, "'restart' must be one of 'none', 'reset'"),
    ({"restart_interval": 0}, "'restart_interval' must be an integer >= 1"),
    ({"filter_tolerance": 1.0}, "'filter_tolerance' must be in [0, 1)"),
    ({"max_columns": 0}, "'max_columns' must be an integer >= 1"),
    ({"reset_on_failure": 1}, "'reset_on_failure' must be True or False"),
    ({"omega": 0.5}, "unknown key(s) 'omega' for acceleration 'iqn-imvj'"),
])
def test_iqn_imvj_options_are_validated(options, message):
    with pytest.raises(ValueError) as info:
        CouplingConfig(acceleration="iqn-imvj", acceleration_options=options)
    assert message in str(info.value)
    assert ACCELERATIONS["iqn-imvj"] is IQNIMVJ


# --------------------------------------------------------------------------- Jacobi


@pytest.mark.parametrize("acceleration", ["none", "constant", "iqn-ils", "iqn-imvj"])
def test_jacobi_and_gauss_seidel_reach_the_same_fixed_point(contracting, acceleration):
    tol = 1e-10
    options = {"scale": jacobi_scale(contracting)} if acceleration != "none" else {}
    jacobi = run_step(contracting, CouplingConfig(
        scheme="jacobi", acceleration=acceleration, acceleration_options=options,
        relative_tolerance=tol, max_iterations=400))
    gs = run_step(contracting, CouplingConfig(acceleration=acceleration, relative_tolerance=tol,
                                              max_iterations=400))
    x_star, y_star = contracting.fixed_point()
    assert jacobi.converged and gs.converged
    np.testing.assert_allclose(jacobi.x, gs.x, rtol=1e-7)
    np.testing.assert_allclose(jacobi.y, y_star, rtol=1e-6, atol=1e-7 * np.abs(y_star).max())


def test_jacobi_does_not_stop_on_the_force_residual_alone(contracting):
    # From y_0 = first(x_0) and no acceleration, the second iteration has
    # x~ == x exactly while y is still wrong: the y test must keep it going.
    result = run_step(contracting, CouplingConfig(scheme="jacobi", acceleration="none",
                                                  relative_tolerance=1e-9, max_iterations=400))
    assert result.iterations > 2
    np.testing.assert_allclose(result.x, contracting.fixed_point()[0], rtol=1e-7)


def test_jacobi_iqn_ils_with_scaling_on_strong_coupling(strongly_coupled):
    config = CouplingConfig(scheme="jacobi", acceleration="iqn-ils", relative_tolerance=1e-10,
                            acceleration_options={"scale": jacobi_scale(strongly_coupled)})
    x_star, y_star = strongly_coupled.fixed_point()
    result = run_step(strongly_coupled, config, y0=np.zeros(strongly_coupled.n_y))
    assert result.converged
    np.testing.assert_allclose(result.x, x_star, rtol=1e-7)


def test_jacobi_needs_no_extra_call_without_y0(contracting):
    first, second = contracting.subsystems()
    result = CouplingEngine(CouplingConfig(scheme="jacobi")).step(
        first, second, np.zeros(contracting.n_x), step_index=0, time=0.0)
    assert first.calls == second.calls == result.iterations


# --------------------------------------------------------------------------- failure policies


def test_fail_policy_raises_with_step_time_and_residual(strongly_coupled):
    config = CouplingConfig(acceleration="none", max_iterations=5)
    with pytest.raises(CouplingDivergedError,
                       match=r"step 7 \(time 0\.35 s\) did not converge after 5 .*residual \d") \
            as info:
        run_step(strongly_coupled, config, step_index=7, time=0.35)
    assert info.value.step == 7 and info.value.time == 0.35
    assert info.value.iterations == 5 and info.value.residual > 0
    clone = pickle.loads(pickle.dumps(info.value))
    assert str(clone) == str(info.value)


def test_accept_policy_returns_unconverged_and_warns(strongly_coupled, caplog):
    config = CouplingConfig(acceleration="none", max_iterations=5, on_nonconvergence="accept")
    with caplog.at_level(logging.WARNING, logger="trainbridge.orchestrator.coupling"):
        result = run_step(strongly_coupled, config, step_index=3, time=0.1)
    assert not result.converged and result.iterations == 5
    assert "step 3" in caplog.text and "did not converge" in caplog.text


@pytest.mark.parametrize("policy", ["fail", "accept"])
@pytest.mark.parametrize("scheme", list(SCHEMES))
def test_non_finite_residual_raises_immediately(contracting, policy, scheme):
    first, second = contracting.subsystems()
    calls = []

    def broken_second(y):
        calls.append(1)
        out = second(y).copy()
        if len(calls) == 2 or scheme == "explicit":
            out[1] = np.nan
        return out

    engine = CouplingEngine(CouplingConfig(scheme=scheme, on_nonconvergence=policy))
    with pytest.raises(CouplingDivergedError, match=r"step 4 \(time 2 s\).*non-finite"):
        engine.step(first, broken_second, np.zeros(contracting.n_x), step_index=4, time=2.0)
    assert len(calls) == (1 if scheme == "explicit" else 2)


def test_wrongly_shaped_subsystem_output_is_a_value_error(contracting):
    first, _ = contracting.subsystems()
    with pytest.raises(ValueError, match=r"subsystem 'second' returned shape \(2,\)"):
        CouplingEngine().step(first, lambda y: np.ones(2), np.zeros(contracting.n_x),
                              step_index=0, time=0.0)


def test_non_finite_predictor_is_a_value_error(contracting):
    first, second = contracting.subsystems()
    with pytest.raises(ValueError, match="x0"):
        CouplingEngine().step(first, second, np.full(contracting.n_x, np.inf),
                              step_index=0, time=0.0)


# --------------------------------------------------------------------------- configuration


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"acceleration": "constant", "acceleration_options": {"omega": 0}},
         r"'omega' must be a finite number > 0; got 0"),
        ({"acceleration": "constant", "acceleration_options": {"omega": -0.5}}, r"omega.*-0\.5"),
        ({"acceleration": "aitken", "acceleration_options": {"initial_omega": 0.0}},
         r"'initial_omega'.*got 0\.0"),
        ({"acceleration": "aitken", "acceleration_options": {"max_omega": 0.2}},
         r"'initial_omega' = 0\.5 exceeds 'max_omega' = 0\.2"),
        ({"acceleration": "aitken", "acceleration_options": {"min_omega": 0.6}},
         r"'min_omega' = 0\.6 exceeds 'initial_omega' = 0\.5"),
        ({"acceleration_options": {"reuse": -1}}, r"'reuse' must be an integer >= 0; got -1"),
        ({"acceleration_options": {"filter_tolerance": 1.5}}, r"'filter_tolerance'.*1\.5"),
        ({"acceleration_options": {"scale": [1.0, -2.0]}}, r"'scale'"),
        ({"acceleration_options": {"omgea": 0.3}}, r"unknown key\(s\) 'omgea'.*initial_omega"),
        ({"scheme": "seidel"}, r"'scheme' = 'seidel' is unknown; expected one of 'gauss-seidel'"),
        ({"acceleration": "anderson"}, r"'acceleration' = 'anderson' is unknown"),
        ({"max_iterations": 0}, r"'max_iterations' must be an integer >= 1; got 0"),
        ({"min_iterations": 4, "max_iterations": 3}, r"'max_iterations' = 3 is below"),
        ({"relative_tolerance": -1e-6}, r"'relative_tolerance'.*-1e-06"),
        ({"absolute_tolerance": float("nan")}, r"'absolute_tolerance'.*nan"),
        ({"relative_tolerance": None}, r"all None; expected at least one tolerance"),
        ({"norm": "inf"}, r"'norm' must be one of '2', 'max'; got 'inf'"),
        ({"on_nonconvergence": "ignore"},
         r"'on_nonconvergence' must be one of 'fail', 'accept'; got 'ignore'"),
    ],
)
def test_config_validation_names_key_and_value(kwargs, message):
    with pytest.raises(ValueError, match=message):
        CouplingConfig(**kwargs)


def test_explicit_scheme_needs_no_tolerance():
    assert CouplingConfig(scheme="explicit", relative_tolerance=None).scheme == "explicit"


def test_from_mapping_rejects_unknown_keys():
    config = CouplingConfig.from_mapping({"scheme": "jacobi", "max_iterations": 12})
    assert config.max_iterations == 12
    with pytest.raises(ValueError, match=r"unknown coupling option\(s\) 'tolerance'"):
        CouplingConfig.from_mapping({"tolerance": 1e-6})


def test_scale_of_wrong_length_is_reported_at_the_first_update(contracting):
    config = CouplingConfig(scheme="jacobi", acceleration_options={"scale": np.ones(3)})
    with pytest.raises(ValueError, match=r"'scale' has length 3 .* length 15"):
        run_step(contracting, config)


def test_registries_accept_a_class(contracting):
    class HeavyRelaxation(ConstantRelaxation):
        def __init__(self, *, scale=None):
            super().__init__(omega=0.3, scale=scale)
    config = CouplingConfig(scheme=GaussSeidelScheme, acceleration=HeavyRelaxation,
                            relative_tolerance=1e-9, max_iterations=500)
    result = run_step(contracting, config)
    assert result.converged
    np.testing.assert_allclose(result.x, contracting.fixed_point()[0], rtol=1e-7)
    with pytest.raises(ValueError, match=r"'acceleration' = <class 'int'> is unknown"):
        CouplingConfig(acceleration=int)


@pytest.mark.parametrize("name", sorted(SCHEMES))
def test_config_iterates_and_names_from_a_registered_scheme(name):
    by_name = CouplingConfig(scheme=name, acceleration="none")
    by_class = CouplingConfig(scheme=SCHEMES[name], acceleration=ACCELERATIONS["none"])
    expected = name != "explicit"
    assert SCHEMES[name].implicit is expected
    for config in (by_name, by_class):
        assert config.iterates is expected
        assert config.scheme_name == name
        assert config.acceleration_name == "none"


@pytest.mark.parametrize("name", sorted(ACCELERATIONS))
def test_config_acceleration_name_is_the_registry_key(name):
    assert CouplingConfig(acceleration=name).acceleration_name == name
    assert CouplingConfig(acceleration=ACCELERATIONS[name]).acceleration_name == name


def test_config_names_of_unregistered_classes_are_their_class_names():
    class SinglePass(GaussSeidelScheme):
        implicit = False

    class HeavyRelaxation(ConstantRelaxation):
        pass

    config = CouplingConfig(scheme=SinglePass, acceleration=HeavyRelaxation)
    assert config.iterates is False
    assert config.scheme_name == "SinglePass"
    assert config.acceleration_name == "HeavyRelaxation"
    assert CouplingConfig(scheme=type("Sweep", (GaussSeidelScheme,), {})).iterates is True


def test_config_properties_are_read_only():
    config = CouplingConfig()
    for attribute in ("iterates", "scheme_name", "acceleration_name"):
        with pytest.raises(AttributeError):
            setattr(config, attribute, None)


# --------------------------------------------------------------------------- convergence measures


def data(x, x_tilde, y, y_change=None, iteration=1) -> IterationData:
    x, x_tilde, y = (np.asarray(v, dtype=float) for v in (x, x_tilde, y))
    r = x_tilde - x
    return IterationData(iteration, x, x_tilde, r, y,
                         None if y_change is None else np.asarray(y_change, float), x_tilde, r)


def test_norms_are_euclidean_or_max():
    d = data([0.0, 0.0], [3.0, 4.0], [0.0])
    assert AbsoluteConvergence(5.0)(d) and not AbsoluteConvergence(4.99)(d)
    assert AbsoluteConvergence(4.0, norm="max")(d) and not AbsoluteConvergence(3.99, norm="max")(d)


def test_relative_measure_has_a_floor():
    zero = data([0.0, 0.0], [0.0, 0.0], [0.0])
    assert RelativeConvergence(1e-6)(zero)
    tiny = data([0.0, 0.0], [1e-20, 0.0], [0.0])
    assert RelativeConvergence(1e-6, floor=1e-12)(tiny)
    assert not RelativeConvergence(1e-6, floor=1e-30)(tiny)
    with pytest.raises(ValueError, match=r"'floor' must be a finite number > 0; got 0\.0"):
        RelativeConvergence(1e-6, floor=0.0)
    assert RelativeConvergence(0.1)(data([1.0], [1.1], [0.0]))
    assert not RelativeConvergence(0.05)(data([1.0], [1.1], [0.0]))


def test_kinematic_measure_needs_a_previous_value():
    assert not AbsoluteConvergence(1.0, quantity="y")(data([1.0], [1.0], [2.0]))
    assert AbsoluteConvergence(1e-3, quantity="y")(data([1.0], [1.0], [2.0], [1e-4]))
    assert not RelativeConvergence(1e-5, quantity="y")(data([1.0], [1.0], [2.0], [1e-4]))


def test_all_of_and_min_iterations():
    measure = AllOf(MinIterations(3), AbsoluteConvergence(1.0)) & RelativeConvergence(0.5)
    assert len(measure.measures) == 3
    assert not measure(data([1.0], [1.0], [0.0], iteration=2))
    assert measure(data([1.0], [1.0], [0.0], iteration=3))


def test_min_iterations_forces_extra_iterations(contracting):
    result = run_step(contracting, CouplingConfig(min_iterations=4, relative_tolerance=1.0))
    assert result.iterations == 4


def test_kinematic_tolerance_in_the_engine(contracting):
    # A y-only criterion (m): Gauss-Seidel needs two iterations before it can hold.
    config = CouplingConfig(relative_tolerance=None, y_absolute_tolerance=1e-12,
                            acceleration="iqn-ils")
    result = run_step(contracting, config)
    _, y_star = contracting.fixed_point()
    assert result.converged and result.iterations >= 2
    np.testing.assert_allclose(result.y, y_star, atol=1e-10)
    custom = CouplingConfig(convergence=AbsoluteConvergence(1e-12, quantity="y"),
                            relative_tolerance=None)
    assert run_step(contracting, custom).iterations == result.iterations


# --------------------------------------------------------------------------- predictor


@pytest.mark.parametrize("order", [0, 1, 2])
def test_extrapolate_is_exact_for_polynomials_of_its_order(order):
    coefficients = np.array([[1.5, -2.0, 0.25], [-3.0, 0.5, 4.0]])[:, : order + 1]

    def poly(t):
        return coefficients @ (t ** np.arange(order + 1))

    dt = 0.01
    history = [poly(k * dt) for k in range(5)]
    np.testing.assert_allclose(extrapolate(history, order), poly(5 * dt), rtol=1e-12, atol=1e-14)
    if order < 2:  # one order too few is not exact
        one_more = [np.array([(k * dt) ** (order + 1)]) for k in range(5)]
        assert abs(extrapolate(one_more, order)[0] - (5 * dt) ** (order + 1)) > 1e-8


def test_extrapolate_starts_up_with_short_history_and_validates():
    assert extrapolate([np.array([2.0])], order=2)[0] == 2.0
    assert extrapolate([np.array([1.0]), np.array([2.0])], order=2)[0] == 3.0
    history = [np.array([1.0])]
    result = extrapolate(history, 0)
    result += 1.0
    assert history[0][0] == 1.0  # a new array, not a view
    with pytest.raises(ValueError, match=r"'order' must be 0, 1 or 2; got 3"):
        extrapolate(history, 3)
    with pytest.raises(ValueError, match="non-empty 'history'"):
        extrapolate([], 1)


# --------------------------------------------------------------------------- state across steps


def test_iqn_ils_drops_columns_of_unconverged_steps(strongly_coupled):
    engine = CouplingEngine(CouplingConfig(acceleration="iqn-ils", acceleration_options={"reuse": 2},
                                           max_iterations=3,
                                           on_nonconvergence="accept",
                                           relative_tolerance=1e-14))
    result = run_step(strongly_coupled, engine.config, engine=engine)
    assert not result.converged
    assert engine.acceleration.n_columns == 0
    engine.reset()
    assert isinstance(engine.acceleration, IQNILS)


def test_defaults_iqn_imvj_for_the_engine_newton_for_scenarios():
    """The engine alone knows no Jacobian: IQN-IMVJ. A scenario asks for Newton, which the FMI
    master runs when the FMUs offer their step Jacobians (else it falls back to IQN-IMVJ)."""
    from trainbridge.orchestrator import scenario

    assert isinstance(CouplingEngine().acceleration, IQNIMVJ)
    assert scenario.load("paper").solver.acceleration == "newton"
