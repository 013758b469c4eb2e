"""Where a study's runs are computed: worker processes on this machine or a Dask cluster, and
the study's progress line.

Both executors offer ``submit(fn, *args) -> Future``, ``wait(futures) -> done``,
``release(future) -> death message or None`` and ``close()``; :mod:`.study` knows nothing else
of them.
"""
from __future__ import annotations

import contextlib
import logging
import os
import signal
import sys
import time
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from .errors import ScenarioError

log = logging.getLogger("trainbridge.orchestrator.study")


@contextlib.contextmanager
def blas_threads_for_children():
    """One BLAS thread in the processes started within: set in this process's environment, which
    a spawned worker inherits, and restored after.

    The worker's initializer sets it too, but a spawned worker imports the parent's main module
    first, and a main module that imports numpy (a benchmark script) starts OpenBLAS with a thread
    per core before the initializer runs: two workers then ran their steps 1.5-2.5 times slower,
    their idle BLAS threads spinning against each other's loops.
    """
    from .workers import BLAS_THREAD_VARIABLES

    saved = {v: os.environ.get(v) for v in BLAS_THREAD_VARIABLES}
    for v, old in saved.items():
        if old is None:
            os.environ[v] = "1"
    try:
        yield
    finally:
        for v, old in saved.items():
            if old is None:
                os.environ.pop(v, None)


@contextlib.contextmanager
def _interrupts_held():
    """SIGINT held back in this thread while a worker is started: the worker inherits the mask and
    starts with Ctrl-C blocked (its initializer then ignores it, see
    :func:`~.workers.one_blas_thread`), so an interruption reaches this process alone, once,
    instead of printing a traceback from every worker that was starting."""
    if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover - not POSIX
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


class LocalProcesses:
    """Processes on this machine (not threads: FMUs and numpy loops share one GIL).

    Each worker process is a pool of its own, so a worker that dies (a crashing FMU, the
    out-of-memory killer) breaks only its own pool: the run it was computing is known, no other
    run is lost, and a fresh process takes its place.

    Parameters
    ----------
    workers : int
        Number of worker processes.
    """

    def __init__(self, workers: int):
        import multiprocessing as mp

        self.capacity = workers
        self._context = mp.get_context("spawn")
        self._idle: list[ProcessPoolExecutor | None] = [None] * workers  # None: started on first use
        self._busy: dict[Future, tuple[ProcessPoolExecutor, list]] = {}

    def _new_pool(self) -> ProcessPoolExecutor:
        from .workers import one_blas_thread

        # one BLAS thread per worker, set in the worker before numpy loads: no oversubscription,
        # bitwise-reproducible results, and the parent's environment untouched; the worker also
        # dies with this process (no orphans after a kill -9). The kernel ties that to the thread
        # that starts the worker: this one, which runs the whole study.
        return ProcessPoolExecutor(max_workers=1, mp_context=self._context, initializer=one_blas_thread,
                                   initargs=(os.getpid(),))

    def submit(self, fn, *args) -> Future:
        """Start ``fn(*args)`` in an idle worker (at most :attr:`capacity` at a time)."""
        pool = self._idle.pop() or self._new_pool()
        with blas_threads_for_children(), _interrupts_held():  # a worker is spawned here, on its first task
            try:
                fut = pool.submit(fn, *args)
            except BrokenProcessPool:  # its idle worker died meanwhile: take a fresh one
                pool.shutdown(wait=False)
                pool = self._new_pool()
                fut = pool.submit(fn, *args)
        # the worker process, for its exit code should it die (the pool keeps no other record)
        self._busy[fut] = (pool, list((getattr(pool, "_processes", None) or {}).values()))
        return fut

    def wait(self, futures):
        done, _ = wait(futures, return_when=FIRST_COMPLETED)
        return done

    def release(self, fut: Future) -> str | None:
        """Take back the worker of a finished future; if that worker died, say how."""
        pool, processes = self._busy.pop(fut)
        exc = None if fut.cancelled() else fut.exception()
        if not isinstance(exc, BrokenProcessPool):
            self._idle.append(pool)
            return None
        pool.shutdown(wait=False)
        self._idle.append(None)
        return worker_death(exc, processes)

    def close(self):
        """Stop the workers; a worker still computing (the study was interrupted or failed) is
        terminated: its run was not stored and is computed again on resume."""
        for pool, processes in self._busy.values():
            for proc in processes:
                if proc.is_alive():
                    proc.terminate()
            pool.shutdown(wait=False, cancel_futures=True)
        for pool in self._idle:
            if pool is not None:
                pool.shutdown(cancel_futures=True)
        self._busy.clear()


def worker_death(exc: BrokenProcessPool, processes: list) -> str:
    """Why a worker's pool broke: its exit status, or the reason the pool gave."""
    for p in processes:
        p.join(timeout=5)  # the pool reaps it concurrently: wait for the status
        code = p.exitcode
        if code is not None and code < 0:
            try:
                return f"the worker process computing it was killed by signal {signal.Signals(-code).name}"
            except ValueError:
                return f"the worker process computing it was killed by signal {-code}"
        if code is not None:
            return f"the worker process computing it exited abruptly with code {code}"
    cause = str(exc.__cause__ or "").strip().splitlines()
    return f"the worker process computing it died ({cause[-1] if cause else exc})"


#: Time to reach a Dask scheduler where the Dask configuration sets none (Dask's own default,
#: 30 s, is long to wait for a mistyped address).
SCHEDULER_CONNECT_TIMEOUT = "10s"
#: The Dask setting of the time to wait for a connection.
CONNECT_TIMEOUT_KEY = "distributed.comm.timeouts.connect"


def scheduler_connect_timeout() -> str:
    """How long to wait for the scheduler of ``--scheduler``, as Dask writes durations (``"10s"``).

    Dask's ``distributed.comm.timeouts.connect`` where the Dask configuration sets it (a YAML
    file, ``DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT=60s``, :func:`dask.config.set`), else
    :data:`SCHEDULER_CONNECT_TIMEOUT` (10 s); a setting equal to Dask's own default counts as none.
    """
    import dask.config

    value = dask.config.get(CONNECT_TIMEOUT_KEY)
    shipped = dask.config.get(CONNECT_TIMEOUT_KEY, None, config=dask.config.merge(*dask.config.defaults))
    return SCHEDULER_CONNECT_TIMEOUT if value == shipped else value


class DaskCluster:
    """Runs on an existing Dask distributed cluster (``--scheduler ADDRESS``).

    The scheduler must answer within :func:`scheduler_connect_timeout` (10 s unless the Dask
    configuration says otherwise).
    """

    def __init__(self, address: str):
        try:
            from dask.distributed import Client
        except ImportError:
            raise ScenarioError("--scheduler", address, "dask[distributed] installed (pip install 'trainbridge[dask]')") from None
        try:
            self.client = Client(address, timeout=scheduler_connect_timeout())
        except Exception as exc:
            raise ScenarioError("--scheduler", address, f"a reachable Dask scheduler ({exc})") from None

    #: Tasks in flight per worker thread: one computing, one waiting on the worker, so that no
    #: worker waits for a round trip to this process; a study's shared set-up (bridges, static
    #: envelopes) is sent with the runs held here, not queued ahead on the scheduler.
    PER_THREAD = 2

    @property
    def capacity(self) -> int:
        """Tasks to keep in flight: :data:`PER_THREAD` per worker thread of the cluster (read
        again at most once a second, as workers come and go), at least 2."""
        now = time.monotonic()
        if now - getattr(self, "_counted_at", -1e9) > 1.0:
            try:
                self._threads = sum(self.client.nthreads().values())
            except Exception as exc:  # the scheduler went away: the waiting futures will say so
                log.debug("study: no thread count from the scheduler (%s)", exc)
                self._threads = getattr(self, "_threads", 1)
            self._counted_at = now
        return max(2, self.PER_THREAD * self._threads)

    def submit(self, fn, *args):
        return self.client.submit(fn, *args, pure=False)

    def wait(self, futures):
        from dask.distributed import wait as dwait

        return dwait(list(futures), return_when="FIRST_COMPLETED").done

    def release(self, fut) -> None:  # Dask retries or reports a lost worker itself (KilledWorker)
        return None

    def close(self):
        self.client.close()


#: Share of the study's work measured before its time left is shown.
MIN_WORK_FRACTION = 0.01


class StudyProgress:
    """Runs done, failed and the time left on stderr (one updating line on a terminal, a line
    every 10 s otherwise).

    The time left rests on the rate of the runs finished after the first ``warmup`` (those
    include the start of the worker processes and the compilation of their kernels): before that
    the line says ``ETA estimating...``.

    Parameters
    ----------
    total : int
        Runs of the study.
    skipped : int
        Runs already stored (a resumed study), counted done.
    warmup : int, optional
        Runs of the start-up, the first wave of the workers (default: one per CPU, the default
        number of local workers); the time left also waits for as many runs after them, and for
        :data:`MIN_WORK_FRACTION` of ``todo_work``.
    todo_work : float, optional
        Work of the runs to compute, e.g. the sum of :func:`~.progress.run_work` of each (default:
        one unit per run); :meth:`update` then takes each run's own.
    stream : file, optional
        Where the line goes (default ``sys.stderr``).
    clock : callable, optional
        Seconds (``time.perf_counter``), replaceable in tests.
    """

    def __init__(self, total: int, skipped: int, *, warmup: int | None = None, todo_work: float | None = None,
                 stream=None, clock=time.perf_counter):
        from .progress import Rate

        self.total, self.done, self.failed = total, skipped, 0
        self.stream, self.clock = stream or sys.stderr, clock
        self.t0 = clock()
        self.start_done = skipped
        self.todo_work = float(total - skipped if todo_work is None else todo_work)
        self.work_done = 0.0
        n = max(int(warmup if warmup is not None else (os.cpu_count() or 1)), 1)
        # and a hundredth of the work measured: the zero-speed runs come first and cost little
        self.rate = Rate(warmup=n, min_events=n, min_work=MIN_WORK_FRACTION * self.todo_work)
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.last: float | None = None

    def update(self, ok: bool, work: float = 1.0) -> None:
        """A run finished (``ok``: with results; else it failed); ``work`` is its share of
        ``todo_work``."""
        self.done += ok
        self.failed += not ok
        now = self.clock()
        self.work_done += work
        self.rate.add(now, self.work_done)
        left = self.total - self.done - self.failed
        eta = 0.0 if left == 0 else self.rate.left_s(now, max(self.todo_work - self.work_done, 0.0))
        msg = (f"study: {self.done}/{self.total} runs done, {self.failed} failed, "
               f"ETA {'estimating...' if eta is None else _hms(eta)}")
        if self.tty:
            self.stream.write("\r" + msg + " " * 8)
            self.stream.flush()
        elif self.last is None or now - self.last > 10 or left == 0:
            self.stream.write(msg + "\n")
            self.stream.flush()
            self.last = now

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")


def _hms(s: float) -> str:
    if s == float("inf"):
        return "--"
    s = int(s)
    return f"{s // 3600}h{s % 3600 // 60:02d}m{s % 60:02d}s" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"
