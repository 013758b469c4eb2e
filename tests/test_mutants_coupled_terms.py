"""The wheel-side terms of a coupled step (solvers/coupled_terms) against their definitions:

* the contact law's coefficients are the dependence on the deck's ``d`` of the vehicles' contact
  force (the stepper's, eq. 9) once the rail motion of eqs. (17)-(19) and the integrator's
  ``d' = cv d + hv``, ``d'' = ca d + ha`` are put in, and the irregularity's load is its
  dependence on ``r, r', r''``;
* the deck under the wheels of a block of steps is the bridge's own interpolation (eq. 15), in
  both the numpy form (window matrices) and the compiled one.
"""
from __future__ import annotations

import numpy as np
import pytest

from trainbridge.models import jit
from trainbridge.models.bridge.linear import linearise
from trainbridge.models.bridge.operator import BridgeOperator
from trainbridge.models.presets.beams import continuous_beam
from trainbridge.models.solvers.coupled_terms import ContactCoefficients, _irregularity_load, step_block
from trainbridge.models.vehicles.simple import moving_mass, sprung_mass
from trainbridge.models.vehicles.stepper import VehicleStepper
from trainbridge.models.vehicles.trains import train_from_vehicles, train_matrices

SPEED, H = 27.0, 2e-3


def stepper() -> VehicleStepper:
    t = train_from_vehicles([sprung_mass(1200.0, 150.0, 9e5, 4e3, length=5.0), moving_mass(2e3, length=3.0),
                             sprung_mass(800.0, 90.0, 5e5, 2e3, length=4.0)])
    return VehicleStepper(train_matrices(t), H, "newmark")


def contact_force(st, state, n0, n1, n2, hv, ha, r, r1, r2):
    """The stepper's contact force with the rail motion of eqs. (17)-(19) for a deck whose
    ``N_b d, N_b' d, N_b'' d`` under the wheels are ``n0, n1, n2`` (and the histories' values
    ``hv, ha`` there, velocity ``cv d + hv``, acceleration ``ca d + ha``)."""
    v = SPEED
    z = n0 + r
    zd = (st.cv * n0 + hv[0]) + v * n1 + v * r1
    zdd = (st.ca * n0 + ha[0]) + 2 * v * (st.cv * n1 + hv[1]) + v * v * n2 + v * v * r2
    return st.step(state, z, zd, zdd)[1]


def test_the_coefficients_are_the_contact_forces_dependence_on_the_deck():
    st = stepper()
    na = st.n_axles
    coef = ContactCoefficients.of(st, SPEED, st.ca, st.cv)
    rng = np.random.default_rng(4)
    state = tuple(1e-3 * rng.standard_normal(st.n_upper) for _ in range(3))
    hv, ha = 1e-3 * rng.standard_normal((2, na)), 1e-3 * rng.standard_normal((2, na))
    zero = np.zeros(na)
    base = contact_force(st, state, zero, zero, zero, hv, ha, zero, zero, zero)
    for q, block in enumerate((coef.on_N, coef.on_dN, coef.on_d2N)):
        for k in range(na):  # one unit deck term under one wheel at a time: a column
            n = [zero, zero, zero]
            n[q] = np.eye(na)[k] * 1e-4
            F = contact_force(st, state, *n, hv, ha, zero, zero, zero)
            np.testing.assert_allclose(F - base, 1e-4 * block[:, k], rtol=1e-7, atol=1e-9 * np.abs(base).max())
    np.testing.assert_array_equal(coef.stacked, np.hstack([coef.on_N, coef.on_dN, coef.on_d2N]))
    assert coef.stacked.shape == (na, 3 * na)


def test_the_irregularity_load_is_the_contact_forces_dependence_on_the_track():
    st = stepper()
    na = st.n_axles
    rng = np.random.default_rng(5)
    state = tuple(1e-3 * rng.standard_normal(st.n_upper) for _ in range(3))
    zero, zz = np.zeros(na), np.zeros((2, na))
    base = contact_force(st, state, zero, zero, zero, zz, zz, zero, zero, zero)
    r, r1, r2 = 1e-3 * rng.standard_normal((3, 2, na))  # two steps of a block at once
    for k in range(2):
        F = contact_force(st, state, zero, zero, zero, zz, zz, r[k], r1[k], r2[k])
        np.testing.assert_allclose(F - base, _irregularity_load(st, SPEED, r, r1, r2)[k], rtol=1e-8,
                                   atol=1e-9 * np.abs(base).max())


class Bumps:
    """``r = a cos(x / l)`` (m), its slope and curvature."""

    def evaluate(self, x):
        a, ell = 1e-3, 1.7
        return a * np.cos(x / ell), -a / ell * np.sin(x / ell), -a / ell ** 2 * np.cos(x / ell)


@pytest.fixture(scope="module")
def bridge():
    return linearise(continuous_beam([9.0, 12.0], 10, 2.87e10, 0.9, 2.0, 9000.0, name="two_spans"), None)


@pytest.mark.parametrize("dense", [True] + ([False] if jit.available() else []), ids=["numpy", "compiled"][:1 + jit.available()])
def test_the_block_holds_the_bridges_interpolation_under_each_wheel(bridge, dense):
    op = BridgeOperator(bridge, H)
    st = stepper()
    na = st.n_axles
    # three steps; wheels on both spans, on the middle support, at a deck end, off the deck
    x = np.array([[20.5, 15.0, 9.0, 4.2, 0.0], [21.0, 16.1, 9.5, 2.0, -0.5], [25.0, 18.0, 11.3, 3.3, -3.0]])[:, :na]
    blk = step_block(bridge, op, st, SPEED, x, Bumps(), dense=dense)
    rng = np.random.default_rng(6)
    d = rng.standard_normal(bridge.n)
    d_deck = np.append(d[op.deck_dofs], 0.0)  # deck space; index n_dd: a restrained DOF, zero
    for m in range(len(x)):
        pts = bridge.deck_interpolation(x[m])
        full = np.append(d, 0.0)[pts.index]
        for q, S in enumerate((pts.N, pts.dN, pts.d2N)):
            expected = np.sum(S * full, axis=1)  # N_b d, N_b' d, N_b'' d
            np.testing.assert_allclose(np.sum(blk.S[m, q] * d_deck[blk.dd[m]], axis=1), expected, rtol=1e-12,
                                       atol=1e-12)
            lo, w = blk.lo[m], blk.width[m]
            assert np.all((blk.dd[m] == op.n_dd) | ((blk.dd[m] >= lo) & (blk.dd[m] < lo + w)))
            if dense:
                window = np.zeros(blk.W.shape[-1])  # the step's window; then zeros, the last a spare column
                window[:w] = d_deck[lo:lo + w]
                np.testing.assert_allclose(blk.W[m, q] @ window, expected, rtol=1e-12, atol=1e-12)
        assert not blk.S[m][:, ~pts.on].any()  # off the deck: nothing
    assert blk.W is None if not dense else blk.W.shape == (3, 3, na, int(blk.width.max()) + 1)
    r, r1, r2 = Bumps().evaluate(x)
    np.testing.assert_array_equal(blk.r, r)
    np.testing.assert_array_equal(blk.r1, r1)
    np.testing.assert_array_equal(blk.r2, r2)
    np.testing.assert_allclose(blk.load, _irregularity_load(st, SPEED, r, r1, r2), rtol=1e-14)
    assert blk.lo.shape == blk.width.shape == (3,) and blk.dd.shape == (3, na, 4) and blk.S.shape == (3, 3, na, 4)
    assert blk.lo.dtype == blk.width.dtype == blk.dd.dtype == np.int64  # indices, as the steps read them
    if dense:  # the numpy step's form is the default
        default = step_block(bridge, op, st, SPEED, x, Bumps())
        assert default.W is not None and np.array_equal(default.W, blk.W)


@pytest.mark.skipif(not jit.available(), reason="numba is not installed")
def test_the_compiled_and_numpy_blocks_agree(bridge):
    op = BridgeOperator(bridge, H)
    st = stepper()
    x = np.array([[20.5, 15.0, 9.0], [21.0, 16.1, 9.5]])
    a = step_block(bridge, op, st, SPEED, x, Bumps(), dense=True)
    b = step_block(bridge, op, st, SPEED, x, Bumps(), dense=False)
    for name in ("lo", "width", "dd"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_allclose(a.S, b.S, rtol=1e-14, atol=0)
