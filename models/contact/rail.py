"""The rail motion under a wheel: deck motion plus irregularity (eqs. 17-19 of Au, Wang & Cheung 2001).

A wheel at ``x = x0 + v t`` on the deck sees the rail at ``z = N(x) d + r(x)`` and, since ``x``
moves, the total time derivatives ``zd = N d' + v (N' d + r')`` and
``zdd = N d'' + 2 v N' d' + v^2 (N'' d + r'')``.

:func:`rail_elevation`, :func:`rail_velocity` and :func:`rail_acceleration` are these three
equations, written once: every solver calls them (numpy on arrays, the compiled steps on scalars,
:func:`~trainbridge.models.jit.rule`). Within a step the deck's velocity and acceleration are the
integrator's ``cv d + hv`` and ``ca d + ha``; the functions take the deck's displacement terms
``w = N d``, ``w1 = N' d``, ``w2 = N'' d`` and the history terms ``N hv``, ``N' hv``, ``N ha``
apart, so that the same lines give the rail under no contact force (``d = d*``), the rail's
compliance per unit contact force (``w`` a row of ``N Keff^-1 N^T``, no history, no
irregularity) and, with ``cv = ca = 0`` and the state's own ``N v``, ``N a``, the rail under a
given bridge state. :func:`rail_motion` and :func:`wheel_kinematics` are the latter for a set of
wheels.
"""
from __future__ import annotations

import numpy as np

from ..bridge.linear import DeckPoints
from ..jit import rule


@rule
def rail_elevation(w, r):
    """Eq. (17): the rail under a wheel, ``z = N d + r`` (m) from the deck's ``w = N d`` and the
    irregularity ``r`` (m)."""
    return w + r


@rule
def rail_velocity(cv, w, w1, hv, speed, r1):
    """Eq. (18): the rail's velocity under a wheel moving at ``speed``, ``N d' + v (N' d + r')``.

    Parameters
    ----------
    cv : float
        The integrator's ``d' = cv d + hv`` (1/s); 0 for a given state.
    w, w1 : float or ndarray
        ``N d`` (m) and ``N' d`` (-) under the wheel.
    hv : float or ndarray
        ``N hv`` (m/s): the deck velocity's history part (``N d'`` itself with ``cv = 0``).
    speed : float or ndarray
        Horizontal speed v, m/s.
    r1 : float or ndarray
        The irregularity's slope r' (-).

    Returns
    -------
    float or ndarray
        m/s (m/(s N) for a compliance row).
    """
    return cv * w + speed * w1 + hv + speed * r1


@rule
def rail_acceleration(ca, cv, w, w1, w2, hv1, ha, speed, r2):
    """Eq. (19): the rail's acceleration under a wheel, ``N d'' + 2 v N' d' + v^2 (N'' d + r'')``.

    Parameters
    ----------
    ca, cv : float
        The integrator's ``d'' = ca d + ha``, ``d' = cv d + hv`` (1/s^2, 1/s); 0 for a given state.
    w, w1, w2 : float or ndarray
        ``N d`` (m), ``N' d`` (-), ``N'' d`` (1/m) under the wheel.
    hv1, ha : float or ndarray
        ``N' hv`` (1/s) and ``N ha`` (m/s^2): the history parts (``N' d'``, ``N d''`` with
        ``cv = ca = 0``).
    speed : float or ndarray
        m/s.
    r2 : float or ndarray
        The irregularity's curvature r'' (1/m).

    Returns
    -------
    float or ndarray
        m/s^2 (m/(s^2 N) for a compliance row).
    """
    return ca * w + ha + 2.0 * speed * (cv * w1 + hv1) + speed * speed * (w2 + r2)


@rule
def rail_acceleration_coefficients(ca, cv, speed):
    """Eq. (19)'s factors on ``N d``, ``N' d``, ``N'' d``: ``(ca, 2 v cv, v^2)`` (1/s^2, 1/s, m^2/s^2).

    The rail's acceleration per unit contact force (a compliance row, no history, no irregularity)
    is linear in the deck terms; a row is these factors times ``N Q``, ``N' Q``, ``N'' Q``, each
    factor formed once from scalars (the products are rounded in that order)."""
    return (rail_acceleration(ca, cv, 1.0, 0.0, 0.0, 0.0, 0.0, speed, 0.0),
            rail_acceleration(ca, cv, 0.0, 1.0, 0.0, 0.0, 0.0, speed, 0.0),
            rail_acceleration(ca, cv, 0.0, 0.0, 1.0, 0.0, 0.0, speed, 0.0))


def rail_motion(N, dN, d2N, de, ve, ae, speed: float, irr) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eqs. (17)-(19): rail elevation under each wheel and its total time derivatives.

    Parameters
    ----------
    N, dN, d2N : ndarray, shape (m, 4)
        Deck shape functions and their x-derivatives (1/m, 1/m^2) at the wheels.
    de, ve, ae : ndarray, shape (m, 4)
        Bridge displacement (m), velocity (m/s) and acceleration (m/s^2) at each wheel's four
        element DOFs.
    speed : float
        Horizontal speed v, m/s.
    irr : tuple of ndarray
        ``(r, r', r'')`` of the irregularity at the wheels (m, -, 1/m).

    Returns
    -------
    z, zd, zdd : ndarray, shape (m,)
        m, m/s, m/s^2.
    """
    r, r1, r2 = irr
    w, w1, w2 = (np.einsum("ak,ak->a", S, de) for S in (N, dN, d2N))
    v0, v1 = np.einsum("ak,ak->a", N, ve), np.einsum("ak,ak->a", dN, ve)
    a0 = np.einsum("ak,ak->a", N, ae)
    return (rail_elevation(w, r), rail_velocity(0.0, w, w1, v0, speed, r1),
            rail_acceleration(0.0, 0.0, w, w1, w2, v1, a0, speed, r2))


def wheel_kinematics(pts: DeckPoints, d, v, a, speed: float, irr) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rail motion under each wheel, eqs. (17)-(19), from the bridge state.

    Parameters
    ----------
    pts : DeckPoints
        Deck interpolation at the wheel positions.
    d, v, a : ndarray (n,)
        Bridge displacement (m), velocity (m/s), acceleration (m/s^2) (reduced DOFs).
    speed : float
        Train speed, m/s.
    irr : tuple of ndarray
        ``(r, r', r'')`` at the wheel positions.
    """
    de, ve, ae = (np.append(x, 0.0)[pts.index] for x in (d, v, a))
    return rail_motion(pts.N, pts.dN, pts.d2N, de, ve, ae, speed, irr)
