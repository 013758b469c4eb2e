"""The band Cholesky factorisation of the effective bridge matrix against dense and sparse solves."""
from __future__ import annotations

import logging

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from trainbridge.models.bridge.banded import MAX_BAND_FRACTION, BandCholesky, band_storage, factor_spd


def _spd_band(n: int, kd: int, seed: int) -> sp.csr_matrix:
    """A random symmetric positive definite matrix of half-bandwidth kd, its rows shuffled symmetrically."""
    rng = np.random.default_rng(seed)
    A = sp.diags([rng.standard_normal(n - k) for k in range(1, kd + 1)], list(range(1, kd + 1)), shape=(n, n))
    A = A + A.T + sp.identity(n) * (2.0 * kd + 1.0)  # diagonally dominant: positive definite
    p = rng.permutation(n)
    return sp.csr_matrix(A)[p][:, p]


def _full_band(n: int, kd: int, seed: int) -> sp.csr_matrix:
    """A symmetric positive definite matrix whose every diagonal up to kd is full (no ordering
    has a half-bandwidth below kd), its rows shuffled symmetrically."""
    A = sp.diags([np.full(n - k, -1.0) for k in range(1, kd + 1)], list(range(1, kd + 1)), shape=(n, n))
    A = A + A.T + sp.identity(n) * (2.0 * kd + 1.0)
    p = np.random.default_rng(seed).permutation(n)
    return sp.csr_matrix(A)[p][:, p]


def test_band_storage_is_lapacks_upper_band():
    A = _spd_band(12, 2, 0)
    perm = np.arange(12)
    ab = band_storage(A, perm)
    D = A.toarray()
    kd = ab.shape[0] - 1
    for j in range(12):
        for i in range(max(0, j - kd), j + 1):
            assert ab[kd + i - j, j] == D[i, j]


def test_shuffled_band_matrix_is_reordered_to_its_band_and_solved_exactly():
    A = _spd_band(300, 4, 1)
    f = factor_spd(A)
    assert isinstance(f, BandCholesky) and f.bandwidth <= 12  # RCM recovers a narrow band
    b = np.random.default_rng(2).standard_normal((300, 3))
    x = f.solve(b)
    np.testing.assert_allclose(A @ x, b, rtol=0, atol=1e-12 * np.abs(b).max())
    np.testing.assert_allclose(f.solve(b[:, 0]), np.linalg.solve(A.toarray(), b[:, 0]), rtol=1e-12, atol=1e-14)


def test_an_indefinite_matrix_falls_back_to_sparse_lu():
    A = _spd_band(50, 2, 3) - sp.identity(50) * 100.0  # symmetric, negative definite
    f = factor_spd(A)
    assert not isinstance(f, BandCholesky)
    b = np.ones(50)
    np.testing.assert_allclose(A @ f.solve(b), b, atol=1e-10)


def test_the_paper_bridge_effective_matrix_is_banded_and_solved_like_superlu(paper_bridge_model):
    from trainbridge.models.bridge.operator import BridgeOperator

    bridge, _ = paper_bridge_model
    op = BridgeOperator(bridge, 0.0025)
    assert isinstance(op.lu, BandCholesky) and op.lu.bandwidth <= 40
    Keff = (bridge.K + op.ca * bridge.M + op.cv * bridge.C).tocsc()
    b = np.random.default_rng(4).standard_normal(bridge.n)
    ref = spla.splu(Keff).solve(b)
    np.testing.assert_allclose(op.lu.solve(b), ref, rtol=0, atol=1e-12 * np.abs(ref).max())


def test_band_storage_of_a_matrix_without_entries_is_one_row_of_zeros():
    """No stored entry means half-bandwidth 0: one row of n zeros, n = 0 included."""
    for n in (0, 5):
        ab = band_storage(sp.csr_matrix((n, n)), np.arange(n))
        assert ab.shape == (1, n)
        assert not ab.any()


def test_a_single_dof_is_a_band_of_width_zero():
    """A 1 x 1 matrix [k] (N/m) is its own band: x = b / k."""
    f = factor_spd(sp.csr_matrix([[4.0e6]]))
    assert isinstance(f, BandCholesky) and f.bandwidth == 0
    np.testing.assert_allclose(f.solve(np.array([2.0e3])), [5.0e-4], rtol=1e-15)


def test_the_band_is_kept_up_to_the_stated_fraction_of_the_size_and_superlu_beyond():
    """Half-bandwidth MAX_BAND_FRACTION * n is still a band; one more diagonal goes to SuperLU.
    Both solve the system."""
    n = 16
    kd = int(MAX_BAND_FRACTION * n)
    assert kd == MAX_BAND_FRACTION * n  # the boundary itself is tested
    b = np.random.default_rng(5).standard_normal(n)
    for width, banded in ((kd, True), (kd + 1, False)):
        A = _full_band(n, width, 6)
        f = factor_spd(A)
        assert isinstance(f, BandCholesky) is banded, width
        if banded:
            assert f.bandwidth == width
        np.testing.assert_allclose(A @ f.solve(b), b, rtol=0, atol=1e-12 * np.abs(b).max())


def test_the_fallback_to_sparse_lu_logs_the_first_pivot_that_is_not_positive(caplog):
    """A chain of 10 unit springs fixed at both ends with unit masses, ``K - w^2 M``, with
    ``w^2 = 2 - 2 cos(theta)`` between its first two eigenvalues. Its k-th leading minor is
    ``sin((k + 1) theta) / sin(theta)``: positive up to k = 4, negative at k = 5 for
    ``pi / 6 <= theta < pi / 5``, so the Cholesky fails at pivot 5 (LAPACK info 5) in either
    direction of the chain (the matrix is persymmetric)."""
    n, theta = 10, 0.55
    lam = 2.0 - 2.0 * np.cos(np.arange(1, n + 1) * np.pi / (n + 1))  # eigenvalues of K
    w2 = 2.0 - 2.0 * np.cos(theta)
    assert lam[0] < w2 < lam[1]
    K = sp.diags([np.full(n - 1, -1.0), np.full(n, 2.0), np.full(n - 1, -1.0)], [-1, 0, 1])
    A = sp.csr_matrix(K - w2 * sp.identity(n))
    with caplog.at_level(logging.INFO, logger="trainbridge.models.bridge.banded"):
        f = factor_spd(A)
    assert not isinstance(f, BandCholesky)
    assert [r.getMessage() for r in caplog.records] == [
        "effective matrix not positive definite (dpbtrf info 5): sparse LU instead"
    ]
    b = np.ones(n)
    np.testing.assert_allclose(A @ f.solve(b), b, atol=1e-12)


def test_a_factor_without_rows_is_an_error_naming_lapacks_info_code():
    """A factor of shape (0, n) has half-bandwidth -1: LAPACK rejects its 3rd argument (kd)."""
    f = BandCholesky(np.zeros((0, 3)), np.arange(3))
    with pytest.raises(np.linalg.LinAlgError, match=r"^band Cholesky solve failed \(info = -3\)$"):
        f.solve(np.ones(3))
