"""Set-up of a study's worker processes (this module imports nothing heavy: it runs first)."""
from __future__ import annotations

import ctypes
import ctypes.util
import logging
import os
import signal
import sys

log = logging.getLogger(__name__)

#: Thread-count variables of the BLAS libraries numpy and scipy may load.
BLAS_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")

#: ``prctl`` option that asks the kernel for a signal when the parent dies (linux/prctl.h).
PR_SET_PDEATHSIG = 1


def one_blas_thread(parent_pid: int | None = None) -> None:
    """Worker initializer: one BLAS thread, and no life beyond the study's main process.

    It runs in the fresh (spawned) worker before the tasks import numpy, so the parent's
    environment is left alone.

    Parameters
    ----------
    parent_pid : int, optional
        Process id of the study's main process. When given, the worker is terminated as soon
        as that process dies (see :func:`die_with_parent`).
    """
    for var in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(var, "1")
    # Ctrl-C is the study's to handle (it stops its workers): a worker ignores it, then lets it be
    # delivered (it was started with SIGINT blocked, see executors._interrupts_held)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    if parent_pid is not None:
        die_with_parent(parent_pid)


def die_with_parent(parent_pid: int) -> None:
    """Have this process receive SIGTERM when ``parent_pid`` dies (Linux; elsewhere a no-op).

    A worker blocks forever on its task queue once the main process is gone (it holds the
    queue's write end itself, so it never sees end-of-file): after a ``kill -9`` of the main
    process it would live on. The kernel's parent-death signal ends it instead.

    Parameters
    ----------
    parent_pid : int
        Process id the caller expects as its parent.
    """
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) != 0:
            log.warning("prctl(PR_SET_PDEATHSIG) failed (errno %d): this worker outlives a killed study",
                        ctypes.get_errno())
            return
    except OSError as exc:  # no usable libc (a static or exotic build): keep working without it
        log.warning("no parent-death signal (%s): this worker outlives a killed study", exc)
        return
    # the parent may have died before prctl took effect: then nobody will send the signal
    if os.getppid() != parent_pid:
        os._exit(1)


#: ``mallopt`` parameters of glibc (malloc.h).
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
#: The largest mmap threshold glibc's own dynamic rule reaches on 64-bit systems, and its trim
#: threshold (twice it): what a process that never pinned them converges to, bytes.
MMAP_THRESHOLD = 32 * 1024 * 1024
TRIM_THRESHOLD = 2 * MMAP_THRESHOLD
#: Environment variables that pin glibc's thresholds (and switch its dynamic rule off).
PINNED_MALLOC = ("MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_")
_malloc_tuned = False


def unpin_malloc() -> bool:
    """Give glibc's allocator the thresholds it would reach by itself, where the environment pinned them.

    A Dask nanny starts its workers with ``MALLOC_TRIM_THRESHOLD_=65536``. A pinned threshold
    switches off glibc's dynamic mmap threshold, so every array of 128 kB or more is mapped
    afresh and unmapped when freed: a run of the paper study then took about 25 000 page faults
    (50 in a local worker) and its worker a third more processor time. Set once per process
    (``mallopt``), only where one of :data:`PINNED_MALLOC` is set; the numbers computed do not
    depend on it. Returns whether the thresholds were set.
    """
    global _malloc_tuned
    if _malloc_tuned or not sys.platform.startswith("linux") or not any(v in os.environ for v in PINNED_MALLOC):
        return False
    _malloc_tuned = True
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        ok = libc.mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1 and libc.mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
    except (OSError, AttributeError) as exc:  # not glibc (musl has no mallopt): nothing to undo
        log.debug("no mallopt (%s): the allocator's thresholds stay as the environment set them", exc)
        return False
    log.info("malloc thresholds set to %d / %d bytes (the environment pinned them: %s)", MMAP_THRESHOLD,
             TRIM_THRESHOLD, ", ".join(f"{v}={os.environ[v]}" for v in PINNED_MALLOC if v in os.environ))
    return ok
