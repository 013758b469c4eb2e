"""The compiled contact system of a step: elimination, and the active set of unilateral contact.

See :mod:`~trainbridge.models.contact.laws` for the law and
:func:`~trainbridge.models.contact.laws.active_set_solve` for the same algebra written with numpy
(the reference the tests hold this one to). The active-set policy is
:mod:`~trainbridge.models.contact.rules`'s and the rail terms are
:mod:`~trainbridge.models.contact.rail`'s, the same functions the numpy steps call. The kernels
take their arguments as named tuples (numba compiles attribute access on them).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..jit import jit as _jit
from ..jit import jit_inlined as _inlined
from ..jit import u as _u
from .laws import MAX_ACTIVE_SET_PASSES
from .rail import rail_acceleration, rail_acceleration_coefficients, rail_elevation, rail_velocity
from .rules import asks_to_switch, landing_factor, landing_impulse, landing_impulse_rate

#: What :func:`active_set_step` returns.
SETTLED, UNSETTLED, SINGULAR = 0, 1, -1


class CSR(NamedTuple):
    """A sparse matrix in compressed rows: ``indptr`` (rows + 1,), ``indices``, ``data``."""

    indptr: np.ndarray
    indices: np.ndarray
    data: np.ndarray


class StepCoefficients(NamedTuple):
    """The constants of every step of a run.

    With the integrator's ``d' = cv d + hv``, ``d'' = ca d + ha`` at the end of the step and the
    history of the start-of-step state ``ha = a_d d + a_v v + a_a a``, ``hv = v_d d + v_v v +
    v_a a``.

    Attributes
    ----------
    ca, cv : float
        1/s^2, 1/s.
    speed : float
        Train speed, m/s.
    h : float
        Step, s.
    a_d, a_v, a_a, v_d, v_v, v_a : float
        The history's coefficients (1/s^2, 1/s, - and 1/s, -, s).
    """

    ca: float
    cv: float
    speed: float
    h: float
    a_d: float
    a_v: float
    a_a: float
    v_d: float
    v_v: float
    v_a: float


class ContactLaw(NamedTuple):
    """The vehicles' contact law condensed on the wheels, ``F = F0 + A_z z + A_zd zd + m_w zdd``.

    Attributes
    ----------
    B : CSR
        ``[on_N, on_dN, on_d2N]`` (na, 3 na; N/m, N, N m): the law applied to the rows ``N_b,
        N_b', N_b''`` of the rail motion (the contact coefficients of the step).
    A_z, A_zd : ndarray (na, na)
        N/m, N s/m.
    m_w : ndarray (na,)
        Wheel masses, kg.
    """

    B: CSR
    A_z: np.ndarray
    A_zd: np.ndarray
    m_w: np.ndarray


class StepContact(NamedTuple):
    """One step's terms of the contact system.

    Attributes
    ----------
    F0 : ndarray (na,)
        State part of the contact law, N.
    r, r1, r2 : ndarray (na,)
        Irregularity under the wheels (m, -, 1/m).
    Q : ndarray (3, na, na)
        ``N_b, N_b', N_b''`` rows of ``Keff^-1 N_b^T`` (m/N, 1/N, 1/(m N)).
    P3 : ndarray (3, na, 3)
        The same rows applied to ``d*``, ``hv`` and ``ha`` of the step.
    """

    F0: np.ndarray
    r: np.ndarray
    r1: np.ndarray
    r2: np.ndarray
    Q: np.ndarray
    P3: np.ndarray


class ActiveSetWork(NamedTuple):
    """Work space of :func:`active_set_step` (``na`` wheels): the solves allowed per step, the
    system ``S X = rhs`` and per wheel its flight history ``hv, ha``, the rail's ``z, zd, zdd``
    under it, the flags and the step's landing impulse (N s, 0 but for a wheel landing in it)."""

    passes: int
    S: np.ndarray
    rhs: np.ndarray
    X: np.ndarray
    hv: np.ndarray
    ha: np.ndarray
    z_rail: np.ndarray
    zd_rail: np.ndarray
    zdd_rail: np.ndarray
    flip: np.ndarray
    switched: np.ndarray
    landing: np.ndarray
    impulse: np.ndarray


@_inlined
def active_set_work(na, passes=MAX_ACTIVE_SET_PASSES):
    """An :class:`ActiveSetWork` for ``na`` wheels, at most ``passes`` solves a step."""
    v = np.zeros((10, na))
    return ActiveSetWork(passes, np.empty((na, na)), np.empty(na), np.empty(na), v[0], v[1], v[2], v[3], v[4], v[5], v[6],
                         v[7], v[8])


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


@_inlined
def _unilateral_system(law, coef, step, air, work):
    """``S X = rhs`` with ``X`` a contact wheel's force or a flying wheel's displacement.

    The contact law ``F = F0 + A_z z + A_zd zd + m_w zdd`` with the rail motion (eqs. 17-19 under
    ``d = d* - Keff^-1 N_b^T F``) for the wheels in contact and the wheel's own Newmark motion
    (``zd = cv z + hv``, ``zdd = ca z + ha``, ``F = 0``) for those in the air: the rows of
    ``B = [on_N, on_dN, on_d2N]`` touch only the rail motion of wheels in contact, and a flying
    wheel's column is ``-on_N``. With no wheel in the air it is the bilateral system.
    """
    S, rhs, P3, Q = work.S, work.rhs, step.P3, step.Q
    ca, cv, V = coef.ca, coef.cv, coef.speed
    na = step.F0.shape[0]
    indptr, indices, data = law.B.indptr, law.B.indices, law.B.data
    for ai in range(na):
        for b in range(na):
            S[ai, _u(b)] = 0.0
        if air[ai]:
            s = step.F0[ai] + law.m_w[ai] * work.ha[ai]
        else:  # the rail's acceleration under no contact force, d*'s part apart (in B below)
            S[ai, ai] = 1.0
            s = step.F0[ai] + law.m_w[ai] * rail_acceleration(ca, cv, 0.0, 0.0, 0.0, P3[1, ai, 1], P3[0, ai, 2], V,
                                                              step.r2[ai])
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
            bu = _u(b)
            if air[b]:
                s += law.A_zd[ai, bu] * work.hv[bu]
            else:
                s += (law.A_zd[ai, bu] * rail_velocity(cv, 0.0, 0.0, P3[0, bu, 1], V, step.r1[bu])
                      + law.A_z[ai, bu] * rail_elevation(0.0, step.r[bu]))
        rhs[ai] = s


@_inlined
def _landing_rows(law, coef, step, air, work):
    """The landing impulse in the rows of wheels back on the rail in this step.

    A plastic impact gives the wheel the rail's velocity, so its contact force carries
    ``m_w (zd_rail - v) / h`` beyond the law, the impulse the rail receives; ``v`` is its free
    flight under the vehicle's force ``F_car`` of the same solution, ``cv (-F_car / m_w - ha) / ca
    + hv``. The row becomes ``F = g F_car + m_w zdd + (m_w / h)(zd_rail - hv + cv ha / ca)`` with
    ``g`` the :func:`~trainbridge.models.contact.rules.landing_factor`: of the law's row,
    ``F_car``'s part scaled by ``g``.
    """
    S, rhs, P3, Q, m_w = work.S, work.rhs, step.P3, step.Q, law.m_w
    ca, cv, V, h = coef.ca, coef.cv, coef.speed, coef.h
    na = rhs.shape[0]
    c0, c1, c2 = rail_acceleration_coefficients(ca, cv, V)
    for ai in range(na):
        if work.landing[ai] != 0.0:
            g = landing_factor(m_w[ai], h, ca, cv)
            lam = landing_impulse_rate(m_w[ai], h)
            for b in range(na):
                bu = _u(b)
                if air[b]:
                    S[ai, bu] *= g
                else:
                    d = 1.0 if b == ai else 0.0
                    gzdd = c0 * Q[0, ai, bu] + c1 * Q[1, ai, bu] + c2 * Q[2, ai, bu]
                    gzd = rail_velocity(cv, Q[0, ai, bu], Q[1, ai, bu], 0.0, V, 0.0)
                    S[ai, bu] = d + g * (S[ai, bu] - d) - (g - 1.0) * m_w[ai] * gzdd + lam * gzd
            zd0 = rail_velocity(cv, P3[0, ai, 0], P3[1, ai, 0], P3[0, ai, 1], V, step.r1[ai])
            zdd0 = rail_acceleration(ca, cv, P3[0, ai, 0], P3[1, ai, 0], P3[2, ai, 0], P3[1, ai, 1], P3[0, ai, 2], V,
                                     step.r2[ai])
            rhs[ai] = g * rhs[ai] - (g - 1.0) * m_w[ai] * zdd0 + lam * (zd0 - work.hv[ai] + cv * work.ha[ai] / ca)


@_inlined
def _rail_under_wheels(coef, step, F, work):
    """The rail under every wheel (eqs. 17-19 with ``d = d* - Keff^-1 N_b^T F``) into ``work``."""
    P3, Q = step.P3, step.Q
    na = F.shape[0]
    for ai in range(na):
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for b in range(na):
            bu = _u(b)
            s0 += Q[0, ai, bu] * F[bu]
            s1 += Q[1, ai, bu] * F[bu]
            s2 += Q[2, ai, bu] * F[bu]
        w0, w1, w2 = P3[0, ai, 0] - s0, P3[1, ai, 0] - s1, P3[2, ai, 0] - s2
        # the rail under no contact force less its compliance times F, as the bilateral step adds them
        work.z_rail[ai] = rail_elevation(P3[0, ai, 0], step.r[ai]) - s0
        work.zd_rail[ai] = rail_velocity(coef.cv, w0, w1, P3[0, ai, 1], coef.speed, step.r1[ai])
        work.zdd_rail[ai] = rail_acceleration(coef.ca, coef.cv, w0, w1, w2, P3[1, ai, 1], P3[0, ai, 2], coef.speed,
                                              step.r2[ai])


@_jit
def active_set_step(law, coef, step, air, motion, work, F, z, zd):
    """The contact forces and wheel motions of one step with unilateral contact.

    Starting from the set of flying wheels ``air``, solve :func:`_unilateral_system` (with the
    landing rows of :func:`_landing_rows`), then switch the wheels that
    :func:`~trainbridge.models.contact.rules.asks_to_switch` names (a tensile wheel leaves the
    rail, a flying one below the rail and coming down onto it lands, each at most once), until
    none does, at most ``work.passes`` solves
    (:data:`~trainbridge.models.contact.laws.MAX_ACTIVE_SET_PASSES`; the last one is kept).

    Parameters
    ----------
    law : ContactLaw
        The vehicles' condensed contact law.
    coef : StepCoefficients
        The integrator's coefficients, the speed and the step.
    step : StepContact
        The step's ``F0``, irregularity, ``Q`` and ``P3``.
    air : ndarray of int8 (na,)
        Wheels in the air at the start of the step; overwritten with those over it.
    motion : ndarray (3, na)
        Each wheel's ``z, zd, zdd`` at the start of the step, overwritten with the end (m, m/s,
        m/s^2): the rail's for a wheel in contact, its own in the air.
    work : ActiveSetWork
        Work space (:func:`active_set_work`).
    F, z, zd : ndarray (na,)
        Out: contact forces (N; 0 in the air) and the wheel motion the vehicles' upper DOFs see.

    Returns
    -------
    int
        :data:`SETTLED`; :data:`UNSETTLED` if a wheel still asked to switch after the last
        solve allowed; :data:`SINGULAR` if a contact system was singular.
    """
    ca, cv = coef.ca, coef.cv
    na = step.F0.shape[0]
    X, flip, switched, landing = work.X, work.flip, work.switched, work.landing
    for ai in range(na):
        switched[ai] = 0.0
        landing[ai] = 0.0
        work.ha[ai] = coef.a_d * motion[0, ai] + coef.a_v * motion[1, ai] + coef.a_a * motion[2, ai]
        work.hv[ai] = coef.v_d * motion[0, ai] + coef.v_v * motion[1, ai] + coef.v_a * motion[2, ai]
    status = UNSETTLED
    for it in range(work.passes):
        _unilateral_system(law, coef, step, air, work)
        _landing_rows(law, coef, step, air, work)
        if not gauss_solve(work.S, work.rhs, X):
            return SINGULAR
        for ai in range(na):
            F[ai] = 0.0 if air[ai] else X[ai]
        _rail_under_wheels(coef, step, F, work)
        changed = False
        for ai in range(na):
            own_z = X[ai] if air[ai] else work.z_rail[ai]
            own_zd = cv * X[ai] + work.hv[ai] if air[ai] else work.zd_rail[ai]
            flip[ai] = 1.0 if asks_to_switch(air[ai], switched[ai], F[ai], own_z, own_zd, work.z_rail[ai],
                                             work.zd_rail[ai]) else 0.0
            changed = changed or flip[ai] != 0.0
        if not changed:
            status = SETTLED
            break
        if it < work.passes - 1:
            for ai in range(na):
                if flip[ai] != 0.0:
                    if air[ai]:  # it lands
                        landing[ai] = 1.0
                    air[ai] = 1 - air[ai]
                    switched[ai] = 1.0
    for ai in range(na):
        if air[ai]:
            zeta = X[ai]
            motion[0, ai], motion[1, ai], motion[2, ai] = zeta, cv * zeta + work.hv[ai], ca * zeta + work.ha[ai]
        else:
            motion[0, ai], motion[1, ai], motion[2, ai] = work.z_rail[ai], work.zd_rail[ai], work.zdd_rail[ai]
        z[ai], zd[ai] = motion[0, ai], motion[1, ai]
        work.impulse[ai] = 0.0
        if landing[ai] != 0.0 and not air[ai]:  # m_w (zd_rail - v): the impact alone
            work.impulse[ai] = landing_impulse(F[ai], law.m_w[ai], work.zd_rail[ai], work.zdd_rail[ai], work.hv[ai],
                                               work.ha[ai], coef.h, ca, cv)
    return status
