"""Vehicle FMU ``moving_force_4axle``: a car as four constant moving forces (Figure 13b).

Thin wrapper: the vehicle is built from the FMU parameters through the vendored
``models.presets.vehicle_specs`` and stepped by ``models.vehicles.stepper.VehicleStepper`` (see
``tb_vehiclebase.TrainbridgeVehicle``).
"""
from __future__ import annotations

from tb_vehiclebase import TrainbridgeVehicle


class TrainbridgeMovingForce4axle(TrainbridgeVehicle):
    """One car: ``preset`` locomotive / carriage (Tables 2, 3) or the custom car data."""

    MODEL = "moving_force_4axle"
