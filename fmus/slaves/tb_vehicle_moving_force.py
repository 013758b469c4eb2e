"""Vehicle FMU ``moving_force``: a single constant moving force.

Thin wrapper: the vehicle is built from the FMU parameters through the vendored
``models.presets.vehicle_specs`` and stepped by ``models.vehicles.stepper.VehicleStepper`` (see
``tb_vehiclebase.TrainbridgeVehicle``).
"""
from __future__ import annotations

from tb_vehiclebase import TrainbridgeVehicle


class TrainbridgeMovingForce(TrainbridgeVehicle):
    """A single constant moving force."""

    MODEL = "moving_force"
