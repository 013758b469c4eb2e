"""declares interface_version 2 but keeps the version-1 inputs zdd[i]; expect: zdd[1]

Otherwise the valid vehicle of sound_vehicle.py (build with it as a project file:
``pythonfmu build -f zdd_input.py sound_vehicle.py --handle-state --serialize-state``).
"""
from sound_vehicle import SoundVehicle


class BadZddInput(SoundVehicle):
    """The sound vehicle with the one fault above."""

    RAIL_INPUTS = ("z", "zd", "zdd")
