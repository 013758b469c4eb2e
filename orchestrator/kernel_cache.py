"""Where the orchestrator's compiled functions are cached: by the content of all their sources.

The master's compiled steps (:mod:`.master_kernels`) compile the coupling algebra of
:mod:`.coupling.lean_kernels` and the FMI calls of :mod:`.fmi_calls` into themselves. numba's
own cache is checked against the one file a function is defined in, so after an edit of
``lean_kernels.py`` alone the compiled steps would load the algebra as it was. This module keys
the cache of every function defined in :data:`SOURCES` by the content of all of them (under
:func:`trainbridge.models.jit.cache_root`, as the models' compiled functions are), so a change in
any one compiles them again. Import it before the modules' functions are decorated.
"""
from __future__ import annotations

import functools
import hashlib
from pathlib import Path

from trainbridge.models import jit as _jit


#: This package's folder, and the files of its compiled functions (relative to it).
ROOT = Path(__file__).resolve().parent
SOURCES = ("coupling/lean_kernels.py", "master_kernels.py", "fmi_calls.py", "kernel_cache.py")


@functools.lru_cache(maxsize=1)
def digest() -> str:
    """SHA-256 (20 hex digits) of :data:`SOURCES`, names and contents."""
    h = hashlib.sha256()
    for name in SOURCES:
        h.update(name.encode() + b"\0" + (ROOT / name).read_bytes() + b"\0")
    return h.hexdigest()[:20]


if _jit.available():
    _jit.register_cache_locator(ROOT, "orchestrator", digest, frozenset((ROOT / name).resolve() for name in SOURCES),
                                name="KernelSourcesLocator")
