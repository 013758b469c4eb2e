"""Where the FMI master's recorded rows go: a :class:`RowSink`, fed in blocks of rows.

The master (:mod:`.master`) collects a few hundred steps' responses, contact forces and axle
positions in a :class:`RowBlock` and hands them to its sink together: :class:`AllRows` keeps
every row; a run's history recorder keeps every k-th row and the extremes of all.
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from trainbridge.models.contact.laws import ContactEventRecorder


#: Rows the master collects before it hands them to its :class:`RowSink`.
BLOCK_ROWS = 256


@runtime_checkable
class RowSink(Protocol):
    """Where the master's recorded rows go, in order: row 0 (t = 0), then each step's."""

    def add(self, responses: np.ndarray, contact: np.ndarray, axle_x: np.ndarray) -> None:
        """Consecutive rows: responses (m, n_responses), slot forces and positions (m, K)."""

    def histories(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(t, responses, contact, axle_x)`` of the rows kept so far."""


class AllRows:
    """The default :class:`RowSink`: every row, in arrays allocated for the whole run."""

    def __init__(self, n_steps: int, n_responses: int, K: int, dt: float):
        self.t = np.arange(n_steps + 1) * dt
        self.responses = np.empty((n_steps + 1, n_responses))
        self.contact = np.empty((n_steps + 1, K))
        self.axle_x = np.empty((n_steps + 1, K))
        self.n = 0

    def add(self, responses: np.ndarray, contact: np.ndarray, axle_x: np.ndarray) -> None:
        rows = slice(self.n, self.n + len(responses))
        self.responses[rows], self.contact[rows], self.axle_x[rows] = responses, contact, axle_x
        self.n += len(responses)

    def histories(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        n = self.n
        return self.t[:n], self.responses[:n], self.contact[:n], self.axle_x[:n]


class RowBlock:
    """A few hundred rows collected step by step and handed to a sink together (unilateral contact:
    the airborne flags of the steps after row 0 to a :class:`ContactEventRecorder`)."""

    def __init__(self, rows: int, n_responses: int, K: int, sink: RowSink, events: ContactEventRecorder | None = None):
        self.r, self.F, self.x = np.empty((rows, n_responses)), np.empty((rows, K)), np.empty((rows, K))
        self.air = np.zeros((rows, K)) if events is not None else None
        self.n, self.sink, self.events, self.skip = 0, sink, events, 1

    def put(self, responses: np.ndarray, contact: np.ndarray, axle_x: np.ndarray, airborne: np.ndarray | None) -> None:
        self.r[self.n], self.F[self.n], self.x[self.n] = responses, contact, axle_x
        if self.air is not None:
            self.air[self.n] = airborne
        self.n += 1
        if self.n == len(self.r):
            self.flush()

    def flush(self) -> None:
        if self.n:
            self.sink.add(self.r[: self.n], self.F[: self.n], self.x[: self.n])
            if self.events is not None:
                self.events.add(self.air[self.skip : self.n] > 0.5, self.F[self.skip : self.n])
            self.n, self.skip = 0, 0
