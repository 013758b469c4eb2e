"""Vehicle FMU ``moving_mass``: a single moving mass riding on the rail.

Thin wrapper: the vehicle is built from the FMU parameters through the vendored
``models.presets.vehicle_specs`` and stepped by ``models.vehicles.stepper.VehicleStepper`` (see
``tb_vehiclebase.TrainbridgeVehicle``).
"""
from __future__ import annotations

from tb_vehiclebase import TrainbridgeVehicle


class TrainbridgeMovingMass(TrainbridgeVehicle):
    """A single moving mass riding on the rail."""

    MODEL = "moving_mass"
