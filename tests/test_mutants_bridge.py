"""The modal bridge (bridge/modal_bridge) against the simple beam's closed forms and the
definitions of its docstring: the Eurocode cutoff's edge cases, the operator's effective
stiffness, history and bounds, the static correction of the truncated modes, the cached bases.
"""
from __future__ import annotations

import numpy as np
import pytest

from trainbridge.models.bridge.linear import Damping, linearise
from trainbridge.models.bridge.modal_bridge import (
    ModalBasis,
    ModalOperator,
    Reduction,
    eurocode_cutoff_hz,
    make_operator,
    residual_responses,
)
from trainbridge.models.bridge.responses import response_matrix, section_responses
from trainbridge.models.presets.beams import simple_beam
from trainbridge.models.solvers.deck_acceleration import deck_nodes

L, E, I, MU = 25.0, 2.87e9, 2.9, 2303.0


@pytest.fixture(scope="module")
def damped():
    s = simple_beam(L, 10, E, I, 1.0e3, MU)
    return s, linearise(s, None, Damping(ratios=(0.02, 0.02)))


@pytest.mark.parametrize("freqs, expected", [([50.0], 75.0),  # one mode: 1.5 f0 (f3 is f0)
                                             ([40.0, 20.0], 40.0),  # unsorted; f3 is the highest of two
                                             ([22.0, 24.0, 31.0, 90.0], 33.0),  # 1.5 f0 above f3
                                             ([5.0, 8.0, 29.0], 30.0)])
def test_the_cutoff_with_few_or_unsorted_modes(freqs, expected):
    assert eurocode_cutoff_hz(freqs) == pytest.approx(expected, rel=1e-15)


def test_the_cutoff_needs_a_frequency_and_reductions_say_what_is_wrong():
    with pytest.raises(ValueError, match=r"^freqs_hz = \[\]: expected the lowest natural frequencies of the bridge$"):
        eurocode_cutoff_hz([])
    for kwargs, message in [({"kind": "guyan"}, "reduction = 'guyan': expected one of none, modal"),
                            ({"kind": "modal", "modes": 2, "cutoff_hz": 9.0},
                             "modes and cutoff_hz: expected at most one of them"),
                            ({"kind": "modal", "modes": 1.5}, "modes = 1.5: expected a whole number >= 1"),
                            ({"kind": "modal", "modes": -1}, "modes = -1: expected a whole number >= 1"),
                            ({"kind": "modal", "cutoff_hz": 0.0}, "cutoff_hz = 0.0: expected a frequency > 0 Hz"),
                            ({"kind": "modal", "cutoff_hz": float("inf")},
                             "cutoff_hz = inf: expected a frequency > 0 Hz")]:
        with pytest.raises(ValueError) as err:
            Reduction(**kwargs)
        assert str(err.value) == message
    assert Reduction("modal", modes=1).modal and not Reduction().modal
    assert Reduction("modal", modes=np.int64(3)).modes == 3 and Reduction("modal", cutoff_hz=1e-3).cutoff_hz == 1e-3


def test_a_basis_is_computed_once_per_bridge_and_reduction(damped):
    _, b = damped
    red = Reduction("modal", modes=3)
    first = ModalBasis.of(b, red)
    assert ModalBasis.of(b, Reduction("modal", modes=3)) is first
    assert ModalBasis.of(b, Reduction("modal", modes=2)) is not first
    other = linearise(simple_beam(L, 10, E, I, 1.0e3, MU), None)
    assert ModalBasis.of(other, red) is not first  # another bridge: its own modes
    for k in range(1, 10):  # more bases than the cache keeps: still each its own, and right
        assert len(ModalBasis.of(b, Reduction("modal", modes=k)).freq_hz) == k
    np.testing.assert_array_equal(ModalBasis.of(b, red).freq_hz, first.freq_hz)


def test_the_basis_summary_and_the_rayleigh_damping_of_each_mode(damped):
    """``2 zeta w = alpha + beta w^2``: 2 % at the two modes the ratios were asked at."""
    _, b = damped
    basis = ModalBasis.of(b, Reduction("modal", modes=4))
    w = basis.omega
    np.testing.assert_allclose(w, 2 * np.pi * basis.freq_hz, rtol=1e-15)
    alpha, beta = b.rayleigh
    np.testing.assert_allclose(basis.damping, alpha + beta * w**2, rtol=1e-12)
    assert basis.damping[0] / (2 * w[0]) == pytest.approx(0.02, rel=1e-6)
    assert basis.summary(True) == {"reduction": "modal", "modes": 4, "highest_hz": float(basis.freq_hz[-1]),
                                   "cutoff_hz": basis.cutoff_hz, "static_correction": True}
    assert basis.cutoff_hz == basis.freq_hz[-1] and basis.summary(False)["static_correction"] is False


def test_the_modal_operator_is_each_modes_own_newmark_step(damped):
    """Newmark on ``eta'' + 2 zeta w eta' + w^2 eta = f``: ``Keff = w^2 + ca + cv 2 zeta w`` and the
    displacement under no load is ``-(ha + 2 zeta w hv) / Keff`` from the history terms."""
    _, b = damped
    h = 2e-3
    op = make_operator(b, h, "newmark", Reduction("modal", modes=3))
    assert isinstance(op, ModalOperator) and op.n == 3 and op.modal
    ca, cv = 4 / h**2, 2 / h
    w, c = op.basis.omega, op.basis.damping
    np.testing.assert_allclose(op.keff, w**2 + ca + cv * c, rtol=1e-12)
    d, v, a = np.array([1e-3, -2e-4, 5e-5]), np.array([0.02, 0.01, -0.03]), np.array([1.0, -3.0, 2.0])
    hv, ha, star = op.history((d, v, a))
    np.testing.assert_allclose(hv, -cv * d - v, rtol=1e-12)  # v_end = cv d_end + hv
    np.testing.assert_allclose(ha, -ca * d - 4 / h * v - a, rtol=1e-12)  # a_end = ca d_end + ha
    np.testing.assert_allclose(star, -(ha + c * hv) / op.keff, rtol=1e-12)
    # a free mode over one step: the end state solves the modal equation with f = 0
    np.testing.assert_allclose((w**2) * star + c * (cv * star + hv) + (ca * star + ha), 0.0, atol=1e-9)
    z = op.initial_state()
    assert all(x.shape == (3,) and not x.any() for x in z) and z[0] is not z[1]


def test_deck_values_and_physical_displacements_are_the_mode_shapes(damped):
    _, b = damped
    op = make_operator(b, 1e-3, "newmark", Reduction("modal", modes=3))
    eta = np.array([2.0, -1.0, 0.5])
    d = op.physical(eta)
    np.testing.assert_allclose(d, op.basis.shapes @ eta, rtol=1e-14)
    np.testing.assert_allclose(op.physical(np.vstack((eta, 2 * eta))), [d, 2 * d], rtol=1e-14)
    np.testing.assert_allclose(op.deck_values(eta, 0, op.n_dd), d[op.deck_dofs], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(op.deck_values(eta, 2, 5), d[op.deck_dofs[2:5]], rtol=1e-12, atol=1e-15)
    assert op.deck_values(eta, op.n_dd, op.n_dd + 1) == pytest.approx([0.0])  # the padding row
    np.testing.assert_allclose(op.deck_map().toarray() @ eta, np.append(d[op.deck_dofs], 0.0), rtol=1e-12, atol=1e-15)
    # the compliance on the deck: Phi_dd Keff^-1 Phi_dd^T
    np.testing.assert_allclose(op.Zdd, (op.Phi_dd / op.keff) @ op.Phi_dd.T, rtol=1e-12)
    M, C = op.history_matrix[:, :3].toarray(), op.history_matrix[:, 3:].toarray()
    np.testing.assert_array_equal(M, np.eye(3))
    np.testing.assert_allclose(C, np.diag(op.basis.damping), rtol=1e-15)


def test_the_bound_on_a_modal_state_is_that_of_its_displacements(damped):
    """A state is within the bound when every physical displacement is: the cheap test by the
    modes' largest entries decides the clear cases, the exact one the others."""
    _, b = damped
    op = make_operator(b, 1e-3, "newmark", Reduction("modal", modes=3))
    phi = op.basis.shapes
    eta = np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 1.0], [0.0, 0.0, 0.0], [np.nan, 0.0, 0.0], [1.0, -1.0, 0.5]])
    top = np.abs(eta @ phi.T).max(axis=1)
    for bound in (0.5 * np.nanmax(top), np.nanmax(top) * 1.0001, top[0], top[1] * 0.999):
        got = op.within(eta, bound)
        want = np.array([np.all(np.abs(phi @ e) < bound) for e in eta])
        np.testing.assert_array_equal(got, want)
    assert not op.within(eta[3:4], 1e300)[0] and op.within(eta[2:3], 1e-300)[0]


def test_the_static_correction_completes_one_mode_to_the_beams_static_deflection(damped):
    """A unit load at midspan: the retained mode's static response ``R Phi Omega^-2 Phi^T f`` plus
    the correction of the truncated ones is the simple beam's ``L^3 / (48 E I)`` (midspan
    deflection) and ``L / 4`` (moment), each exact for a Hermite beam loaded at a node."""
    s, b = damped
    resp = section_responses(s.section("mid"), ("deflection", "moment"))
    R = response_matrix(b, resp).tocsr()
    op = make_operator(b, 1e-3, "newmark", Reduction("modal", modes=1))
    G = residual_responses(b, op.basis, R, op.deck_dofs)
    assert G.shape == (2, op.n_dd + 1) and not G[:, -1].any()
    x, dof = deck_nodes(b)
    j = int(np.flatnonzero(op.deck_dofs == dof[5])[0])  # the vertical DOF at midspan (node 5 of 10)
    f = np.zeros(b.n)
    f[dof[5]] = -1.0  # 1 N downward
    phi, w2 = op.basis.shapes, op.basis.omega**2
    modal = R @ (phi @ ((phi.T @ f) / w2))
    total = modal - G[:, j]  # G is per unit load in +y on the deck DOF
    assert x[5] == pytest.approx(L / 2)
    assert total[0] == pytest.approx(-L**3 / (48 * E * I), rel=1e-9)
    assert total[1] == pytest.approx(L / 4, rel=1e-9)
    assert abs(modal[0] - total[0]) > 1e-3 * abs(total[0])  # one mode alone falls short: the correction is real
    every = make_operator(b, 1e-3, "newmark", Reduction("modal", modes=b.n))
    none_left = np.abs(residual_responses(b, every.basis, R, every.deck_dofs)).max(axis=1)
    assert none_left[0] < 1e-8 * L**3 / (48 * E * I) and none_left[1] < 1e-8 * L / 4  # every mode kept: nothing to add
