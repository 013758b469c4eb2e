"""Kinematics of a train passage: where the axles are.

* :class:`Passage`: one passage at constant speed (DESIGN.md section 3: the train moves in +x, its
  leading axle at ``start_x`` at t = 0).
* :func:`axle_positions`, :func:`axle_speeds`: every axle of a :class:`~trainbridge.models.vehicles.trains.Train`.

The rail motion under the wheels (eqs. 17-19) is :func:`~trainbridge.models.contact.rail.rail_motion`;
the deck's DOFs in order along x are :func:`~trainbridge.models.bridge.deck_table.deck_space`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..vehicles.trains import Train

__all__ = ["Passage", "axle_positions", "axle_speeds"]


def _lead_positions(x0: float, speed: float, t: Any, offsets: np.ndarray) -> np.ndarray:
    """Axle positions (m) behind a leading axle at ``x0 + v t``: shape ``np.shape(t) + offsets.shape``."""
    return np.asarray(x0 + speed * t)[..., None] - offsets


@dataclass(frozen=True)
class Passage:
    """Kinematics of one train passage at constant speed.

    Attributes
    ----------
    speed : float
        Train speed, m/s (> 0).
    start_x : float
        Position of the leading axle at t = 0, m (0: entering the bridge).
    tail : float
        Free-vibration time after the last axle leaves the bridge, s.
    """

    speed: float
    start_x: float = 0.0
    tail: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.speed) and self.speed > 0):
            raise ValueError(f"speed must be positive, got {self.speed!r} m/s")

    def duration(self, train: Train, bridge_end: float) -> float:
        """Time until the last axle leaves the deck plus the tail, s."""
        return (bridge_end + train.wheelbase - self.start_x) / self.speed + self.tail

    def n_steps(self, train: Train, bridge_end: float, h: float) -> int:
        """Time steps of the passage at step ``h`` (s): the last axle ends strictly past the deck end.

        Every solver and every estimate counts the steps of a passage here.

        Raises
        ------
        OverflowError
            The count is infinite (a crawling train, a vanishing step).
        """
        return math.floor(self.duration(train, bridge_end) / h + 1e-9) + 1

    def positions(self, train: Train, t: float) -> np.ndarray:
        """Position of every axle at time ``t`` (s), m, shape (n_axles,)."""
        return _lead_positions(self.start_x, self.speed, t, train.axle_offsets)


def _kinematics_inputs(t: Any, speed: Any) -> tuple[np.ndarray, float]:
    t = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(t)):
        raise ValueError(f"t = {t!r}: expected finite times in s")
    try:
        v = float(speed)
    except (TypeError, ValueError):
        raise ValueError(f"speed = {speed!r}: expected a real number (m/s)") from None
    if not np.isfinite(v) or v < 0.0:
        raise ValueError(f"speed = {speed!r}: expected a finite speed >= 0 m/s (the train moves in +x)")
    return t, v


def axle_positions(train: Train, t: Any, speed: float, x_front0: float = 0.0) -> np.ndarray:
    """Position x of every axle at time(s) t.

    The leading axle is at ``x_front0 + v t`` and every other axle ``axle_offsets[i]`` behind it
    (project convention: ``x_front0 = 0``, the leading axle at the bridge entrance at t = 0). The
    train's front end is ``front_axle_offset`` ahead of it.

    Parameters
    ----------
    train : Train
    t : float or array_like
        Time(s), s.
    speed : float
        Speed v, m/s (>= 0).
    x_front0 : float, default 0
        Position of the leading axle at t = 0, m.

    Returns
    -------
    ndarray, shape ``np.shape(t) + (n_axles,)``
        Axle positions, m.
    """
    t, v = _kinematics_inputs(t, speed)
    try:
        x0 = float(x_front0)
    except (TypeError, ValueError):
        raise ValueError(f"x_front0 = {x_front0!r}: expected a real position in m") from None
    if not np.isfinite(x0):
        raise ValueError(f"x_front0 = {x_front0!r}: expected a finite position in m")
    return _lead_positions(x0, v, t, train.axle_offsets)


def axle_speeds(train: Train, t: Any, speed: float) -> np.ndarray:
    """Horizontal speed of every axle at time(s) t, m/s (rigid train at constant speed)."""
    t, v = _kinematics_inputs(t, speed)
    return np.full(t.shape + (train.n_axles,), v)


