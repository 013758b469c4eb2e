"""Vehicle FMU ``sprung_2axle``: a car as two 2-DOF sprung masses at the bogie centres (Figure 13e).

Thin wrapper: the vehicle is built from the FMU parameters through the vendored
``models.presets.vehicle_specs`` and stepped by ``models.vehicles.stepper.VehicleStepper`` (see
``tb_vehiclebase.TrainbridgeVehicle``).
"""
from __future__ import annotations

from tb_vehiclebase import TrainbridgeVehicle


class TrainbridgeSprung2axle(TrainbridgeVehicle):
    """One car: ``preset`` locomotive / carriage (Tables 2, 3) or the custom car data."""

    MODEL = "sprung_2axle"
