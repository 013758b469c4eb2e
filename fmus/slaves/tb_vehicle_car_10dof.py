"""Vehicle FMU ``car_10dof``: the paper's 4-axle 10-DOF car (Figure 1, Appendix A of Au, Wang & Cheung 2001).

Thin wrapper: the vehicle is built from the FMU parameters through the vendored
``models.presets.vehicle_specs`` and stepped by ``models.vehicles.stepper.VehicleStepper`` (see
``tb_vehiclebase.TrainbridgeVehicle``).
"""
from __future__ import annotations

from tb_vehiclebase import TrainbridgeVehicle


class TrainbridgeCar10dof(TrainbridgeVehicle):
    """One car: ``preset`` locomotive / carriage (Tables 2, 3) or the custom car data."""

    MODEL = "car_10dof"
