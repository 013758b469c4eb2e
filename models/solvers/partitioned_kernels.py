"""The bridge's side of a partitioned step as compiled loops (numba): history, wheel map, end state.

The algebra is that of :class:`~trainbridge.models.solvers.partitioned.BridgeStepper` (which stays
as the reference written with numpy), built from the pieces of the coupled solver's compiled step
(:mod:`~trainbridge.models.solvers.coupled_kernels`), so that both solvers compute the deck
interpolation, the contact compliance and the rail terms with the same lines:

* :func:`history`: ``hv, ha`` of the start-of-step state and ``d* = -Keff^-1 (M ha + C hv)``;
* :func:`wheel_map`: the step's affine map ``[z; zd; zdd; F_c] = A F + b`` of the wheelset forces;
* :func:`wheel_factors`, :func:`wheel_outputs`, :func:`wheel_jacobian`: the same map factored,
  its outputs under given forces and its Jacobian rows, made only when asked for;
* :func:`finish`: the end-of-step state under the contact forces ``F_c``.

The arrays are the named tuples of :mod:`~trainbridge.models.solvers.kernel_args`; nothing is
stored between calls. Only Newmark (whose end state is the evaluation point) is compiled.
"""
from __future__ import annotations

import numpy as np

from ..contact.rail import rail_acceleration, rail_elevation, rail_velocity
from ..jit import jit as _jit
from ..jit import u as _u
from .coupled_kernels import _band_solve, _csr_matvec, _deck_correction, _deck_values, _history, _wheel_compliance
from .coupled_kernels import _wheel_rows, deck_block

#: What :func:`wheel_map` returns when the wheelsets' contact system is singular.
SINGULAR = -1


@_jit
def history(coef, bridge, d, v, a):
    """``(hv, ha, d_star)`` of the state ``d, v, a``: the integrator's histories and the displacement
    under no contact force, ``d* = -Keff^-1 (M ha + C hv)`` (new arrays).

    Parameters
    ----------
    coef : StepCoefficients
    bridge : BridgeArrays
    d, v, a : ndarray (n,)
        Displacement (m), velocity (m/s), acceleration (m/s^2) of every DOF (or mode).
    """
    n = d.shape[0]
    hah = np.empty(2 * n)  # [ha, hv]: one product with [M C]
    ha, hv = hah[:n], hah[n:]
    _history(coef, d, v, a, ha, hv)
    rhs = np.empty(n)
    _csr_matvec(bridge.mc, hah, rhs, -1.0, False)
    d_star = np.empty(n)
    _band_solve(bridge.band, bridge.perm, rhs, d_star, np.empty(n))
    return hv, ha, d_star


@_jit
def wheel_map(coef, bridge, deck, hist, axles, w, A, b):
    """The step's affine map of the wheelset forces ``F`` (N): ``[z; zd; zdd; F_c] = A F + b``.

    As :meth:`~trainbridge.models.solvers.partitioned.BridgeStepper.wheel_map`: with ``Qq`` the
    ``N_b, N_b', N_b''`` rows of the contact compliance on the deck window and ``H`` the rail's
    acceleration per unit contact force (eq. 19), ``F_c = S^-1 (F + m_w e)`` with
    ``S = I + m_w H`` and ``e`` the rail acceleration under no contact force.

    Parameters
    ----------
    coef : StepCoefficients
    bridge : BridgeArrays
    deck : DeckArrays
    hist : History
        Of the step's start state.
    axles : Axles
        Positions, speeds, wheelset masses and the irregularity under the wheels.
    w : MapWork
        Work space (its deck rows hold the wheels' deck interpolation on return).
    A : ndarray (4 na, na)
    b : ndarray (4 na,)
        Overwritten with the map.

    Returns
    -------
    int
        0, or :data:`SINGULAR` (``A`` and ``b`` then undefined).
    """
    na = axles.x.shape[0]
    _rail_rows(coef, bridge, deck, hist, axles, w, w.H, b)
    H = w.H
    for ai in range(na):
        w.rhs[ai] = axles.m_w[ai] * b[2 * na + ai]
    if not _inverse_into(H[2], axles.m_w, w.M, A[3 * na :], w.Yt[0]):  # Yt: free once Q is made
        return SINGULAR
    S_inv = A[3 * na :]
    for ai in range(na):  # c = S^-1 (m_w e)
        s = 0.0
        for bj in range(na):
            s += S_inv[ai, _u(bj)] * w.rhs[_u(bj)]
        b[3 * na + ai] = s
    for q in range(3):  # rows -Hq S^-1 and b -= Hq c
        for ai in range(na):
            row = A[q * na + ai]
            row[:] = 0.0
            s = 0.0
            for k in range(na):
                h = H[q, ai, _u(k)]
                s += h * b[3 * na + k]
                for bj in range(na):
                    row[_u(bj)] -= h * S_inv[_u(k), _u(bj)]
            b[q * na + ai] -= s
    return 0


@_jit
def rail_parts(coef, bridge, deck, hist, axles, w, H, b):
    """The rail's side of a step (:func:`_rail_rows`), for
    :meth:`~trainbridge.models.solvers.partitioned.BridgeStepper.rail_parts`: ``H`` (3, na, na)
    and ``b`` (3 na,) overwritten."""
    _rail_rows(coef, bridge, deck, hist, axles, w, H, b)


@_jit
def _rail_rows(coef, bridge, deck, hist, axles, w, H, b):
    """The rail's side of a step before the wheelsets' contact system: ``H`` (3, na, na), the
    ``z, zd, zdd`` rows of the contact compliance per unit contact force, and ``b[:3 na]``, the
    rail motion ``z0, zd0, e`` under no contact force (eqs. 17-19 on the deck window; ``w``'s deck
    rows, compliance and deck values are overwritten)."""
    na = axles.x.shape[0]
    deck_block(axles.x.reshape(1, na), deck.ends, deck.index, deck.dmap, deck.n, deck.tol, w.dd, w.S, w.window)
    dd, S = w.dd[0], w.S[0]
    lo, hi = w.window[0, 0], w.window[0, 1]
    _wheel_compliance(dd, S, lo, hi, bridge.Zdd, w.Y, w.Yt, w.Q)
    _deck_values(bridge.deck, lo, hi, hist.d_star, hist.hv, hist.ha, w.dv)
    _wheel_rows(dd, S, w.dv, w.P3)
    ca, cv = coef.ca, coef.cv
    P3, Q = w.P3, w.Q
    for ai in range(na):
        V = axles.speed[ai]
        p0, p1, p2 = P3[0, ai, 0], P3[1, ai, 0], P3[2, ai, 0]  # N_b, N_b', N_b'' of d*
        b[ai] = rail_elevation(p0, axles.r[ai])
        b[na + ai] = rail_velocity(cv, p0, p1, P3[0, ai, 1], V, axles.r1[ai])
        e = rail_acceleration(ca, cv, p0, p1, p2, P3[1, ai, 1], P3[0, ai, 2], V, axles.r2[ai])
        b[2 * na + ai] = e
        for bj in range(na):  # the compliance rows per unit contact force: no history, no irregularity
            q0, q1, q2 = Q[0, ai, _u(bj)], Q[1, ai, _u(bj)], Q[2, ai, _u(bj)]
            H[0, ai, _u(bj)] = q0
            H[1, ai, _u(bj)] = rail_velocity(cv, q0, q1, 0.0, V, 0.0)
            H[2, ai, _u(bj)] = rail_acceleration(ca, cv, q0, q1, q2, 0.0, 0.0, V, 0.0)


@_jit
def _inverse(H2, m_w, M, out):
    """``out = (I + diag(m_w) H2)^-1`` (:func:`_inverse_into` with a row of its own); False if singular."""
    return _inverse_into(H2, m_w, M, out, np.empty(m_w.shape[0]))


@_jit
def _inverse_into(H2, m_w, M, out, row):
    """``out = (I + diag(m_w) H2)^-1`` by Gauss-Jordan elimination with partial pivoting (``M``
    work, overwritten; ``row`` (na,) work, an array apart from ``out``); False if singular.

    At step ``k`` only the columns of ``M`` right of ``k`` are updated: those left of it (and
    column ``k`` once it is the pivot's) are never read again, by the pivots, the multipliers
    or ``out``, so ``out`` is what the full update gives, at half the work on ``M``. The pivot
    row of ``out`` is read from its copy in ``row``, which lets the compiler vectorise the
    update of the other rows (it cannot tell rows of one array apart).
    """
    na = m_w.shape[0]
    for i in range(na):
        for k in range(na):
            M[i, _u(k)] = m_w[i] * H2[i, _u(k)]
            out[i, _u(k)] = 0.0
        M[i, i] += 1.0
        out[i, i] = 1.0
    for k in range(na):
        p = k
        big = abs(M[k, k])
        for i in range(k + 1, na):
            if abs(M[i, k]) > big:
                big, p = abs(M[i, k]), i
        if big == 0.0:
            return False
        if p != k:
            for j in range(k, na):
                M[k, _u(j)], M[p, _u(j)] = M[p, _u(j)], M[k, _u(j)]
            for j in range(na):
                out[k, _u(j)], out[p, _u(j)] = out[p, _u(j)], out[k, _u(j)]
        inv = 1.0 / M[k, k]
        for j in range(k + 1, na):
            M[k, _u(j)] *= inv
        for j in range(na):
            out[k, _u(j)] *= inv
            row[_u(j)] = out[k, _u(j)]
        for i in range(na):
            f = M[i, k]
            if i != k and f != 0.0:
                for j in range(k + 1, na):
                    M[i, _u(j)] -= f * M[k, _u(j)]
                for j in range(na):
                    out[i, _u(j)] -= f * row[_u(j)]
    return True


@_jit
def wheel_factors(coef, bridge, deck, hist, axles, w, f):
    """The step's wheelset contact system factored (``f``, a
    :class:`~trainbridge.models.solvers.kernel_args.ContactFactors`, overwritten):
    what :func:`wheel_map` inverts, LU-factored instead, so that a step costs two triangular solves
    and three small products (:func:`wheel_outputs`) and the Jacobian is made only when asked for
    (:func:`wheel_jacobian`).

    Parameters are those of :func:`wheel_map` but ``f``. Returns 0, or :data:`SINGULAR`.
    """
    na = axles.x.shape[0]
    _rail_rows(coef, bridge, deck, hist, axles, w, f.H, f.b)
    for ai in range(na):
        f.b[3 * na + ai] = axles.m_w[ai] * f.b[2 * na + ai]
    return 0 if _lu_into(f.H[2], axles.m_w, f.lu, f.piv) else SINGULAR


@_jit
def _lu_into(H2, m_w, lu, piv):
    """``lu, piv``: the LU factors of ``S = I + diag(m_w) H2`` (:func:`lu_factor`); False if singular."""
    na = m_w.shape[0]
    for i in range(na):
        for k in range(na):
            lu[i, _u(k)] = m_w[i] * H2[i, _u(k)]
        lu[i, i] += 1.0
    return lu_factor(lu, piv, na)


@_jit
def lu_factor(lu, piv, n):
    """The leading ``n x n`` block of ``lu`` LU-factored in place with partial pivoting (row ``k``
    exchanged with row ``piv[k]`` before step ``k``, as LAPACK's getrf; unit lower triangle below
    the diagonal); False if singular."""
    for k in range(n):
        p = k
        big = abs(lu[k, k])
        for i in range(k + 1, n):
            if abs(lu[i, k]) > big:
                big, p = abs(lu[i, k]), i
        if big == 0.0:
            return False
        piv[k] = p
        if p != k:
            for j in range(n):
                lu[k, _u(j)], lu[p, _u(j)] = lu[p, _u(j)], lu[k, _u(j)]
        inv = 1.0 / lu[k, k]
        for i in range(k + 1, n):
            m = lu[i, k] * inv
            lu[i, k] = m
            if m != 0.0:
                for j in range(k + 1, n):
                    lu[i, _u(j)] -= m * lu[k, _u(j)]
    return True


@_jit
def lu_solve(lu, piv, n, x):
    """``x`` (its first ``n`` entries) overwritten with ``S^-1 x`` from :func:`lu_factor`'s factors."""
    for k in range(n):
        p = piv[k]
        if p != k:
            x[k], x[p] = x[p], x[k]
    for i in range(n):  # L (unit diagonal)
        s = x[i]
        for j in range(i):
            s -= lu[i, _u(j)] * x[_u(j)]
        x[i] = s
    for i in range(n - 1, -1, -1):  # U
        s = x[i]
        for j in range(i + 1, n):
            s -= lu[i, _u(j)] * x[_u(j)]
        x[i] = s / lu[i, i]


@_jit
def wheel_outputs(f, F, out):
    """The step's outputs ``[z; zd; zdd; F_c]`` (out, 4 na) under the wheelset forces ``F`` (N)
    from the factors ``f`` (:func:`wheel_factors`): ``S F_c = F + m_w e``, then
    ``[z; zd; zdd] = [z0; zd0; e] - H F_c``."""
    na = F.shape[0]
    b, H = f.b, f.H
    x = out[3 * na :]
    for i in range(na):
        x[i] = F[i] + b[3 * na + i]
    lu_solve(f.lu, f.piv, na, x)
    for q in range(3):
        for ai in range(na):
            s = b[q * na + ai]
            for j in range(na):
                s -= H[q, ai, _u(j)] * x[_u(j)]
            out[q * na + ai] = s


@_jit
def wheel_jacobian(f, T, J):
    """The step Jacobian ``J = d[z; zd]/dF = -[H0; H1] S^-1`` (2 na, na) from the factors ``f``
    (:func:`compliance_times_inverse` over every wheel; ``T`` (na, 2 na) work)."""
    na = f.lu.shape[0]
    on = np.arange(na)
    compliance_times_inverse(f.H, f.lu, f.piv, on, na, T, J)


@_jit
def compliance_times_inverse(H, lu, piv, on, n, T, J):
    """``J[:, on[:n]] = -[H0; H1][:, on[:n]] S^-1`` (2 na rows) with ``S`` the ``n x n`` system of
    the wheels ``on[:n]`` factored by :func:`lu_factor`; the other columns of ``J`` are left.

    ``X S = -H01`` with ``P S = L U`` is solved for all ``2 na`` rows at once on the transposed
    unknown ``T`` (at least n rows of 2 na; work), one row of ``T`` a column of ``X``, so that
    every update runs along a contiguous row: ``W U = -H01``, ``Y L = W``, ``X = Y P``. The updates
    take four rows of ``T`` at a time (:func:`_eliminate`): one load and store of the row per
    four products.
    """
    na = H.shape[1]
    m = 2 * na
    for j in range(n):  # W U = -H01: T[j] = (-H01[:, on[j]] - sum_i<j U[i, j] T[i]) / U[j, j]
        row = T[j]
        c = on[j]
        for q in range(2):
            for ai in range(na):
                row[q * na + ai] = -H[q, ai, c]
        _eliminate(row, T, lu[:, j], 0, j)
        inv = 1.0 / lu[j, j]
        for r in range(m):
            row[_u(r)] *= inv
    for i in range(n - 2, -1, -1):  # Y L = W: T[i] -= sum_j>i L[j, i] T[j]
        _eliminate(T[i], T, lu[:, i], i + 1, n)
    for k in range(n - 1, -1, -1):  # X = Y P: the column exchanges in reverse
        p = piv[k]
        if p != k:
            for r in range(m):
                T[k, _u(r)], T[p, _u(r)] = T[p, _u(r)], T[k, _u(r)]
    for r in range(m):
        for j in range(n):
            J[r, on[j]] = T[j, _u(r)]


@_jit
def _eliminate(row, T, c, lo, hi):
    """``row -= sum_{lo <= i < hi} c[i] T[i]``, four rows of ``T`` a pass."""
    m = row.shape[0]
    i = lo
    while i + 4 <= hi:
        c0, c1, c2, c3 = c[i], c[i + 1], c[i + 2], c[i + 3]
        t0, t1, t2, t3 = T[i], T[i + 1], T[i + 2], T[i + 3]
        for r in range(m):
            row[_u(r)] -= (c0 * t0[_u(r)] + c1 * t1[_u(r)]) + (c2 * t2[_u(r)] + c3 * t3[_u(r)])
        i += 4
    while i < hi:
        ci, ti = c[i], T[i]
        for r in range(m):
            row[_u(r)] -= ci * ti[_u(r)]
        i += 1


@_jit
def finish(coef, bridge, deck, hist, x, F_c, w):
    """The state at the end of a step taken with contact forces ``F_c`` (N) at ``x`` (m):
    ``d = d* - Keff^-1 N_b^T F_c``, ``d' = cv d + hv``, ``d'' = ca d + ha`` (new arrays).

    ``w`` is a :class:`~trainbridge.models.solvers.kernel_args.MapWork` (its deck rows are
    overwritten with those of ``x``).
    """
    na = x.shape[0]
    deck_block(x.reshape(1, na), deck.ends, deck.index, deck.dmap, deck.n, deck.tol, w.dd, w.S, w.window)
    n = hist.d_star.shape[0]
    corr = np.empty(n)
    _deck_correction(w.dd[0], w.S[0, 0], F_c, w.window[0, 0], w.window[0, 1], bridge.ZT, w.u, corr)
    d, v, a = np.empty(n), np.empty(n), np.empty(n)
    for i in range(n):
        di = hist.d_star[i] - corr[i]
        d[i] = di
        v[i] = coef.cv * di + hist.hv[i]
        a[i] = coef.ca * di + hist.ha[i]
    return d, v, a


@_jit
def responses(R, corr, residual, deck, d, x, F, w, out):
    """The monitored responses of one state: ``out = R d + correction(x) F`` (and, for a modal
    bridge with static correction, the truncated modes' static response to ``-N_b^T F``), as
    :class:`~trainbridge.models.solvers.coupled.ResponseRecorder` computes them.

    Parameters
    ----------
    R : CSR
        Response rows (of the DOFs, or of the modes: ``R Phi``).
    corr : Correction
        The point-load correction of nodal section forces
        (:class:`~trainbridge.models.bridge.responses.PointLoadCorrection`).
    residual : ndarray (n_dd + 1, n_resp) or (0, n_resp)
        The truncated modes' static response per unit deck load, or no rows for none.
    deck : DeckArrays
    d : ndarray (n,)
        The state's displacements (or modal coordinates).
    x, F : ndarray (na,)
        Wheel positions (m) and contact forces (N, downward positive).
    w : MapWork
        Work space (its deck rows are overwritten with those of ``x``).
    out : ndarray (n_resp,)
        Overwritten.
    """
    _csr_matvec(R, d, out, 1.0, False)
    na = x.shape[0]
    if residual.shape[0] > 0:
        deck_block(x.reshape(1, na), deck.ends, deck.index, deck.dmap, deck.n, deck.tol, w.dd, w.S, w.window)
        for ai in range(na):
            for i in range(4):
                s = w.S[0, 0, ai, i] * F[ai]
                if s != 0.0:
                    row = residual[w.dd[0, ai, i]]
                    for r in range(out.shape[0]):
                        out[r] -= s * row[_u(r)]
    for j in range(corr.rows.shape[0]):
        xa, xb = corr.span[j, 0], corr.span[j, 1]
        L = xb - xa
        total = 0.0
        for ai in range(na):
            if x[ai] > xa and x[ai] < xb:
                total += _hermite(corr.column[j], (x[ai] - xa) / L, L) * F[ai]
        out[corr.rows[j]] += corr.sign[j] * total


@_jit
def _hermite(column, xi, L):
    """Hermite function ``column`` (0-3) of eq. (15) at ``xi`` on an element of length ``L`` (m)."""
    x2 = xi * xi
    x3 = x2 * xi
    if column == 0:
        return 1 - 3 * x2 + 2 * x3
    if column == 1:
        return L * (xi - 2 * x2 + x3)
    if column == 2:
        return 3 * x2 - 2 * x3
    return L * (x3 - x2)
