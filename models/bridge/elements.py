"""Element physics of the planar bridge model: small pure functions, SI units.

Beam: Euler-Bernoulli, 3 DOFs per node ``[u, v, phi]`` (eq. 10 of Au, Wang & Cheung 2001).
Cable: single bar with the Ernst equivalent modulus (eq. 12).

Local axes of an element run from node i to node j; ``c, s`` are the direction cosines of that
axis in the global frame (x along the deck, y upward).
"""
from __future__ import annotations

import numpy as np


def beam_stiffness(E: float, A: float, I: float, L: float) -> np.ndarray:
    """Linear stiffness of a planar Euler-Bernoulli beam in local axes (6 x 6, N/m, N, N m).

    Parameters
    ----------
    E : float
        Young's modulus, Pa.
    A : float
        Cross-sectional area, m^2.
    I : float
        Second moment of area, m^4.
    L : float
        Length, m.
    """
    ea = E * A / L
    ei = E * I
    k = np.zeros((6, 6))
    k[0, 0] = k[3, 3] = ea
    k[0, 3] = k[3, 0] = -ea
    bend = ei / L**3 * np.array(
        [
            [12.0, 6.0 * L, -12.0, 6.0 * L],
            [6.0 * L, 4.0 * L**2, -6.0 * L, 2.0 * L**2],
            [-12.0, -6.0 * L, 12.0, -6.0 * L],
            [6.0 * L, 2.0 * L**2, -6.0 * L, 4.0 * L**2],
        ]
    )
    idx = [1, 2, 4, 5]
    k[np.ix_(idx, idx)] = bend
    return k


def beam_geometric_stiffness(N: float, L: float) -> np.ndarray:
    """Consistent geometric stiffness of a beam under axial force ``N`` (tension positive), local axes.

    The transverse terms follow from the cubic Hermite shape functions (Przemieniecki 1968;
    eq. 11 of the paper). Axial terms are omitted, as is usual for frame elements.

    Parameters
    ----------
    N : float
        Axial force, N, tension positive.
    L : float
        Length, m.
    """
    g = N / (30.0 * L) * np.array(
        [
            [36.0, 3.0 * L, -36.0, 3.0 * L],
            [3.0 * L, 4.0 * L**2, -3.0 * L, -(L**2)],
            [-36.0, -3.0 * L, 36.0, -3.0 * L],
            [3.0 * L, -(L**2), -3.0 * L, 4.0 * L**2],
        ]
    )
    k = np.zeros((6, 6))
    idx = [1, 2, 4, 5]
    k[np.ix_(idx, idx)] = g
    return k


def beam_consistent_mass(m: float, L: float) -> np.ndarray:
    """Consistent mass of a planar beam in local axes (6 x 6, kg, kg m, kg m^2).

    Parameters
    ----------
    m : float
        Mass per unit length, kg/m.
    L : float
        Length, m.
    """
    M = np.zeros((6, 6))
    ax = m * L / 6.0
    M[0, 0] = M[3, 3] = 2.0 * ax
    M[0, 3] = M[3, 0] = ax
    tr = m * L / 420.0 * np.array(
        [
            [156.0, 22.0 * L, 54.0, -13.0 * L],
            [22.0 * L, 4.0 * L**2, 13.0 * L, -3.0 * L**2],
            [54.0, 13.0 * L, 156.0, -22.0 * L],
            [-13.0 * L, -3.0 * L**2, -22.0 * L, 4.0 * L**2],
        ]
    )
    idx = [1, 2, 4, 5]
    M[np.ix_(idx, idx)] = tr
    return M


def rotation(c: float, s: float) -> np.ndarray:
    """Transformation ``T`` with ``d_local = T @ d_global`` for a 2-node, 3-DOF-per-node element."""
    r = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    T = np.zeros((6, 6))
    T[:3, :3] = r
    T[3:, 3:] = r
    return T


def hermite(xi: np.ndarray | float, L: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cubic Hermite shape functions of the transverse displacement and their x-derivatives.

    The transverse displacement at local coordinate ``x = xi * L`` is
    ``v(x) = N(x) @ [v_i, phi_i, v_j, phi_j]`` (eq. 15).

    Parameters
    ----------
    xi : float or array
        Position along the element as a fraction of its length (0 at node i, 1 at node j).
    L : float
        Element length, m.

    Returns
    -------
    N, dN, d2N : ndarray, shape (..., 4)
        ``N`` (-, m), ``N' = dN/dx`` (1/m, -) and ``N'' = d2N/dx2`` (1/m^2, 1/m).
    """
    xi = np.asarray(xi, dtype=float)
    x2 = xi * xi
    x3 = x2 * xi
    N = np.stack(
        [1 - 3 * x2 + 2 * x3, L * (xi - 2 * x2 + x3), 3 * x2 - 2 * x3, L * (x3 - x2)], axis=-1
    )
    dN = np.stack(
        [(-6 * xi + 6 * x2) / L, 1 - 4 * xi + 3 * x2, (6 * xi - 6 * x2) / L, 3 * x2 - 2 * xi],
        axis=-1,
    )
    d2N = np.stack(
        [(-6 + 12 * xi) / L**2, (-4 + 6 * xi) / L, (6 - 12 * xi) / L**2, (6 * xi - 2) / L],
        axis=-1,
    )
    return N, dN, d2N


def ernst_modulus(E: float, w: float, H: float, A: float, T: float) -> float:
    """Ernst equivalent modulus of a sagging cable, eq. (12).

    ``E_eq = E / (1 + (w H)^2 A E / (12 T^3))``.

    Parameters
    ----------
    E : float
        Effective modulus of the cable material, Pa.
    w : float
        Weight per unit length, N/m.
    H : float
        Horizontal projected length, m.
    A : float
        Cross-sectional area, m^2.
    T : float
        Prevailing tension, N (must be positive: a slack cable has no equivalent modulus).
    """
    if not T > 0.0:
        raise ValueError(f"cable tension must be positive for the Ernst modulus, got T = {T!r} N")
    return E / (1.0 + (w * H) ** 2 * A * E / (12.0 * T**3))


def sagging_cable_force(strain: float, E: float, w: float, H: float, A: float) -> tuple[float, float]:
    """Tension of a sagging cable whose chord strain is ``strain``, with the Ernst modulus at that tension.

    Solves the secant law ``N = E_eq(N) A strain`` (eq. 12 evaluated at the prevailing tension),
    i.e. ``N + c / N^2 = E A strain`` with ``c = (w H)^2 A E / 12``, by Newton's method.

    Returns
    -------
    N : float
        Tension, N (``0.0`` when the cable is slack: no positive root).
    dN_dstrain : float
        Tangent ``dN/d strain``, N.
    """
    s = E * A * strain
    c = (w * H) ** 2 * A * E / 12.0
    if c == 0.0:
        return s, E * A
    n_min = (2.0 * c) ** (1.0 / 3.0)  # the left side has its minimum there; below it: slack
    if s <= 1.5 * n_min:
        return 0.0, 0.0
    N = s
    for _ in range(60):
        f = N + c / N**2 - s
        fp = 1.0 - 2.0 * c / N**3
        step = f / fp
        N -= step
        if N < n_min:
            N = 0.5 * (N + step + n_min)
        if abs(step) <= 1e-14 * s:
            break
    return N, E * A / (1.0 - 2.0 * c / N**3)


def bar_tangent(EA_over_L: float, N: float, l: float, c: float, s: float) -> np.ndarray:
    """Tangent stiffness of a straight bar in global translations ``[ux_i, uy_i, ux_j, uy_j]`` (4 x 4).

    ``K = EA/L e e^T + N/l (I - e e^T)`` expanded to the two nodes; the second term is the bar's
    geometric stiffness.

    Parameters
    ----------
    EA_over_L : float
        Axial stiffness, N/m.
    N : float
        Axial force, N (tension positive).
    l : float
        Current length, m.
    c, s : float
        Direction cosines of the chord.
    """
    e = np.array([c, s])
    ee = np.outer(e, e)
    k2 = EA_over_L * ee + N / l * (np.eye(2) - ee)
    return np.block([[k2, -k2], [-k2, k2]])


def bar_internal(L0: float, EA: float, xi: np.ndarray, xj: np.ndarray) -> tuple[float, np.ndarray, float, float, float]:
    """Internal force of a nonlinear bar (engineering strain on the unstressed length ``L0``).

    Returns
    -------
    N : float
        Axial force, N, tension positive.
    f : ndarray, shape (4,)
        Internal nodal forces on ``[ux_i, uy_i, ux_j, uy_j]``, N.
    l, c, s : float
        Current length, m, and direction cosines.
    """
    d = xj - xi
    l = float(np.hypot(d[0], d[1]))
    c, s = d[0] / l, d[1] / l
    N = EA * (l - L0) / L0
    f = N * np.array([-c, -s, c, s])
    return N, f, l, c, s


def corotational_beam(
    E: float, A: float, I: float, L0: float, beta0: float, xi: np.ndarray, xj: np.ndarray, di: np.ndarray, dj: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """Internal forces and tangent of a corotational planar beam (Crisfield 1991, ch. 7).

    Large rigid-body rotations, small local strains: the local deformations (axial extension,
    two end rotations relative to the chord) act on the linear beam.

    Parameters
    ----------
    E, A, I : float
        Modulus (Pa), area (m^2), inertia (m^4).
    L0, beta0 : float
        Initial length (m) and chord angle (rad).
    xi, xj : ndarray, shape (2,)
        Initial nodal coordinates, m.
    di, dj : ndarray, shape (3,)
        Nodal displacements ``[ux, uy, rz]``.

    Returns
    -------
    f : ndarray, shape (6,)
        Global internal forces, N, N m.
    K : ndarray, shape (6, 6)
        Consistent tangent.
    N : float
        Axial force, N, tension positive.
    """
    d = (xj + dj[:2]) - (xi + di[:2])
    l = float(np.hypot(d[0], d[1]))
    c, s = d[0] / l, d[1] / l
    beta = np.arctan2(d[1], d[0])
    rigid = beta - beta0
    # wrap to (-pi, pi] so that the local rotations stay small
    t1 = np.arctan2(np.sin(di[2] - rigid), np.cos(di[2] - rigid))
    t2 = np.arctan2(np.sin(dj[2] - rigid), np.cos(dj[2] - rigid))
    u = l - L0
    N = E * A * u / L0
    k = E * I / L0
    M1 = k * (4.0 * t1 + 2.0 * t2)
    M2 = k * (2.0 * t1 + 4.0 * t2)
    r = np.array([-c, -s, 0.0, c, s, 0.0])
    z = np.array([s, -c, 0.0, -s, c, 0.0])
    B = np.vstack([r, np.array([0, 0, 1.0, 0, 0, 0]) - z / l, np.array([0, 0, 0, 0, 0, 1.0]) - z / l])
    D = np.array([[E * A / L0, 0.0, 0.0], [0.0, 4.0 * k, 2.0 * k], [0.0, 2.0 * k, 4.0 * k]])
    f = B.T @ np.array([N, M1, M2])
    K = B.T @ D @ B + N / l * np.outer(z, z) + (M1 + M2) / l**2 * (np.outer(r, z) + np.outer(z, r))
    return f, K, N
