"""Progress of a long run, shown without ``-v``.

A run that lasts more than a few seconds reports how far it is: on a terminal as one line
rewritten in place, otherwise (a log file, CI) as a line every few seconds. Short runs stay
silent, so their only output is the one line of the result.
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

    def __call__(self, k: int, n: int) -> None:
        now = self.clock()
        if now < self.next or n <= 0:
            if k >= n > 0:
                self.close()
            return
        self.next = now + (EVERY_TTY_S if self.tty else EVERY_LOG_S)
        elapsed = now - self.t0
        eta = elapsed * (n - k) / max(k, 1)
        text = f"{self.name}: {100 * k / n:3.0f}% ({k:,}/{n:,} steps, {elapsed:.0f} s, about {eta:.0f} s left)"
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
