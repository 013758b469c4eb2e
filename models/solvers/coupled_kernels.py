"""The coupled solver's step as compiled loops (numba): a block of Newmark steps in one call.

The algebra is that of :meth:`trainbridge.models.solvers.coupled.CoupledSolver.step` (which stays as the
reference written with numpy), done without temporaries or Python calls per step:

* the history right-hand side ``-(M ha + C hv)`` as one CSR product;
* ``d* = Keff^-1 rhs`` and ``Keff^-1 N_b^T F`` by the band Cholesky factor (two triangular band
  sweeps each) instead of a dense block of ``Keff^-1``;
* the contact compliance on the wheels, ``N_b^q Keff^-1 N_b^T``, from the 4 x 4 entries of the
  deck-restricted inverse that each pair of wheels touches (16 products per pair, not a product
  over the whole window);
* the contact law's coefficient blocks as a sparse matrix (a car's axles couple only among
  themselves);
* the small contact system by Gaussian elimination with partial pivoting.

Only Newmark-family schemes (whose end state is the evaluation point itself) are compiled;
Wilson's method goes through the numpy step.
"""
from __future__ import annotations

import logging

import numpy as np

from ..contact.compiled import active_set_step
from ..contact.compiled import gauss_solve as _gauss_solve
from ..jit import available
from ..jit import jit as _jit
from ..jit import u as _u

log = logging.getLogger(__name__)

__all__ = ["available", "deck_block", "newmark_block"]


@_jit
def _band_solve(abT, perm, b, x, y):
    """``x = A^-1 b`` with ``A[perm][:, perm] = U^T U``, ``abT[j, kd + i - j] = U[i, j]``.

    ``y`` is a work vector of the same length.
    """
    n, kd1 = abT.shape
    kd = kd1 - 1
    for j in range(n):  # U^T y = b[perm]
        s = b[perm[j]]
        k0 = kd - j if j < kd else 0
        base = j - kd  # abT[j, k] multiplies y[base + k]
        for k in range(k0, kd):
            s -= abT[j, _u(k)] * y[_u(base + k)]
        y[j] = s / abT[j, kd]
    for j in range(n - 1, -1, -1):  # U x' = y, column by column
        xj = y[j] / abT[j, kd]
        y[j] = xj
        k0 = kd - j if j < kd else 0
        base = j - kd
        for k in range(k0, kd):
            y[_u(base + k)] -= abT[j, _u(k)] * xj
    for j in range(n):
        x[perm[j]] = y[j]


@_jit
def _csr_matvec(A, x, out, scale, accumulate):
    """``out (+)= scale * A x`` with ``A = (indptr, indices, data)`` in CSR."""
    indptr, indices, data = A
    for i in range(len(indptr) - 1):
        s = 0.0
        for p in range(indptr[i], indptr[i + 1]):
            s += data[_u(p)] * x[_u(indices[_u(p)])]
        out[i] = out[i] + scale * s if accumulate else scale * s


@_jit
def _history(coef, d, v, a, ha, hv):
    """The integrator's ``ha``, ``hv`` of the start-of-step state (see :func:`newmark_block`)."""
    for i in range(d.shape[0]):
        ha[i] = coef[3] * d[i] + coef[4] * v[i] + coef[5] * a[i]
        hv[i] = coef[6] * d[i] + coef[7] * v[i] + coef[8] * a[i]


@_jit
def _wheel_compliance(dd, Sh, lo, hi, Zdd, Y, Yt, Q):
    """``Q[q] = N_b^q Keff^-1 N_b^T`` (na, na) on the deck window ``[lo, hi)``.

    ``Y[b] = Keff^-1 N_b^T`` of wheel ``b`` on the window (four contiguous rows of the symmetric
    ``Zdd`` combined), then each wheel's rows gather from it. ``Y`` (na, n_dd + 1) is work space.
    """
    na = dd.shape[0]
    n_dd = Zdd.shape[0] - 1
    for b in range(na):
        yb = Y[b]
        for e in range(lo, hi):
            yb[_u(e)] = 0.0
        for j in range(4):
            w = Sh[0, b, j]
            e = dd[b, j]
            if w != 0.0 and e < n_dd:
                zrow = Zdd[_u(e)]
                for g in range(lo, hi):
                    yb[_u(g)] += w * zrow[_u(g)]
    for e in range(lo, hi):  # transposed, so that a wheel's row of Q combines contiguous rows
        for b in range(na):
            Yt[_u(e), _u(b)] = Y[_u(b), _u(e)]
    for b in range(na):
        Yt[n_dd, _u(b)] = 0.0
    for qq in range(3):
        for ai in range(na):
            y0, y1, y2, y3 = Yt[_u(dd[ai, 0])], Yt[_u(dd[ai, 1])], Yt[_u(dd[ai, 2])], Yt[_u(dd[ai, 3])]
            w0, w1, w2, w3 = Sh[qq, ai, 0], Sh[qq, ai, 1], Sh[qq, ai, 2], Sh[qq, ai, 3]
            for b in range(na):
                bu = _u(b)
                Q[qq, ai, bu] = w0 * y0[bu] + w1 * y1[bu] + w2 * y2[bu] + w3 * y3[bu]


@_jit
def _deck_values(Dmap, lo, hi, d_star, hv, ha, dv):
    """``dv[e] = (d*, hv, ha)`` at deck-space DOF ``e`` of the window ``[lo, hi)``; ``Dmap`` (CSR,
    n_dd + 1 rows) gives a deck value from the state (a unit entry, or a row of mode shapes)."""
    indptr, indices, data = Dmap
    for e in range(lo, hi):
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for p in range(indptr[e], indptr[e + 1]):
            g = _u(indices[_u(p)])
            w = data[_u(p)]
            s0 += w * d_star[g]
            s1 += w * hv[g]
            s2 += w * ha[g]
        dv[e, 0] = s0
        dv[e, 1] = s1
        dv[e, 2] = s2
    n_dd = dv.shape[0] - 1
    dv[n_dd, 0] = dv[n_dd, 1] = dv[n_dd, 2] = 0.0  # the pad of restrained DOFs


@_jit
def _wheel_rows(dd, Sh, dv, P3):
    """``P3[q, a] = N_b^q`` of wheel ``a`` applied to ``d*``, ``hv`` and ``ha`` (deck values ``dv``)."""
    for qq in range(3):
        for ai in range(dd.shape[0]):
            s0 = 0.0
            s1 = 0.0
            s2 = 0.0
            for i in range(4):
                e = _u(dd[ai, i])
                w = Sh[qq, ai, i]
                s0 += w * dv[e, 0]
                s1 += w * dv[e, 1]
                s2 += w * dv[e, 2]
            P3[qq, ai, 0] = s0
            P3[qq, ai, 1] = s1
            P3[qq, ai, 2] = s2


@_jit
def _contact_system(Bsp, A_zd, m_w, V, F0, load, Q, P3, S, rhsF):
    """``S = I + B Q`` and its right-hand side (eqs. 17-19 with ``d = d* - Keff^-1 N_b^T F``)."""
    na = F0.shape[0]
    indptr, indices, data = Bsp
    for ai in range(na):
        for b in range(na):
            S[ai, _u(b)] = 0.0
        S[ai, ai] = 1.0
        s = F0[ai] + load[ai] + m_w[ai] * (P3[0, ai, 2] + 2.0 * V * P3[1, ai, 1])
        for p in range(indptr[ai], indptr[ai + 1]):
            col = indices[p]
            qq = col // na
            k = col - qq * na
            val = data[p]
            s += val * P3[qq, k, 0]
            for b in range(na):
                S[ai, _u(b)] += val * Q[qq, k, _u(b)]
        for b in range(na):
            s += A_zd[ai, _u(b)] * P3[0, _u(b), 1]
        rhsF[ai] = s


@_jit
def _deck_correction(dd, S0, F, lo, hi, ZT, u, corr):
    """``corr = Keff^-1 N_b^T F``: the wheel loads gathered per deck DOF of the window ``[lo, hi)``,
    then those columns of ``Keff^-1`` summed. ``u`` (n_dd + 1) is work space."""
    n_dd = ZT.shape[0]
    for e in range(lo, hi):
        u[_u(e)] = 0.0
    for ai in range(dd.shape[0]):
        for i in range(4):
            e = dd[ai, i]
            if e < n_dd:
                u[e] += S0[ai, i] * F[ai]
    corr[:] = 0.0
    n = corr.shape[0]
    for e in range(lo, hi):
        f = u[_u(e)]
        if f != 0.0:
            zrow = ZT[_u(e)]
            for g in range(n):
                corr[_u(g)] += f * zrow[_u(g)]


@_jit
def _meter_step(meter, coef, u, lo, hi, acc):
    """One Newmark step of the modes a deck-acceleration meter follows, under the wheel loads
    ``-N_b^T F`` gathered per deck DOF of the window (``u``); their accelerations into ``acc``."""
    PhiT, keff, damping, q, qd, qdd = meter
    ca, cv = coef[0], coef[1]
    for i in range(q.shape[0]):
        ha = coef[3] * q[i] + coef[4] * qd[i] + coef[5] * qdd[i]
        hv = coef[6] * q[i] + coef[7] * qd[i] + coef[8] * qdd[i]
        f = 0.0
        for e in range(lo, hi):
            f += u[_u(e)] * PhiT[i, _u(e)]
        qi = -(ha + damping[i] * hv + f) / keff[i]
        q[i] = qi
        qd[i] = cv * qi + hv
        qdd[i] = ca * qi + ha
        acc[i] = qdd[i]


@_jit
def deck_block(x, ends, deck_index, dmap, n, tol, dd, S, window):
    """The deck under the wheels of a block of steps, as :meth:`LinearBridge.deck_interpolation`
    (eq. 15) and :func:`~trainbridge.models.bridge.deck_table.deck_window` compute it, in one pass.

    ``x`` (m, na) axle positions, m; ``ends`` (n_deck, 2) element ends, ascending; ``deck_index``
    (n_deck, 4) reduced DOFs (``n`` if restrained); ``dmap`` reduced DOF -> deck space. Fills
    ``dd`` (m, na, 4) deck-space indices (``n_dd`` if restrained or off the deck), ``S`` (m, 3,
    na, 4) ``N, N', N''`` there (zero where not valid) and ``window`` (m, 2) ``[lo, hi)`` (``(0, 1)``
    if no DOF is touched).
    """
    m, na = x.shape
    n_el = ends.shape[0]
    x0, x1 = ends[0, 0], ends[n_el - 1, 1]
    n_dd = dmap[n]
    for c in range(m):
        lo, hi = n_dd + 1, -1
        for a in range(na):
            xa_ = x[c, a]
            on = xa_ >= x0 - tol and xa_ <= x1 + tol
            k = np.searchsorted(ends[:, 1], xa_)  # the first element whose right end is >= x
            k = min(max(k, 0), n_el - 1)
            xa, xb = ends[k, 0], ends[k, 1]
            L = xb - xa
            xi = min(max((xa_ - xa) / L, 0.0), 1.0)
            x2 = xi * xi
            x3 = x2 * xi
            N = (1 - 3 * x2 + 2 * x3, L * (xi - 2 * x2 + x3), 3 * x2 - 2 * x3, L * (x3 - x2))
            dN = ((-6 * xi + 6 * x2) / L, 1 - 4 * xi + 3 * x2, (6 * xi - 6 * x2) / L, 3 * x2 - 2 * xi)
            d2N = ((-6 + 12 * xi) / L ** 2, (-4 + 6 * xi) / L, (6 - 12 * xi) / L ** 2, (6 * xi - 2) / L)
            for i in range(4):
                g = deck_index[k, i]
                if on and g < n:
                    e = dmap[g]
                    dd[c, a, i] = e
                    S[c, 0, a, i], S[c, 1, a, i], S[c, 2, a, i] = N[i], dN[i], d2N[i]
                    lo = min(lo, e)
                    hi = max(hi, e + 1)
                else:
                    dd[c, a, i] = n_dd
                    S[c, 0, a, i] = S[c, 1, a, i] = S[c, 2, a, i] = 0.0
        if hi < 0:
            lo, hi = 0, 1
        window[c, 0], window[c, 1] = lo, hi


@_jit
def _vehicle_law(coef, vstate, veh, haq, hvq, hu, F0):
    """The vehicles' histories and the state part of the contact law, ``F0 = R + C_lu hv + P hu``
    (``hu = -(M_uu ha + C_uu hv)``)."""
    q, qd, qdd = vstate
    static, M_uu, C_uu, C_lu, P = veh[0], veh[1], veh[2], veh[3], veh[4]
    _history(coef, q, qd, qdd, haq, hvq)
    _csr_matvec(M_uu, haq, hu, -1.0, False)
    _csr_matvec(C_uu, hvq, hu, -1.0, True)
    F0[:] = static
    _csr_matvec(C_lu, hvq, F0, 1.0, True)
    _csr_matvec(P, hu, F0, 1.0, True)


@_jit
def _finish(cv, ca, d_star, corr, hv, ha, d, v, a, d_row):
    """The bridge state at the end of the step from ``d = d* - Keff^-1 N_b^T F`` (``corr``)."""
    for i in range(d.shape[0]):
        dt_i = d_star[i] - corr[i]
        d[i] = dt_i
        v[i] = cv * dt_i + hv[i]
        a[i] = ca * dt_i + ha[i]
        d_row[i] = dt_i


@_jit
def _rail_motion(cv, V, Q, P3, r, r1, F, z, zd, F_row):
    """The rail motion under the wheels (eqs. 17-18 with ``d = d* - Keff^-1 N_b^T F``), and the
    forces into their output row."""
    na = F.shape[0]
    for ai in range(na):
        s0 = 0.0
        s1 = 0.0
        for b in range(na):
            bu = _u(b)
            s0 += Q[0, ai, bu] * F[bu]
            s1 += (cv * Q[0, ai, bu] + V * Q[1, ai, bu]) * F[bu]
        z[ai] = P3[0, ai, 0] + r[ai] - s0
        zd[ai] = cv * P3[0, ai, 0] + V * P3[1, ai, 0] + P3[0, ai, 1] + V * r1[ai] - s1
        F_row[ai] = F[ai]


@_jit
def _upper_dofs(cv, ca, veh, hu, zd, z, haq, hvq, q, qd, qdd):
    """The vehicles' upper DOFs from the wheel motion (eqs. 23, 26): ``q = Ku^-1 (hu - C_ul zd -
    K_ul z)`` (``hu`` overwritten)."""
    Ku_inv, C_ul, K_ul = veh[7], veh[8], veh[9]
    _csr_matvec(C_ul, zd, hu, -1.0, True)
    _csr_matvec(K_ul, z, hu, -1.0, True)
    _csr_matvec(Ku_inv, hu, q, 1.0, False)
    for i in range(q.shape[0]):
        qd[i] = cv * q[i] + hvq[i]
        qdd[i] = ca * q[i] + haq[i]


@_jit
def newmark_block(state, vstate, coef, mc, band, Zdd, ZT, Dmap, Bsp, veh, blk, F_out, d_out, meter, acc_out, contact):
    """Advance bridge and vehicles over the steps of one block, in place.

    Parameters
    ----------
    state : tuple (d, v, a)
        Bridge state (n,), overwritten with the state after the block.
    vstate : tuple (q, qd, qdd)
        The vehicles' upper DOFs (nu,), overwritten likewise.
    coef : ndarray (9,)
        ``ca, cv, speed, hd, hv, ha, gd, gv, ga``: the integrator's ``d' = cv d + hv``,
        ``d'' = ca d + ha`` with ``ha = hd d + hv v + ha a`` and ``hv = gd d + gv v + ga a`` of
        the start-of-step state, and the train speed (m/s).
    mc : tuple (indptr, indices, data)
        CSR of ``[M C]`` (n, 2n).
    band : tuple (abT, perm)
        Band Cholesky factor of the permuted ``Keff`` (row j: column j of LAPACK's storage; a
        modal bridge's is diagonal, one column).
    Zdd : ndarray (n_dd + 1, n_dd + 1)
        ``Keff^-1`` on deck space, padded with a zero row and column.
    ZT : ndarray (n_dd, n)
        ``Keff^-1`` from deck space to every DOF, one deck DOF a row.
    Dmap : tuple (indptr, indices, data)
        CSR (n_dd + 1, n) of the deck-space values of a state: a unit entry a row for the full
        model, the mode shapes for a modal bridge (whose state is modal and ``n`` its modes).
    Bsp : tuple (indptr, indices, data)
        CSR of ``[on_N, on_dN, on_d2N]`` (na, 3 na).
    veh : tuple
        ``(static, M_uu, C_uu, C_lu, P, A_zd, m_w, Ku_inv, C_ul, K_ul)``: the static wheel
        loads (na,), ``A_zd`` dense (na, na), ``m_w`` (na,), the others as CSR tuples (block
        diagonal: one block per vehicle).
    blk : tuple (dd, window, S, r, r1, load)
        Per step: deck-space index of each wheel's DOFs (m, na, 4; ``n_dd`` if restrained or
        off the deck), the window ``[lo, hi)`` of deck space they lie in (m, 2), ``N_b, N_b', N_b''`` there (m, 3, na, 4; zero where not valid),
        irregularity and slope (m, na), irregularity load (m, na).
    F_out : ndarray (m, na)
        Contact forces at the end of each step, N.
    d_out : ndarray (m, n)
        Bridge displacement at the end of each step, m (of the modes, for a modal bridge).
    meter : tuple (PhiT, keff, damping, eta, eta', eta'')
        The modes a deck-acceleration meter follows (Nm of them, possibly none): their shapes on
        deck space (Nm, n_dd + 1; zero pad column), effective stiffness ``w^2 + ca + cv c`` and
        ``c = 2 zeta w``, and their state, overwritten. With classical damping the modal
        coordinates of the bridge obey their own Newmark steps under the wheel loads
        ``-N_b^T F``, exactly, so they cost a few products per step, not a projection of the
        whole state.
    acc_out : ndarray (m, Nm)
        Their accelerations at the end of each step, 1/s^2 (mass-normalised).
    contact : tuple (unilateral, A_z, r2, air, wheels, passes, h, air_out)
        ``unilateral`` 0: bilateral contact, the other entries unused. 1: the active set of
        :func:`~trainbridge.models.contact.compiled.active_set_step` with the contact law's
        ``A_z`` (na, na), the irregularity's curvature (m, na), the wheels in the air (int8, na)
        and every wheel's ``z, zd, zdd`` (3, na), both overwritten, the passes allowed, the step
        (s) and the wheels in the air over each step (int8, m, na).

    Returns
    -------
    int
        The row of the first step whose contact system was singular, or -1.
    """
    d, v, a = state
    q, qd, qdd = vstate
    ca, cv, V = coef[0], coef[1], coef[2]
    abT, perm = band
    A_zd, m_w = veh[5], veh[6]
    dd, window, Sh, r, r1, load = blk
    uni, A_z, r2, air, wst, passes, h, air_out = contact
    n = d.shape[0]
    na = m_w.shape[0]
    nu = q.shape[0]
    n_dd = Zdd.shape[0] - 1
    hah = np.empty(2 * n)  # [ha, hv]
    ha, hv = hah[:n], hah[n:]
    rhs = np.empty(n)
    d_star = np.empty(n)
    corr = np.empty(n)
    work = np.empty(n)
    hqq = np.empty(2 * nu)
    haq, hvq = hqq[:nu], hqq[nu:]
    hu = np.empty(nu)
    F0 = np.empty(na)
    Y = np.empty((na, n_dd + 1))
    Yt = np.empty((n_dd + 1, na))
    u = np.empty(n_dd + 1)
    Q = np.empty((3, na, na))
    P3 = np.empty((3, na, 3))
    dv = np.empty((n_dd + 1, 3))
    S = np.empty((na, na))
    rhsF = np.empty(na)
    F = np.empty(na)
    z = np.empty(na)
    zd = np.empty(na)
    X = np.empty(na)
    cwork = np.empty((8, na))
    for c in range(dd.shape[0]):
        # bridge: history and the displacement under no contact force, d* = -Keff^-1 (M ha + C hv)
        _history(coef, d, v, a, ha, hv)
        _csr_matvec(mc, hah, rhs, -1.0, False)
        _band_solve(abT, perm, rhs, d_star, work)
        _vehicle_law(coef, vstate, veh, haq, hvq, hu, F0)
        # the contact system on the wheels
        lo, hi = window[c, 0], window[c, 1]
        _wheel_compliance(dd[c], Sh[c], lo, hi, Zdd, Y, Yt, Q)
        _deck_values(Dmap, lo, hi, d_star, hv, ha, dv)
        _wheel_rows(dd[c], Sh[c], dv, P3)
        if uni:
            if not active_set_step(Bsp, A_z, A_zd, m_w, coef, F0, r[c], r1[c], r2[c], Q, P3, air, wst, passes, h, S,
                                   rhsF, X, F, z, zd, cwork):
                return c
        else:
            _contact_system(Bsp, A_zd, m_w, V, F0, load[c], Q, P3, S, rhsF)
            if not _gauss_solve(S, rhsF, F):
                return c
        # the bridge under the contact forces: d = d* - Keff^-1 N_b^T F
        _deck_correction(dd[c], Sh[c, 0], F, lo, hi, ZT, u, corr)
        _finish(cv, ca, d_star, corr, hv, ha, d, v, a, d_out[c])
        _meter_step(meter, coef, u, lo, hi, acc_out[c])
        # the rail motion under the wheels and the vehicles' upper DOFs (eqs. 23, 26)
        if uni:  # z, zd are the wheels' own motion already
            for ai in range(na):
                F_out[c, ai] = F[ai]
                air_out[c, ai] = air[ai]
        else:
            _rail_motion(cv, V, Q, P3, r[c], r1[c], F, z, zd, F_out[c])
        _upper_dofs(cv, ca, veh, hu, zd, z, haq, hvq, q, qd, qdd)
    return -1
