"""v[i] is 2 * speed (the axles' x[i] move at speed); expect: v[1]

Otherwise the valid vehicle of sound_vehicle.py (build with it as a project file:
``pythonfmu build -f wrong_speed.py sound_vehicle.py --handle-state --serialize-state``).
"""
from sound_vehicle import SoundVehicle


class BadWrongSpeed(SoundVehicle):
    """The sound vehicle with the one fault above."""

    def axle_speed(self, k):
        return 2.0 * self.speed
