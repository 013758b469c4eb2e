"""x[1] at t = 0 is x0 + 5 m instead of x0 (every axle 5 m ahead); expect: x[1]

Otherwise the valid vehicle of sound_vehicle.py (build with it as a project file:
``pythonfmu build -f axles_ahead.py sound_vehicle.py --handle-state --serialize-state``).
"""
from sound_vehicle import SoundVehicle


class BadAxlesAhead(SoundVehicle):
    """The sound vehicle with the one fault above."""

    def position(self, k):
        return super().position(k) + 5.0
