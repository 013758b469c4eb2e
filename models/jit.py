"""The compiler settings shared by the compiled steps (numba, optional at import)."""
from __future__ import annotations

import functools

try:  # numba is a dependency; without it (a platform it does not support yet) numpy steps
    from numba import njit
    from numba import uintp as u
    from numba.extending import overload
except ImportError:  # pragma: no cover - exercised only where numba is missing
    njit = None
    overload = None
    u = int

#: Reassociation and contraction let the compiler vectorise the sums; no assumptions about NaN
#: or infinity, so a diverging run still shows as non-finite numbers.
FASTMATH = {"reassoc", "contract", "nsz", "arcp"}


def available() -> bool:
    """Whether the compiled step can be used here."""
    return njit is not None


def jit(fn):
    """``fn`` compiled, or ``fn`` itself where numba is missing.

    cache=True: compiled once per machine (beside the source, or numba's user cache if that
    folder is read-only), so study workers and later runs load it in a fraction of a second.
    Indices are cast to unsigned (``u``) in inner loops: no negative-index wraparound branch, so
    the loops vectorise.
    """
    return njit(cache=True, nogil=True, fastmath=FASTMATH)(fn) if njit is not None else fn


def jit_inlined(fn):
    """``fn`` compiled into each compiled function that calls it (numba inlines its IR).

    For the pieces of a step whose arguments are named tuples of arrays: across a call boundary
    such a tuple is copied and each of its arrays' references counted, every step, and the
    compiler no longer sees that the work arrays are distinct allocations.
    """
    return njit(cache=True, nogil=True, fastmath=FASTMATH, inline="always")(fn) if njit is not None else fn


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

        overload(fn, jit_options={"fastmath": FASTMATH}, inline="always")(typing)
    return fn
