"""The dead-load analysis (bridge/statics) on a cantilever held at its tip by one vertical stay,
where the pretension fit has a closed form, and on small stayed decks: the fit's bounds, its
Tikhonov pull, the first estimate of the stays' forces, the consistent tangent of the Newton
iteration and the refusals of a slack cable.
"""
from __future__ import annotations

import logging
import warnings

import numpy as np
import pytest

from trainbridge.models.bridge import statics
from trainbridge.models.bridge.statics import StaticsError, StaticsOptions, fit_pretensions, solve_dead_load
from trainbridge.models.bridge.structure import Structure, Support

EB, IB, AB, MB = 2.0e11, 0.1, 0.05, 1000.0  # the beam: Pa, m^4, m^2, kg/m
EC, AC, MC = 2.0e11, 1.0e-3, 8.0  # the stay: Pa, m^2, kg/m
L, N_EL, H = 20.0, 10, 20.0  # span, beam elements, stay height, m


def stayed_cantilever(height: float = H, reverse: bool = False) -> Structure:
    """A cantilever of length ``L`` (m), fixed at x = 0, hung at its tip from an anchor ``height`` m
    straight above it (the anchor fully restrained); ``reverse`` lists the stay anchor-first."""
    xs = np.linspace(0.0, L, N_EL + 1)
    coords = np.vstack([np.column_stack([xs, 0 * xs]), [[L, height]]])
    stay = [N_EL + 1, N_EL] if reverse else [N_EL, N_EL + 1]
    conn = np.vstack([np.column_stack([np.arange(N_EL), np.arange(1, N_EL + 1)]), [stay]])
    return Structure(
        name="stayed cantilever", coords=coords, conn=conn, kind=("beam",) * N_EL + ("cable",),
        E=np.r_[np.full(N_EL, EB), EC], A=np.r_[np.full(N_EL, AB), AC], I=np.r_[np.full(N_EL, IB), 0.0],
        mass_per_length=np.r_[np.full(N_EL, MB), MC], group=("deck",) * N_EL + ("cable",),
        cable_no=np.r_[np.zeros(N_EL, dtype=int), 1],
        supports=(Support(0, (True, True, True)), Support(N_EL + 1, (True, True, True))),
        deck_elements=np.arange(N_EL),
    )


def cantilever_fields(g: float) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form deck deflections (m) at the nodes of :func:`stayed_cantilever`: under self
    weight, and under a unit pretension of the stay (1 N pulling the tip up and the anchor down).

    The stay is a spring ``k_c = EC AC / H`` at the tip; the beam's tip stiffness is
    ``3 EI / L^3``; the stay's own weight hangs half on the tip.
    """
    x = np.linspace(0.0, L, N_EL + 1)
    EI, kc = EB * IB, EC * AC / H
    w, p_stay = MB * g, 0.5 * MC * g * H
    shape_tip = x**2 * (3 * L - x) / (6 * EI)  # deflection per N of upward tip force
    shape_w = -w * x**2 * (6 * L**2 - 4 * L * x + x**2) / (24 * EI)
    # gravity: tip deflection d with the stay's reaction -kc d
    d = (shape_w[-1] - p_stay * shape_tip[-1]) / (1.0 + kc * shape_tip[-1])
    u_g = shape_w + (-kc * d - p_stay) * shape_tip
    # unit pretension: 1 N up at the tip, shared by the beam and the stay acting as springs
    kb = 1.0 / shape_tip[-1]
    u_p = kb / (kb + kc) * shape_tip
    return u_g, u_p


@pytest.mark.parametrize("g", [9.81, 3.7])
def test_one_stay_is_fitted_by_least_squares_of_the_deck_deflections(g):
    s = stayed_cantilever()
    u_g, u_p = cantilever_fields(g)
    t = fit_pretensions(s, StaticsOptions(g=g, regularisation=0.0, min_stress=1e6))
    assert t.shape == (s.n_elements,) and np.all(t[:N_EL] == 0.0)
    assert t[N_EL] == pytest.approx(-(u_p @ u_g) / (u_p @ u_p), rel=1e-7)


def test_the_tikhonov_pull_is_towards_the_first_estimate_in_units_of_a_millimetre():
    """Rows ``(u_g + U_p t) / 1 mm`` and ``lambda (t / T0 - 1)``; here ``T0`` is the lower bound
    (a stay at the deck's end carries no tributary length), so the optimum has a closed form."""
    s = stayed_cantilever()
    opts = StaticsOptions(min_stress=20e6, regularisation=2.0)
    u_g, u_p = cantilever_fields(opts.g)
    t0 = opts.min_stress * AC
    a = u_p * t0 / 1e-3
    b = -(u_g + u_p * t0) / 1e-3
    x = (a @ b) / (a @ a + opts.regularisation**2)
    assert x > 0.01
    assert fit_pretensions(s, opts)[N_EL] == pytest.approx(t0 * (1 + x), rel=1e-7)


def test_the_fit_keeps_each_stay_within_its_stress_bounds():
    s = stayed_cantilever()
    u_g, u_p = cantilever_fields(9.81)
    free = -(u_p @ u_g) / (u_p @ u_p)  # the unbounded optimum, N
    low = fit_pretensions(s, StaticsOptions(regularisation=0.0, min_stress=2 * free / AC, max_stress=4 * free / AC))
    assert low[N_EL] == pytest.approx(2 * free, rel=1e-9)
    high = fit_pretensions(s, StaticsOptions(regularisation=0.0, min_stress=0.1 * free / AC,
                                             max_stress=0.5 * free / AC))
    assert high[N_EL] == pytest.approx(0.5 * free, rel=1e-9)


def test_the_fit_is_logged_with_the_count_and_range_of_the_forces(caplog):
    s = stayed_cantilever()
    with caplog.at_level(logging.INFO, logger=statics.__name__):
        t = fit_pretensions(s, StaticsOptions(regularisation=0.0, min_stress=1e6))
    u_g, u_p = cantilever_fields(9.81)
    resid = np.abs(u_g + u_p * t[N_EL]).max()
    expected = (f"pretension fit: 1 cables, {t[N_EL] / 1e6:.3g}..{t[N_EL] / 1e6:.3g} MN, "
                f"max target displacement {resid:.3g} m (linear)")
    assert expected in caplog.messages


def test_a_structure_without_stays_has_no_pretension():
    s = stayed_cantilever()
    beams = Structure(name="beam", coords=s.coords[:-1], conn=s.conn[:-1], kind=s.kind[:-1], E=s.E[:-1],
                      A=s.A[:-1], I=s.I[:-1], mass_per_length=s.mass_per_length[:-1], group=s.group[:-1],
                      cable_no=s.cable_no[:-1], supports=s.supports[:1], deck_elements=s.deck_elements)
    t = fit_pretensions(beams)
    assert t.shape == (N_EL,) and not t.any()


def two_stay_deck(reverse_second: bool) -> Structure:
    """A deck of 30 m on two supports, stays at x = 10 and 20 m to anchors at (4, 15) and (26, 15) m."""
    xs = np.linspace(0.0, 30.0, 7)
    coords = np.vstack([np.column_stack([xs, 0 * xs]), [[4.0, 15.0], [26.0, 15.0]]])
    second = [8, 4] if reverse_second else [4, 8]
    conn = np.vstack([np.column_stack([np.arange(6), np.arange(1, 7)]), [[2, 7], second]])
    return Structure(
        name="two stays", coords=coords, conn=conn, kind=("beam",) * 6 + ("cable",) * 2,
        E=np.r_[np.full(6, EB), EC, EC], A=np.r_[np.full(6, AB), AC, AC], I=np.r_[np.full(6, IB), 0.0, 0.0],
        mass_per_length=np.r_[np.full(6, MB), MC, MC], group=("deck",) * 6 + ("cable",) * 2,
        cable_no=np.r_[np.zeros(6, dtype=int), 1, 2],
        supports=(Support(0, (True, True, False)), Support(6, (False, True, False)), Support(7, (True,) * 3),
                  Support(8, (True,) * 3)),
        deck_elements=np.arange(6),
    )


@pytest.mark.parametrize("reverse_second", [False, True])
def test_the_first_estimate_lifts_the_deck_between_the_midpoints_to_the_neighbouring_anchors(reverse_second):
    s = two_stay_deck(reverse_second)
    w = MB * 9.81
    # stay 1 at x = 10 m: from itself to the midpoint 15 m; stay 2 at 20 m: from 15 m to itself
    sin1, sin2 = 15.0 / np.hypot(6.0, 15.0), 15.0 / np.hypot(6.0, 15.0)
    est = statics._balance_estimate(s, s.cable_elements, 9.81)
    np.testing.assert_allclose(est, [5.0 * w / sin1, 5.0 * w / sin2], rtol=1e-12)


def internal_forces(s: Structure, u: np.ndarray, L0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(f_int, K)`` of the dead-load iteration at displacements ``u`` (N, N/m)."""
    d = s.coords[s.conn[:, 1]] - s.coords[s.conn[:, 0]]
    f, K, _ = statics._internal(s, u, L0, 9.81, np.arctan2(d[:, 1], d[:, 0]))
    return f, K.toarray()


def test_the_newton_tangent_is_the_derivative_of_the_internal_forces():
    """Central differences of the internal forces against the tangent, with sagging stays whose
    tension and direction both change with the displacements."""
    s = two_stay_deck(False)
    L0 = s.lengths * np.where(s.is_cable, 1 - 2e-3, 1.0)  # stays 0.2 % short: in tension
    rng = np.random.default_rng(3)
    u = 1e-3 * rng.standard_normal(s.n_dofs)
    _, K = internal_forces(s, u, L0)
    eps = 1e-7
    fd = np.empty_like(K)
    for k in range(s.n_dofs):
        e = np.zeros(s.n_dofs)
        e[k] = eps
        fd[:, k] = (internal_forces(s, u + e, L0)[0] - internal_forces(s, u - e, L0)[0]) / (2 * eps)
    assert np.abs(K - fd).max() <= 1e-5 * np.abs(K).max()
    anchor = [21, 22]  # node 7, held by stay 1 alone: its block is the stay's, geometric terms included
    block = np.ix_(anchor, anchor)
    np.testing.assert_allclose(K[block], fd[block], rtol=1e-6, atol=1e-6 * np.abs(K[block]).max())


def test_a_stay_without_pretension_is_refused_as_slack():
    s = stayed_cantilever()
    with pytest.raises(StaticsError) as err:
        solve_dead_load(s, pretension=np.zeros(s.n_elements))
    assert str(err.value) == ("cable 1 goes slack under dead load (T = 0 N); "
                              "the structure cannot carry its weight with these pretensions")


def test_a_stay_listed_tower_first_is_fitted_as_one_listed_deck_first():
    """The order of a stay's nodes is the file's, not the physics': the same forces either way."""
    np.testing.assert_allclose(fit_pretensions(two_stay_deck(True)), fit_pretensions(two_stay_deck(False)),
                               rtol=1e-12)


def test_the_dead_load_solve_uses_the_options_gravity_and_pretension_fit():
    s = stayed_cantilever()
    opts = StaticsOptions(g=3.7, regularisation=0.0, min_stress=1e6)
    state = solve_dead_load(s, opts)
    assert state.pretension[N_EL] == pytest.approx(fit_pretensions(s, opts)[N_EL], rel=1e-12)
    assert state.pretension.dtype == float and np.all(state.pretension[:N_EL] == 0.0)  # beams: none
    weight = 3.7 * (MB * L + MC * H)
    assert state.reactions[1::3].sum() == pytest.approx(weight, rel=1e-9)


def unloaded_cantilever() -> Structure:
    """The deck of :func:`stayed_cantilever` alone, fixed at x = 0."""
    s = stayed_cantilever()
    return Structure(name="beam", coords=s.coords[:-1], conn=s.conn[:-1], kind=s.kind[:-1], E=s.E[:-1],
                     A=s.A[:-1], I=s.I[:-1], mass_per_length=s.mass_per_length[:-1], group=s.group[:-1],
                     cable_no=s.cable_no[:-1], supports=s.supports[:1], deck_elements=s.deck_elements)


def test_without_load_the_first_iterate_is_the_equilibrium_and_is_logged(caplog):
    """No weight (g = 0): the residual is measured against 1 N, zero at once, even with a zero
    tolerance; one iteration, logged at debug level."""
    with caplog.at_level(logging.DEBUG, logger=statics.__name__):
        state = solve_dead_load(unloaded_cantilever(), StaticsOptions(g=0.0, tolerance=0.0))
    assert state.iterations == 1 and state.residual == 0.0 and not state.displacement.any()
    assert "dead load NR iteration 1: residual 0.000e+00" in caplog.messages
    assert "dead load converged in 1 iterations (residual 0.00e+00)" in caplog.messages


def test_an_iteration_limit_is_refused_with_the_residual_reached():
    s = unloaded_cantilever()
    with pytest.raises(StaticsError) as err:
        solve_dead_load(s, StaticsOptions(max_iterations=0))
    assert str(err.value) == ("dead-load Newton-Raphson did not converge in 0 iterations "
                              "(relative residual inf, tolerance 1.0e-07)")
    used = solve_dead_load(s).iterations  # self weight on the corotational beam: a few iterations
    assert used > 1 and solve_dead_load(s, StaticsOptions(max_iterations=used)).iterations == used
    with pytest.raises(StaticsError, match=f"did not converge in {used - 1} iterations"):
        solve_dead_load(s, StaticsOptions(max_iterations=used - 1))


def test_a_stay_that_goes_slack_while_iterating_is_refused_after_three_iterations():
    """A stay hanging from the tip to an anchor below it, 1 N pretension: the deck's weight
    shortens it at the first step. Slack stays are let be for three iterations (the iteration
    may pass through them), then refused by number."""
    s = stayed_cantilever(height=-H)
    with pytest.raises(StaticsError) as err:
        solve_dead_load(s, pretension=np.r_[np.zeros(N_EL), 1.0])
    assert str(err.value) == ("cable 1 goes slack in the dead-load solve (iteration 4); "
                              "the pretensions cannot hold the structure")


def test_a_stay_left_slack_at_equilibrium_is_refused():
    """The hanging stay under a stiff deck: the iteration converges within three iterations with
    the stay slack, and the equilibrium is refused."""
    s = stayed_cantilever(height=-H)
    s = Structure(**{**s.__dict__, "I": np.r_[np.full(N_EL, 10.0), 0.0]})
    with pytest.raises(StaticsError) as err:
        solve_dead_load(s, pretension=np.r_[np.zeros(N_EL), 1.0])
    assert str(err.value) == "cable 1 goes slack under dead load (T = 0 N)"


def test_a_structure_free_to_move_is_refused_as_unstable():
    free = Structure(**{**unloaded_cantilever().__dict__, "supports": ()})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy warns of the singular matrix before the refusal
        with pytest.raises(StaticsError) as err:
            solve_dead_load(free)
    assert str(err.value) == "dead-load iteration 1 produced non-finite displacements (unstable structure?)"
