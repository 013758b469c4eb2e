"""F[1] is NaN after initialisation (its start value is finite); expect: F[1]

Otherwise the valid vehicle of sound_vehicle.py (build with it as a project file:
``pythonfmu build -f nan_at_init.py sound_vehicle.py --handle-state --serialize-state``).
"""
from sound_vehicle import AXLES, SoundVehicle


class BadNanAtInit(SoundVehicle):
    """The sound vehicle with the one fault above."""

    def initial_forces(self):
        return [float("nan")] + [self.static()] * (AXLES - 1)
