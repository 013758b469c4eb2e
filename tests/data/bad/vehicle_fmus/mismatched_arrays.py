"""three outputs x[1..3] but two F[1..2] (and two v, z, zd); expect: x[3]

Otherwise the valid vehicle of sound_vehicle.py (build with it as a project file:
``pythonfmu build -f mismatched_arrays.py sound_vehicle.py --handle-state --serialize-state``).
"""
from sound_vehicle import AXLES, SoundVehicle


class BadMismatchedArrays(SoundVehicle):
    """The sound vehicle with the one fault above."""

    OUTPUTS = {"x": AXLES + 1, "v": AXLES, "F": AXLES}
