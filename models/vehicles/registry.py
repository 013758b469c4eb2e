"""Vehicle models: the registry of every model of a rail vehicle, and its public names.

The generic :class:`Vehicle` and the contact force of eq. (9) are in
:mod:`~trainbridge.models.vehicles.base`; the models are built by

* :func:`car_10dof` -- the paper's 4-axle, 10-DOF car (:mod:`~trainbridge.models.vehicles.car10dof`,
  Appendix A; the paper's locomotive and carriage, Tables 2 and 3, are in
  :mod:`~trainbridge.models.presets.paper`);
* :func:`sprung_mass`, :func:`moving_mass`, :func:`moving_force` -- single-axle models, and
  :func:`sprung_4axle`, :func:`sprung_2axle`, :func:`moving_mass_4axle`,
  :func:`moving_force_4axle` -- the simplified models of section 5.3 (Figure 13)
  (:mod:`~trainbridge.models.vehicles.simple`).

:data:`CAR_MODELS` and :data:`VEHICLE_MODELS` map model keys to factories; :func:`build_vehicle`
builds one from its key and parameters.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, Union

from ..constants import G_DEFAULT
from .base import Vehicle, contact_force, natural_frequencies, wheel_force
from .car10dof import CarParameters, car_10dof, car_10dof_from
from .simple import (
    moving_force,
    moving_force_4axle,
    moving_mass,
    moving_mass_4axle,
    sprung_2axle,
    sprung_4axle,
    sprung_mass,
)

__all__ = [
    "Vehicle",
    "CarParameters",
    "contact_force",
    "wheel_force",
    "natural_frequencies",
    "car_10dof",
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

VehicleFactory = Callable[..., Vehicle]

#: Models derived from the parameters of one 10-DOF car: ``factory(car_params) -> Vehicle``.
CAR_MODELS: dict[str, VehicleFactory] = {
    "car_10dof": car_10dof_from,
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
