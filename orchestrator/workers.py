"""Set-up of a study's worker processes (this module imports nothing heavy: it runs first)."""
from __future__ import annotations

import os

#: Thread-count variables of the BLAS libraries numpy and scipy may load.
BLAS_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def one_blas_thread() -> None:
    """Worker initializer: one BLAS thread, unless the user's environment says otherwise.

    It runs in the fresh (spawned) worker before the tasks import numpy, so the parent's
    environment is left alone.
    """
    for var in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(var, "1")
