"""The compiler settings shared by the compiled steps (numba, optional at import)."""
from __future__ import annotations

import functools
import hashlib
import logging
import os
from pathlib import Path

try:  # numba is a dependency; without it (a platform it does not support yet) numpy steps
    from numba import njit
    from numba import uintp as u
    from numba.extending import overload
    NUMBA = True
except ImportError:  # pragma: no cover - exercised only where numba is missing
    NUMBA = False
    overload = None
    u = int

    def njit(**options):
        """Without numba a function is left as it is."""
        return lambda fn: fn

log = logging.getLogger(__name__)

#: The package whose compiled functions this module caches (this file's folder) and its name.
PACKAGE_ROOT = Path(__file__).resolve().parent
PACKAGE_NAME = __name__.rpartition(".")[0] or "models"


def cache_root() -> Path:
    """Where the compiled functions are cached: ``NUMBA_CACHE_DIR/trainbridge`` if that is set,
    else ``$XDG_CACHE_HOME/trainbridge/numba`` (``~/.cache/trainbridge/numba``)."""
    numba_dir = os.environ.get("NUMBA_CACHE_DIR")
    if numba_dir:
        return Path(numba_dir) / "trainbridge"
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(xdg) / "trainbridge" / "numba"


@functools.lru_cache(maxsize=1)
def package_digest() -> str:
    """SHA-256 (20 hex digits) of every source file of the package, names and contents.

    The compiled code of a function also depends on the functions it inlines from other
    modules, so the cache is keyed by the whole package, not by the one file numba checks.
    """
    h = hashlib.sha256()
    for path in sorted(PACKAGE_ROOT.rglob("*.py")):
        h.update(path.relative_to(PACKAGE_ROOT).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()[:20]


def register_cache_locator(root: Path, prefix: str, digest, sources: frozenset | None = None,
                           name: str = "PackageContentLocator") -> None:
    """Cache the compiled functions of the files under ``root`` by content, wherever they are.

    numba's own cache sits beside the source file and is checked against that one file, so a
    copy of the package in a fresh folder (an FMU unpacked by a host, a study worker's copy)
    compiled everything again, seconds per function, and a function that compiles code of
    other files into itself could load it as it was. The locator registered here puts the cache
    under :func:`cache_root` / ``<prefix>-<digest()>`` / the file's folder under ``root``, so
    every copy with the same sources and module names (numba's index refers to the modules by
    name) finds it and an edit of any file keyed by ``digest`` compiles again. Only the files
    in ``sources`` (resolved paths) if given. Registered once per ``root``, first in numba's
    list; where the folder cannot be written, numba's own locators take over.
    """
    try:
        from numba.core import caching
    except ImportError:  # pragma: no cover - numba missing
        return
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    base, mixin = getattr(caching, "_CacheLocator", None), getattr(caching, "_SourceFileBackedLocatorMixin", None)
    if impl is None or base is None or mixin is None:  # pragma: no cover - another numba layout
        log.debug("numba has no cache locator hook here: compiled functions cached beside the sources")
        return

    def __init__(self, py_func, py_file):
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        folder = Path(py_file).resolve().parent.relative_to(root)
        self._cache_path = str(cache_root() / f"{prefix}-{digest()}" / folder)

    def from_function(cls, py_func, py_file):
        try:
            path = Path(py_file).resolve()
            path.relative_to(root)
        except (ValueError, OSError):
            return None
        if sources is not None and path not in sources:
            return None
        return super(locator, cls).from_function(py_func, py_file)

    locator = type(name, (mixin, base), {"root": root, "__init__": __init__,
                                         "get_cache_path": lambda self: self._cache_path,
                                         "from_function": classmethod(from_function)})
    if not any(getattr(c, "root", None) == root for c in impl._locator_classes):  # one per copy
        impl._locator_classes.insert(0, locator)


def _register_cache_locator() -> None:
    """The locator of this package's compiled functions (:func:`register_cache_locator`)."""
    register_cache_locator(PACKAGE_ROOT, PACKAGE_NAME, package_digest)


if NUMBA:
    _register_cache_locator()

#: Reassociation and contraction let the compiler vectorise the sums; no assumptions about NaN
#: or infinity, so a diverging run still shows as non-finite numbers.
FASTMATH = {"reassoc", "contract", "nsz", "arcp"}


def available() -> bool:
    """Whether the compiled step can be used here."""
    return NUMBA


def jit(fn):
    """``fn`` compiled, or ``fn`` itself where numba is missing.

    cache=True: compiled once per machine and version of the package (see
    :func:`_register_cache_locator`), so study workers, FMUs and later runs load it in a fraction
    of a second.
    Indices are cast to unsigned (``u``) in inner loops: no negative-index wraparound branch, so
    the loops vectorise.
    """
    return njit(cache=True, nogil=True, fastmath=FASTMATH)(fn)


def jit_inlined(fn):
    """``fn`` compiled into each compiled function that calls it (numba inlines its IR).

    For the pieces of a step whose arguments are named tuples of arrays: across a call boundary
    such a tuple is copied and each of its arrays' references counted, every step, and the
    compiler no longer sees that the work arrays are distinct allocations.
    """
    return njit(cache=True, nogil=True, fastmath=FASTMATH, inline="always")(fn)


def compiled_body(fn):
    """``fn`` as it is: a function compiled where it is used (the body of a ``cfunc``, a function
    passed to :func:`jit_inlined`), not by a decorator of its own.

    Marked so, it is decorated, and mutation testing (mutmut) leaves it alone: mutmut's trampoline
    cannot be compiled, so a mutant of such a body fails to compile rather than computing
    wrong numbers. Its mutations are applied by hand (docs/verification.md).
    """
    return fn


def rule(fn):
    """``fn`` as it is for Python callers, and compiled into the compiled steps that call it.

    A rule written once (an active-set decision, a rail term) is a plain function that numpy code
    calls on arrays or scalars; a compiled function that calls it gets it compiled and inlined
    (numba's ``overload``), so both paths run the same lines. ``fn`` must use only operations
    that numba supports on scalars and that numpy applies elementwise (comparisons, ``&``, ``|``,
    arithmetic).
    """
    if overload is not None:
        @functools.wraps(fn)  # the same signature, which numba checks against the implementation
        def typing(*args):
            return fn

        # inlined at numba's IR level, its operations take the caller's fastmath flags: no
        # jit_options of its own
        overload(fn, inline="always")(typing)
    return fn


if NUMBA:
    from numba import types as _types
    from numba.extending import intrinsic as _intrinsic

    @_intrinsic
    def pointer(_typingctx, address):
        """An int64 address as ``void *`` (numba has no such cast), for ``numba.carray`` over
        memory a C caller hands over by address (the FMUs' front library)."""
        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(_types.voidptr))
        return _types.voidptr(_types.int64), codegen


class Bound:
    """A compiled function called through the machine code of one argument signature.

    numba types the arguments of every call; for named tuples of arrays that runs in Python
    (tens of microseconds for the step's tuples, more when two copies of the package define
    named tuples of one name, an FMU's beside the installed one). A per-step caller whose
    argument types do not change binds the function once: the first call of each ``key``
    dispatches as usual and keeps the compiled entry point of those types; later calls with that
    key call it directly.

    The caller guarantees that calls of one key have arguments of the same numba types: the
    same named tuples, and arrays of the same dtype, dimensions and layout (C-contiguous), e.g.
    ``np.ascontiguousarray(x, dtype=float)``; ``key`` distinguishes what may still differ
    (read-only or writeable arrays).

    Parameters
    ----------
    fn : numba dispatcher or function
        Without numba (a plain function) calls go straight to it.
    """

    __slots__ = ("fn", "_entries")

    def __init__(self, fn):
        self.fn = fn
        self._entries: dict = {}

    def __call__(self, key, *args):
        entry = self._entries.get(key)
        if entry is not None:
            return entry(*args)
        result = self.fn(*args)
        entry = self._entry_point(args)
        if entry is not None:
            self._entries[key] = entry
        return result

    def _entry_point(self, args):
        """The machine code ``fn`` was compiled to for the types of ``args``, or None."""
        overloads = getattr(self.fn, "overloads", None)
        if overloads is None:
            return None
        try:
            compiled = overloads.get(tuple(self.fn.typeof_pyval(a) for a in args))
        except Exception:  # another numba layout: keep dispatching
            return None
        return getattr(compiled, "entry_point", None)
