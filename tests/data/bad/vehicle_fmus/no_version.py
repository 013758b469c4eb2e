"""no interface_version parameter at all; expect: interface_version

Otherwise the valid vehicle of sound_vehicle.py (build with it as a project file:
``pythonfmu build -f no_version.py sound_vehicle.py --handle-state --serialize-state``).
"""
from sound_vehicle import SoundVehicle


class BadNoVersion(SoundVehicle):
    """The sound vehicle with the one fault above."""

    VERSION = None
