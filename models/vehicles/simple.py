"""Single-axle vehicles and the simplified car models of section 5.3 (Figure 13).

* :func:`sprung_mass`, :func:`moving_mass`, :func:`moving_force` -- single-axle models.
* :func:`sprung_4axle`, :func:`sprung_2axle`, :func:`moving_mass_4axle`,
  :func:`moving_force_4axle` -- derived from a car's parameters
  (:class:`~trainbridge.models.vehicles.car10dof.CarParameters`) by spreading its mass, stiffness and
  damping evenly over the axles.

All quantities are SI (kg, N/m, N s/m, m, N).
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.linalg

from ..checks import nonnegative as _nonnegative
from ..checks import positive as _positive
from ..checks import real as _real
from ..constants import G_DEFAULT
from .base import Vehicle
from .car10dof import CarParameters

__all__ = [
    "sprung_mass", "moving_mass", "moving_force",
    "sprung_4axle", "sprung_2axle", "moving_mass_4axle", "moving_force_4axle",
]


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
