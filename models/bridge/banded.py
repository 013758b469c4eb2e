"""A prefactored symmetric positive definite matrix, solved as a band after reordering.

The effective matrix of a time-stepped bridge, ``K + ca M + cv C``, is symmetric positive
definite and, after a reverse Cuthill-McKee ordering, a narrow band (the paper bridge: 434 DOFs,
half-bandwidth 25). LAPACK's band Cholesky solve (``dpbtrs``) then costs a few times less than a
general sparse LU solve of the same matrix. A matrix that is not positive definite (a bridge
linearised about an unstable state) falls back to SuperLU.
"""
from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.linalg.lapack import dpbtrf, dpbtrs
from scipy.sparse.csgraph import reverse_cuthill_mckee

log = logging.getLogger(__name__)

#: A half-bandwidth beyond this fraction of the size is not worth a band (dense-like storage).
MAX_BAND_FRACTION = 0.25


class BandCholesky:
    """``A^-1 b`` by a band Cholesky factor of the symmetrically permuted ``A``.

    Parameters
    ----------
    factor : ndarray (kd + 1, n)
        Upper band Cholesky factor (LAPACK ``dpbtrf`` storage) of ``A[perm][:, perm]``.
    perm : ndarray of int (n,)
        The ordering; ``inverse`` is its inverse.
    """

    def __init__(self, factor: np.ndarray, perm: np.ndarray):
        self.factor, self.perm = factor, perm
        self.inverse = np.empty_like(perm)
        self.inverse[perm] = np.arange(len(perm))

    @property
    def bandwidth(self) -> int:
        """Half-bandwidth ``kd`` of the reordered matrix."""
        return self.factor.shape[0] - 1

    def solve(self, b: np.ndarray) -> np.ndarray:
        """``A^-1 b`` for ``b`` of shape (n,) or (n, k)."""
        x, info = dpbtrs(self.factor, b[self.perm])  # upper band storage, LAPACK's default
        if info != 0:  # pragma: no cover - only for malformed arguments
            raise np.linalg.LinAlgError(f"band Cholesky solve failed (info = {info})")
        return x[self.inverse]


def band_storage(A: sp.spmatrix, perm: np.ndarray) -> np.ndarray:
    """The upper band of ``A[perm][:, perm]`` in LAPACK storage: ``ab[kd + i - j, j] = A[i, j]``, i <= j."""
    P = sp.csr_matrix(A)[perm][:, perm].tocoo()
    upper = P.row <= P.col
    rows, cols, vals = P.row[upper], P.col[upper], P.data[upper]
    kd = int((cols - rows).max()) if len(rows) else 0
    ab = np.zeros((kd + 1, len(perm)))
    ab[kd + rows - cols, cols] = vals
    return ab


def factor_spd(A: sp.spmatrix):
    """A prefactored ``A`` with ``.solve(b)``: :class:`BandCholesky` when ``A`` is positive definite
    with a narrow band after reordering, else SuperLU (``scipy.sparse.linalg.splu``).

    Parameters
    ----------
    A : sparse matrix (n, n)
        Symmetric (only its upper triangle is read by the band factor).
    """
    A = sp.csr_matrix(A)
    perm = reverse_cuthill_mckee(A, symmetric_mode=True).astype(np.intp)
    ab = band_storage(A, perm)
    if ab.shape[0] - 1 <= MAX_BAND_FRACTION * len(perm):  # (an empty matrix: the ordering refuses it)
        factor, info = dpbtrf(ab)  # upper, as band_storage stores it
        if info == 0:
            return BandCholesky(factor, perm)
        log.info("effective matrix not positive definite (dpbtrf info %d): sparse LU instead", info)
    return spla.splu(A.tocsc())
