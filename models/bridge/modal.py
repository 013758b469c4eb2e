"""Free vibration about the dead-load state and Rayleigh damping constants."""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

_DENSE_LIMIT = 3000  # below this many DOFs a dense symmetric eigensolver is fast and robust


def natural_modes(K: sp.spmatrix, M: sp.spmatrix, count: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Lowest natural frequencies and mass-normalised mode shapes of ``K phi = w^2 M phi``.

    Parameters
    ----------
    K, M : sparse matrices
        Reduced (constrained) stiffness (N/m) and mass (kg), symmetric.
    count : int
        Number of modes.

    Returns
    -------
    freq_hz : ndarray, shape (count,)
        Frequencies, Hz, ascending.
    shapes : ndarray, shape (n, count)
        Mode shapes with ``phi^T M phi = 1``.
    """
    n = K.shape[0]
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count!r}")
    count = min(count, n)
    if n <= _DENSE_LIMIT:
        Kd = K.toarray() if sp.issparse(K) else np.asarray(K)
        Md = M.toarray() if sp.issparse(M) else np.asarray(M)
        Kd = 0.5 * (Kd + Kd.T)
        Md = 0.5 * (Md + Md.T)
        w2, phi = sla.eigh(Kd, Md, subset_by_index=[0, count - 1])
    else:
        w2, phi = spla.eigsh(K.tocsc(), k=count, M=M.tocsc(), sigma=0.0, which="LM")
        order = np.argsort(w2)
        w2, phi = w2[order], phi[:, order]
    if np.any(w2 <= 0):
        raise ValueError(
            f"the structure has a zero or negative eigenvalue ({w2.min():.3e} rad^2/s^2): "
            "it is a mechanism or buckled; check supports and ties"
        )
    return np.sqrt(w2) / (2 * np.pi), phi


def rayleigh_from_modes(f1: float, f2: float, zeta1: float, zeta2: float) -> tuple[float, float]:
    """Rayleigh constants ``(alpha, beta)`` giving damping ratios ``zeta1, zeta2`` at ``f1, f2`` (Hz).

    ``zeta = alpha / (2 w) + beta w / 2`` at each of the two circular frequencies.
    """
    if not (f1 > 0 and f2 > 0 and f1 != f2):
        raise ValueError(f"Rayleigh damping needs two distinct positive frequencies, got {f1!r}, {f2!r} Hz")
    w1, w2 = 2 * np.pi * f1, 2 * np.pi * f2
    A = np.array([[1 / (2 * w1), w1 / 2], [1 / (2 * w2), w2 / 2]])
    alpha, beta = np.linalg.solve(A, [zeta1, zeta2])
    return float(alpha), float(beta)


def rayleigh_ratio(alpha: float, beta: float, f: np.ndarray | float) -> np.ndarray:
    """Damping ratio of Rayleigh damping at frequency ``f`` (Hz)."""
    w = 2 * np.pi * np.asarray(f, dtype=float)
    return alpha / (2 * w) + beta * w / 2
