"""The modal bridge's basis (bridge/modal_bridge) on beams with closed-form frequencies: the
Eurocode cutoff, the first bending frequency, which modes move the deck, a cutoff below the first mode, and the diagonal factor.
"""
from __future__ import annotations

import numpy as np
import pytest

from trainbridge.models.bridge.linear import linearise
from trainbridge.models.bridge.modal_bridge import (
    ModalBasis,
    ModalOperator,
    Reduction,
    first_bending_hz,
    make_operator,
    vertical_modes,
)
from trainbridge.models.bridge.operator import BridgeOperator
from trainbridge.models.presets.beams import simple_beam

E, I, MU = 2.87e9, 2.9, 2303.0  # Pa, m^4, kg/m


def bending_hz(L: float, k: np.ndarray) -> np.ndarray:
    """Simply supported bending frequencies ``k^2 pi / (2 L^2) sqrt(EI/m)``, Hz."""
    return k**2 * np.pi / (2 * L**2) * np.sqrt(E * I / MU)


def test_the_eurocode_cutoff_basis_keeps_every_mode_under_30_hz():
    """94.8 m on 60 elements, axial modes far above: bending modes 1..9 under 30 Hz, the 10th at
    33 Hz; 1.5 f0 and f3 are lower, so the cutoff is 30 Hz."""
    L = 94.8
    b = linearise(simple_beam(L, 60, E, I, 1.0e4, MU), None)
    f = bending_hz(L, np.arange(1, 11))
    assert f[8] < 28.0 and f[9] > 32.0
    basis = ModalBasis.of(b, Reduction("modal"))
    assert basis.cutoff_hz == 30.0
    np.testing.assert_allclose(basis.freq_hz, f[:9], rtol=1e-3)
    assert basis.shapes.shape == (b.n, 9) and basis.shapes.flags.c_contiguous
    assert first_bending_hz(b) == basis.freq_hz[0]  # the same cached basis


def test_only_bending_modes_move_the_deck_vertically():
    L = 20.0
    b = linearise(simple_beam(L, 16, 3.0e10, 0.8, 1.0, 1.2e4), None)
    basis = ModalBasis.of(b, Reduction("modal", modes=6))
    vertical = vertical_modes(b, basis.shapes)
    axial = (2 * np.arange(1, 4) - 1) / (4 * L) * np.sqrt(3.0e10 * 1.0 / 1.2e4)  # pin and roller, Hz
    is_axial = np.array([np.min(np.abs(f - axial)) < 0.03 * f for f in basis.freq_hz])  # 16 elements
    assert is_axial.any() and (~is_axial).sum() >= 3
    assert vertical.tolist() == (~is_axial).tolist()
    assert first_bending_hz(b) == pytest.approx(np.pi / (2 * L**2) * np.sqrt(3.0e10 * 0.8 / 1.2e4), rel=1e-4)


def test_a_cutoff_below_the_first_mode_keeps_the_first_mode():
    b = linearise(simple_beam(25.0, 10, E, I, 1.0e3, MU), None)
    basis = ModalBasis.of(b, Reduction("modal", cutoff_hz=0.1))
    assert len(basis.freq_hz) == 1 and basis.cutoff_hz == 0.1
    assert basis.freq_hz[0] == pytest.approx(bending_hz(25.0, np.array([1]))[0], rel=1e-3)
    two = ModalBasis.of(b, Reduction("modal", cutoff_hz=bending_hz(25.0, np.array([2.5]))[0]))
    np.testing.assert_allclose(two.freq_hz, bending_hz(25.0, np.arange(1, 3)), rtol=1e-3)


def test_the_modal_factor_divides_by_each_modes_effective_stiffness():
    b = linearise(simple_beam(25.0, 10, E, I, 1.0e3, MU), None)
    op = make_operator(b, 0.01, "newmark", Reduction("modal", modes=3))
    assert isinstance(op, ModalOperator) and op.n == 3
    v = np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(op.lu.solve(v), v / op.keff, rtol=1e-15)
    X = np.column_stack([v, -v])
    np.testing.assert_allclose(op.lu.solve(X), X / op.keff[:, None], rtol=1e-15)
    assert op.M.format == "csr" and op.C.format == "csr"
    full = make_operator(b, 0.01)  # the defaults: the full model, Newmark
    assert isinstance(full, BridgeOperator)
    assert full.ca == pytest.approx(1 / (0.25 * 0.01**2), rel=1e-12)


def test_a_first_axial_mode_is_not_the_first_bending_frequency(caplog):
    """A slender section (A = 0.05 m^2): the first axial mode, ``sqrt(EA/m) / (4 L)`` = 4.4 Hz,
    comes before the first bending mode, 5.55 Hz."""
    L, E_, I_, A_, m_ = 20.0, 3.0e10, 0.8, 0.05, 1.2e4
    b = linearise(simple_beam(L, 16, E_, I_, A_, m_), None)
    with caplog.at_level("INFO", logger="trainbridge.models.bridge.modal_bridge"):
        basis = ModalBasis.of(b, Reduction("modal"))
    assert basis.freq_hz[0] == pytest.approx(np.sqrt(E_ * A_ / m_) / (4 * L), rel=1e-3)
    assert first_bending_hz(b) == pytest.approx(np.pi / (2 * L**2) * np.sqrt(E_ * I_ / m_), rel=1e-3)
    f = basis.freq_hz
    assert (f"modal bridge: {len(f)} modes up to {f[-1]:.2f} Hz (cutoff {basis.cutoff_hz:.2f} Hz)"
            in caplog.messages)


def test_the_static_correction_takes_dense_or_sparse_response_rows():
    import scipy.sparse as sp

    from trainbridge.models.bridge.modal_bridge import residual_responses

    b = linearise(simple_beam(25.0, 10, E, I, 1.0e3, MU), None)
    basis = ModalBasis.of(b, Reduction("modal", modes=2))
    R = np.zeros((2, b.n))
    R[0, 5], R[1, 9] = 1.0, -2.0
    dofs = np.arange(0, b.n, 3)
    dense = residual_responses(b, basis, R, dofs)
    np.testing.assert_array_equal(dense, residual_responses(b, basis, sp.csr_matrix(R), dofs))
    assert dense.shape == (2, len(dofs) + 1) and not dense[:, -1].any()


def test_the_eigensolution_grows_until_it_passes_the_cutoff(monkeypatch):
    """A model above the dense limit solves for 40 modes, then twice as many, until the highest
    passes the cutoff. The limit is lowered here so that a 454 m beam on 150 elements (45 bending
    modes under 30 Hz, axial modes above 60 Hz) takes that path in a fraction of a second."""
    from trainbridge.models.bridge import modal_bridge

    monkeypatch.setattr(modal_bridge, "DENSE_MODES", 100)
    L = 454.0
    b = linearise(simple_beam(L, 150, E, I, 1.0e4, MU), None)
    f = bending_hz(L, np.arange(1, 47))
    assert b.n > 100 and f[44] < 29.9 and f[45] > 30.5
    basis = ModalBasis.of(b, Reduction("modal"))
    assert basis.cutoff_hz == 30.0
    np.testing.assert_allclose(basis.freq_hz, f[:45], rtol=5e-3)  # 3 m elements
    few = ModalBasis.of(b, Reduction("modal", cutoff_hz=2.0))  # under the first 40: one solve
    np.testing.assert_allclose(few.freq_hz, f[f <= 2.0], rtol=2e-3)
