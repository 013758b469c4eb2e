"""The prefactored bridge (bridge/operator), its deck space (bridge/deck_table) and the free
vibration (bridge/modal), against their definitions on a simple beam: the inverse restricted to
the deck, the history step, the deck map, the window of DOFs under the wheels, the clamped
shape functions at the deck ends, and the beam's closed-form frequencies on a model large enough
for the sparse eigensolver.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from trainbridge.models.bridge.deck_table import DECK_END_TOLERANCE, DeckTable, deck_space, deck_window
from trainbridge.models.bridge.linear import Damping, linearise
from trainbridge.models.bridge.modal import natural_modes, rayleigh_from_modes, rayleigh_ratio
from trainbridge.models.bridge.operator import BridgeOperator
from trainbridge.models.integrators import make_integrator
from trainbridge.models.presets.beams import simple_beam

L, E, I, A, MU = 20.0, 3.0e10, 0.8, 1.0, 1.2e4  # m, Pa, m^4, m^2, kg/m


@pytest.fixture(scope="module")
def beam():
    return linearise(simple_beam(L, 8, E, I, A, MU), None, Damping(ratios=(0.02, 0.02)))


@pytest.fixture(scope="module")
def op(beam):
    return BridgeOperator(beam, 0.01, "newmark")


def test_the_inverse_is_restricted_to_the_deck_with_a_zero_pad(beam, op):
    ca, cv = make_integrator("newmark").coefficients(0.01)
    Keff = (beam.K + ca * beam.M + cv * beam.C).toarray()
    dd = op.deck_dofs
    assert op.n == beam.n and op.n_dd == len(dd) and not op.modal
    assert op.Zfull.shape == (beam.n, op.n_dd + 1) and op.Zdd.shape == (op.n_dd + 1, op.n_dd + 1)
    unit = np.zeros((beam.n, op.n_dd))
    unit[dd, np.arange(op.n_dd)] = 1.0
    np.testing.assert_allclose(Keff @ op.Zfull[:, :-1], unit, atol=1e-9)
    assert not op.Zfull[:, -1].any() and not op.Zdd[-1].any() and not op.Zdd[:, -1].any()
    np.testing.assert_array_equal(op.Zdd[:-1, :-1], op.Zfull[dd, :-1])


def test_the_history_step_gives_the_displacement_under_no_contact_force(beam, op):
    rng = np.random.default_rng(5)
    state = tuple(1e-3 * rng.standard_normal(beam.n) for _ in range(3))
    hv, ha, d_star = op.history(state)
    hv0, ha0 = make_integrator("newmark").history(*state, 0.01)
    np.testing.assert_allclose(hv, hv0, rtol=1e-15)
    np.testing.assert_allclose(ha, ha0, rtol=1e-15)
    ca, cv = make_integrator("newmark").coefficients(0.01)
    Keff = beam.K + ca * beam.M + cv * beam.C
    np.testing.assert_allclose(Keff @ d_star, -(beam.M @ ha + beam.C @ hv), rtol=1e-9,
                               atol=1e-9 * np.abs(beam.M @ ha).max())
    np.testing.assert_allclose(op.history_matrix.toarray(), sp.hstack([beam.M, beam.C]).toarray(), rtol=0)


def test_the_deck_map_gathers_the_deck_values_and_pads_a_zero(beam, op):
    x = np.arange(beam.n, dtype=float) + 1.0
    D = op.deck_map()
    assert D.shape == (op.n_dd + 1, beam.n)
    np.testing.assert_array_equal(D @ x, np.r_[x[op.deck_dofs], 0.0])
    np.testing.assert_array_equal(op.deck_values(x, 2, 5), x[op.deck_dofs[2:5]])
    X = np.column_stack([x, 2 * x])
    np.testing.assert_array_equal(op.deck_values(X, 0, 3), X[op.deck_dofs[:3]])


def test_bounds_states_and_description_of_the_full_model(op):
    d = np.array([[0.1, -0.2], [0.3, 0.0], [np.nan, 0.0], [np.inf, 0.0], [-0.5, 0.1]])
    assert op.within(d, 0.3).tolist() == [True, False, False, False, False]  # strictly below
    assert op.within(d, 1.0).tolist() == [True, True, False, False, True]
    assert op.describe() is None
    np.testing.assert_array_equal(op.physical(d[:2]), d[:2])
    z = op.initial_state()
    assert len(z) == 3 and all(v.shape == (op.n,) and not v.any() for v in z)
    z[0][0] = 1.0
    assert z[1][0] == 0.0 and z[2][0] == 0.0  # three arrays, not one


def test_deck_space_orders_the_deck_dofs_by_first_appearance(beam):
    dd, dmap = deck_space(beam)
    seq = [int(i) for i in beam.deck_index.ravel() if i < beam.n]
    first = list(dict.fromkeys(seq))
    assert dd.tolist() == first
    assert len(dmap) == beam.n + 1 and dmap.dtype.kind == "i"
    np.testing.assert_array_equal(dmap[dd], np.arange(len(dd)))
    others = np.setdiff1d(np.arange(beam.n + 1), dd)
    assert np.all(dmap[others] == len(dd))


def test_the_window_spans_the_touched_dofs_or_is_one_empty_slot():
    dd = np.array([[[5, 6, 7, 8], [2, 3, 4, 5]], [[9, 9, 9, 9], [1, 1, 1, 1]]])
    valid = np.array([[[True, True, False, True], [False, True, True, True]],
                      [[False, False, False, False], [False, False, False, False]]])
    lo, hi = deck_window(dd, valid)
    assert lo.tolist() == [3, 0] and hi.tolist() == [9, 1]
    lo, hi = deck_window(dd[0], valid[0])
    assert (int(lo), int(hi)) == (3, 9)
    valid[1, 1, 0] = True  # two windows of their own
    lo, hi = deck_window(dd, valid)
    assert lo.tolist() == [3, 1] and hi.tolist() == [9, 2]


def test_the_table_clamps_at_the_deck_ends_and_places_the_window(beam, op):
    table = DeckTable.of(beam, op.dmap)
    x0, x1 = beam.x_range
    ends = np.array([x0 - DECK_END_TOLERANCE, x1 + DECK_END_TOLERANCE, x0 - 0.5 * DECK_END_TOLERANCE])
    got, at_ends = table.at(ends), table.at(np.array([x0, x1, x0]))
    np.testing.assert_array_equal(got.S, at_ends.S)  # the local coordinate clamped to [0, 1]
    assert got.index.dtype.kind == "i" and got.local.dtype.kind == "i"
    # wheels in the middle: the window starts past 0, and each weighted entry sits at dd - lo
    mid = np.array([9.0, 11.5])
    pts = table.at(mid)
    ref = beam.deck_interpolation(mid)
    w = ref.index < beam.n
    dd = op.dmap[ref.index]
    assert pts.lo == dd[w].min() > 0 and pts.hi == dd[w].max() + 1
    np.testing.assert_array_equal(pts.local[w], dd[w] - pts.lo)
    # one wheel off the deck: zero weights and zero offsets for it
    mixed = table.at(np.array([x1 + 1.0, 9.0]))
    assert not mixed.S[:, 0].any() and not mixed.local[0].any()
    np.testing.assert_array_equal(mixed.local[1][w[0]], dd[0][w[0]] - mixed.lo)
    none = table.at(np.array([x0 - 1.0, x1 + 2.0, x1 + 3.0]))
    assert (none.lo, none.hi, none.width) == (0, 1, 1)
    assert none.S.shape == (3, 3, 4) and not none.S.any()
    assert none.local.shape == (3, 4) and not none.local.any()
    # a restrained DOF carries index 0 and no weight
    restrained = beam.deck_index >= beam.n
    assert restrained.any() and not table.index[restrained].any()


def simply_supported_hz(count: int) -> np.ndarray:
    """The lowest ``count`` closed-form frequencies of the simple beam (Hz): bending
    ``k^2 pi / (2 L^2) sqrt(EI/m)`` and, a pin at one end and a roller at the other, axial
    ``(2j - 1) / (4 L) sqrt(EA/m)``."""
    k = np.arange(1, count + 1)
    bending = k**2 * np.pi / (2 * L**2) * np.sqrt(E * I / MU)
    axial = (2 * k - 1) / (4 * L) * np.sqrt(E * A / MU)
    return np.sort(np.r_[bending, axial])[:count]


def test_a_large_model_uses_the_sparse_eigensolver_and_gets_the_beam_frequencies():
    big = linearise(simple_beam(L, 1010, E, I, A, MU), None)  # 3033 DOFs, past the dense limit
    assert big.n > 3000
    f, phi = natural_modes(big.K, big.M, 4)
    np.testing.assert_allclose(f, simply_supported_hz(4), rtol=1e-6)
    np.testing.assert_allclose(phi.T @ (big.M @ phi), np.eye(4), atol=1e-8)


def test_the_dense_path_symmetrises_and_refuses_mechanisms_and_counts(beam):
    f, _ = natural_modes(beam.K, beam.M, 3)
    np.testing.assert_allclose(f, simply_supported_hz(3), rtol=5e-3)  # 8 elements
    Kd, Md = beam.K.toarray(), beam.M.toarray()
    # matrices a rounding away from symmetric are taken by their symmetric parts
    up = np.triu(np.full_like(Kd, 1e-3 * np.abs(Kd).max()), 1)
    um = np.triu(np.full_like(Md, 1e-3 * np.abs(Md).max()), 1)
    w2 = np.linalg.eigvals(np.linalg.solve(Md + 0.5 * (um + um.T), Kd + 0.5 * (up + up.T)))
    ref = np.sqrt(np.sort(w2.real)[:3]) / (2 * np.pi)
    np.testing.assert_allclose(natural_modes(Kd + up, Md + um, 3)[0], ref, rtol=1e-8)
    f2, _ = natural_modes(Kd, Md, 100)  # dense input and more modes than DOFs: all of them
    assert len(f2) == beam.n and np.all(np.diff(f2) >= 0)
    np.testing.assert_allclose(f2[:3], f, rtol=1e-10)
    assert len(natural_modes(beam.K, beam.M)[0]) == 10  # ten modes unless asked
    soft = linearise(simple_beam(L, 8, E, 6.5e-5, A, MU), None)  # f1 = 0.05 Hz: w^2 below 1 rad^2/s^2
    f_soft, _ = natural_modes(soft.K, soft.M, 1)
    assert f_soft[0] == pytest.approx(np.pi / (2 * L**2) * np.sqrt(E * 6.5e-5 / MU), rel=1e-3)
    with pytest.raises(ValueError) as err:
        natural_modes(beam.K, beam.M, 0)
    assert str(err.value) == "count must be >= 1, got 0"
    with pytest.raises(ValueError) as err:
        natural_modes(sp.csr_matrix(np.diag([1.0, 0.0])), sp.identity(2, format="csr"), 1)
    assert str(err.value) == ("the structure has a zero or negative eigenvalue (0.000e+00 rad^2/s^2): "
                              "it is a mechanism or buckled; check supports and ties")


def test_rayleigh_constants_give_the_ratios_at_both_frequencies():
    alpha, beta = rayleigh_from_modes(0.5, 3.0, 0.01, 0.03)
    assert type(alpha) is float and type(beta) is float
    np.testing.assert_allclose(rayleigh_ratio(alpha, beta, [0.5, 3.0]), [0.01, 0.03], rtol=1e-12)
    w = 2 * np.pi * 1.7
    assert rayleigh_ratio(alpha, beta, 1.7) == pytest.approx(alpha / (2 * w) + beta * w / 2, rel=1e-15)
    assert rayleigh_ratio(alpha, beta, 2).dtype == float
    for f1, f2 in ((1.0, 1.0), (0.0, 2.0), (2.0, -1.0), (2.0, 0.0)):
        with pytest.raises(ValueError) as err:
            rayleigh_from_modes(f1, f2, 0.02, 0.02)
        assert str(err.value) == f"Rayleigh damping needs two distinct positive frequencies, got {f1!r}, {f2!r} Hz"
