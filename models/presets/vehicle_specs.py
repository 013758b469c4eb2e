"""Vehicle specifications: the one way from "model name + preset or parameters" to a Vehicle.

A :class:`VehicleSpec` names a model of the registry :data:`~trainbridge.models.vehicles.registry.VEHICLE_MODELS`
and either one of the paper's cars (Table 2, ``"locomotive"`` or ``"carriage"``, with its damping
case of Table 3) or the model's explicit parameters. :func:`vehicle_from_spec` builds the
:class:`~trainbridge.models.vehicles.registry.Vehicle`, :func:`train_from_specs` a whole train, and
:func:`paper_train_specs` gives the specs of the paper's train (a locomotive and seven carriages,
or the solitary locomotive).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from ..constants import G_DEFAULT
from ..vehicles.registry import CAR_MODELS, VEHICLE_MODELS, Vehicle, build_vehicle
from ..vehicles.trains import PAPER_N_CARRIAGES, Train, train_from_vehicles
from .paper import carriage, locomotive

__all__ = ["VehicleSpec", "PAPER_CARS", "vehicle_from_spec", "train_from_specs", "paper_train_specs"]

#: The paper's cars (Table 2) by preset name: ``preset(damping_case, g) -> car parameters``.
PAPER_CARS = {"locomotive": locomotive, "carriage": carriage}


@dataclass(frozen=True)
class VehicleSpec:
    """What a vehicle is made of: a model key and a paper preset or explicit parameters.

    Parameters
    ----------
    model : str
        Key of :data:`~trainbridge.models.vehicles.registry.VEHICLE_MODELS`, e.g. ``"car_10dof"``.
    preset : {"locomotive", "carriage"} or None
        One of the paper's cars (Table 2) for a car model; None for explicit parameters.
    damping_case : {1, 2, 3}
        Damping case of a preset (Table 3 Rayleigh constants, half of them, zero).
    params : tuple of (str, value)
        Explicit parameters (a car model's car data, a single-axle model's keyword arguments),
        SI units; empty with a preset. Stored as pairs so that the spec is hashable.
    g : float
        Gravitational acceleration, m/s^2.
    """

    model: str
    preset: str | None = None
    damping_case: int = 1
    params: tuple[tuple[str, Any], ...] = ()
    g: float = G_DEFAULT

    def __post_init__(self) -> None:
        if not isinstance(self.model, str) or self.model not in VEHICLE_MODELS:
            raise ValueError(f"model = {self.model!r}: expected one of {sorted(VEHICLE_MODELS)}")
        params = self.params.items() if isinstance(self.params, Mapping) else self.params
        object.__setattr__(self, "params", tuple((str(k), v) for k, v in params))
        if self.preset is None:
            return
        if self.preset not in PAPER_CARS:
            raise ValueError(f"preset = {self.preset!r}: expected one of {sorted(PAPER_CARS)} or None")
        if self.model not in CAR_MODELS:
            raise ValueError(f"preset = {self.preset!r}: a preset needs a car model, one of {sorted(CAR_MODELS)}")
        if self.params:
            raise ValueError(f"params = {dict(self.params)!r}: expected none with preset = {self.preset!r}")

    @classmethod
    def from_table(cls, table: Mapping[str, Any], g: float = G_DEFAULT) -> VehicleSpec:
        """The spec of a vehicle table ``{"model": ..., "preset": ..., "damping_case": ...}`` or
        ``{"model": ..., <parameters>}`` (the form of a resolved scenario's vehicle)."""
        if "preset" in table:
            return cls(table["model"], preset=table["preset"], damping_case=table["damping_case"], g=g)
        return cls(table["model"], params=tuple((k, v) for k, v in table.items() if k != "model"), g=g)

    @property
    def parameters(self) -> dict[str, Any]:
        """The model's parameter mapping (preset data with ``g``, or the explicit parameters and ``g``)."""
        if self.preset is not None:
            return PAPER_CARS[self.preset](self.damping_case, g=self.g)
        return {**dict(self.params), "g": self.g}


def vehicle_from_spec(spec: VehicleSpec) -> Vehicle:
    """Build the vehicle of a spec through the model registry.

    Raises
    ------
    ValueError
        For a bad parameter name or value.
    """
    return build_vehicle(spec.model, spec.parameters)


def train_from_specs(specs: Sequence[VehicleSpec]) -> Train:
    """A train of the vehicles of ``specs``, front to back, coupled at their lengths ``l3``.

    Equal specs share one (immutable) vehicle object.
    """
    built: dict[VehicleSpec, Vehicle] = {}
    vehicles = []
    for spec in specs:
        if spec not in built:
            built[spec] = vehicle_from_spec(spec)
        vehicles.append(built[spec])
    return train_from_vehicles(vehicles)


def paper_train_specs(
    model: str = "car_10dof", damping_case: int = 1, *, n_carriages: int = PAPER_N_CARRIAGES, g: float = G_DEFAULT
) -> tuple[VehicleSpec, ...]:
    """Specs of the paper's train: the locomotive and ``n_carriages`` carriages (Table 2).

    Parameters
    ----------
    model : str, default "car_10dof"
        Car model of every vehicle (one of :data:`~trainbridge.models.vehicles.registry.CAR_MODELS`).
    damping_case : {1, 2, 3}
        Table 3 Rayleigh constants, half of them, or zero.
    n_carriages : int, default 7
        Carriages behind the locomotive; 0 gives the solitary locomotive (section 5.2).
    g : float, default 9.81
        Gravitational acceleration, m/s^2.
    """
    if isinstance(n_carriages, bool) or not isinstance(n_carriages, int) or n_carriages < 0:
        raise ValueError(f"n_carriages = {n_carriages!r}: expected an integer >= 0")
    loco = VehicleSpec(model, preset="locomotive", damping_case=damping_case, g=g)
    car = VehicleSpec(model, preset="carriage", damping_case=damping_case, g=g)
    return (loco,) + (car,) * n_carriages
