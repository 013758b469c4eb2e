"""Vehicle FMU ``sprung_mass``: a single-axle sprung mass on a spring-damper over a wheel mass.

Thin wrapper: the vehicle is built from the FMU parameters through the vendored
``models.presets.vehicle_specs`` and stepped by ``models.vehicles.stepper.VehicleStepper`` (see
``tb_vehiclebase.TrainbridgeVehicle``).
"""
from __future__ import annotations

from tb_vehiclebase import TrainbridgeVehicle


class TrainbridgeSprungMass(TrainbridgeVehicle):
    """A single-axle sprung mass on a spring-damper over a wheel mass."""

    MODEL = "sprung_mass"
