"""Results of one train passage, kept apart from the models (frozen, with a status).

Both ways of solving a passage, the coupled solver and the FMU co-simulation, return a
:class:`PassageResult`. Wheel-rail separation is derived from the result in one place,
:func:`detect_separation`.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from ..bridge.linear import DECK_END_TOLERANCE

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
    hit = _first_loss(axle_x[1:], contact[1:], x_range)
    if hit is None:
        return Separation(False)
    k, axle = hit
    return Separation(True, float(t[k + 1]), axle + 1)


def _first_loss(axle_x: np.ndarray, contact: np.ndarray, x_range: tuple[float, float]) -> tuple[int, int] | None:
    """``(row, axle)`` (0-based) of the first contact force <= 0 of an axle on the deck, or None."""
    x0, x1 = x_range
    lost = (axle_x >= x0 - DECK_END_TOLERANCE) & (axle_x <= x1 + DECK_END_TOLERANCE) & (contact <= 0.0)
    if not lost.any():
        return None
    k, axle = np.argwhere(lost)[0]  # row-major: the earliest step, then the leading axle
    return int(k), int(axle)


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
    deck_acceleration : DeckAcceleration or None
        The largest vertical acceleration of every deck node (coupled runs).
    bridge_model : dict or None
        How the bridge was represented when not by the full FE model (a modal bridge: its
        number of modes, highest frequency and cutoff, Hz).
    extremes : Extremes or None
        The extremes and the separation over every step, when the histories hold every k-th
        step only (:class:`HistoryRecorder`); None when they hold every step.
    contact_events : ContactEvents or None
        The wheels' flights of a run with unilateral contact
        (:mod:`~trainbridge.models.contact.laws`); None with bilateral contact.
    cpu_time_s : float
        Processor time of the solver's time loop, s (of this process).
    damping : dict or None
        The bridge's modes up to the Eurocode cutoff and the damping ratio each gets
        (:func:`~trainbridge.models.bridge.modal_bridge.damping_summary`; coupled runs).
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
    extremes: Extremes | None = field(default=None, repr=False)
    bridge_model: dict | None = field(default=None, repr=False)
    deck_acceleration: Any = field(default=None, repr=False)
    contact_events: Any = field(default=None, repr=False)
    cpu_time_s: float = 0.0
    damping: dict | None = field(default=None, repr=False)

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
        """Steps of the passage (every step, whatever the histories keep)."""
        return len(self.t) - 1 if self.extremes is None else self.extremes.n_steps

    @cached_property
    def separation(self) -> Separation:
        """The first wheel-rail separation (:func:`detect_separation`), over every step."""
        if self.extremes is not None:
            return self.extremes.separation
        return detect_separation(self.t, self.axle_x, self.contact, self.x_range)

    @cached_property
    def response_range(self) -> tuple[np.ndarray, np.ndarray]:
        """``(min, max)`` of every response over every step, in ``response_units``."""
        if self.extremes is not None:
            return self.extremes.response_min, self.extremes.response_max
        return self.responses.min(axis=0), self.responses.max(axis=0)

    @cached_property
    def contact_range(self) -> tuple[float, float] | None:
        """``(min, max)`` contact force while on the deck over every step, N (None if never on it)."""
        if self.extremes is not None:
            return self.extremes.contact_range
        return _contact_range(self.axle_x, self.contact, self.x_range)

    @property
    def columns(self) -> Mapping[str, np.ndarray]:
        """Extra per-step columns of ``history.csv`` (the iterations of a co-simulation)."""
        if self.coupling is None:
            return {}
        every = 1 if self.extremes is None else self.extremes.every
        return {"iterations": self.coupling.iterations[::every]}



def _contact_range(axle_x: np.ndarray, contact: np.ndarray, x_range: tuple[float, float]) -> tuple[float, float] | None:
    """Extremes of the contact forces of axles on the deck (``x0 <= x <= x1``), N."""
    on = (axle_x >= x_range[0]) & (axle_x <= x_range[1])
    if not on.any():
        return None
    F = contact[on]
    return float(F.min()), float(F.max())


@dataclass(frozen=True)
class Extremes:
    """What a passage reached over every step, kept beside histories that hold every k-th step.

    Attributes
    ----------
    n_steps : int
    every : int
        The histories hold rows ``0, every, 2 every, ...``.
    response_min, response_max : ndarray (n_responses,)
        In the responses' units.
    contact_range : (float, float) or None
        Contact force while on the deck, N.
    separation : Separation
    """

    n_steps: int
    every: int
    response_min: np.ndarray
    response_max: np.ndarray
    contact_range: tuple[float, float] | None
    separation: Separation


class HistoryRecorder:
    """Collects a passage block by block, keeping rows ``0, k, 2k, ...`` and the extremes of all.

    Memory grows with ``n_steps / every``, not with the number of steps, while the extremes,
    the contact range and the first separation are those of every step (bitwise the values a
    recorder of every step gives). Rows are added in order: row 0 (the static state), then
    blocks of consecutive steps.

    Parameters
    ----------
    n_steps : int
        Steps of the passage.
    n_responses, n_axles : int
        Columns kept; further columns of the contact forces and positions (the spare contact
        slots of a co-simulation) are ignored.
    x_range : (float, float)
        Deck extent, m.
    every : int
        Keep every ``every``-th row (1: all).
    dt : float
        Time step, s (``t = k dt``).
    """

    def __init__(self, n_steps: int, n_responses: int, n_axles: int, x_range: tuple[float, float], every: int,
                 dt: float):
        if every < 1:
            raise ValueError(f"every = {every!r}: expected an integer >= 1")
        self.every, self.dt, self.x_range, self.n_axles = int(every), float(dt), x_range, int(n_axles)
        rows = n_steps // self.every + 1
        self.responses = np.empty((rows, n_responses))
        self.contact = np.empty((rows, n_axles))
        self.axle_x = np.empty((rows, n_axles))
        self.n = 0  # rows added (steps + 1)
        self.r_min = np.full(n_responses, np.inf)
        self.r_max = np.full(n_responses, -np.inf)
        self.F_lo, self.F_hi = np.inf, -np.inf
        self.separation = Separation(False)

    def add(self, responses: np.ndarray, contact: np.ndarray, axle_x: np.ndarray) -> None:
        """Append consecutive rows (m, ...): responses, contact forces (N), axle positions (m)."""
        m, k0 = len(responses), self.n
        if m == 0:
            return
        contact, axle_x = contact[:, : self.n_axles], axle_x[:, : self.n_axles]
        if self.every > 1:  # every row kept: the result derives its extremes from the rows
            self._extremes_of(k0, responses, contact, axle_x)
        keep = np.flatnonzero((k0 + np.arange(m)) % self.every == 0)
        dst = (k0 + keep) // self.every
        self.responses[dst], self.contact[dst], self.axle_x[dst] = responses[keep], contact[keep], axle_x[keep]
        self.n += m

    def _extremes_of(self, k0: int, responses: np.ndarray, contact: np.ndarray, axle_x: np.ndarray) -> None:
        """Fold rows ``k0, k0 + 1, ...`` into the running extremes and the first separation."""
        np.minimum(self.r_min, responses.min(axis=0), out=self.r_min)
        np.maximum(self.r_max, responses.max(axis=0), out=self.r_max)
        rng = _contact_range(axle_x, contact, self.x_range)
        if rng is not None:
            self.F_lo, self.F_hi = min(self.F_lo, rng[0]), max(self.F_hi, rng[1])
        if not self.separation.occurred:
            first = 1 if k0 == 0 else 0  # row 0 (the static state) is not checked
            hit = _first_loss(axle_x[first:], contact[first:], self.x_range)
            if hit is not None:
                self.separation = Separation(True, float((k0 + first + hit[0]) * self.dt), hit[1] + 1)

    @property
    def n_steps(self) -> int:
        return self.n - 1

    def extremes(self) -> Extremes | None:
        """The :class:`Extremes` of the rows added, None when every row is kept (the result
        derives them from its rows)."""
        if self.every == 1:
            return None
        contact = None if self.F_lo > self.F_hi else (float(self.F_lo), float(self.F_hi))
        return Extremes(self.n_steps, self.every, self.r_min.copy(), self.r_max.copy(), contact, self.separation)

    def histories(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(t, responses, contact, axle_x)`` of the rows kept so far."""
        rows = (self.n - 1) // self.every + 1 if self.n else 0
        t = (np.arange(rows) * self.every) * self.dt  # as np.arange(n) * dt, then every k-th
        return t, self.responses[:rows], self.contact[:rows], self.axle_x[:rows]
