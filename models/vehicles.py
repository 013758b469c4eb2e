"""Vehicle models: one interface for every model of a rail vehicle.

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

Models provided
---------------
* :func:`car_10dof` -- the paper's 4-axle, 10-DOF car (Appendix A, matrices A32-A39), with the
  presets :func:`locomotive` and :func:`carriage` (Tables 2 and 3).
* :func:`sprung_mass`, :func:`moving_mass`, :func:`moving_force` -- single-axle models.
* :func:`sprung_4axle`, :func:`sprung_2axle`, :func:`moving_mass_4axle`,
  :func:`moving_force_4axle` -- the simplified models of section 5.3 (Figure 13), derived from a
  car's parameters by spreading its mass, stiffness and damping evenly over the axles.

All quantities are SI (kg, kg m^2, N/m, N s/m, m, N, rad).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, Union

import numpy as np
import scipy.linalg
from .checks import real as _real, positive as _positive, nonnegative as _nonnegative
from .presets.paper import G_DEFAULT, carriage, locomotive, table3_rayleigh

__all__ = [
    "Vehicle",
    "CarParameters",
    "contact_force",
    "wheel_force",
    "upper_load",
    "natural_frequencies",
    "car_10dof",
    "locomotive",
    "carriage",
    "table3_rayleigh",
    "sprung_mass",
    "moving_mass",
    "moving_force",
    "sprung_4axle",
    "sprung_2axle",
    "moving_mass_4axle",
    "moving_force_4axle",
    "VEHICLE_MODELS",
    "CAR_MODELS",
    "get_vehicle_model",
    "build_vehicle",
    "G_DEFAULT",
]

logger = logging.getLogger(__name__)


# Relative tolerance for the symmetry check of C and K (round-off of assembled products).
_SYM_RTOL = 1e-10


# ---------------------------------------------------------------------------------------------
# Input checking helpers
# ---------------------------------------------------------------------------------------------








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


def _check_symmetric(name: str, a: np.ndarray) -> None:
    scale = float(np.max(np.abs(a))) if a.size else 0.0
    if a.size and not np.allclose(a, a.T, rtol=0.0, atol=_SYM_RTOL * max(scale, 1e-300)):
        worst = np.unravel_index(np.argmax(np.abs(a - a.T)), a.shape)
        raise ValueError(
            f"{name}: expected a symmetric matrix, but entry {worst} = {a[worst]!r} differs from "
            f"its transpose entry {a[worst[::-1]]!r}"
        )


# ---------------------------------------------------------------------------------------------
# The common vehicle interface
# ---------------------------------------------------------------------------------------------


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
        m_uu = np.array(self.M_uu, dtype=float, ndmin=2) if np.size(self.M_uu) else np.zeros((0, 0))
        nu = m_uu.shape[0]
        m_w = np.atleast_1d(np.array(self.m_w, dtype=float))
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

    @property
    def n_dof(self) -> int:
        """Total number of DOFs ``nu + na``."""
        return self.n_upper + self.n_axles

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


def upper_load(vehicle: Vehicle, z: Any, zd: Any) -> np.ndarray:
    """Right-hand side of the upper equations, ``-(C_ul zd + K_ul z)``.

    Parameters
    ----------
    vehicle : Vehicle
    z, zd : array_like, shape (..., na)
        Rail elevation under each wheel (m) and its total time derivative (m/s).

    Returns
    -------
    ndarray, shape (..., nu)
        Generalised force on the upper DOFs, N (N m for rotations).
    """
    z = np.asarray(z, dtype=float)
    zd = np.asarray(zd, dtype=float)
    return -(zd @ vehicle.C_ul.T + z @ vehicle.K_ul.T)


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


# ---------------------------------------------------------------------------------------------
# The paper's 4-axle 10-DOF car
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CarParameters:
    """Parameters of the 4-axle 10-DOF car of Figure 1 (Table 2 symbols), SI units.

    Parameters
    ----------
    m_v : float
        Car body mass, kg.
    I_v : float
        Car body pitch moment of inertia about its centroid, kg m^2.
    m_f : float
        Mass of each bogie frame, kg.
    I_f : float
        Pitch moment of inertia of each bogie frame, kg m^2.
    m_w : float
        Mass of each axle with its wheels, kg.
    k_1, c_1 : float
        Secondary suspension stiffness (N/m) and damping (N s/m), per bogie.
    k_2, c_2 : float
        Primary suspension stiffness (N/m) and damping (N s/m), per axle.
    l_1 : float
        Distance between the two bogie centres, m.
    l_2 : float
        Axle base of a bogie (distance between its two axles), m.
    l_3 : float
        Overall body length, m (>= l_1 + l_2).
    rayleigh_alpha, rayleigh_beta : float or None
        Rayleigh constants (1/s and s). If either is given, ``C = alpha M + beta K`` on the
        whole car and ``c_1``, ``c_2`` are ignored; a missing one counts as zero.
    g : float
        Gravitational acceleration, m/s^2.
    name : str
        Name of the car, e.g. ``"locomotive"``.
    """

    m_v: float
    I_v: float
    m_f: float
    I_f: float
    m_w: float
    k_1: float
    c_1: float
    k_2: float
    c_2: float
    l_1: float
    l_2: float
    l_3: float
    rayleigh_alpha: float | None = None
    rayleigh_beta: float | None = None
    g: float = G_DEFAULT
    name: str = "car"

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for key in ("m_v", "I_v", "m_f", "I_f", "k_1", "k_2", "l_1", "l_2", "l_3", "g"):
            set_(self, key, _positive(key, getattr(self, key)))
        for key in ("m_w", "c_1", "c_2"):
            set_(self, key, _nonnegative(key, getattr(self, key)))
        for key in ("rayleigh_alpha", "rayleigh_beta"):
            value = getattr(self, key)
            if value is not None:
                set_(self, key, _nonnegative(key, value))
        if self.l_2 > self.l_1:
            raise ValueError(
                f"l_2 = {self.l_2!r}: expected an axle base <= bogie-centre distance l_1 = {self.l_1!r} m "
                "(otherwise the bogies overlap and the axle order changes)"
            )
        if self.l_3 < self.l_1 + self.l_2:
            raise ValueError(
                f"l_3 = {self.l_3!r}: expected an overall length >= l_1 + l_2 = {self.l_1 + self.l_2!r} m "
                "so that all axles lie under the body"
            )
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name = {self.name!r}: expected a non-empty string")

    @classmethod
    def from_mapping(cls, params: Mapping[str, Any] | CarParameters) -> CarParameters:
        """Build from a dict (e.g. :func:`locomotive`); unknown keys raise ``ValueError``."""
        if isinstance(params, CarParameters):
            return params
        if not isinstance(params, Mapping):
            raise ValueError(f"car_params = {params!r}: expected a mapping of car parameters")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(params) - known)
        if unknown:
            raise ValueError(f"car_params: unknown keys {unknown}; expected a subset of {sorted(known)}")
        missing = sorted(f.name for f in fields(cls) if f.default is MISSING and f.name not in params)
        if missing:
            raise ValueError(f"car_params: missing keys {missing}")
        return cls(**dict(params))

    @property
    def uses_rayleigh(self) -> bool:
        """True if the damping is Rayleigh damping rather than ``c_1``, ``c_2``."""
        return self.rayleigh_alpha is not None or self.rayleigh_beta is not None

    @property
    def rayleigh(self) -> tuple[float, float]:
        """``(alpha, beta)`` with a missing constant counted as zero."""
        return (self.rayleigh_alpha or 0.0, self.rayleigh_beta or 0.0)

    @property
    def axle_load(self) -> float:
        """Static wheel load per axle ``R_w = m_v g/4 + m_f g/2 + m_w g`` (eq. 2), N."""
        return self.m_v * self.g / 4.0 + self.m_f * self.g / 2.0 + self.m_w * self.g

    @property
    def total_mass(self) -> float:
        """Mass of the whole car ``m_v + 2 m_f + 4 m_w``, kg."""
        return self.m_v + 2.0 * self.m_f + 4.0 * self.m_w

    @property
    def axle_xi(self) -> np.ndarray:
        """Axle positions rearward of the body centre, m: ``xi`` of axles 1..4 (1 leads)."""
        h1, h2 = self.l_1 / 2.0, self.l_2 / 2.0
        return np.array([-h1 - h2, -h1 + h2, h1 - h2, h1 + h2])

    @property
    def axle_offsets(self) -> np.ndarray:
        """Axle distances behind the car's front end, ``l_3/2 + xi``, m."""
        return self.l_3 / 2.0 + self.axle_xi

    @property
    def bogie_offsets(self) -> np.ndarray:
        """Bogie-centre distances behind the car's front end, ``l_3/2 -+ l_1/2``, m."""
        return self.l_3 / 2.0 + np.array([-self.l_1 / 2.0, self.l_1 / 2.0])

    def as_dict(self) -> dict[str, Any]:
        """Plain dict of the parameters (inverse of :meth:`from_mapping`)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def _suspension_matrices(k_1: float, k_2: float, l_1: float, l_2: float) -> np.ndarray:
    """10 x 10 suspension matrix of A34-A39 for spring rates (or dashpot rates) k_1, k_2.

    The same pattern gives the stiffness matrix (k) and the damping matrix (c), so the caller
    passes either pair. DOF order ``[y_v, th_v, y_f1, th_f1, y_f2, th_f2, y_1, y_2, y_3, y_4]``.
    """
    a, b = l_1 / 2.0, l_2 / 2.0
    k = np.zeros((10, 10))
    # Upper-upper block, A37 (A34).
    k[0, 0] = 2.0 * k_1
    k[0, 2] = k[2, 0] = -k_1
    k[0, 4] = k[4, 0] = -k_1
    k[1, 1] = k_1 * l_1**2 / 2.0
    k[1, 2] = k[2, 1] = k_1 * a
    k[1, 4] = k[4, 1] = -k_1 * a
    k[2, 2] = k[4, 4] = k_1 + 2.0 * k_2
    k[3, 3] = k[5, 5] = k_2 * l_2**2 / 2.0
    # Upper-wheel block, A38 (A35), and its transpose.
    for bogie, (yf, th) in enumerate(((2, 3), (4, 5))):
        front, rear = 6 + 2 * bogie, 7 + 2 * bogie
        k[yf, front] = k[front, yf] = -k_2
        k[yf, rear] = k[rear, yf] = -k_2
        k[th, front] = k[front, th] = k_2 * b
        k[th, rear] = k[rear, th] = -k_2 * b
    # Wheel-wheel block, A39 (A36).
    k[6:, 6:] = np.diag([k_2] * 4)
    return k


def car_10dof(
    m_v: float,
    I_v: float,
    m_f: float,
    I_f: float,
    m_w: float,
    k_1: float,
    c_1: float,
    k_2: float,
    c_2: float,
    l_1: float,
    l_2: float,
    l_3: float,
    *,
    rayleigh_alpha: float | None = None,
    rayleigh_beta: float | None = None,
    g: float = G_DEFAULT,
    name: str = "car",
) -> Vehicle:
    """The 4-axle 10-DOF car of the paper (Figure 1, Appendix A).

    Parameters
    ----------
    m_v, I_v : float
        Body mass (kg) and pitch inertia (kg m^2).
    m_f, I_f : float
        Mass (kg) and pitch inertia (kg m^2) of each bogie frame.
    m_w : float
        Mass of each axle with wheels, kg.
    k_1, c_1 : float
        Secondary suspension stiffness (N/m) and damping (N s/m).
    k_2, c_2 : float
        Primary suspension stiffness (N/m) and damping (N s/m).
    l_1, l_2, l_3 : float
        Bogie-centre distance, axle base and overall body length, m.
    rayleigh_alpha, rayleigh_beta : float, optional
        If either is given the damping is Rayleigh damping ``C = alpha M + beta K`` on the whole
        10-DOF car (full mass matrix including the wheels), and **c_1, c_2 are ignored**.
    g : float, default 9.81
        Gravitational acceleration, m/s^2.
    name : str, default "car"

    Returns
    -------
    Vehicle
        ``nu = 6`` upper DOFs ``[y_v, th_v, y_f1, th_f1, y_f2, th_f2]``, ``na = 4`` wheels
        ``y_1..y_4``; matrices exactly A32-A39, static loads eq. (2).

    Notes
    -----
    Sign convention (eqs. A8-A13): a local coordinate ``xi`` runs **rearward** from the centre of
    the body (or bogie), and a point at ``xi`` moves by ``y + theta xi``: positive rotation raises
    the rear. Axle 1 leads. The axles sit at ``xi = [-l1/2 - l2/2, -l1/2 + l2/2, l1/2 - l2/2,
    l1/2 + l2/2]``, the bogie pair centred in the body, so their offsets behind the front end are
    ``l3/2 + xi``.

    The paper's eq. (A27) prints ``+(k_2 l_2/2) theta_f1``; the free-body equations (A7, A15)
    and the symmetric matrix A38 give ``-(k_2 l_2/2) theta_f1`` for axle 2 (as A27's own damping
    term has), which is what is used here.
    """
    p = CarParameters(
        m_v=m_v, I_v=I_v, m_f=m_f, I_f=I_f, m_w=m_w, k_1=k_1, c_1=c_1, k_2=k_2, c_2=c_2,
        l_1=l_1, l_2=l_2, l_3=l_3, rayleigh_alpha=rayleigh_alpha, rayleigh_beta=rayleigh_beta,
        g=g, name=name,
    )
    return _car_10dof_from(p)


def _car_10dof_from(p: CarParameters, name: str | None = None) -> Vehicle:
    m_uu = np.diag([p.m_v, p.I_v, p.m_f, p.I_f, p.m_f, p.I_f])  # A32
    m_w = np.full(4, p.m_w)  # A33
    k = _suspension_matrices(p.k_1, p.k_2, p.l_1, p.l_2)  # A37-A39
    if p.uses_rayleigh:
        if p.c_1 or p.c_2:
            logger.info("car %r: Rayleigh damping given, c_1 and c_2 ignored", p.name)
        alpha, beta = p.rayleigh
        c = alpha * scipy.linalg.block_diag(m_uu, np.diag(m_w)) + beta * k
    else:
        c = _suspension_matrices(p.c_1, p.c_2, p.l_1, p.l_2)  # A34-A36
    return Vehicle(
        name=name or p.name,
        model="car_10dof",
        M_uu=m_uu,
        m_w=m_w,
        C=c,
        K=k,
        axle_offsets=p.axle_offsets,
        static_loads=np.full(4, p.axle_load),
        length=p.l_3,
        upper_names=("y_v", "th_v", "y_f1", "th_f1", "y_f2", "th_f2"),
    )


# ---------------------------------------------------------------------------------------------
# Single-axle and simplified models
# ---------------------------------------------------------------------------------------------


def _sprung_units(
    masses: np.ndarray,
    wheel_masses: np.ndarray,
    stiffness: np.ndarray,
    damping: np.ndarray | None,
    rayleigh: tuple[float, float] | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Matrices of n independent sprung masses, each on a spring-damper over its own wheel.

    DOF order ``[y_s1..y_sn, z_1..z_n]``; unit i couples ``y_si`` with ``z_i`` only. If
    ``rayleigh = (alpha, beta)`` the damping is ``alpha M + beta K``, else ``damping``.
    """
    n = masses.size
    eye = np.eye(n)
    k = np.block([[np.diag(stiffness), -np.diag(stiffness)], [-np.diag(stiffness), np.diag(stiffness)]])
    m_uu = np.diag(masses)
    if rayleigh is not None:
        alpha, beta = rayleigh
        c = alpha * scipy.linalg.block_diag(m_uu, np.diag(wheel_masses)) + beta * k
    else:
        d = np.diag(damping) if damping is not None else 0.0 * eye
        c = np.block([[d, -d], [-d, d]])
    return m_uu, k, c


def _single_axle_offset(length: float) -> np.ndarray:
    # A single axle sits in the middle of its vehicle (at the front if length = 0).
    return np.array([length / 2.0])


def sprung_mass(
    mass: float,
    wheel_mass: float,
    stiffness: float,
    damping: float = 0.0,
    *,
    rayleigh_alpha: float | None = None,
    rayleigh_beta: float | None = None,
    length: float = 0.0,
    g: float = G_DEFAULT,
    name: str = "sprung_mass",
) -> Vehicle:
    """A 2-DOF single-axle vehicle: a sprung mass on a spring-damper over a wheel mass.

    Parameters
    ----------
    mass : float
        Sprung mass, kg (> 0).
    wheel_mass : float
        Unsprung (wheel) mass, kg (>= 0; 0 gives the classic sprung mass of Biggs / Yang & Yau).
    stiffness : float
        Suspension stiffness, N/m (> 0).
    damping : float, default 0
        Suspension damping, N s/m (>= 0). Ignored if Rayleigh constants are given.
    rayleigh_alpha, rayleigh_beta : float, optional
        Rayleigh damping ``C = alpha M + beta K`` of the 2-DOF system instead of ``damping``.
    length : float, default 0
        Vehicle length, m; the axle sits at ``length/2`` behind the front end.
    g : float, default 9.81
        Gravitational acceleration, m/s^2.
    name : str

    Returns
    -------
    Vehicle
        ``nu = 1`` (``y_s``), ``na = 1``; static load ``(mass + wheel_mass) g``.
    """
    mass = _positive("mass", mass)
    wheel_mass = _nonnegative("wheel_mass", wheel_mass)
    stiffness = _positive("stiffness", stiffness)
    damping = _nonnegative("damping", damping)
    length = _nonnegative("length", length)
    g = _positive("g", g)
    rayleigh = _rayleigh_pair(rayleigh_alpha, rayleigh_beta)
    m_uu, k, c = _sprung_units(
        np.array([mass]), np.array([wheel_mass]), np.array([stiffness]), np.array([damping]), rayleigh
    )
    return Vehicle(
        name=name, model="sprung_mass", M_uu=m_uu, m_w=np.array([wheel_mass]), C=c, K=k,
        axle_offsets=_single_axle_offset(length), static_loads=np.array([(mass + wheel_mass) * g]),
        length=length, upper_names=("y_s",),
    )


def moving_mass(mass: float, *, length: float = 0.0, g: float = G_DEFAULT, name: str = "moving_mass") -> Vehicle:
    """A single moving mass riding on the rail: ``F = m g + m zdd``.

    Parameters
    ----------
    mass : float
        Mass, kg (> 0).
    length : float, default 0
        Vehicle length, m; the axle sits at ``length/2``.
    g : float, default 9.81
        m/s^2.
    name : str

    Returns
    -------
    Vehicle
        ``nu = 0``, ``na = 1``, no stiffness or damping.
    """
    mass = _positive("mass", mass)
    length = _nonnegative("length", length)
    g = _positive("g", g)
    return Vehicle(
        name=name, model="moving_mass", M_uu=np.zeros((0, 0)), m_w=np.array([mass]),
        C=np.zeros((1, 1)), K=np.zeros((1, 1)), axle_offsets=_single_axle_offset(length),
        static_loads=np.array([mass * g]), length=length, upper_names=(),
    )


def moving_force(force: float, *, length: float = 0.0, g: float = G_DEFAULT, name: str = "moving_force") -> Vehicle:
    """A single constant moving force: ``F = force`` (no inertia, ``m_w = 0``).

    Parameters
    ----------
    force : float
        Downward load on the rail, N (compression positive; any finite value).
    length : float, default 0
        Vehicle length, m; the axle sits at ``length/2``.
    g : float, default 9.81
        Unused (kept so every single-axle model has the same options).
    name : str
    """
    force = _real("force", force)
    length = _nonnegative("length", length)
    _positive("g", g)
    return Vehicle(
        name=name, model="moving_force", M_uu=np.zeros((0, 0)), m_w=np.zeros(1),
        C=np.zeros((1, 1)), K=np.zeros((1, 1)), axle_offsets=_single_axle_offset(length),
        static_loads=np.array([force]), length=length, upper_names=(),
    )


def _rayleigh_pair(alpha: float | None, beta: float | None) -> tuple[float, float] | None:
    if alpha is None and beta is None:
        return None
    a = 0.0 if alpha is None else _nonnegative("rayleigh_alpha", alpha)
    b = 0.0 if beta is None else _nonnegative("rayleigh_beta", beta)
    return (a, b)


def _series(*rates: float) -> float:
    """Series combination ``(sum 1/r)^-1`` of springs or dashpots; 0 if any rate is 0."""
    if any(r == 0.0 for r in rates):
        return 0.0
    return 1.0 / sum(1.0 / r for r in rates)


def _per_axle_suspension(p: CarParameters) -> tuple[float, float]:
    """Per-axle stiffness and damping of the 4-axle 2-DOF model (section 5.3).

    One axle's share of the car's suspension path is one primary spring (k_2) in series with
    half a secondary spring (a bogie's k_1 carries two axles): ``(2/k_1 + 1/k_2)^-1``. Four of
    them in parallel give the car's total vertical stiffness ``(1/(2 k_1) + 1/(4 k_2))^-1``.
    """
    return _series(p.k_1 / 2.0, p.k_2), _series(p.c_1 / 2.0, p.c_2)


def sprung_4axle(car_params: Mapping[str, Any] | CarParameters, *, name: str | None = None) -> Vehicle:
    """4-axle model of 2-DOF moving vehicles derived from a car (Figure 13d).

    Four independent sprung masses ``(m_v + 2 m_f)/4``, each on a spring-damper over a wheel
    mass ``m_w``, at the car's axle offsets. Per-axle stiffness ``(2/k_1 + 1/k_2)^-1`` keeps the
    car's total vertical static stiffness. Damping: if the car has Rayleigh constants they are
    applied to the 2-DOF mass and stiffness matrices, otherwise ``c_1``, ``c_2`` are combined in
    series like the springs.

    Parameters
    ----------
    car_params : mapping or CarParameters
        Parameters of :func:`car_10dof` (e.g. :func:`locomotive`).
    name : str, optional
        Defaults to the car's name.
    """
    p = CarParameters.from_mapping(car_params)
    k_axle, c_axle = _per_axle_suspension(p)
    masses = np.full(4, (p.m_v + 2.0 * p.m_f) / 4.0)
    wheels = np.full(4, p.m_w)
    m_uu, k, c = _sprung_units(
        masses, wheels, np.full(4, k_axle), np.full(4, c_axle), p.rayleigh if p.uses_rayleigh else None
    )
    return Vehicle(
        name=name or p.name, model="sprung_4axle", M_uu=m_uu, m_w=wheels, C=c, K=k,
        axle_offsets=p.axle_offsets, static_loads=(masses + wheels) * p.g, length=p.l_3,
        upper_names=tuple(f"y_s{i + 1}" for i in range(4)),
    )


def sprung_2axle(car_params: Mapping[str, Any] | CarParameters, *, name: str | None = None) -> Vehicle:
    """2-axle model of 2-DOF moving vehicles derived from a car (Figure 13e).

    Two sprung masses ``(m_v + 2 m_f)/2`` over wheel masses ``2 m_w``, each with twice the
    per-axle stiffness (and damping) of :func:`sprung_4axle`, placed at the two bogie centres.
    """
    p = CarParameters.from_mapping(car_params)
    k_axle, c_axle = _per_axle_suspension(p)
    masses = np.full(2, (p.m_v + 2.0 * p.m_f) / 2.0)
    wheels = np.full(2, 2.0 * p.m_w)
    m_uu, k, c = _sprung_units(
        masses, wheels, np.full(2, 2.0 * k_axle), np.full(2, 2.0 * c_axle),
        p.rayleigh if p.uses_rayleigh else None,
    )
    return Vehicle(
        name=name or p.name, model="sprung_2axle", M_uu=m_uu, m_w=wheels, C=c, K=k,
        axle_offsets=p.bogie_offsets, static_loads=(masses + wheels) * p.g, length=p.l_3,
        upper_names=("y_s1", "y_s2"),
    )


def moving_mass_4axle(car_params: Mapping[str, Any] | CarParameters, *, name: str | None = None) -> Vehicle:
    """4-axle moving-mass model of a car (Figure 13c): ``(m_v + 2 m_f + 4 m_w)/4`` per axle."""
    p = CarParameters.from_mapping(car_params)
    m = np.full(4, p.total_mass / 4.0)
    return Vehicle(
        name=name or p.name, model="moving_mass_4axle", M_uu=np.zeros((0, 0)), m_w=m,
        C=np.zeros((4, 4)), K=np.zeros((4, 4)), axle_offsets=p.axle_offsets,
        static_loads=m * p.g, length=p.l_3, upper_names=(),
    )


def moving_force_4axle(car_params: Mapping[str, Any] | CarParameters, *, name: str | None = None) -> Vehicle:
    """4-axle moving-force model of a car (Figure 13b): constant ``R_w`` (eq. 2) per axle."""
    p = CarParameters.from_mapping(car_params)
    return Vehicle(
        name=name or p.name, model="moving_force_4axle", M_uu=np.zeros((0, 0)), m_w=np.zeros(4),
        C=np.zeros((4, 4)), K=np.zeros((4, 4)), axle_offsets=p.axle_offsets,
        static_loads=np.full(4, p.axle_load), length=p.l_3, upper_names=(),
    )


def _car_10dof_factory(car_params: Mapping[str, Any] | CarParameters, *, name: str | None = None) -> Vehicle:
    return _car_10dof_from(CarParameters.from_mapping(car_params), name=name)


# ---------------------------------------------------------------------------------------------
# Registries
# ---------------------------------------------------------------------------------------------

VehicleFactory = Callable[..., Vehicle]

#: Models derived from the parameters of one 10-DOF car: ``factory(car_params) -> Vehicle``.
CAR_MODELS: dict[str, VehicleFactory] = {
    "car_10dof": _car_10dof_factory,
    "sprung_4axle": sprung_4axle,
    "sprung_2axle": sprung_2axle,
    "moving_mass_4axle": moving_mass_4axle,
    "moving_force_4axle": moving_force_4axle,
}

#: Every model: ``factory(params: Mapping) -> Vehicle``. Car models take a car's parameter dict;
#: single-axle models take their keyword arguments as a dict (e.g. ``{"mass": 5750.0, ...}``).
VEHICLE_MODELS: dict[str, VehicleFactory] = {
    **CAR_MODELS,
    "sprung_mass": lambda params: sprung_mass(**params),
    "moving_mass": lambda params: moving_mass(**params),
    "moving_force": lambda params: moving_force(**params),
}


def get_vehicle_model(model: Union[str, VehicleFactory]) -> VehicleFactory:
    """Resolve a registry key or pass a callable ``factory(params) -> Vehicle`` through."""
    if callable(model):
        return model
    if isinstance(model, str) and model in VEHICLE_MODELS:
        return VEHICLE_MODELS[model]
    raise ValueError(f"model = {model!r}: expected one of {sorted(VEHICLE_MODELS)} or a callable")


def build_vehicle(model: Union[str, VehicleFactory], params: Mapping[str, Any]) -> Vehicle:
    """Build a vehicle from a model key (or factory) and its parameter mapping.

    Raises ``ValueError`` for bad parameter names as well as bad values.
    """
    factory = get_vehicle_model(model)
    try:
        vehicle = factory(params)
    except TypeError as exc:  # wrong keyword names for a single-axle model
        raise ValueError(f"params for model {model!r}: {exc}") from None
    if not isinstance(vehicle, Vehicle):
        raise ValueError(f"model {model!r} returned {type(vehicle).__name__}, expected a Vehicle")
    return vehicle
