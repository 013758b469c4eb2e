"""no outputs F[i] (the forces on the wheelsets are not exposed); expect: F[1]

Otherwise the valid vehicle of sound_vehicle.py (build with it as a project file:
``pythonfmu build -f no_F.py sound_vehicle.py --handle-state --serialize-state``).
"""
from sound_vehicle import AXLES, SoundVehicle


class BadNoF(SoundVehicle):
    """The sound vehicle with the one fault above."""

    OUTPUTS = {"x": AXLES, "v": AXLES}
