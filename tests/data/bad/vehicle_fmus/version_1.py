"""interface_version has start value 1 (version 2 is required); expect: interface_version

Otherwise the valid vehicle of sound_vehicle.py (build with it as a project file:
``pythonfmu build -f version_1.py sound_vehicle.py --handle-state --serialize-state``).
"""
from sound_vehicle import SoundVehicle


class BadVersion1(SoundVehicle):
    """The sound vehicle with the one fault above."""

    VERSION = 1
