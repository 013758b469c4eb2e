"""The band Cholesky factorisation of the effective bridge matrix against dense and sparse solves."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from trainbridge.models.bridge.banded import BandCholesky, band_storage, factor_spd


def _spd_band(n: int, kd: int, seed: int) -> sp.csr_matrix:
    """A random symmetric positive definite matrix of half-bandwidth kd, its rows shuffled symmetrically."""
    rng = np.random.default_rng(seed)
    A = sp.diags([rng.standard_normal(n - k) for k in range(1, kd + 1)], list(range(1, kd + 1)), shape=(n, n))
    A = A + A.T + sp.identity(n) * (2.0 * kd + 1.0)  # diagonally dominant: positive definite
    p = rng.permutation(n)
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
