"""Vehicles whose dynamics live elsewhere (a user's FMU): their axles and static loads only.

A train holds such a vehicle for what every solver and check needs to know before the run
(the axle layout, the static axle loads of eq. 31's R_s, the wheelset masses the bridge carries,
the length that places the next vehicle); its dynamics are computed by its FMU. The monolithic
(coupled) solver cannot take one: it needs the vehicle's matrices.
"""
from __future__ import annotations

import numpy as np

from ..checks import ModelInputError
from .base import Vehicle

__all__ = ["EXTERNAL_MODEL", "axle_vehicle", "external_vehicle", "is_external", "refuse_external"]

#: The ``model`` of a vehicle known by its axles alone.
EXTERNAL_MODEL = "fmu"


def external_vehicle(name: str, axle_offsets, static_loads, wheel_masses=None, length: float | None = None) -> Vehicle:
    """A vehicle of which only the axles are known.

    Parameters
    ----------
    name : str
        Its name (the FMU's, in messages).
    axle_offsets : array_like, shape (na,)
        Distance of each axle behind the leading one, m (first 0, non-decreasing).
    static_loads : array_like, shape (na,)
        Static contact force of each axle, N (compression positive; the wheelset's weight included).
    wheel_masses : array_like, shape (na,), optional
        Wheelset masses, kg (default massless).
    length : float, optional
        Distance from the leading axle to the front end of the next vehicle, m (default the
        wheelbase: nothing follows). The vehicle's front end is at its leading axle.
    """
    return axle_vehicle(name, EXTERNAL_MODEL, axle_offsets, static_loads, wheel_masses, length)


def axle_vehicle(name: str, model: str, axle_offsets, static_loads, wheel_masses=None,
                 length: float | None = None) -> Vehicle:
    """A vehicle of axles alone: no upper DOFs, no springs or dampers, ``model`` its registry key.

    The parameters are those of :func:`external_vehicle`; :class:`Vehicle` converts the arrays
    to float and checks them.
    """
    offsets = np.ravel(axle_offsets)
    na = offsets.size
    masses = np.zeros(na) if wheel_masses is None else np.ravel(wheel_masses)
    span = float(offsets[-1]) if na else 0.0  # no axles: Vehicle refuses the vehicle by name
    return Vehicle(name=name, model=model, M_uu=np.zeros((0, 0)), m_w=masses, C=np.zeros((na, na)),
                   K=np.zeros((na, na)), axle_offsets=offsets, static_loads=static_loads,
                   length=span if length is None else float(length))


def is_external(vehicle: Vehicle) -> bool:
    """Whether ``vehicle`` is known by its axles alone (:func:`external_vehicle`)."""
    return vehicle.model == EXTERNAL_MODEL


def refuse_external(vehicles, solver: str) -> None:
    """Raise :class:`ModelInputError` if any of ``vehicles`` is external: ``solver`` needs their matrices."""
    for k, v in enumerate(vehicles):
        if is_external(v):
            raise ModelInputError(f"vehicle {k + 1} ({v.name!r}) is known by its axles alone (its dynamics are in its FMU): "
                                  f"the {solver} needs every vehicle's matrices; run it on the FMUs (method 'iterative' "
                                  "or 'explicit')")
