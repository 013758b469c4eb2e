"""Progress of a long run, shown without ``-v``.

A run that lasts more than a few seconds reports how far it is: on a terminal as one line
rewritten in place, otherwise (a log file, CI) as a line every few seconds. Short runs stay
silent, so their only output is the one line of the result.

The time left is estimated from the rate of the work measured *after* the start-up (:class:`Rate`):
the first steps of a run include the compilation of its kernels and the start of its FMUs, and the
first runs of a study the start of its worker processes, so a rate over them is far too low (a run
of 6 825 steps said "about 121875 s left" at step 0). Until such a rate exists the line says so.
"""
from __future__ import annotations

import logging
import sys
import time
from typing import TextIO

log = logging.getLogger("trainbridge.progress")

#: Seconds before the first report (a shorter run says nothing), and between reports.
QUIET_S = 5.0
EVERY_TTY_S = 0.5
EVERY_LOG_S = 10.0
#: Seconds of measured work a run's estimate needs (the time between its first and last reports).
MIN_MEASURED_S = 1.0
#: What a progress line says before a rate is measured.
ESTIMATING = "estimating time left"


class Rate:
    """Rate of work measured from a warm-up event on, and the time left at that rate.

    Events report the work done so far (steps, runs, or any measure of work); the first
    ``warmup`` events are the start-up, the last of them the anchor the rate is measured from.

    Parameters
    ----------
    warmup : int
        Events of the start-up (>= 1): the rate counts the work done after the ``warmup``-th event.
    min_events : int
        Events after the anchor before there is an estimate.
    min_span_s : float
        Seconds between the anchor and the last event before there is an estimate.
    min_work : float
        Work done after the anchor before there is an estimate (a few cheap runs say little of
        the rest).
    """

    def __init__(self, warmup: int = 1, min_events: int = 1, min_span_s: float = 0.0, min_work: float = 0.0):
        self.warmup, self.min_events, self.min_span_s = max(int(warmup), 1), max(int(min_events), 1), min_span_s
        self.min_work = min_work
        self.events = 0
        self.anchor: tuple[float, float] | None = None  # (time s, work done) at the warm-up's last event
        self.last: tuple[float, float] | None = None

    def add(self, now: float, done: float) -> None:
        """An event at time ``now`` (s) with ``done`` units of work done in all."""
        self.events += 1
        if self.events == self.warmup:
            self.anchor = (now, done)
        self.last = (now, done)

    def per_second(self) -> float | None:
        """Work per second since the anchor; None until enough has been measured."""
        if self.anchor is None or self.last is None or self.events - self.warmup < self.min_events:
            return None
        span, work = self.last[0] - self.anchor[0], self.last[1] - self.anchor[1]
        if span < max(self.min_span_s, 1e-9) or work <= max(self.min_work, 0.0):
            return None
        return work / span

    def left_s(self, now: float, remaining: float) -> float | None:
        """Seconds to do ``remaining`` units of work at the measured rate, less the time since the
        last event (never negative); None while there is no rate."""
        rate = self.per_second()
        if rate is None:
            return None
        return max(remaining / rate - (now - self.last[0]), 0.0)


class RunProgress:
    """``progress(k, n)`` callback of the solvers: steps done ``k`` of ``n``.

    Parameters
    ----------
    name : str
        What is running (shown first on the line).
    stream : file, optional
        Where the line goes (default ``sys.stderr``).
    clock : callable, optional
        Seconds (``time.perf_counter``), replaceable in tests.
    """

    def __init__(self, name: str, stream: TextIO | None = None, clock=time.perf_counter):
        self.name, self.stream, self.clock = name, stream or sys.stderr, clock
        self.t0 = clock()
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.next = self.t0 + QUIET_S
        self.open_line = False
        # the solvers report after their first block of steps, which holds the compilation and
        # the FMUs' start: the rate is measured from that report on
        self.rate = Rate(warmup=1, min_events=1, min_span_s=MIN_MEASURED_S)

    def __call__(self, k: int, n: int) -> None:
        now = self.clock()
        self.rate.add(now, k)
        if now < self.next or n <= 0:
            if k >= n > 0:
                self.close()
            return
        self.next = now + (EVERY_TTY_S if self.tty else EVERY_LOG_S)
        text = progress_line(self.name, k, n, now - self.t0, self.rate.left_s(now, n - k))
        if self.tty:
            self.stream.write("\r" + text + "\x1b[K")
            self.stream.flush()
            self.open_line = True
        elif logging.getLogger().isEnabledFor(logging.INFO):
            log.info(text)  # -v: with the other log lines
        else:
            self.stream.write(f"trainbridge: {text}\n")
            self.stream.flush()
        if k >= n:
            self.close()

    def close(self) -> None:
        """End the rewritten line, so the next message starts on its own."""
        if self.open_line:
            self.stream.write("\r\x1b[K")
            self.stream.flush()
            self.open_line = False


def progress_line(name: str, k: int, n: int, elapsed_s: float, left_s: float | None) -> str:
    """``paper (coupled):  60% (600/1,000 steps, 6 s, about 4 s left)``, or ``estimating time left``
    in place of the time left while ``left_s`` is None."""
    left = ESTIMATING if left_s is None else f"about {left_s:.0f} s left"
    return f"{name}: {100 * k / n:3.0f}% ({k:,}/{n:,} steps, {elapsed_s:.0f} s, {left})"


#: Relative cost of a study run beyond its time steps (per-run set-up), in units of one time step
#: of a run at 1 km/h-s; measured on the paper's quick study: stepping time about 0.35 s +
#: 0.68 s / (v dt) with v in km/h and dt in s.
RUN_OVERHEAD = 0.5
#: Relative cost of a zero-speed run (quasi-static: no time stepping, its set-up alone).
STATIC_RUN = RUN_OVERHEAD


def run_work(spec: dict) -> float:
    """Relative cost of one study run, for the study's time left: its time steps, proportional to
    ``1 / (v dt)`` over the same passage, plus :data:`RUN_OVERHEAD`.

    The study runs its slowest, longest runs first, so a count of runs done overstates the time
    left by the ratio of the first runs' cost to the mean (a study said 27 min and took 7).

    Parameters
    ----------
    spec : dict
        A run of the study, with ``speed_kmh`` (km/h) and ``dt_s`` (s).

    Returns
    -------
    float
        Dimensionless (only ratios between runs matter).
    """
    v, dt = float(spec.get("speed_kmh", 0.0)), float(spec.get("dt_s", 0.0))
    if v <= 0.0 or dt <= 0.0:
        return STATIC_RUN
    return RUN_OVERHEAD + 1.0 / (v * dt)
