"""The compiled contact system of a step: elimination, and the active set of unilateral contact.

See :mod:`~trainbridge.models.contact.laws` for the law and
:func:`~trainbridge.models.contact.laws.active_set_solve` for the same algebra written with numpy
(the reference the tests hold this one to).
"""
from __future__ import annotations

from ..jit import jit as _jit
from ..jit import u as _u


@_jit
def gauss_solve(S, rhs, F):
    """``F = S^-1 rhs`` by elimination with partial pivoting (``S`` and ``rhs`` overwritten).

    Returns False if ``S`` is singular.
    """
    n = S.shape[0]
    for k in range(n):
        p = k
        big = abs(S[k, k])
        for i in range(k + 1, n):
            if abs(S[i, k]) > big:
                big, p = abs(S[i, k]), i
        if big == 0.0:
            return False
        if p != k:
            for j in range(k, n):
                S[k, j], S[p, j] = S[p, j], S[k, j]
            rhs[k], rhs[p] = rhs[p], rhs[k]
        inv = 1.0 / S[k, k]
        for i in range(k + 1, n):
            f = S[i, k] * inv
            if f != 0.0:
                for j in range(k + 1, n):
                    S[i, _u(j)] -= f * S[k, _u(j)]
                rhs[i] -= f * rhs[k]
    for k in range(n - 1, -1, -1):
        s = rhs[k]
        for j in range(k + 1, n):
            s -= S[k, _u(j)] * F[_u(j)]
        F[k] = s / S[k, k]
    return True


@_jit
def _unilateral_system(Bsp, A_z, A_zd, m_w, V, F0, r, r1, r2, Q, P3, air, hvw, haw, S, rhs):
    """``S X = rhs`` with ``X`` a contact wheel's force or a flying wheel's displacement.

    The contact law ``F = F0 + A_z z + A_zd zd + m_w zdd`` with the rail motion (eqs. 17-19 under
    ``d = d* - Keff^-1 N_b^T F``) for the wheels in contact and the wheel's own Newmark motion
    (``zd = cv z + hv``, ``zdd = ca z + ha``, ``F = 0``) for those in the air: the rows of
    ``B = [on_N, on_dN, on_d2N]`` touch only the rail motion of wheels in contact, and a flying
    wheel's column is ``-on_N``. With no wheel in the air it is the bilateral system.
    """
    na = F0.shape[0]
    indptr, indices, data = Bsp
    for ai in range(na):
        for b in range(na):
            S[ai, _u(b)] = 0.0
        if air[ai]:
            s = F0[ai] + m_w[ai] * haw[ai]
        else:
            S[ai, ai] = 1.0
            s = F0[ai] + m_w[ai] * (P3[0, ai, 2] + 2.0 * V * P3[1, ai, 1] + V * V * r2[ai])
        for p in range(indptr[ai], indptr[ai + 1]):
            col = indices[p]
            qq = col // na
            k = col - qq * na
            val = data[p]
            if air[k]:
                if qq == 0:
                    S[ai, k] -= val
            else:
                s += val * P3[qq, k, 0]
                for b in range(na):
                    if not air[b]:
                        S[ai, _u(b)] += val * Q[qq, k, _u(b)]
        for b in range(na):
            if air[b]:
                s += A_zd[ai, _u(b)] * hvw[_u(b)]
            else:
                s += A_zd[ai, _u(b)] * (P3[0, _u(b), 1] + V * r1[_u(b)]) + A_z[ai, _u(b)] * r[_u(b)]
        rhs[ai] = s


@_jit
def _landing_rows(m_w, h, ca, cv, V, r1, r2, Q, P3, air, landing, hvw, haw, S, rhs):
    """The landing impulse in the rows of wheels back on the rail in this step.

    A plastic impact gives the wheel the rail's velocity, so its contact force carries
    ``m_w (zd_rail - v) / h`` beyond the law, the impulse the rail receives; ``v`` is its free
    flight under the vehicle's force ``F_car`` of the same solution, ``cv (-F_car / m_w - ha) / ca
    + hv``. The row becomes ``F = g F_car + m_w zdd + (m_w / h)(zd_rail - hv + cv ha / ca)`` with
    ``g = 1 + cv / (h ca)``: of the law's row, ``F_car``'s part scaled by ``g``.
    """
    na = rhs.shape[0]
    g = 1.0 + cv / (h * ca)
    for ai in range(na):
        if landing[ai] != 0.0 and m_w[ai] > 0.0:  # a massless wheel carries no impulse
            lam = m_w[ai] / h
            for b in range(na):
                bu = _u(b)
                if air[b]:
                    S[ai, bu] *= g
                else:
                    d = 1.0 if b == ai else 0.0
                    gzdd = ca * Q[0, ai, bu] + 2.0 * V * cv * Q[1, ai, bu] + V * V * Q[2, ai, bu]
                    gzd = cv * Q[0, ai, bu] + V * Q[1, ai, bu]
                    S[ai, bu] = d + g * (S[ai, bu] - d) - (g - 1.0) * m_w[ai] * gzdd + lam * gzd
            zd0 = cv * P3[0, ai, 0] + V * P3[1, ai, 0] + P3[0, ai, 1] + V * r1[ai]
            zdd0 = (ca * P3[0, ai, 0] + P3[0, ai, 2] + 2.0 * V * (cv * P3[1, ai, 0] + P3[1, ai, 1])
                    + V * V * (P3[2, ai, 0] + r2[ai]))
            rhs[ai] = g * rhs[ai] - (g - 1.0) * m_w[ai] * zdd0 + lam * (zd0 - hvw[ai] + cv * haw[ai] / ca)


@_jit
def active_set_step(Bsp, A_z, A_zd, m_w, coef, F0, r, r1, r2, Q, P3, air, wst, passes, h, S, rhs, X, F, z, zd,
                    work):
    """The contact forces and wheel motions of one step with unilateral contact.

    Starting from the set of flying wheels ``air`` (int8, na; updated), solve
    :func:`_unilateral_system`, then release wheels in contact whose force came out tensile and
    put back flying wheels that came out below the rail while coming down onto it, each wheel at
    most once, until the set holds (at most ``passes`` solves; the last one is kept).

    Parameters
    ----------
    Bsp : tuple (indptr, indices, data)
        CSR of ``[on_N, on_dN, on_d2N]`` (na, 3 na; N/m, N, N m).
    A_z, A_zd : ndarray (na, na)
        The condensed contact law's stiffness (N/m) and damping (N s/m).
    m_w : ndarray (na,)
        Wheel masses, kg.
    coef : ndarray (9,)
        As in :func:`~trainbridge.models.solvers.coupled_kernels.newmark_block` (``ca, cv, speed`` and the
        history coefficients).
    F0 : ndarray (na,)
        State part of the contact law, N.
    r, r1, r2 : ndarray (na,)
        Irregularity under the wheels (m, -, 1/m).
    Q, P3 : ndarray (3, na, na), (3, na, 3)
        As in :func:`~trainbridge.models.contact.laws.active_set_solve`.
    air : ndarray of int8 (na,)
        Wheels in the air at the start of the step; overwritten with those over it.
    passes : int
        Solves at most.
    wst : ndarray (3, na)
        Each wheel's ``z, zd, zdd`` at the start of the step, overwritten with the end (m, m/s,
        m/s^2): the rail's for a wheel in contact, its own in the air.
    F, z, zd : ndarray (na,)
        Out: contact forces (N; 0 in the air) and the wheel motion the vehicles' upper DOFs see.
    h : float
        Step, s (the landing impulse of :func:`_landing_rows` is spread over it).
    S, rhs, X : work space (na, na), (na,), (na,); ``work`` (8, na).

    Returns
    -------
    bool
        False if a contact system was singular.
    """
    ca, cv, V = coef[0], coef[1], coef[2]
    na = F0.shape[0]
    hvw, haw, zr, zdr, zddr = work[0], work[1], work[2], work[3], work[4]
    flip, switched, landing = work[5], work[6], work[7]
    for ai in range(na):
        switched[ai] = 0.0
        landing[ai] = 0.0
        haw[ai] = coef[3] * wst[0, ai] + coef[4] * wst[1, ai] + coef[5] * wst[2, ai]
        hvw[ai] = coef[6] * wst[0, ai] + coef[7] * wst[1, ai] + coef[8] * wst[2, ai]
    for it in range(passes):
        _unilateral_system(Bsp, A_z, A_zd, m_w, V, F0, r, r1, r2, Q, P3, air, hvw, haw, S, rhs)
        _landing_rows(m_w, h, ca, cv, V, r1, r2, Q, P3, air, landing, hvw, haw, S, rhs)
        if not gauss_solve(S, rhs, X):
            return False
        for ai in range(na):
            F[ai] = 0.0 if air[ai] else X[ai]
        changed = False
        for ai in range(na):  # the rail under every wheel, eqs. 17-19 with d = d* - Keff^-1 N_b^T F
            s0 = 0.0
            s1 = 0.0
            s2 = 0.0
            for b in range(na):
                bu = _u(b)
                s0 += Q[0, ai, bu] * F[bu]
                s1 += Q[1, ai, bu] * F[bu]
                s2 += Q[2, ai, bu] * F[bu]
            zr[ai] = P3[0, ai, 0] + r[ai] - s0
            zdr[ai] = cv * (P3[0, ai, 0] - s0) + V * (P3[1, ai, 0] - s1) + P3[0, ai, 1] + V * r1[ai]
            zddr[ai] = (ca * (P3[0, ai, 0] - s0) + P3[0, ai, 2] + 2.0 * V * (cv * (P3[1, ai, 0] - s1) + P3[1, ai, 1])
                        + V * V * (P3[2, ai, 0] - s2 + r2[ai]))
            if switched[ai] != 0.0:
                flip[ai] = 0.0
            elif air[ai]:  # below the rail and coming down onto it: it has landed
                flip[ai] = 1.0 if X[ai] < zr[ai] and cv * X[ai] + hvw[ai] < zdr[ai] else 0.0
            else:  # tensile: it leaves the rail
                flip[ai] = 1.0 if X[ai] < 0.0 else 0.0
            changed = changed or flip[ai] != 0.0
        if not changed:
            break
        if it < passes - 1:
            for ai in range(na):
                if flip[ai] != 0.0:
                    if air[ai]:  # it lands
                        landing[ai] = 1.0
                    air[ai] = 1 - air[ai]
                    switched[ai] = 1.0
    for ai in range(na):
        if air[ai]:
            zeta = X[ai]
            wst[0, ai], wst[1, ai], wst[2, ai] = zeta, cv * zeta + hvw[ai], ca * zeta + haw[ai]
        else:
            wst[0, ai], wst[1, ai], wst[2, ai] = zr[ai], zdr[ai], zddr[ai]
        z[ai], zd[ai] = wst[0, ai], wst[1, ai]
    return True
