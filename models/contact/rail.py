"""The rail motion under a wheel: deck motion plus irregularity (eqs. 17-19 of Au, Wang & Cheung 2001).

A wheel at ``x = x0 + v t`` on the deck sees the rail at ``z = N(x) d + r(x)`` and, since ``x``
moves, the total time derivatives ``zd = N d' + v (N' d + r')`` and
``zdd = N d'' + 2 v N' d' + v^2 (N'' d + r'')``. :func:`rail_motion` is these three equations for
any set of wheels; :func:`wheel_kinematics` evaluates them from a bridge state.
"""
from __future__ import annotations

import numpy as np

from ..bridge.linear import DeckPoints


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
    z = np.einsum("ak,ak->a", N, de) + r
    zd = np.einsum("ak,ak->a", N, ve) + speed * np.einsum("ak,ak->a", dN, de) + speed * r1
    zdd = (
        np.einsum("ak,ak->a", N, ae)
        + 2 * speed * np.einsum("ak,ak->a", dN, ve)
        + speed**2 * np.einsum("ak,ak->a", d2N, de)
        + speed**2 * r2
    )
    return z, zd, zdd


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
