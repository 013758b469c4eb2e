"""The paper's 4-axle, 10-DOF car (Figure 1, Appendix A: eqs. A20-A39).

:class:`CarParameters` holds the Table 2 symbols; :func:`car_10dof` builds the
:class:`~trainbridge.models.vehicles.base.Vehicle` with the mass matrices A32-A33 and the suspension
matrices A34-A39. The paper's locomotive and carriage data are in
:mod:`trainbridge.models.presets.paper`.
"""
from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, fields
from typing import Any

import numpy as np
import scipy.linalg

from ..checks import nonnegative as _nonnegative
from ..checks import positive as _positive
from ..constants import G_DEFAULT
from .base import Vehicle

__all__ = ["CarParameters", "car_10dof", "car_10dof_from"]

logger = logging.getLogger(__name__)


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
    return car_10dof_from(p)


def car_10dof_from(car_params: Mapping[str, Any] | CarParameters, *, name: str | None = None) -> Vehicle:
    """The 10-DOF car of a parameter mapping or :class:`CarParameters` (see :func:`car_10dof`).

    ``name`` overrides the car's name. This is the factory of the model registry.
    """
    p = CarParameters.from_mapping(car_params)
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

