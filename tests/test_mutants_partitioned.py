"""The bridge's side of a partitioned step (solvers/partitioned, ``BridgeStepper``) against an
independent computation: the beam's equations ``M d'' + C d' + K d = -N_b^T F`` stepped by the
textbook average-acceleration Newmark update written out here, and the rail motion of eqs.
(17)-(19) evaluated on the state that update gives.

The wheelsets' mass on the bridge's side is held to its definition: the contact force is the
wheelset force plus the wheelset's inertia on the rail, ``F_c = F + m_w z''``, with ``z''`` the
rail's acceleration under ``F_c`` itself.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from trainbridge.models import jit
from trainbridge.models.bridge.linear import linearise
from trainbridge.models.bridge.modal_bridge import Reduction, make_operator
from trainbridge.models.contact.partitioned import resting_wheels
from trainbridge.models.presets.beams import continuous_beam
from trainbridge.models.solvers.partitioned import BridgeStepper

H = 0.002  # s
KERNELS = ["numpy"] + (["compiled"] if jit.available() else [])


class Waves:
    """``r = a sin(x / l)`` and its derivatives (m, -, 1/m)."""

    def evaluate(self, x):
        a, ell = 1.5e-3, 2.5
        return a * np.sin(x / ell), a / ell * np.cos(x / ell), -a / ell ** 2 * np.sin(x / ell)


@pytest.fixture(scope="module")
def bridge():
    """Two continuous spans with Rayleigh damping (C not zero)."""
    b = linearise(continuous_beam([10.0, 14.0], 12, 2.87e10, 0.9, 2.0, 9000.0, name="two_spans"), None)
    return replace(b, C=(0.5 * b.M + 3e-4 * b.K).tocsc())


def newmark(b, state, p):
    """One average-acceleration Newmark step of ``M a + C v + K d = p`` (dense, textbook form)."""
    beta, gamma = 0.25, 0.5
    M, C, K = (X.toarray() for X in (b.M, b.C, b.K))
    d, v, a = state
    Keff = K + M / (beta * H * H) + gamma / (beta * H) * C
    rhs = (p + M @ (d / (beta * H * H) + v / (beta * H) + (0.5 / beta - 1.0) * a)
           + C @ (gamma / (beta * H) * d + (gamma / beta - 1.0) * v + H * (0.5 * gamma / beta - 1.0) * a))
    d1 = np.linalg.solve(Keff, rhs)
    a1 = (d1 - d - H * v) / (beta * H * H) - (0.5 / beta - 1.0) * a
    v1 = v + H * ((1.0 - gamma) * a + gamma * a1)
    return d1, v1, a1


def wheel_load(b, x, F):
    """``-N_b^T F``: the wheels push the deck down (restrained DOFs and off-deck wheels dropped)."""
    pts = b.deck_interpolation(x)
    p = np.zeros(b.n + 1)
    np.add.at(p, pts.index, -pts.N * F[:, None])
    return p[: b.n]


def rail(b, x, V, state):
    """Eqs. (17)-(19): ``z = N d + r``, ``zd = N d' + V N' d + V r'``,
    ``zdd = N d'' + 2 V N' d' + V^2 N'' d + V^2 r''`` under each wheel."""
    pts = b.deck_interpolation(x)
    r, r1, r2 = Waves().evaluate(x)
    d, v, a = (np.append(s, 0.0)[pts.index] for s in state)  # (na, 4); index n: zero

    def on(S, u):
        return np.sum(S * u, axis=1)

    return (on(pts.N, d) + r, on(pts.N, v) + V * on(pts.dN, d) + V * r1,
            on(pts.N, a) + 2 * V * on(pts.dN, v) + V ** 2 * on(pts.d2N, d) + V ** 2 * r2)


def start(b, seed=3, scales=(1e-4, 1e-3, 1e-2)):
    """A random state (m, m/s, m/s^2 and the rotations alike): the deck shaken hard."""
    rng = np.random.default_rng(seed)
    return tuple(scale * rng.standard_normal(b.n) for scale in scales)


# wheels on both spans, one on the middle support, one off the deck
X = np.array([22.7, 17.1, 10.0, 6.3, 1.4, -0.9])
FORCES = np.array([8e4, 9e4, 7e4, 1.1e5, 6e4, 5e4])


def _close(a, b, what):
    scale = np.abs(b).max()
    assert np.abs(np.asarray(a) - b).max() <= 1e-9 * scale, what


@pytest.mark.parametrize("kernel", KERNELS)
def test_a_step_under_given_forces_is_newmarks_step_and_the_rail_follows_eqs_17_to_19(bridge, kernel):
    op = make_operator(bridge, H, "newmark", Reduction())
    stepper = BridgeStepper(op, Waves(), kernel)
    assert stepper.compiled is (kernel == "compiled")
    state = start(bridge)
    V = 30.0
    new, (z, zd, zdd) = stepper.step(state, stepper.history(state), X, V, FORCES)
    expected = newmark(bridge, state, wheel_load(bridge, X, FORCES))
    for got, ref, what in zip(new, expected, ("d", "v", "a")):
        _close(got, ref, what)
    for got, ref, what in zip((z, zd, zdd), rail(bridge, X, V, expected), ("z", "zd", "zdd")):
        _close(got, ref, what)
    # finish is the same state without the kinematics
    for got, ref in zip(stepper.finish(state, stepper.history(state), X, FORCES), expected):
        _close(got, ref, "finish")


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("speeds", [28.0, np.array([28.0, 28.0, 28.0, 31.0, 31.0, 31.0])], ids=["one", "each"])
def test_wheelsets_on_the_bridge_add_their_inertia_on_the_rail_to_the_contact_force(bridge, kernel, speeds):
    op = make_operator(bridge, H, "newmark", Reduction())
    stepper = BridgeStepper(op, Waves(), kernel)
    state = start(bridge, 5)
    m_w = np.array([1800.0, 1800.0, 0.0, 2200.0, 2200.0, 900.0])
    hist = stepper.history(state)
    new, (z, zd, zdd), F_c = stepper.step_with_wheels(state, hist, X, speeds, FORCES, m_w)
    _close(F_c, FORCES + m_w * zdd, "F_c = F + m_w z''")
    expected = newmark(bridge, state, wheel_load(bridge, X, F_c))
    for got, ref, what in zip(new, expected, ("d", "v", "a")):
        _close(got, ref, what)
    for got, ref, what in zip((z, zd, zdd), rail(bridge, X, speeds, expected), ("z", "zd", "zdd")):
        _close(got, ref, what)
    # the affine map answers any F alike
    A, b = stepper.wheel_map(hist, X, speeds, m_w)
    assert A.shape == (4 * len(X), len(X)) and b.shape == (4 * len(X),)
    F2 = 0.5 * FORCES[::-1]
    z2, _, zdd2, Fc2 = np.split(A @ F2 + b, 4)
    _close(Fc2, F2 + m_w * zdd2, "the map's F_c")
    _, kin2 = stepper.step(state, hist, X, speeds, Fc2)
    _close(kin2[0], z2, "the map's z")
    # massless wheelsets: the contact force is the wheelset force
    new0, _, F0 = stepper.step_with_wheels(state, hist, X, speeds, FORCES, np.zeros(len(X)))
    assert F0.dtype == float and np.array_equal(F0, FORCES)
    _close(new0[0], newmark(bridge, state, wheel_load(bridge, X, FORCES))[0], "massless")


@pytest.mark.parametrize("kernel", KERNELS)
def test_wheels_pressed_onto_the_rail_stay_on_it_and_step_as_bilateral_ones(bridge, kernel):
    op = make_operator(bridge, H, "newmark", Reduction())
    stepper = BridgeStepper(op, Waves(), kernel)
    state = start(bridge, 7, (1e-6, 1e-5, 1e-4))  # gently: every wheel stays pressed on
    m_w = np.array([1800.0, 1800.0, 1500.0, 2200.0, 2200.0, 900.0])
    hist = stepper.history(state)
    bi_state, bi_kin, bi_F = stepper.step_with_wheels(state, hist, X, 25.0, FORCES, m_w)
    wheels = resting_wheels(*rail(bridge, X, 25.0, state))
    uni_state, uni_kin, uni_F, after = stepper.step_unilateral(state, hist, X, 25.0, FORCES, m_w, wheels)
    assert not after[0].any()  # nobody left the rail
    _close(uni_F, bi_F, "F_c")
    for a, b in zip(uni_state + uni_kin, bi_state + bi_kin):
        _close(a, b, "unilateral = bilateral")
    for a, b in zip(after[1:], bi_kin):
        _close(a, b, "the wheels' own motion is the rail's")


@pytest.mark.parametrize("kernel", KERNELS)
def test_a_wheel_pulled_up_leaves_the_rail_and_flies_on_its_own_newmark_step(bridge, kernel):
    """A wheelset force upward (tensile) on one wheel: it carries no contact force and moves by
    ``m z'' = -F`` (its suspension's force on it, downward positive), the others as before."""
    op = make_operator(bridge, H, "newmark", Reduction())
    stepper = BridgeStepper(op, Waves(), kernel)
    state = start(bridge, 9, (1e-6, 1e-5, 1e-4))
    m_w = np.full(len(X), 2000.0)
    F = FORCES.copy()
    F[1] = -3e5  # pulled up hard
    hist = stepper.history(state)
    wheels = resting_wheels(*rail(bridge, X, 25.0, state))
    new, _, F_c, after = stepper.step_unilateral(state, hist, X, 25.0, F, m_w, wheels)
    assert after[0].tolist() == [False, True, False, False, False, False]
    assert F_c[1] == 0.0 and np.all(F_c[[0, 2, 3, 4]] > 0)
    # the flying wheel: Newmark on m z'' = -F from its resting state
    z0, zd0, zdd0 = wheels[1][1], wheels[2][1], wheels[3][1]
    a1 = -F[1] / m_w[1]
    zd1 = zd0 + 0.5 * H * (zdd0 + a1)
    z1 = z0 + H * zd0 + 0.25 * H * H * (zdd0 + a1)
    np.testing.assert_allclose([after[1][1], after[2][1], after[3][1]], [z1, zd1, a1], rtol=1e-9)
    # the bridge steps under the others' contact forces only
    expected = newmark(bridge, state, wheel_load(bridge, X, F_c))
    _close(new[0], expected[0], "d under the wheels on the rail")
    rail_now = rail(bridge, X, 25.0, expected)
    on = [0, 2, 3, 4]
    _close(F_c[on], F[on] + m_w[on] * rail_now[2][on], "F_c on the rail")
    assert after[1][1] > rail_now[0][1]  # above the rail


def test_wilson_is_refused_for_unilateral_contact_and_bad_kernels_by_name(bridge):
    op = make_operator(bridge, H, "wilson", Reduction())
    stepper = BridgeStepper(op, Waves(), "numpy")
    state = start(bridge)
    wheels = resting_wheels(np.zeros(len(X)), np.zeros(len(X)), np.zeros(len(X)))
    with pytest.raises(ValueError) as err:
        stepper.contact_maps(stepper.history(state), X, 25.0, np.ones(len(X)), wheels)
    assert str(err.value) == ("unilateral contact needs an integrator evaluated at the end of the step (newmark), "
                              "not 'wilson'")
    with pytest.raises(ValueError) as err:
        BridgeStepper(op, Waves(), "fast")
    assert str(err.value).startswith("kernel 'fast': expected one of ")


def wilson(b, state, p, theta=1.4):
    """One step of Wilson's theta method for a load ``p`` at ``t + theta h`` (dense, textbook form):
    the end state, and the state at ``t + theta h``."""
    M, C, K = (X.toarray() for X in (b.M, b.C, b.K))
    d, v, a = state
    tau = theta * H
    Keff = K + 6.0 / tau ** 2 * M + 3.0 / tau * C
    rhs = p + M @ (6.0 / tau ** 2 * d + 6.0 / tau * v + 2.0 * a) + C @ (3.0 / tau * d + 2.0 * v + 0.5 * tau * a)
    d_tau = np.linalg.solve(Keff, rhs)
    a_tau = 6.0 / tau ** 2 * (d_tau - d) - 6.0 / tau * v - 2.0 * a
    v_tau = 3.0 / tau * (d_tau - d) - 2.0 * v - 0.5 * tau * a
    a1 = a + (a_tau - a) / theta
    v1 = v + 0.5 * H * (a + a1)
    d1 = d + H * v + H * H / 6.0 * (a1 + 2.0 * a)
    return (d1, v1, a1), (d_tau, v_tau, a_tau)


def test_a_wilson_step_is_the_textbook_step_and_runs_in_numpy(bridge, caplog):
    import logging

    op = make_operator(bridge, H, "wilson", Reduction())
    with caplog.at_level(logging.DEBUG, logger="trainbridge.models.solvers.partitioned"):
        stepper = BridgeStepper(op, Waves(), "compiled")  # compiled asked: Wilson is not compiled
    assert not stepper.compiled
    assert "partitioned bridge step: numpy (the compiled step needs numba, Newmark and a band factor)" in [
        r.getMessage() for r in caplog.records]
    state = start(bridge, 11)
    hist = stepper.history(state)
    new, kin = stepper.step(state, hist, X, 30.0, FORCES)
    end, at_tau = wilson(bridge, state, wheel_load(bridge, X, FORCES))
    for got, ref, what in zip(new, end, ("d", "v", "a")):
        _close(got, ref, what)
    for got, ref, what in zip(kin, rail(bridge, X, 30.0, at_tau), ("z", "zd", "zdd")):
        _close(got, ref, what)  # the rail's motion at the evaluation point, t + theta h
    for got, ref in zip(stepper.finish(state, hist, X, FORCES), end):
        _close(got, ref, "finish")


@pytest.mark.parametrize("kernel", KERNELS)
def test_a_modal_step_moves_the_rail_with_the_deck_of_its_modes(bridge, kernel):
    """States are modal: the rail follows eqs. (17)-(19) on the deck ``Phi q`` of the state the
    step returns, and the contact forces of the wheelsets' mass follow it as on the full model."""
    op = make_operator(bridge, H, "newmark", Reduction("modal", cutoff_hz=60.0, static_correction=False))
    assert op.modal
    stepper = BridgeStepper(op, Waves(), kernel)
    rng = np.random.default_rng(13)
    state = tuple(s * rng.standard_normal(op.n) for s in (1e-4, 1e-3, 1e-2))
    hist = stepper.history(state)
    new, kin = stepper.step(state, hist, X, 30.0, FORCES)
    physical = tuple(op.basis.shapes @ q for q in new)
    for got, ref, what in zip(kin, rail(bridge, X, 30.0, physical), ("z", "zd", "zdd")):
        _close(got, ref, what)
    m_w = np.array([1800.0, 1800.0, 0.0, 2200.0, 2200.0, 900.0])
    new_w, kin_w, F_c = stepper.step_with_wheels(state, hist, X, 30.0, FORCES, m_w)
    _close(F_c, FORCES + m_w * kin_w[2], "F_c = F + m_w z''")
    for got, ref, what in zip(kin_w, rail(bridge, X, 30.0, tuple(op.basis.shapes @ q for q in new_w)), "zvA"):
        _close(got, ref, what)


def test_the_unsettled_active_set_is_reported_with_the_wheels_positions(bridge, caplog, monkeypatch):
    import logging

    from trainbridge.models.contact.partitioned import MAX_ACTIVE_SET_PASSES
    from trainbridge.models.solvers import partitioned

    op = make_operator(bridge, H, "newmark", Reduction())
    stepper = BridgeStepper(op, Waves(), "numpy")
    state = start(bridge, 7, (1e-6, 1e-5, 1e-4))
    hist = stepper.history(state)
    m_w = np.full(len(X), 2000.0)
    wheels = resting_wheels(*rail(bridge, X, 25.0, state))
    settled = partitioned.settle
    seen = []

    def unsettled(maps, F, airborne, m, x):  # the same set, said not to have settled
        seen.append(x)
        out = settled(maps, F, airborne, m, x)
        return out[0], out[1], out[2], True

    monkeypatch.setattr(partitioned, "settle", unsettled)
    with caplog.at_level(logging.WARNING, logger="trainbridge.models.solvers.partitioned"):
        stepper.step_unilateral(state, hist, X, 25.0, FORCES, m_w, wheels)
    np.testing.assert_array_equal(seen[0], X)
    assert [r.getMessage() for r in caplog.records] == [
        (f"bridge step with the wheels at x = {np.array2string(X, precision=4)} m: the wheels in the air did not "
         f"settle within {MAX_ACTIVE_SET_PASSES} solves; the last one is kept")]
    assert "22.7" in caplog.records[0].getMessage()


def test_forces_given_as_whole_numbers_and_wheel_counts_that_change(bridge):
    op = make_operator(bridge, H, "newmark", Reduction())
    stepper = BridgeStepper(op, Waves(), "numpy")
    state = start(bridge, 5)
    hist = stepper.history(state)
    _, _, F0 = stepper.step_with_wheels(state, hist, X, 28.0, np.array([80000, 90000, 70000, 110000, 60000, 50000]),
                                      np.zeros(6, dtype=int))
    assert F0.dtype == float and F0.tolist() == [8e4, 9e4, 7e4, 1.1e5, 6e4, 5e4]
    m_w = np.array([1800.0, 1800.0, 0.0, 2200.0, 2200.0, 900.0])
    for idx in ([0, 1, 2, 3, 4, 5], [1, 3, 4], [0, 1, 2, 3, 4, 5]):  # another number of wheels, then back
        _, kin, F_c = stepper.step_with_wheels(state, hist, X[idx], 28.0, FORCES[idx], m_w[idx])
        _close(F_c, FORCES[idx] + m_w[idx] * kin[2], f"F_c of {len(idx)} wheels")


def test_a_singular_wheelset_system_is_named_for_the_wheelset_masses(bridge, monkeypatch):
    """``I + m_w H`` singular: the error names the wheelsets' masses (small_inverse's message
    itself is tested with the contact rules)."""
    from trainbridge.models.contact import partitioned as contact
    from trainbridge.models.solvers import partitioned

    op = make_operator(bridge, H, "newmark", Reduction())
    stepper = BridgeStepper(op, Waves(), "numpy")
    state = start(bridge, 5)
    hist = stepper.history(state)
    monkeypatch.setattr(partitioned, "small_inverse", lambda S, what: contact.small_inverse(0.0 * S, what))
    with pytest.raises(np.linalg.LinAlgError) as err:
        stepper.wheel_map(hist, X, 25.0, np.full(len(X), 1000.0))
    assert str(err.value) == "singular contact system of the wheelset masses"
