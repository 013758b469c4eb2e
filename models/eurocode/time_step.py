"""The time step of an EN 1991-2 dynamic check, from the highest frequency it must follow.

A check keeps the modes up to the cutoff ``fc`` (the greatest of 30 Hz, 1.5 f0 and f3,
EN 1991-2 §6.4.6.5(4)), so its step must follow a mode of ``fc``. The average-acceleration
Newmark rule lengthens a mode's period by about ``(w dt)^2 / 12``; the deck acceleration, which
the highest modes carry, errs by more. Measured on the shipped 20 m example (fc = 59.1 Hz,
HSLM-A1 at 210 km/h and HSLM-A8 at 300 km/h, against a run at 0.125 ms): +4.6 % and -2.9 % at
1 ms, +0.84 % and -0.77 % at 0.5 ms, +0.15 % and -0.16 % at 0.25 ms: about
``13 (fc dt)^2`` at 1 ms (:data:`ERROR_COEFFICIENT`), less at finer steps. Sixty steps per period
of ``fc`` (0.28 ms there) keep it under 0.4 % by that rule (about 0.2 % measured), so that a
quarter of the step changes the acceleration by less than 0.5 %.
"""
from __future__ import annotations

import math

#: Steps per period of the cutoff frequency an EN check steps at by default.
STEPS_PER_CUTOFF_PERIOD = 60.0

#: ``|error of the deck acceleration| ~ ERROR_COEFFICIENT (fc dt)^2`` (fitted, see module docstring).
ERROR_COEFFICIENT = 13.0


def _positive(name: str, value: float, unit: str) -> float:
    if isinstance(value, bool) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} = {value!r}: expected a positive value in {unit}")
    return float(value)


def code_time_step(cutoff_hz: float, steps_per_period: float = STEPS_PER_CUTOFF_PERIOD) -> float:
    """``1 / (steps_per_period fc)`` rounded down to two significant digits, s.

    Parameters
    ----------
    cutoff_hz : float
        The highest frequency the check keeps, Hz.
    steps_per_period : float
        Steps per period of that frequency.
    """
    dt = 1.0 / (_positive("steps_per_period", steps_per_period, "steps") * _positive("cutoff_hz", cutoff_hz, "Hz"))
    scale = 10.0 ** (math.floor(math.log10(dt)) - 1)
    return float(f"{math.floor(dt / scale * (1 + 1e-12)) * scale:.12g}")


def expected_acceleration_error(dt: float, cutoff_hz: float) -> float:
    """The expected relative error of the deck acceleration at step ``dt`` (s), a fraction."""
    return ERROR_COEFFICIENT * (_positive("dt", dt, "s") * _positive("cutoff_hz", cutoff_hz, "Hz")) ** 2
