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
import logging
from pathlib import Path

from trainbridge.models import jit as _jit

log = logging.getLogger(__name__)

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


def _register() -> None:
    """Put a locator for the functions of :data:`SOURCES` first in numba's list (once per copy)."""
    try:
        from numba.core import caching
    except ImportError:  # pragma: no cover - numba missing
        return
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    base, mixin = getattr(caching, "_CacheLocator", None), getattr(caching, "_SourceFileBackedLocatorMixin", None)
    if impl is None or base is None or mixin is None:  # pragma: no cover - another numba layout
        log.debug("numba has no cache locator hook here: the master's kernels cached beside their sources")
        return
    sources = {(ROOT / name).resolve() for name in SOURCES}

    class KernelSourcesLocator(mixin, base):
        root = ROOT

        def __init__(self, py_func, py_file):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            folder = Path(py_file).resolve().parent.relative_to(ROOT)
            self._cache_path = str(_jit.cache_root() / f"orchestrator-{digest()}" / folder)

        def get_cache_path(self):
            return self._cache_path

        @classmethod
        def from_function(cls, py_func, py_file):
            try:
                if Path(py_file).resolve() not in sources:
                    return None
            except OSError:
                return None
            return super().from_function(py_func, py_file)

    if not any(getattr(c, "root", None) == ROOT for c in impl._locator_classes):
        impl._locator_classes.insert(0, KernelSourcesLocator)


if _jit.available():
    _register()
