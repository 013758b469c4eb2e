"""A co-simulation with FMUs of unknown origin, run in a child process under a watchdog.

An FMU is foreign code in our process: one that sleeps in ``doStep`` hangs the run, one that
calls ``exit`` ends the program with whatever status it chooses, one that dereferences NULL
kills it without a word. :func:`run_watched` runs the co-simulation in a child process (spawned,
so no state of this process is shared) and watches it from here:

* the master reports each step it completes and the FMU instance it is calling
  (:class:`Beacon`, shared memory, a few hundred nanoseconds a step);
* no step completed within the step time limit: the child is killed and the run fails, naming
  the step, the time and the FMU instance that did not return;
* the child ends without a result (an ``exit`` inside an FMU, a signal): the run fails, naming
  how it ended and the FMU it was calling.

Either way the caller gets a :class:`~.errors.RunFailed`, so the run's folder gets a failed
``summary.json``, as for any failed run.
"""
from __future__ import annotations

import logging
import multiprocessing as mp
import signal
import time
from collections.abc import Callable
from typing import Any

from .errors import RunFailed, portable

log = logging.getLogger(__name__)

#: Longest name of an FMU instance the beacon carries (bytes).
NAME_BYTES = 120
#: How often the watchdog looks at the beacon, s.
POLL_S = 0.25
#: Longest set-up before the first step (spawning, imports, loading and initialising the FMUs), s;
#: the step limit applies from the first step on.
SETUP_LIMIT_S = 600.0


class Beacon:
    """What the child's master last did: the steps completed, the time reached and the instance called.

    Attributes live in shared memory (``multiprocessing.RawValue`` / ``RawArray``), written by the
    child and read by the watchdog without locks (a torn read of the name only blurs a message).
    """

    def __init__(self, ctx) -> None:
        self._steps = ctx.RawValue("q", -1)  # -1: still setting up (the FMUs are loaded and initialised)
        self._time = ctx.RawValue("d", 0.0)
        self._name = ctx.RawArray("c", NAME_BYTES)

    def step(self, k: int, t: float) -> None:
        """Step ``k`` (1-based) completed, at time ``t`` (s)."""
        self._steps.value = k
        self._time.value = t

    def calling(self, name: bytes) -> None:
        """The master is calling into FMU instance ``name`` (encoded, at most :data:`NAME_BYTES`)."""
        self._name.value = name

    @property
    def steps(self) -> int:
        return int(self._steps.value)

    @property
    def time_s(self) -> float:
        return float(self._time.value)

    @property
    def instance(self) -> str:
        return self._name.value.decode("utf-8", "replace")


#: The beacon of this process, when it is the watched child (None elsewhere).
BEACON: Beacon | None = None


def _child(conn, beacon: Beacon, fn: Callable, args: tuple) -> None:
    """The child's entry point: run ``fn(*args)`` and send back ``("ok", result)`` or ``("error", exc)``."""
    global BEACON
    BEACON = beacon
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle: it kills this process
    try:
        conn.send(("ok", fn(*args)))
    except BaseException as exc:  # sent to the parent, which raises it
        partial = getattr(exc, "partial", None)  # the steps computed, for the run's folder
        exc = portable(exc)
        if partial is not None and isinstance(exc, RunFailed):
            exc.partial = partial
        conn.send(("error", exc))
    finally:
        conn.close()


def _ended(proc, beacon: Beacon) -> RunFailed:
    """Why the child ended without a result, naming the FMU instance it was calling."""
    code = proc.exitcode
    if code is not None and code < 0:
        try:
            how = f"was killed by signal {signal.Signals(-code).name}"
        except ValueError:
            how = f"was killed by signal {-code}"
    else:
        how = f"exited with code {code} without a result"
    where = (f"during step {beacon.steps + 1} (t = {beacon.time_s:.4f} s)" if beacon.steps >= 0
             else "while the FMUs were set up")
    who = f", in a call into FMU instance '{beacon.instance}'" if beacon.instance else ""
    return RunFailed(f"the co-simulation process {how} {where}{who}: an FMU ended or crashed the process")


def can_watch() -> bool:
    """Whether this process may start the watched child (a daemonic process, e.g. a Dask worker's,
    may not have children)."""
    return not mp.current_process().daemon


def run_watched(fn: Callable, args: tuple, step_limit_s: float) -> Any:
    """``fn(*args)`` in a child process under the watchdog; its result, or its exception raised here.

    Parameters
    ----------
    fn : callable
        A module-level function (sent to the child by name).
    args : tuple
        Its arguments (pickled).
    step_limit_s : float
        Longest time a step may take, s: beyond it the child is killed and the run fails.

    Raises
    ------
    RunFailed
        The child hung, ended without a result or crashed; or ``fn`` raised it.
    """
    ctx = mp.get_context("spawn")
    beacon = Beacon(ctx)
    receive, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(send, beacon, fn, args), daemon=True)
    proc.start()
    send.close()
    try:
        return _watch(proc, receive, beacon, step_limit_s)
    finally:
        if proc.is_alive():
            proc.kill()
        proc.join(timeout=10)
        receive.close()


def _watch(proc, receive, beacon: Beacon, step_limit_s: float) -> Any:
    last, since = beacon.steps, time.monotonic()
    while True:
        if receive.poll(POLL_S):
            try:
                status, value = receive.recv()
            except EOFError:  # the child closed the pipe as it died
                proc.join(timeout=5)
                raise _ended(proc, beacon) from None
            if status == "error":
                raise value
            return value
        if not proc.is_alive():
            raise _ended(proc, beacon)
        if beacon.steps != last:
            last, since = beacon.steps, time.monotonic()
            continue
        limit = step_limit_s if last >= 0 else max(SETUP_LIMIT_S, step_limit_s)
        if time.monotonic() - since > limit:
            proc.kill()
            who = f"FMU instance '{beacon.instance}'" if beacon.instance else "an FMU"
            if last < 0:
                raise RunFailed(f"the co-simulation did not start within {limit:g} s: {who} does not return from "
                                "its set-up; the run was stopped")
            raise RunFailed(f"no step completed for {step_limit_s:g} s at step {last + 1} (t = "
                            f"{beacon.time_s:.4f} s): {who} does not return; the run was stopped "
                            "([fmus] step_timeout_s sets the limit)")
