"""Results of one train passage, kept apart from the models (frozen, with a status).

Both ways of solving a passage, the coupled solver and the FMU co-simulation, return a
:class:`PassageResult`. Wheel-rail separation is derived from the result in one place,
:func:`detect_separation`.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np

from .bridge import DECK_END_TOLERANCE

#: What a result can be: a whole passage, or the part computed before a failure.
STATUSES = ("complete", "partial")


@dataclass(frozen=True)
class Separation:
    """Wheel-rail separation in a passage: a contact force <= 0 N while the wheel is on the deck.

    Attributes
    ----------
    occurred : bool
    first_time_s : float or None
        Time of the first separation, s.
    axle : int or None
        Its axle (1-based, axle 1 leads).
    """

    occurred: bool
    first_time_s: float | None = None
    axle: int | None = None

    def as_dict(self) -> dict[str, Any]:
        return {"occurred": self.occurred, "first_time_s": self.first_time_s, "axle": self.axle}


def detect_separation(t: np.ndarray, axle_x: np.ndarray, contact: np.ndarray,
                      x_range: tuple[float, float]) -> Separation:
    """The first wheel-rail separation of a passage, if any.

    Parameters
    ----------
    t : ndarray (n,)
        Times, s; row 0 is the initial (static) state, which is not checked.
    axle_x, contact : ndarray (n, n_axles)
        Axle positions (m) and total contact forces (N, compression positive).
    x_range : (float, float)
        Deck extent, m; a wheel within ``DECK_END_TOLERANCE`` of an end counts as on the deck,
        as in the deck interpolation.
    """
    x0, x1 = x_range
    x, F = axle_x[1:], contact[1:]
    lost = (x >= x0 - DECK_END_TOLERANCE) & (x <= x1 + DECK_END_TOLERANCE) & (F <= 0.0)
    if not lost.any():
        return Separation(False)
    k, axle = np.argwhere(lost)[0]  # row-major: the earliest step, then the leading axle
    return Separation(True, float(t[k + 1]), int(axle) + 1)


@dataclass(frozen=True)
class CouplingStats:
    """Iterations of a co-simulation (absent for the coupled solver).

    Attributes
    ----------
    scheme, acceleration : str
        Registry names of the coupling scheme and acceleration.
    tolerance : float
        Relative tolerance of the convergence measure.
    iterations : ndarray of int (n,)
        Iterations of each step (row 0: 0).
    converged : ndarray of bool (n,)
        Whether each step met the convergence measure.
    """

    scheme: str
    acceleration: str
    tolerance: float
    iterations: np.ndarray
    converged: np.ndarray

    def as_dict(self) -> dict[str, Any]:
        """The ``coupling`` entry of ``summary.json``."""
        it = self.iterations[1:]
        return {"scheme": self.scheme, "acceleration": self.acceleration, "tolerance": self.tolerance,
                "iterations_mean": float(it.mean()), "iterations_max": int(it.max()),
                "nonconverged_steps": int((~self.converged[1:]).sum())}


@dataclass(frozen=True)
class PassageResult:
    """Time histories of one passage, with how they were obtained and whether they are whole.

    Attributes
    ----------
    t : ndarray (n,)
        Times, s (``k * dt``).
    responses : ndarray (n, n_responses)
        Monitored responses from the dead-load state, in ``response_units``.
    contact : ndarray (n, n_axles)
        Total wheel-rail contact forces, N, compression positive.
    axle_x : ndarray (n, n_axles)
        Axle positions along the deck, m.
    response_keys, response_units : tuple of str
    x_range : (float, float)
        Deck extent, m.
    method : str
        ``"coupled"``, ``"iterative"`` or ``"explicit"``.
    status : str
        ``"complete"``, or ``"partial"``: the steps computed before a failure.
    message : str
        Why a partial result stops.
    wall_time_s : float
        Solver wall time, s.
    coupling : CouplingStats or None
        Iteration statistics of a co-simulation.
    """

    t: np.ndarray
    responses: np.ndarray
    contact: np.ndarray
    axle_x: np.ndarray
    response_keys: tuple[str, ...]
    response_units: tuple[str, ...]
    x_range: tuple[float, float]
    method: str = "coupled"
    status: str = "complete"
    message: str = ""
    wall_time_s: float = 0.0
    coupling: CouplingStats | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"status = {self.status!r}: expected one of {STATUSES}")
        object.__setattr__(self, "response_keys", tuple(self.response_keys))
        object.__setattr__(self, "response_units", tuple(self.response_units))
        object.__setattr__(self, "x_range", (float(self.x_range[0]), float(self.x_range[1])))

    @property
    def complete(self) -> bool:
        return self.status == "complete"

    @property
    def n_steps(self) -> int:
        return len(self.t) - 1

    @cached_property
    def separation(self) -> Separation:
        """The first wheel-rail separation (:func:`detect_separation`)."""
        return detect_separation(self.t, self.axle_x, self.contact, self.x_range)

    @property
    def columns(self) -> Mapping[str, np.ndarray]:
        """Extra per-step columns of ``history.csv`` (the iterations of a co-simulation)."""
        return {} if self.coupling is None else {"iterations": self.coupling.iterations}

    def partial(self, n_steps: int, message: str) -> PassageResult:
        """The first ``n_steps`` steps of this result, marked partial with ``message``."""
        n = n_steps + 1
        return replace(self, t=self.t[:n], responses=self.responses[:n], contact=self.contact[:n],
                       axle_x=self.axle_x[:n], status="partial", message=message, coupling=None)
