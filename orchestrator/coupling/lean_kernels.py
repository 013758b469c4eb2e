"""The compiled interface algebra of one Gauss-Seidel coupling iteration (numba, optional).

Two functions over preallocated arrays, each one compiled call (:class:`~.lean.LeanCoupling`
drives them):

* :func:`accept_and_predict`: the converged forces of a step into the history, and the next
  step's prediction (the extrapolation of :func:`~.predictor.extrapolate`, the same operations
  in the same order);
* :func:`iteration`: the residual, its norms and the convergence test, and Newton's update
  ``x <- x + (I - J)^-1 (x~ - x)`` with ``J = Jv Jb`` (the vehicles' and the bridge's step
  Jacobians), its LU factors kept for the step.

Plain Python functions where numba is missing (the caller then uses the generic engine: their
loops are too slow uncompiled); the tests call them uncompiled against numpy and LAPACK.
"""
from __future__ import annotations

import math

import numpy as np

from trainbridge.models import jit as _jit
from trainbridge.models.jit import u

from .. import kernel_cache  # noqa: F401 (cached by the content of every kernel source)

#: Return codes of :func:`iteration`.
CONVERGED, UPDATED, NEEDS_JACOBIAN, AT_LIMIT, NON_FINITE, SINGULAR = 1, 0, 2, 3, -1, -2
#: ``state[0]`` of :func:`iteration`: no Jacobian this step, a fresh one to factorise, factors ready.
NO_JACOBIAN, FRESH_JACOBIAN, FACTORISED = 0, 1, 2
#: Layout of the ``opts`` array of :func:`iteration`.
OPT_RTOL, OPT_ATOL, OPT_FLOOR, OPT_MIN_IT, OPT_MAX_IT, OPT_MAX_NORM, OPT_PIECEWISE, OPT_NEWTON = range(8)
N_OPTS = 8


def _compiled(fn):
    # no fastmath: the same roundings as the numpy reference where the operations are the same
    return _jit.njit(cache=True, nogil=True)(fn) if _jit.njit is not None else fn


@_compiled
def accept_and_predict(hist, n_hist, order, F, x, state):
    """Push ``F`` into ``hist`` and write the prediction of the next step into ``x``.

    Parameters
    ----------
    hist : ndarray (3, K)
        Past converged forces, N, newest first (row 0); shifted down by one.
    n_hist : int
        Rows of ``hist`` that hold values before the push.
    order : int
        Extrapolation order (0, 1 or 2), lowered at start-up as :func:`~.predictor.extrapolate` does.
    F : ndarray (K,)
        The step's converged forces, N.
    x : ndarray (K,)
        Out: the next step's prediction, N.
    state : ndarray of int64 (1,)
        Out: reset to :data:`NO_JACOBIAN` (a new step).

    Returns
    -------
    int
        Rows of ``hist`` that hold values now (at most 3).
    """
    K = F.shape[0]
    for i in range(K):
        hist[2, i] = hist[1, i]
        hist[1, i] = hist[0, i]
        hist[0, i] = F[i]
    n = min(n_hist + 1, 3)
    used = min(order, n - 1)
    for i in range(K):
        if used == 0:
            x[i] = hist[0, i]
        elif used == 1:
            x[i] = 2.0 * hist[0, i] + (-1.0) * hist[1, i]
        else:
            x[i] = (3.0 * hist[0, i] + (-3.0) * hist[1, i]) + 1.0 * hist[2, i]
    state[0] = 0
    return n


@_compiled
def _interface_matrix(Jv, Jb, M):
    """``M = I - Jv Jb`` (K, K); the zeros of the block-diagonal ``Jv`` (K, 2K) are skipped."""
    K, n = Jv.shape
    for i in range(K):
        for c in range(K):
            M[i, c] = 0.0
        for j in range(n):
            a = Jv[i, j]
            if a != 0.0:
                for c in range(K):
                    M[i, c] += a * Jb[j, c]
        for c in range(K):
            M[i, c] = -M[i, c]
        M[i, i] += 1.0


@_compiled
def _factorise(M, piv):
    """LU factors of ``M`` in place with partial pivoting (row ``k`` swapped with ``piv[k]``);
    False if a pivot is zero (``M`` singular)."""
    K = M.shape[0]
    for k in range(K):
        p, big = k, abs(M[k, k])
        for i in range(k + 1, K):
            if abs(M[i, k]) > big:
                p, big = i, abs(M[i, k])
        piv[k] = p
        if big == 0.0:
            return False
        if p != k:
            for c in range(K):
                M[k, c], M[p, c] = M[p, c], M[k, c]
        inv = 1.0 / M[k, k]
        uk = u(k)
        for i in range(k + 1, K):
            ui = u(i)
            f = M[ui, uk] * inv
            M[ui, uk] = f
            if f != 0.0:
                for c in range(uk + u(1), u(K)):  # unsigned: no negative-index branch, the loop vectorises
                    M[ui, c] -= f * M[uk, c]
    return True


@_compiled
def _solve(M, piv, r, d):
    """``d`` = the solution of ``LU d = P r`` for the factors of :func:`_factorise`."""
    K = M.shape[0]
    for i in range(K):
        d[i] = r[i]
    for k in range(K):
        p = piv[k]
        if p != k:
            d[k], d[p] = d[p], d[k]
    for i in range(K):
        s = d[i]
        for c in range(i):
            s -= M[i, c] * d[c]
        d[i] = s
    for i in range(K - 1, -1, -1):
        s = d[i]
        for c in range(i + 1, K):
            s -= M[i, c] * d[c]
        d[i] = s / M[i, i]


@_compiled
def iteration(it, state, x, Ft, r, Jv, Jb, M, piv, d, opts, out):
    """The algebra of coupling iteration ``it`` (1-based) after both subsystems answered.

    Parameters
    ----------
    it : int
    state : ndarray of int64 (1,)
        :data:`NO_JACOBIAN`, :data:`FRESH_JACOBIAN` (``Jb`` was just read) or
        :data:`FACTORISED`; updated.
    x : ndarray (K,)
        The forces handed to the bridge, N; overwritten by the next iterate on an update.
    Ft : ndarray (K,)
        The vehicles' answer ``x~``, N.
    r : ndarray (K,)
        Out: ``x~ - x``, N.
    Jv : ndarray (K, 2K)
        ``dF / d[z; zd]`` of the vehicles, N/m and N s/m.
    Jb : ndarray (2K, K)
        ``d[z; zd] / dF`` of the bridge, m/N and m/(N s).
    M, piv, d : ndarray (K, K), int64 (K,), (K,)
        Work: the LU factors of ``I - Jv Jb`` (kept within the step), the pivots, the correction.
    opts : ndarray (8,)
        At :data:`OPT_RTOL` ... :data:`OPT_NEWTON`: relative and absolute tolerance (negative:
        not tested), the floor of the reference norm (N), minimum and maximum iterations, 1 for
        the max-norm (else the 2-norm), 1 if ``J`` may change between iterations (a piecewise
        affine map: asked again before every update), 1 for Newton's update (else none).
    out : ndarray (2,)
        Out: the 2-norm of ``r`` and the norm of ``x~`` the relative test uses, N.

    Returns
    -------
    int
        :data:`CONVERGED`, :data:`UPDATED`, :data:`NEEDS_JACOBIAN` (read ``Jb``, set
        ``state[0] = FRESH_JACOBIAN`` and call again), :data:`AT_LIMIT`, :data:`NON_FINITE` or
        :data:`SINGULAR`.
    """
    K = x.shape[0]
    s2, m, f2, fm = 0.0, 0.0, 0.0, 0.0
    for i in range(K):
        ri = Ft[i] - x[i]
        r[i] = ri
        s2 += ri * ri
        m = max(m, abs(ri))
        f2 += Ft[i] * Ft[i]
        fm = max(fm, abs(Ft[i]))
    rn2 = math.sqrt(s2)
    out[0] = rn2
    if not math.isfinite(rn2):
        return -1
    use_max = opts[5] != 0.0
    rn = m if use_max else rn2
    fn = fm if use_max else math.sqrt(f2)
    out[1] = fn
    ok = it >= opts[3]
    if opts[0] >= 0.0:
        ok = ok and rn <= opts[0] * max(fn, opts[2])
    if opts[1] >= 0.0:
        ok = ok and rn <= opts[1]
    if ok:
        return 1
    if it >= opts[4]:
        return 3
    if opts[7] == 0.0:  # no acceleration: the answer is the next iterate
        for i in range(K):
            x[i] = Ft[i]
        return 0
    if state[0] == 0:
        return 2
    if state[0] == 1:
        _interface_matrix(Jv, Jb, M)
        if not _factorise(M, piv):
            return -2
        state[0] = 0 if opts[6] != 0.0 else 2
    _solve(M, piv, r, d)
    for i in range(K):
        x[i] += d[i]
    return 0


def options(relative: float | None, absolute: float | None, floor: float, min_iterations: int,
            max_iterations: int, max_norm: bool, piecewise: bool, newton: bool) -> np.ndarray:
    """The ``opts`` array of :func:`iteration` (a tolerance of None is not tested)."""
    out = np.zeros(N_OPTS)
    out[OPT_RTOL] = -1.0 if relative is None else float(relative)
    out[OPT_ATOL] = -1.0 if absolute is None else float(absolute)
    out[OPT_FLOOR] = float(floor)
    out[OPT_MIN_IT], out[OPT_MAX_IT] = float(min_iterations), float(max_iterations)
    out[OPT_MAX_NORM], out[OPT_PIECEWISE], out[OPT_NEWTON] = float(max_norm), float(piecewise), float(newton)
    return out
