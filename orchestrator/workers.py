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
