"""The unilateral bridge step over flat buffers, callable from C (the bridge FMU's front library).

With unilateral contact the bridge FMU keeps the wheels' own state in its state array too
(``air, wz, wzd, wzdd`` of :class:`~trainbridge.models.solvers.served_layout.BridgeLayout`), so
that its step and its FMU states are served like the bilateral ones
(:mod:`~trainbridge.models.solvers.served_bridge`). ``ustep(ctx, t, h)`` completes a pending end
state and the history, makes the rail's side of the step (``partitioned_kernels.rail_parts``,
kept in the map array keyed by the positions, speeds, history and the wheels' start state),
chooses the active set (``unilateral_kernels.settle``) and makes the Jacobian rows of the set
kept (once per set and map), then writes the outputs, the ``airborne`` outputs and the wheels'
end state. It declines (returns non-zero) what the Python step handles: another step size, a
pending state of another one, non-finite inputs, an irregularity not compiled, and any step
whose set did not settle, whose system is singular or whose massless wheel turns tensile, so
that the Python step logs or raises as it does. :func:`address` gives the compiled function
(``int ustep(void *ctx, double t, double h)``, over a :class:`~.served_bridge.ServedBridge`
context, which :meth:`~.served_bridge.ServedBridge.bind` makes callable from Python).
"""
from __future__ import annotations

import numpy as np

from .. import jit as _jit
from .served_layout import HEADER, MAP_JSET, MAP_VALID, RAIL

if _jit.available():
    from numba import carray as _carray

    from .coupled_kernels import _history
    from .kernel_args import Flight, FlightCoefficients, SettleWork
    from .partitioned_kernels import _rail_rows
    from .served_bridge import (
        A_AIRB, A_BUF, A_CACHE, A_CH, A_JAC, A_MW, A_ON, A_PARAMS, A_RAIL, A_SRHS, A_START, A_SW, A_TT, A_WORK,
        A_YU, CTX_SIZE, I_AIR_FROM, I_FACTORED, I_IRR, I_K, I_N, I_PASSES, P_COEF, SLOT, _begin_step, _coef, _deck,
        _end_step, _f1, _f2, _factors, _i1, _key_map, _map_key_holds, _map_work, _pointer, _rail_inputs, _same_bits,
    )
    from .served_irregularity import UNSUPPORTED
    from .unilateral_kernels import SETTLED, set_jacobian, settle

    @_jit.jit_inlined
    def _b1(c, i):
        return _carray(_pointer(c[i * SLOT]), (c[i * SLOT + 1],), np.bool_)

    @_jit.jit_inlined
    def _wheel_key(c):
        """Offset in the map array of the wheels' part (``wkey, whv, wha, jset``: :class:`MapLayout`)."""
        K = c[I_K]
        return c[I_FACTORED] + 6 * K * K + 5 * K

    @_jit.jit_inlined
    def _make_parts(c, work, cache, p, buf, h):
        """The rail's side of the step into the map array (``H``, ``fb``) with its key, and the
        wheels' flight history (``whv, wha``)."""
        n, K = c[I_N], c[I_K]
        bridge, hist, axles = _rail_inputs(c, work, buf)
        cache[MAP_VALID] = 0.0
        f, _ = _factors(c, cache)
        _rail_rows(_coef(p), bridge, _deck(c, p), hist, axles, _map_work(c), f.H, f.b)
        e = HEADER + 6 * n + 2 * K  # the wheels' start state: air, z, zd, zdd
        wk = _wheel_key(c)
        for i in range(4 * K):
            cache[wk + i] = work[e + i]
        _history(_coef(p), work[e + K : e + 2 * K], work[e + 2 * K : e + 3 * K], work[e + 3 * K : e + 4 * K],
                 cache[wk + 5 * K : wk + 6 * K], cache[wk + 4 * K : wk + 5 * K])
        _key_map(c, work, cache, buf, h, RAIL)
        cache[MAP_JSET] = 0.0
        cache[MAP_VALID] = 1.0

    @_jit.compiled_body
    def unilateral_step_body(ctx, t, h):
        """0 after the outputs of a unilateral step of the served size whose set settled, else 1."""
        c = _carray(ctx, (CTX_SIZE,), np.int64)
        work, cache, p, buf = _f1(c, A_WORK), _f1(c, A_CACHE), _f1(c, A_PARAMS), _f1(c, A_BUF)
        n, K = c[I_N], c[I_K]
        if c[I_IRR] == UNSUPPORTED or c[I_AIR_FROM] < 0 or not _begin_step(c, work, p, buf, h):
            return 1
        e = HEADER + 6 * n + 2 * K
        wk = _wheel_key(c)
        # the key: that of a bilateral map, and the wheels' start state
        if not (_map_key_holds(c, work, cache, buf, h, RAIL)
                and _same_bits(work[e : e + 4 * K], cache[wk : wk + 4 * K])):
            _make_parts(c, work, cache, p, buf, h)
        f, J = _factors(c, cache)
        start, air = _b1(c, A_START), _b1(c, A_AIRB)
        for k in range(K):
            start[k] = cache[wk + k] != 0.0
            air[k] = start[k]
        flight = Flight(_f1(c, A_MW), start, cache[wk + 4 * K : wk + 5 * K], cache[wk + 5 * K : wk + 6 * K])
        coef = FlightCoefficients(p[P_COEF], p[P_COEF + 1], h)
        w = SettleWork(_i1(c, A_ON), _f1(c, A_SRHS), _f1(c, A_RAIL), _f2(c, A_TT), _b1(c, A_SW), _b1(c, A_CH))
        y = _f1(c, A_YU)
        if settle(f, flight, coef, buf[2 * K : 3 * K], air, y, w, c[I_PASSES]) != SETTLED:
            return 1  # the Python step logs an unsettled set and raises for the others
        if c[A_JAC * SLOT] != 0:
            jset = cache[wk + 6 * K : wk + 7 * K]
            same = cache[MAP_JSET] != 0.0
            for k in range(K):
                if jset[k] != (1.0 if air[k] else 0.0):
                    same = False
            if not same:
                set_jacobian(f, flight, coef, air, J, w)
                for k in range(K):
                    jset[k] = 1.0 if air[k] else 0.0
                cache[MAP_JSET] = 1.0
            jac = _f2(c, A_JAC)
            for r in range(2 * K):
                for j in range(K):
                    jac[r, j] = J[r, j]
        af = c[I_AIR_FROM]
        for i in range(4 * K):
            buf[3 * K + i] = y[i]
        x0 = HEADER + 6 * n
        for k in range(K):
            a = 1.0 if air[k] else 0.0
            buf[af + k] = a
            work[x0 + k] = buf[k]
            work[x0 + K + k] = y[3 * K + k]
            work[e + k] = a
            work[e + K + k] = y[k]
            work[e + 2 * K + k] = y[K + k]
            work[e + 3 * K + k] = y[2 * K + k]
        _end_step(c, work, t, h)
        return 0


_CFUNC: list = []  # the compiled function, made (or loaded from the cache) at the first use


def address() -> int:
    """Address of the compiled unilateral step (numba needed)."""
    if not _CFUNC:
        from numba import cfunc, types

        _CFUNC.append(cfunc(types.int32(types.voidptr, types.float64, types.float64), cache=True, nogil=True,
                            fastmath=_jit.FASTMATH)(unilateral_step_body))
    return int(_CFUNC[0].address)
