"""The generic rail vehicle: one interface for every vehicle model, and eq. (9).

Every vehicle is a linear system with two groups of vertical degrees of freedom (DOFs):

* the *upper* DOFs ``q`` (car body, bogie frames, sprung masses), which are not in contact with
  the rail, measured from their static equilibrium on rigid, smooth track, ``y`` upward;
* the *wheel* DOFs (one per axle), which follow the rail: their vertical motion ``z`` is the rail
  elevation under the wheel (bridge deflection plus irregularity, eq. 17 of Au, Wang & Cheung
  2001), with total time derivatives ``zd`` and ``zdd`` (eqs. 18 and 19).

With the DOF order ``[upper..., wheels...]`` the equations of motion (eq. 8 of the paper) split
into the upper equations

    ``M_uu q'' + C_uu q' + K_uu q = -(C_ul zd + K_ul z)``

and the wheel-rail contact force per axle (eq. 9 with A26-A29), compression positive,

    ``F = static_loads + m_w zdd + C_lu q' + C_ll zd + K_lu q + K_ll z``.

All quantities are SI (kg, kg m^2, N/m, N s/m, m, N, rad).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg

from ..checks import nonnegative as _nonnegative

__all__ = ["Vehicle", "wheel_force", "contact_force", "natural_frequencies"]

# Relative tolerance for the symmetry check of C and K (round-off of assembled products).
_SYM_RTOL = 1e-10


def _frozen_array(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    """Copy ``value`` to a read-only float array of the given shape, finite entries only."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a real array of shape {shape}, got {value!r}") from None
    if arr.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected finite entries, got {arr!r}")
    arr.setflags(write=False)
    return arr


def _real_array(name: str, value: Any, ndmin: int = 0) -> np.ndarray:
    """``value`` as a float array, or a ValueError naming the field."""
    try:
        return np.array(value, dtype=float, ndmin=ndmin)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a real array, got {value!r}") from None


def _check_symmetric(name: str, a: np.ndarray) -> None:
    scale = float(np.max(np.abs(a))) if a.size else 0.0
    if a.size and not np.allclose(a, a.T, rtol=0.0, atol=_SYM_RTOL * max(scale, 1e-300)):
        worst = tuple(int(i) for i in np.unravel_index(np.argmax(np.abs(a - a.T)), a.shape))
        raise ValueError(
            f"{name}: expected a symmetric matrix, but entry {worst} = {float(a[worst])!r} differs from "
            f"its transpose entry {float(a[worst[::-1]])!r}"
        )


@dataclass(frozen=True, eq=False)
class Vehicle:
    """A linear rail-vehicle model with upper DOFs and one wheel DOF per axle.

    Parameters
    ----------
    name : str
        Human-readable name, e.g. ``"locomotive"``, ``"carriage"``, ``"sprung_mass"``.
    model : str
        Registry key of the model that built it, e.g. ``"car_10dof"``.
    M_uu : ndarray, shape (nu, nu)
        Mass matrix of the upper (unconstrained) DOFs, kg (translations) or kg m^2 (rotations).
    m_w : ndarray, shape (na,)
        Wheel (axle) masses, kg: the diagonal of ``m_ll`` in eq. (8).
    C : ndarray, shape (nu + na, nu + na)
        Damping matrix, DOF order ``[upper..., wheels...]``, N s/m (N m s/rad for rotations).
    K : ndarray, shape (nu + na, nu + na)
        Stiffness matrix, same DOF order, N/m (N m/rad for rotations).
    axle_offsets : ndarray, shape (na,)
        Distance of each axle behind the vehicle's front end, m, ``0 <= offset <= length``.
    static_loads : ndarray, shape (na,)
        Static wheel-rail contact force per axle on rigid smooth track, N, compression positive.
    length : float
        Overall length ``l3``, m; sets the spacing of consecutive vehicles in a train.
    upper_names : tuple of str
        Names of the upper DOFs (length nu).

    Notes
    -----
    Upper DOFs are measured from static equilibrium on rigid, smooth track, ``y`` upward, so the
    gravity loads do not appear in the equations of motion; they are carried by
    ``static_loads`` (eq. 9). Arrays are stored as read-only copies.
    """

    name: str
    model: str
    M_uu: np.ndarray
    m_w: np.ndarray
    C: np.ndarray
    K: np.ndarray
    axle_offsets: np.ndarray
    static_loads: np.ndarray
    length: float
    upper_names: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name = {self.name!r}: expected a non-empty string")
        if not isinstance(self.model, str) or not self.model:
            raise ValueError(f"model = {self.model!r}: expected a non-empty string")
        m_uu, m_w = _real_array("M_uu", self.M_uu, ndmin=2), np.atleast_1d(_real_array("m_w", self.m_w))
        if not m_uu.size:
            m_uu = np.zeros((0, 0))
        nu = m_uu.shape[0]
        na = m_w.shape[0]
        if na < 1:
            raise ValueError(f"m_w = {self.m_w!r}: expected at least one axle")
        n = nu + na
        set_ = object.__setattr__  # frozen dataclass: normalise fields once, here
        set_(self, "M_uu", _frozen_array("M_uu", m_uu, (nu, nu)))
        set_(self, "m_w", _frozen_array("m_w", m_w, (na,)))
        set_(self, "C", _frozen_array("C", self.C, (n, n)))
        set_(self, "K", _frozen_array("K", self.K, (n, n)))
        set_(self, "axle_offsets", _frozen_array("axle_offsets", np.atleast_1d(self.axle_offsets), (na,)))
        set_(self, "static_loads", _frozen_array("static_loads", np.atleast_1d(self.static_loads), (na,)))
        set_(self, "length", _nonnegative("length", self.length))
        _check_symmetric("M_uu", self.M_uu)
        _check_symmetric("C", self.C)
        _check_symmetric("K", self.K)
        if np.any(np.diag(self.M_uu) < 0.0):
            raise ValueError(f"M_uu: expected non-negative diagonal masses, got {np.diag(self.M_uu)!r}")
        if np.any(self.m_w < 0.0):
            raise ValueError(f"m_w = {self.m_w!r}: expected wheel masses >= 0")
        if np.any(self.axle_offsets < 0.0) or np.any(self.axle_offsets > self.length * (1 + 1e-12)):
            raise ValueError(
                f"axle_offsets = {self.axle_offsets!r}: expected offsets in [0, length = {self.length}] m"
            )
        names = tuple(self.upper_names) if self.upper_names else tuple(f"q{i + 1}" for i in range(nu))
        if len(names) != nu or not all(isinstance(s, str) for s in names):
            raise ValueError(f"upper_names = {self.upper_names!r}: expected {nu} strings (one per upper DOF)")
        set_(self, "upper_names", names)

    # -- sizes -----------------------------------------------------------------------------
    @property
    def n_upper(self) -> int:
        """Number of upper (unconstrained) DOFs ``nu``."""
        return self.M_uu.shape[0]

    @property
    def n_axles(self) -> int:
        """Number of axles (wheel DOFs) ``na``."""
        return self.m_w.shape[0]

    # -- blocks of eq. (8) -----------------------------------------------------------------
    @property
    def C_uu(self) -> np.ndarray:
        """Damping block upper-upper, shape (nu, nu)."""
        return self.C[: self.n_upper, : self.n_upper]

    @property
    def C_ul(self) -> np.ndarray:
        """Damping block upper-wheel, shape (nu, na)."""
        return self.C[: self.n_upper, self.n_upper :]

    @property
    def C_lu(self) -> np.ndarray:
        """Damping block wheel-upper, shape (na, nu)."""
        return self.C[self.n_upper :, : self.n_upper]

    @property
    def C_ll(self) -> np.ndarray:
        """Damping block wheel-wheel, shape (na, na)."""
        return self.C[self.n_upper :, self.n_upper :]

    @property
    def K_uu(self) -> np.ndarray:
        """Stiffness block upper-upper, shape (nu, nu)."""
        return self.K[: self.n_upper, : self.n_upper]

    @property
    def K_ul(self) -> np.ndarray:
        """Stiffness block upper-wheel, shape (nu, na)."""
        return self.K[: self.n_upper, self.n_upper :]

    @property
    def K_lu(self) -> np.ndarray:
        """Stiffness block wheel-upper, shape (na, nu)."""
        return self.K[self.n_upper :, : self.n_upper]

    @property
    def K_ll(self) -> np.ndarray:
        """Stiffness block wheel-wheel, shape (na, na)."""
        return self.K[self.n_upper :, self.n_upper :]

    @property
    def total_weight(self) -> float:
        """Sum of the static axle loads, N."""
        return float(np.sum(self.static_loads))

    def mass_matrix(self) -> np.ndarray:
        """Full mass matrix ``diag(M_uu, diag(m_w))``, shape (nu + na, nu + na), kg / kg m^2."""
        return scipy.linalg.block_diag(self.M_uu, np.diag(self.m_w))


def _times(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    # a @ x for one state, x @ a.T for a batch (..., n): same products, one per state
    return a @ x if x.ndim == 1 else x @ a.T


def wheel_force(blocks: Any, q: np.ndarray, qd: np.ndarray, z: np.ndarray, zd: np.ndarray,
                zdd: np.ndarray) -> np.ndarray:
    """Eq. (9) with A26-A29: ``F = R_w + m_w zdd + C_ll zd + K_ll z + C_lu qd + K_lu q``.

    The one statement of the contact force, unchecked (used in stepping loops).

    Parameters
    ----------
    blocks : Vehicle or TrainMatrices
        Anything with the blocks ``static_loads, m_w, C_ll, K_ll, C_lu, K_lu`` of eq. (8).
    q, qd : ndarray, shape (nu,) or (..., nu)
        Upper DOF displacements (m, rad) and velocities (m/s, rad/s) from static equilibrium.
    z, zd, zdd : ndarray, shape (na,) or (..., na)
        Rail elevation under each wheel (m) and its total time derivatives (m/s, m/s^2).

    Returns
    -------
    ndarray, shape (na,) or (..., na)
        Contact force per axle, N, compression positive.
    """
    b = blocks
    return (b.static_loads + b.m_w * zdd + _times(b.C_ll, zd) + _times(b.K_ll, z)
            + _times(b.C_lu, qd) + _times(b.K_lu, q))


def contact_force(vehicle: Vehicle, q: Any, qd: Any, z: Any, zd: Any, zdd: Any) -> np.ndarray:
    """Total wheel-rail contact force per axle (eq. 9), compression positive, checked inputs.

    ``F = static_loads + m_w zdd + C_lu qd + C_ll zd + K_lu q + K_ll z`` (see :func:`wheel_force`).

    Parameters
    ----------
    vehicle : Vehicle
    q, qd : array_like, shape (..., nu)
        Upper DOF displacements (m, rad) and velocities (m/s, rad/s) from static equilibrium.
    z, zd, zdd : array_like, shape (..., na)
        Rail elevation under each wheel (m) and its total time derivatives (m/s, m/s^2).

    Returns
    -------
    ndarray, shape (..., na)
        Contact force per axle, N. A negative value means the wheel would lift off.
    """
    q, qd, z, zd, zdd = (np.asarray(a, dtype=float) for a in (q, qd, z, zd, zdd))
    if q.shape[-1:] != (vehicle.n_upper,) and vehicle.n_upper:
        raise ValueError(f"q: expected last dimension {vehicle.n_upper}, got shape {q.shape}")
    if z.shape[-1:] != (vehicle.n_axles,):
        raise ValueError(f"z: expected last dimension {vehicle.n_axles}, got shape {z.shape}")
    if not vehicle.n_upper:  # no upper DOFs: empty state of the batch's shape
        q = qd = np.zeros(z.shape[:-1] + (0,))
    return wheel_force(vehicle, q, qd, z, zd, zdd)


def natural_frequencies(vehicle: Vehicle, on_rigid_track: bool = True) -> np.ndarray:
    """Undamped natural frequencies of a vehicle, Hz, ascending.

    Parameters
    ----------
    vehicle : Vehicle
    on_rigid_track : bool, default True
        If True the wheels are held fixed (``z = 0``) and the eigenproblem is
        ``K_uu phi = omega^2 M_uu phi``. If False the wheels are free (full ``K``, full mass
        matrix); the rigid-body modes then appear as (near-)zero frequencies.

    Returns
    -------
    ndarray
        Natural frequencies ``omega / (2 pi)``, Hz. Empty for a vehicle without upper DOFs when
        ``on_rigid_track`` is True.
    """
    if on_rigid_track:
        k, m = vehicle.K_uu, vehicle.M_uu
    else:
        k, m = vehicle.K, vehicle.mass_matrix()
    if k.shape[0] == 0:
        return np.zeros(0)
    if np.any(np.linalg.eigvalsh(m) <= 0.0):
        raise ValueError(
            f"vehicle {vehicle.name!r}: mass matrix is not positive definite "
            f"(diagonal {np.diag(m)!r}); natural frequencies need positive masses"
        )
    lam = scipy.linalg.eigh(k, m, eigvals_only=True)
    # Rigid-body modes give tiny negative round-off eigenvalues: clip them to zero.
    return np.sqrt(np.clip(lam, 0.0, None)) / (2.0 * math.pi)
