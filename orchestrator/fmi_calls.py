"""FMI 2.0 co-simulation calls from compiled code: the C functions called through their addresses.

A loaded FMU's ``fmi2SetReal``, ``fmi2GetReal``, ``fmi2DoStep``, ``fmi2GetFMUstate``,
``fmi2SetFMUstate`` and ``fmi2FreeFMUstate`` are plain C functions; numba code calls them here
by address (an integer argument, so the compiled code is cached and serves any FMU), with the
component pointer as an integer too, value references and values as arrays. Each function
returns the ``fmi2Status`` (0 OK, 1 warning, 2 discard, 3 error, 4 fatal, 5 pending).

The signatures are those of the FMI 2.0 standard's ``fmi2FunctionTypes.h``: ``fmi2Component``
and ``fmi2FMUstate`` are ``void*``, ``fmi2ValueReference`` is ``unsigned int``, ``size_t`` is
the platform's, ``fmi2Boolean`` and ``fmi2Status`` are ``int``. Without numba this module only
provides :data:`SLOTS` and :func:`addresses`.
"""
from __future__ import annotations

import ctypes
from collections.abc import Callable, Mapping

#: The C functions the compiled step calls, in the order of a slave's row of addresses.
SLOTS = ("fmi2SetReal", "fmi2GetReal", "fmi2DoStep", "fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate")
SET_REAL, GET_REAL, DO_STEP, GET_STATE, SET_STATE, FREE_STATE = range(len(SLOTS))


def address(fn: Callable | None) -> int:
    """The address of a ctypes function pointer (0 for None)."""
    return 0 if fn is None else int(ctypes.cast(fn, ctypes.c_void_p).value or 0)


def addresses(functions: Mapping[str, Callable | None]) -> list[int]:
    """The addresses of the :data:`SLOTS` functions in ``functions`` (0 where one is missing)."""
    return [address(functions.get(name)) for name in SLOTS]


try:
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic
except ImportError:  # pragma: no cover - without numba the master steps in Python
    intrinsic = None

if intrinsic is not None:
    _VOIDP = ir.IntType(8).as_pointer()
    _I32 = ir.IntType(32)

    def _pointer(builder, fn_value, fnty):
        return builder.inttoptr(fn_value, fnty.as_pointer())

    def _data(context, builder, array_type, value):
        return context.make_array(array_type)(context, builder, value)

    def _integer(ty) -> bool:
        return isinstance(ty, types.Integer)

    @intrinsic
    def real_call(_typingctx, fn, component, refs, values):
        """``fn(component, refs, len(refs), values)``: ``fmi2SetReal`` or ``fmi2GetReal``.

        ``refs`` is a contiguous array of uint32 value references, ``values`` a contiguous
        float64 array with at least ``len(refs)`` elements (the caller makes sure).
        """
        if not (_integer(fn) and _integer(component) and isinstance(refs, types.Array)
                and refs.dtype == types.uint32 and isinstance(values, types.Array) and values.dtype == types.float64):
            return None
        sig = types.int32(fn, component, refs, values)

        def codegen(context, builder, signature, args):
            size_t = context.get_value_type(types.uintp)
            fnty = ir.FunctionType(_I32, [_VOIDP, _I32.as_pointer(), size_t, ir.DoubleType().as_pointer()])
            r = _data(context, builder, signature.args[2], args[2])
            v = _data(context, builder, signature.args[3], args[3])
            return builder.call(_pointer(builder, args[0], fnty),
                                [builder.inttoptr(args[1], _VOIDP), builder.bitcast(r.data, _I32.as_pointer()),
                                 r.nitems, v.data])
        return sig, codegen

    @intrinsic
    def step_call(_typingctx, fn, component, t, h):
        """``fn(component, t, h, fmi2False)``: ``fmi2DoStep`` (s, s)."""
        if not (_integer(fn) and _integer(component) and isinstance(t, types.Float) and isinstance(h, types.Float)):
            return None
        sig = types.int32(fn, component, types.float64, types.float64)

        def codegen(context, builder, signature, args):
            fnty = ir.FunctionType(_I32, [_VOIDP, ir.DoubleType(), ir.DoubleType(), _I32])
            return builder.call(_pointer(builder, args[0], fnty),
                                [builder.inttoptr(args[1], _VOIDP), args[2], args[3], ir.Constant(_I32, 0)])
        return sig, codegen

    @intrinsic
    def state_call(_typingctx, fn, component, state):
        """``fn(component, state)``: ``fmi2SetFMUstate`` (``state`` the handle, an integer)."""
        if not (_integer(fn) and _integer(component) and _integer(state)):
            return None
        sig = types.int32(fn, component, state)

        def codegen(context, builder, signature, args):
            fnty = ir.FunctionType(_I32, [_VOIDP, _VOIDP])
            return builder.call(_pointer(builder, args[0], fnty),
                                [builder.inttoptr(args[1], _VOIDP), builder.inttoptr(args[2], _VOIDP)])
        return sig, codegen

    @intrinsic
    def state_ref_call(_typingctx, fn, component, cells, i):
        """``fn(component, &cells[i])``: ``fmi2GetFMUstate`` or ``fmi2FreeFMUstate``, the handle
        kept in element ``i`` of an int64 array (0 for none)."""
        if not (_integer(fn) and _integer(component) and isinstance(cells, types.Array)
                and cells.dtype == types.int64 and _integer(i)):
            return None
        sig = types.int32(fn, component, cells, types.intp)

        def codegen(context, builder, signature, args):
            fnty = ir.FunctionType(_I32, [_VOIDP, _VOIDP.as_pointer()])
            c = _data(context, builder, signature.args[2], args[2])
            cell = builder.gep(c.data, [args[3]])
            return builder.call(_pointer(builder, args[0], fnty),
                                [builder.inttoptr(args[1], _VOIDP), builder.bitcast(cell, _VOIDP.as_pointer())])
        return sig, codegen

    @intrinsic
    def clock_call(_typingctx, fn, clock_id, ts):
        """``fn(clock_id, ts)``: POSIX ``clock_gettime`` into an int64 array ``[s, ns]`` (timers of
        the benchmark's phases)."""
        if not (_integer(fn) and _integer(clock_id) and isinstance(ts, types.Array) and ts.dtype == types.int64):
            return None
        sig = types.int32(fn, types.int64, ts)

        def codegen(context, builder, signature, args):
            fnty = ir.FunctionType(_I32, [_I32, _VOIDP])
            c = _data(context, builder, signature.args[2], args[2])
            return builder.call(_pointer(builder, args[0], fnty),
                                [builder.trunc(args[1], _I32), builder.bitcast(c.data, _VOIDP)])
        return sig, codegen
