"""The bridge's side of a unilateral partitioned step as compiled loops (numba): the active set.

:func:`settle` is :func:`~trainbridge.models.contact.partitioned.settle` over
:func:`~trainbridge.models.contact.partitioned.restricted_map` (which stay as the reference
written with numpy): for the wheelset forces ``F`` it chooses which wheels fly, from the last
step's set, with the policy of :mod:`~trainbridge.models.contact.rules` (the same compiled
rules), and returns the wheels' motion and contact forces of the set kept; :func:`set_jacobian`
then gives the step Jacobian of that set. Each pass solves the contact system of the wheels on the rail once
(an LU of at most ``na x na``, :func:`~trainbridge.models.solvers.partitioned_kernels.lu_factor`)
instead of forming its affine map; the Jacobian is made once, for the set kept.
"""
from __future__ import annotations

from ..contact.rules import asks_to_switch, landing_factor, landing_impulse_rate
from ..jit import Bound
from ..jit import jit as _jit
from ..jit import u as _u
from .partitioned_kernels import compliance_times_inverse, lu_factor, lu_solve

#: What :func:`settle` returns: settled; unsettled (the last solve kept); a singular system. A
#: massless wheel whose contact force turns tensile returns ``MASSLESS - k`` (slot index ``k``).
SETTLED, UNSETTLED, SINGULAR, MASSLESS = 0, 1, -1, -2


@_jit
def settle(f, flight, coef, F, airborne, y, w, passes):
    """The active set of a unilateral step for wheelset forces ``F`` (N), and its outputs.

    Parameters
    ----------
    f : ContactFactors
        ``H`` and ``b[:3 na]`` the rail's side of the step (``BridgeStepper.rail_parts``); its
        ``lu, piv`` are work space.
    flight : Flight
        Wheelset masses, the set in the air at the start of the step, each wheel's flight history.
    coef : FlightCoefficients
        The integrator's coefficients and the step.
    F : ndarray (na,)
    airborne : ndarray of bool (na,)
        In: the last step's set; out: the set kept.
    y : ndarray (4 na,)
        Overwritten with ``[z; zd; zdd; F_c]`` of the set kept.
    w : SettleWork
    passes : int
        The solves allowed (:data:`~trainbridge.models.contact.laws.MAX_ACTIVE_SET_PASSES`).

    Returns
    -------
    int
        :data:`SETTLED`, :data:`UNSETTLED`, :data:`SINGULAR` or ``MASSLESS - k``.
    """
    na = F.shape[0]
    ca, cv, h = coef.ca, coef.cv, coef.h
    w.switched[:] = False
    code = UNSETTLED
    for it in range(passes):
        n = _solve_set(f, flight, ca, cv, h, F, airborne, y, w)
        if n < 0:
            return SINGULAR
        asks = False
        for k in range(na):
            c = asks_to_switch(airborne[k], w.switched[k], y[3 * na + k], y[k], y[na + k], w.rail[k], w.rail[na + k])
            w.change[k] = c
            if c:
                asks = True
                if not airborne[k] and flight.m_w[k] == 0.0:
                    return MASSLESS - k
        if not asks:
            code = SETTLED
            break
        if it == passes - 1:
            break
        for k in range(na):
            if w.change[k]:
                airborne[k] = not airborne[k]
                w.switched[k] = True
    return code


@_jit
def _solve_set(f, flight, ca, cv, h, F, airborne, y, w):
    """One solve with the set ``airborne``: ``y`` and the rail's ``z, zd`` under every wheel
    (``w.rail``); the LU of the wheels on the rail left in ``f.lu`` (``w.on`` their slots).
    Returns their number, or -1 if singular."""
    na = F.shape[0]
    H, b, lu = f.H, f.b, f.lu
    n = 0
    for k in range(na):
        if not airborne[k]:
            w.on[n] = k
            n += 1
    for a in range(n):
        i = w.on[a]
        landing = flight.start[i]
        m = flight.m_w[i]
        lam = landing_impulse_rate(m, h) if landing else 0.0
        for c in range(n):
            j = w.on[c]
            lu[a, c] = m * H[2, i, j] + lam * H[1, i, j]
        lu[a, a] += 1.0
        fac = landing_factor(m, h, ca, cv) if landing else 1.0
        w.rhs[a] = fac * F[i] + m * b[2 * na + i] + lam * (b[na + i] - flight.hv[i] + cv * flight.ha[i] / ca)
    if n > 0:
        if not lu_factor(lu, f.piv, n):
            return -1
        lu_solve(lu, f.piv, n, w.rhs)
    for k in range(na):
        y[3 * na + k] = 0.0
    for a in range(n):
        y[3 * na + w.on[a]] = w.rhs[a]
    for q in range(3):
        for k in range(na):
            s = b[q * na + k]
            for a in range(n):
                s -= H[q, k, w.on[a]] * w.rhs[_u(a)]
            y[q * na + k] = s
    for k in range(2 * na):
        w.rail[k] = y[k]
    for k in range(na):
        if airborne[k]:  # its own flight under the car's force alone
            z = (-F[k] / flight.m_w[k] - flight.ha[k]) / ca
            y[k], y[na + k], y[2 * na + k] = z, cv * z + flight.hv[k], ca * z + flight.ha[k]
    return n


@_jit
def set_jacobian(f, flight, coef, airborne, J, w):
    """``J = d[z; zd]/dF`` (2 na, na) of the set ``airborne`` that :func:`settle` kept (its system
    factored last, in ``f.lu`` and ``w.on``): ``-[H0; H1][:, on] S^-1 diag(fac)`` in the columns
    of the wheels on the rail, the free flight's ``dz/dF = -1 / (m_w ca)`` (and ``cv`` times it)
    for a wheel in the air."""
    ca, cv, h = coef.ca, coef.cv, coef.h
    na = airborne.shape[0]
    J[:, :] = 0.0
    n = 0
    for k in range(na):
        if not airborne[k]:
            n += 1
    if n > 0:
        compliance_times_inverse(f.H, f.lu, f.piv, w.on, n, w.T, J)
        for a in range(n):
            i = w.on[a]
            if flight.start[i]:  # a landing wheel's row carries the car's force scaled
                fac = landing_factor(flight.m_w[i], h, ca, cv)
                for r in range(2 * na):
                    J[r, i] *= fac
    for k in range(na):
        if airborne[k]:
            for j in range(na):
                J[k, _u(j)] = 0.0
                J[na + k, _u(j)] = 0.0
            dz = -1.0 / (flight.m_w[k] * ca)
            J[k, k], J[na + k, k] = dz, cv * dz


#: :func:`settle` and :func:`set_jacobian` bound (:class:`~trainbridge.models.jit.Bound`), for a
#: per-step caller: the named tuples typed once per signature.
bound_settle, bound_jacobian = Bound(settle), Bound(set_jacobian)
