"""A co-simulation with FMUs of unknown origin, run in a child process under a watchdog.

An FMU is foreign code in our process: one that sleeps in ``doStep`` hangs the run, one that
calls ``exit`` ends the program with whatever status it chooses, one that dereferences NULL
kills it without a word. :func:`run_watched` runs the co-simulation in a child process (a fresh
interpreter, so no state of this process is shared) and watches it from here:

* the master reports each step it completes and the FMU instance it is calling
  (:class:`Beacon`, a shared memory page, a few hundred nanoseconds a step);
* no step completed within the step time limit: the child is killed and the run fails, naming
  the step, the time and the FMU instance that did not return;
* the child ends without a result (an ``exit`` inside an FMU, a signal): the run fails, naming
  how it ended and the FMU it was calling.

Either way the caller gets a :class:`~.errors.RunFailed`, so the run's folder gets a failed
``summary.json``, as for any failed run.

The child is started with :mod:`subprocess`, not :mod:`multiprocessing`: a daemonic process (a
Dask worker's, a process pool's) may not start multiprocessing children, and a study's runs on
Dask need the watchdog as much as any. The function, its arguments and the result travel over
two pipes (pickled); the beacon is a file mapped in both processes; the child dies with its
parent (:func:`~.workers.die_with_parent`).
"""
from __future__ import annotations

import logging
import mmap
import os
import signal
import struct
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any

from .errors import RunFailed, portable

log = logging.getLogger(__name__)

#: Longest name of an FMU instance the beacon carries (bytes).
NAME_BYTES = 120
#: How often the watchdog looks at the beacon, s.
POLL_S = 0.25
#: Longest set-up before the first step (starting the interpreter, imports, loading and
#: initialising the FMUs), s; the step limit applies from the first step on.
SETUP_LIMIT_S = 600.0
#: Layout of the beacon's page: steps completed (-1: setting up), time reached (s), instance name.
_LAYOUT = struct.Struct(f"qd{NAME_BYTES}s")


class Beacon:
    """What the child's master last did: the steps completed, the time reached and the instance called.

    The fields live in a page mapped by both processes (``mmap`` of one file), written by the
    child and read by the watchdog without locks (a torn read of the name only blurs a message).

    Parameters
    ----------
    fd : int
        A file descriptor of a file at least ``_LAYOUT.size`` bytes long; both processes map it.
    """

    def __init__(self, fd: int) -> None:
        self._page = mmap.mmap(fd, _LAYOUT.size)

    @classmethod
    def new(cls) -> tuple[Beacon, int]:
        """A beacon in a fresh anonymous file (set up: -1 steps); returns it and the file's descriptor."""
        fd, path = tempfile.mkstemp(prefix="trainbridge-beacon-")
        os.unlink(path)  # anonymous: gone with its last descriptor
        os.ftruncate(fd, _LAYOUT.size)
        beacon = cls(fd)
        _LAYOUT.pack_into(beacon._page, 0, -1, 0.0, b"")
        return beacon, fd

    def step(self, k: int, t: float) -> None:
        """Step ``k`` (1-based) completed, at time ``t`` (s)."""
        struct.pack_into("qd", self._page, 0, k, t)

    def calling(self, name: bytes) -> None:
        """The master is calling into FMU instance ``name`` (encoded, at most :data:`NAME_BYTES` - 1)."""
        self._page[16:16 + NAME_BYTES] = name[:NAME_BYTES - 1].ljust(NAME_BYTES, b"\0")

    @property
    def steps(self) -> int:
        return int(struct.unpack_from("q", self._page, 0)[0])

    @property
    def time_s(self) -> float:
        return float(struct.unpack_from("d", self._page, 8)[0])

    @property
    def instance(self) -> str:
        return bytes(self._page[16:16 + NAME_BYTES]).split(b"\0", 1)[0].decode("utf-8", "replace")

    def close(self) -> None:
        self._page.close()


#: The beacon of this process, when it is the watched child (None elsewhere).
BEACON: Beacon | None = None


def child_main(argv: list[str]) -> None:
    """The child's entry point (``python -c``): ``argv`` = task fd, result fd, beacon fd, parent pid.

    Reads ``sys.path`` and then ``(fn, args)`` from the task pipe, runs ``fn(*args)`` and sends
    back ``("ok", result)`` or ``("error", exc)`` on the result pipe.
    """
    global BEACON
    task_fd, result_fd, beacon_fd, parent_pid = (int(a) for a in argv)
    from .workers import die_with_parent, unpin_malloc

    unpin_malloc()  # a child of a Dask worker inherits its pinned thresholds
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle: it kills this process
    die_with_parent(parent_pid)
    BEACON = Beacon(beacon_fd)
    task, conn = Connection(task_fd, writable=False), Connection(result_fd, readable=False)
    try:
        sys.path[:] = task.recv()  # the parent's, before its modules are looked up
        fn, args = task.recv()
        task.close()
        conn.send(("ok", fn(*args)))
    except BaseException as exc:  # sent to the parent, which raises it
        partial = getattr(exc, "partial", None)  # the steps computed, for the run's folder
        exc = portable(exc)
        if partial is not None and isinstance(exc, RunFailed):
            exc.partial = partial
        conn.send(("error", exc))
    finally:
        conn.close()


def _ended(code: int | None, beacon: Beacon) -> RunFailed:
    """Why the child ended (exit status ``code``) without a result, naming the FMU instance it was calling."""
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
    """Whether this process may start the watched child: always, daemonic processes (a Dask
    worker's) included, since the child is not a :mod:`multiprocessing` one."""
    return True


def _start(fn: Callable, args: tuple, beacon_fd: int) -> tuple[subprocess.Popen, Connection]:
    """Start the child and send it its task; returns the process and the result pipe's read end."""
    task_r, task_w = os.pipe()
    result_r, result_w = os.pipe()
    code = "import sys; from trainbridge.orchestrator.isolation import child_main; child_main(sys.argv[1:])"
    fds = (task_r, result_w, beacon_fd)
    try:
        proc = subprocess.Popen([sys.executable, "-c", code, *map(str, fds), str(os.getpid())], pass_fds=fds,
                                stdin=subprocess.DEVNULL)
    except BaseException:
        for fd in (task_r, task_w, result_r, result_w):
            os.close(fd)
        raise
    os.close(task_r)
    os.close(result_w)
    task = Connection(task_w, readable=False)
    try:
        task.send(list(sys.path))
        task.send((fn, args))
    except (BrokenPipeError, ConnectionResetError):  # the child died at once: its exit status says why
        pass
    except BaseException:  # the task cannot be pickled, or Ctrl-C: no child is left waiting for it
        proc.kill()
        proc.wait()
        os.close(result_r)
        raise
    finally:
        task.close()
    return proc, Connection(result_r, writable=False)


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
    beacon, beacon_fd = Beacon.new()
    try:
        proc, receive = _start(fn, args, beacon_fd)
    finally:
        os.close(beacon_fd)  # the child has its own copy; the mapping stays
    try:
        return _watch(proc, receive, beacon, step_limit_s)
    finally:
        if proc.poll() is None:
            proc.kill()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:  # pragma: no cover - a process that ignores SIGKILL
            log.warning("the co-simulation process %d did not end after SIGKILL", proc.pid)
        receive.close()
        beacon.close()


def _watch(proc: subprocess.Popen, receive: Connection, beacon: Beacon, step_limit_s: float) -> Any:
    last, since = beacon.steps, time.monotonic()
    while True:
        if receive.poll(POLL_S):
            try:
                status, value = receive.recv()
            except EOFError:  # the child closed the pipe as it died
                raise _ended(_exit_status(proc), beacon) from None
            if status == "error":
                raise value
            return value
        if proc.poll() is not None:
            raise _ended(proc.returncode, beacon)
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


def _exit_status(proc: subprocess.Popen) -> int | None:
    """The child's exit status, once it has ended (None if it has not within 5 s)."""
    try:
        return proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        return None
