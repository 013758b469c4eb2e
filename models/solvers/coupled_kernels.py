"""The coupled solver's step as compiled loops (numba): a block of Newmark steps in one call.

The algebra is that of :meth:`trainbridge.models.solvers.coupled.CoupledSolver.step` and
:meth:`~trainbridge.models.solvers.coupled.CoupledSolver.step_unilateral` (which stay as the
reference written with numpy), done without temporaries or Python calls per step:

* the history right-hand side ``-(M ha + C hv)`` as one CSR product, and ``d* = Keff^-1 rhs`` by
  the band Cholesky factor of ``Keff`` (two triangular band sweeps; a modal bridge's is diagonal);
* the contact compliance on the wheels, ``N_b^q Keff^-1 N_b^T``, from the precomputed inverse on
  deck space, ``Zdd``: each wheel's column ``Keff^-1 N_b^T`` on the window of deck DOFs under the
  train combines four rows of ``Zdd``, and each wheel's rows gather four entries of those columns
  (:func:`_wheel_compliance`);
* the bridge's correction ``Keff^-1 N_b^T F`` as the wheel loads gathered per deck DOF times those
  rows of the precomputed ``Keff^-1`` from deck space to every DOF, ``ZT`` (:func:`_deck_correction`);
* the contact law's coefficient blocks as a sparse matrix (a car's axles couple only among
  themselves);
* the small contact system by Gaussian elimination with partial pivoting, or with unilateral
  contact the active set of :func:`~trainbridge.models.contact.compiled.active_set_step`.

Two entry points, :func:`bilateral_block` and :func:`unilateral_block`, share the start and the end
of a step; their arguments are the named tuples below. The rail terms (eqs. 17-19) are
:mod:`~trainbridge.models.contact.rail`'s. Only Newmark-family schemes (whose end state is the
evaluation point itself) are compiled; Wilson's method goes through the numpy step.
"""
from __future__ import annotations

import logging

import numpy as np

from ..contact.compiled import CSR, StepContact, active_set_step, active_set_work
from ..contact.compiled import gauss_solve as _gauss_solve
from ..contact.rail import rail_acceleration, rail_elevation, rail_velocity
from ..jit import available
from ..jit import jit as _jit
from ..jit import jit_inlined as _inlined
from ..jit import u as _u
from .kernel_args import BlockOut, BlockWork, BridgeArrays, Meter, Motion, StepRows, VehicleArrays, Wheels

log = logging.getLogger(__name__)

__all__ = ["BlockOut", "BridgeArrays", "Meter", "Motion", "StepRows", "VehicleArrays", "Wheels", "available",
           "bilateral_block", "deck_block", "unilateral_block"]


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
    """``out (+)= scale * A x`` with ``A`` a :class:`~trainbridge.models.contact.compiled.CSR`."""
    indptr, indices, data = A.indptr, A.indices, A.data
    for i in range(len(indptr) - 1):
        s = 0.0
        for p in range(indptr[i], indptr[i + 1]):
            s += data[_u(p)] * x[_u(indices[_u(p)])]
        out[i] = out[i] + scale * s if accumulate else scale * s


@_jit
def _history(coef, d, v, a, ha, hv):
    """The integrator's ``ha``, ``hv`` of the start-of-step state (``coef``:
    :class:`~trainbridge.models.contact.compiled.StepCoefficients`)."""
    for i in range(d.shape[0]):
        ha[i] = coef.a_d * d[i] + coef.a_v * v[i] + coef.a_a * a[i]
        hv[i] = coef.v_d * d[i] + coef.v_v * v[i] + coef.v_a * a[i]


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
    indptr, indices, data = Dmap.indptr, Dmap.indices, Dmap.data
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


@_inlined
def _contact_system(law, coef, step, load, S, rhsF):
    """``S = I + B Q`` and its right-hand side (eqs. 17-19 with ``d = d* - Keff^-1 N_b^T F``)."""
    P3, Q = step.P3, step.Q
    na = step.F0.shape[0]
    indptr, indices, data = law.B.indptr, law.B.indices, law.B.data
    for ai in range(na):
        for b in range(na):
            S[ai, _u(b)] = 0.0
        S[ai, ai] = 1.0
        # the history part of the rail's acceleration (d*'s and the irregularity's are in B and load)
        e_hist = rail_acceleration(coef.ca, coef.cv, 0.0, 0.0, 0.0, P3[1, ai, 1], P3[0, ai, 2], coef.speed, 0.0)
        s = step.F0[ai] + load[ai] + law.m_w[ai] * e_hist
        for p in range(indptr[ai], indptr[ai + 1]):
            col = indices[p]
            qq = col // na
            k = col - qq * na
            val = data[p]
            s += val * P3[qq, k, 0]
            for b in range(na):
                S[ai, _u(b)] += val * Q[qq, k, _u(b)]
        for b in range(na):
            s += law.A_zd[ai, _u(b)] * P3[0, _u(b), 1]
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


@_inlined
def _meter_step(meter, coef, u, lo, hi, acc):
    """One Newmark step of the modes a deck-acceleration meter follows, under the wheel loads
    ``-N_b^T F`` gathered per deck DOF of the window (``u``); their accelerations into ``acc``."""
    PhiT, keff, damping, q, qd, qdd = meter.shapes, meter.keff, meter.damping, meter.q, meter.qd, meter.qdd
    ca, cv = coef.ca, coef.cv
    for i in range(q.shape[0]):
        ha = coef.a_d * q[i] + coef.a_v * qd[i] + coef.a_a * qdd[i]
        hv = coef.v_d * q[i] + coef.v_v * qd[i] + coef.v_a * qdd[i]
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


@_inlined
def _vehicle_law(coef, vstate, veh, w):
    """The vehicles' histories and the state part of the contact law, ``F0 = R + C_lu hv + P hu``
    (``hu = -(M_uu ha + C_uu hv)``)."""
    _history(coef, vstate.d, vstate.v, vstate.a, w.haq, w.hvq)
    _csr_matvec(veh.M_uu, w.haq, w.hu, -1.0, False)
    _csr_matvec(veh.C_uu, w.hvq, w.hu, -1.0, True)
    w.F0[:] = veh.static
    _csr_matvec(veh.C_lu, w.hvq, w.F0, 1.0, True)
    _csr_matvec(veh.P, w.hu, w.F0, 1.0, True)


@_inlined
def _finish(coef, w, state, d_row):
    """The bridge state at the end of the step from ``d = d* - Keff^-1 N_b^T F`` (``w.corr``)."""
    d, v, a = state.d, state.v, state.a
    for i in range(d.shape[0]):
        dt_i = w.d_star[i] - w.corr[i]
        d[i] = dt_i
        v[i] = coef.cv * dt_i + w.hv[i]
        a[i] = coef.ca * dt_i + w.ha[i]
        d_row[i] = dt_i


@_inlined
def _rail_motion(coef, step, F, z, zd):
    """The rail motion under the wheels (eqs. 17-18 with ``d = d* - Keff^-1 N_b^T F``): the rail
    under no contact force less its compliance times ``F``."""
    P3, Q, cv, V = step.P3, step.Q, coef.cv, coef.speed
    na = F.shape[0]
    for ai in range(na):
        s0 = 0.0
        s1 = 0.0
        for b in range(na):
            bu = _u(b)
            s0 += Q[0, ai, bu] * F[bu]
            s1 += rail_velocity(cv, Q[0, ai, bu], Q[1, ai, bu], 0.0, V, 0.0) * F[bu]
        z[ai] = rail_elevation(P3[0, ai, 0], step.r[ai]) - s0
        zd[ai] = rail_velocity(cv, P3[0, ai, 0], P3[1, ai, 0], P3[0, ai, 1], V, step.r1[ai]) - s1


@_inlined
def _upper_dofs(coef, veh, w, vstate):
    """The vehicles' upper DOFs from the wheel motion ``w.z, w.zd`` (eqs. 23, 26): ``q = Ku^-1 (hu
    - C_ul zd - K_ul z)`` (``w.hu`` overwritten)."""
    q = vstate.d
    _csr_matvec(veh.C_ul, w.zd, w.hu, -1.0, True)
    _csr_matvec(veh.K_ul, w.z, w.hu, -1.0, True)
    _csr_matvec(veh.Ku_inv, w.hu, q, 1.0, False)
    for i in range(q.shape[0]):
        vstate.v[i] = coef.cv * q[i] + w.hvq[i]
        vstate.a[i] = coef.ca * q[i] + w.haq[i]


@_inlined
def _block_work(n, na, nu, n_dd):
    """A :class:`~trainbridge.models.solvers.kernel_args.BlockWork` for ``n`` bridge DOFs, ``na``
    wheels, ``nu`` upper vehicle DOFs and ``n_dd`` deck-space DOFs."""
    hah = np.empty(2 * n)  # [ha, hv]: one product with [M C]
    hqq = np.empty(2 * nu)
    return BlockWork(hah, hah[:n], hah[n:], np.empty(n), np.empty(n), np.empty(n), np.empty(n), hqq[:nu], hqq[nu:],
                     np.empty(nu), np.empty(na), np.empty((na, n_dd + 1)), np.empty((n_dd + 1, na)),
                     np.empty(n_dd + 1), np.empty((3, na, na)), np.empty((3, na, 3)), np.empty((n_dd + 1, 3)),
                     np.empty((na, na)), np.empty(na), np.empty(na), np.empty(na), np.empty(na))


@_inlined
def _step_start(c, state, vstate, coef, bridge, veh, rows, w):
    """Step ``c`` up to its contact system: the histories, ``d* = -Keff^-1 (M ha + C hv)``, the
    contact law's ``F0``, and the wheels' rows ``Q``, ``P3`` on the step's deck window."""
    _history(coef, state.d, state.v, state.a, w.ha, w.hv)
    _csr_matvec(bridge.mc, w.hah, w.rhs, -1.0, False)
    _band_solve(bridge.band, bridge.perm, w.rhs, w.d_star, w.work)
    _vehicle_law(coef, vstate, veh, w)
    lo, hi = rows.window[c, 0], rows.window[c, 1]
    _wheel_compliance(rows.dd[c], rows.S[c], lo, hi, bridge.Zdd, w.Y, w.Yt, w.Q)
    _deck_values(bridge.deck, lo, hi, w.d_star, w.hv, w.ha, w.dv)
    _wheel_rows(rows.dd[c], rows.S[c], w.dv, w.P3)


@_inlined
def _step_end(c, state, vstate, coef, bridge, veh, rows, meter, out, w):
    """Step ``c`` from its contact forces ``w.F`` and wheel motion ``w.z, w.zd``: the bridge
    (``d = d* - Keff^-1 N_b^T F``), the meter's modes, the vehicles' upper DOFs, the outputs."""
    lo, hi = rows.window[c, 0], rows.window[c, 1]
    _deck_correction(rows.dd[c], rows.S[c, 0], w.F, lo, hi, bridge.ZT, w.u, w.corr)
    _finish(coef, w, state, out.d[c])
    _meter_step(meter, coef, w.u, lo, hi, out.acc[c])
    out.F[c, :] = w.F
    _upper_dofs(coef, veh, w, vstate)


@_jit
def bilateral_block(state, vstate, coef, bridge, law, veh, rows, meter, out):
    """Advance bridge and vehicles over the steps of one block with bilateral contact, in place.

    Parameters
    ----------
    state, vstate : Motion
        The bridge's state (n,; of the modes for a modal bridge) and the vehicles' upper DOFs
        (nu,), overwritten with the states after the block.
    coef : StepCoefficients
    bridge : BridgeArrays
    law : ContactLaw
    veh : VehicleArrays
    rows : StepRows
        The block's steps, one row each.
    meter : Meter
        The modes a deck-acceleration meter follows (possibly none); their state is overwritten.
    out : BlockOut
        Contact forces, bridge displacements and the meter's accelerations at the end of each step.

    Returns
    -------
    int
        The row of the first step whose contact system was singular, or -1.
    """
    w = _block_work(state.d.shape[0], law.m_w.shape[0], vstate.d.shape[0], bridge.Zdd.shape[0] - 1)
    for c in range(rows.dd.shape[0]):
        _step_start(c, state, vstate, coef, bridge, veh, rows, w)
        step = StepContact(w.F0, rows.r[c], rows.r1[c], rows.r2[c], w.Q, w.P3)
        _contact_system(law, coef, step, rows.load[c], w.S, w.rhsF)
        if not _gauss_solve(w.S, w.rhsF, w.F):
            return c
        _rail_motion(coef, step, w.F, w.z, w.zd)
        _step_end(c, state, vstate, coef, bridge, veh, rows, meter, out, w)
    return -1


@_jit
def unilateral_block(state, vstate, coef, bridge, law, veh, rows, meter, out, wheels):
    """:func:`bilateral_block` with unilateral contact: each step's active set by
    :func:`~trainbridge.models.contact.compiled.active_set_step`.

    ``wheels`` (:class:`~trainbridge.models.solvers.kernel_args.Wheels`): the wheels in the air and
    every wheel's ``z, zd, zdd``, overwritten step by step, and per step of the block the wheels
    in the air and whether the active set did not settle. Returns as :func:`bilateral_block`.
    """
    na = law.m_w.shape[0]
    w = _block_work(state.d.shape[0], na, vstate.d.shape[0], bridge.Zdd.shape[0] - 1)
    aw = active_set_work(na)
    for c in range(rows.dd.shape[0]):
        _step_start(c, state, vstate, coef, bridge, veh, rows, w)
        step = StepContact(w.F0, rows.r[c], rows.r1[c], rows.r2[c], w.Q, w.P3)
        status = active_set_step(law, coef, step, wheels.air, wheels.motion, aw, w.F, w.z, w.zd)
        if status < 0:
            return c
        wheels.unsettled[c] = status
        wheels.air_out[c, :] = wheels.air
        wheels.impulse_out[c, :] = aw.impulse
        _step_end(c, state, vstate, coef, bridge, veh, rows, meter, out, w)
    return -1
