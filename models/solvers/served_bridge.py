"""The partitioned bridge step over flat buffers, callable from C (the bridge FMU's front library).

The bridge of a partitioned step (:class:`~trainbridge.models.solvers.partitioned.BridgeStepper`)
keeps its state in one float64 array and the step's map in a second, derived one
(:mod:`~trainbridge.models.solvers.served_layout`). The compiled step keeps the map factored
(``partitioned_kernels.wheel_factors``: the contact compliance rows and the LU factors of the
wheelsets' system), a third of the affine map's work to make; a step is then two triangular
solves and three small products, and the Jacobian rows are made only where the outputs have
them. Four compiled functions work on the arrays through a context of addresses
(:class:`ServedBridge`; the unilateral step, ``served_unilateral``, uses the same context):

* ``step(ctx, t, h)``: the outputs of a step (``partitioned_kernels.wheel_outputs``; the factors
  made first where they are not cached, with the irregularity of
  :mod:`~trainbridge.models.solvers.served_irregularity` or given by the caller), the pending
  end state and the history completed first;
* ``finish(ctx)``: the end state of a pending step (``d = d* - Keff^-1 N_b^T F_c``);
* ``complete(ctx)``: ``finish`` and the history of the state (a band solve), before a state save;
* ``responses(ctx)``: the monitored responses of the current state into the value buffer.

Each returns 0 when done and non-zero for what it does not handle (another step size,
non-finite inputs, a pending state of another step size, a new map of an irregularity class
not compiled and not given, a singular contact system), having changed nothing but, for a
step, the completion of its state, which the Python path
(:class:`~trainbridge.models.solvers.partitioned.BridgeStepper`) then takes. A Python caller
calls the same machine code (:meth:`ServedBridge.call`), so that a step taken from C and one
taken from Python agree to the last bit. Nothing here knows about FMI.
"""
from __future__ import annotations

import ctypes

import numpy as np

from .. import jit as _jit
from ..contact.compiled import CSR, StepCoefficients
from ..contact.laws import MAX_ACTIVE_SET_PASSES
from .kernel_args import Axles, BridgeArrays, ContactFactors, Correction, DeckArrays, History, MapWork, csr_arrays
from .served_irregularity import UNSUPPORTED, evaluate_inlined, irregularity_arrays
from .served_layout import (  # noqa: F401  (the layouts are part of this module's interface)
    AFFINE, FACTORED, HEADER, HIST_H, HIST_VALID, LAZY, MAP_H, MAP_HEADER, MAP_KIND, MAP_VALID, PENDING, T,
    BridgeLayout, BridgeViews, MapLayout, MapViews,
)


# --- the context: addresses and shapes of the arrays, one slot of SLOT int64 each --------------
SLOT = 5
(A_WORK, A_CACHE, A_BUF, A_JAC, A_CTL, A_PARAMS, A_MC_P, A_MC_I, A_MC_D, A_BAND, A_PERM, A_ZT, A_DECK_P,
 A_DECK_I, A_DECK_D, A_ENDS, A_INDEX, A_DMAP, A_DD, A_S, A_WINDOW, A_U, A_RHS, A_TMP, A_CORR, A_R_P, A_R_I,
 A_R_D, A_C_ROWS, A_C_SPAN, A_C_COL, A_C_SIGN, A_RESID, A_ZDD, A_MW, A_RR, A_Y, A_YT, A_Q, A_DV, A_P3, A_H, A_M,
 A_MRHS, A_IRR_P, A_IRR_B, A_IRR_T,
 # unilateral contact (``served_unilateral``): SettleWork, the start and kept sets, the outputs
 A_ON, A_SRHS, A_RAIL, A_TT, A_SW, A_CH, A_START, A_AIRB, A_YU) = range(56)
N_ARRAYS = 56
#: Integers after the array slots: n, K, first response value reference, responses, deck DOFs n,
#: the irregularity's kind (``served_irregularity``; UNSUPPORTED: Python evaluates it), the
#: irregularity under the slots given by the caller for the next map (1) or not (0), the
#: offset of the factored map in the map array (:attr:`MapLayout.factored`), the first value
#: reference of the ``airborne`` outputs and the active set's solves allowed (unilateral contact).
(I_N, I_K, I_LAZY_FROM, I_NRESP, I_DECK_N, I_IRR, I_RR_GIVEN, I_FACTORED, I_AIR_FROM,
 I_PASSES) = (N_ARRAYS * SLOT + i for i in range(10))
CTX_SIZE = N_ARRAYS * SLOT + 10
#: The float parameters: the served step (s), the deck end tolerance (m), then StepCoefficients.
P_H, P_TOL, P_COEF = 0, 1, 2


def _slot(ctx: np.ndarray, i: int, a: np.ndarray | None) -> None:
    if a is None:
        return
    if not a.flags.c_contiguous or a.dtype not in (np.float64, np.int64, np.int32, np.bool_):
        raise ValueError(f"array {i} of the bridge context: expected C-contiguous float64 / int64 / int32 / bool")
    ctx[i * SLOT] = a.ctypes.data
    ctx[i * SLOT + 1 : i * SLOT + 1 + a.ndim] = a.shape


if _jit.available():
    from numba import carray as _carray
    from numba import cfunc as _cfunc
    from numba import types as _types

    from .coupled_kernels import _band_solve, _csr_matvec, _deck_correction, _history, deck_block
    from .partitioned_kernels import SINGULAR
    from .partitioned_kernels import responses as _responses
    from .partitioned_kernels import wheel_factors as _wheel_factors
    from .partitioned_kernels import wheel_jacobian as _wheel_jacobian
    from .partitioned_kernels import wheel_outputs as _wheel_outputs

    _pointer = _jit.pointer

    _jitted = _jit.jit_inlined

    @_jitted
    def _f1(c, i):
        return _carray(_pointer(c[i * SLOT]), (c[i * SLOT + 1],), np.float64)

    @_jitted
    def _f2(c, i):
        return _carray(_pointer(c[i * SLOT]), (c[i * SLOT + 1], c[i * SLOT + 2]), np.float64)

    @_jitted
    def _i1(c, i):
        return _carray(_pointer(c[i * SLOT]), (c[i * SLOT + 1],), np.int64)

    @_jitted
    def _i2(c, i):
        return _carray(_pointer(c[i * SLOT]), (c[i * SLOT + 1], c[i * SLOT + 2]), np.int64)

    @_jitted
    def _f3(c, i):
        return _carray(_pointer(c[i * SLOT]), (c[i * SLOT + 1], c[i * SLOT + 2], c[i * SLOT + 3]), np.float64)

    @_jitted
    def _map_work(c):
        K = c[I_K]
        dd = _carray(_pointer(c[A_DD * SLOT]), (1, K, 4), np.int64)
        S = _carray(_pointer(c[A_S * SLOT]), (1, 3, K, 4), np.float64)
        return MapWork(dd, S, _i2(c, A_WINDOW), _f2(c, A_Y), _f2(c, A_YT), _f3(c, A_Q), _f2(c, A_DV), _f3(c, A_P3),
                       _f3(c, A_H), _f2(c, A_M), _f1(c, A_MRHS), _f1(c, A_U))

    @_jitted
    def _deck(c, p):
        return DeckArrays(_f2(c, A_ENDS), _i2(c, A_INDEX), _i1(c, A_DMAP), c[I_DECK_N], p[P_TOL])

    @_jitted
    def _csr(c, i):
        return CSR(_i1(c, i), _i1(c, i + 1), _f1(c, i + 2))

    @_jitted
    def _coef(p):
        return StepCoefficients(p[P_COEF], p[P_COEF + 1], p[P_COEF + 2], p[P_COEF + 3], p[P_COEF + 4],
                                p[P_COEF + 5], p[P_COEF + 6], p[P_COEF + 7], p[P_COEF + 8], p[P_COEF + 9])

    @_jitted
    def _finish(c, work, p):
        """The end state of the pending step, in place (``d = d* - Keff^-1 N_b^T F_c``, then the
        integrator's ``d' = cv d + hv``, ``d'' = ca d + ha``), as ``partitioned_kernels.finish``."""
        n, K = c[I_N], c[I_K]
        b = HEADER
        e = b + 6 * n
        x, F = work[e : e + K], work[e + K : e + 2 * K]
        dd = _carray(_pointer(c[A_DD * SLOT]), (1, K, 4), np.int64)
        S = _carray(_pointer(c[A_S * SLOT]), (1, 3, K, 4), np.float64)
        window = _i2(c, A_WINDOW)
        deck_block(x.reshape(1, K), _f2(c, A_ENDS), _i2(c, A_INDEX), _i1(c, A_DMAP), c[I_DECK_N], p[P_TOL], dd, S,
                   window)
        corr = _f1(c, A_CORR)
        _deck_correction(dd[0], S[0, 0], F, window[0, 0], window[0, 1], _f2(c, A_ZT), _f1(c, A_U), corr)
        ca, cv = p[P_COEF], p[P_COEF + 1]
        for i in range(n):
            di = work[b + 5 * n + i] - corr[i]
            work[b + i] = di
            work[b + n + i] = cv * di + work[b + 4 * n + i]
            work[b + 2 * n + i] = ca * di + work[b + 3 * n + i]
        work[PENDING] = 0.0
        work[HIST_VALID] = 0.0

    @_jitted
    def _history_into(c, work, p):
        """``ha, hv`` of the state and ``d* = -Keff^-1 (M ha + C hv)``, in place, as
        ``partitioned_kernels.history``."""
        n = c[I_N]
        b = HEADER
        d, v, a = work[b : b + n], work[b + n : b + 2 * n], work[b + 2 * n : b + 3 * n]
        hah = work[b + 3 * n : b + 5 * n]
        _history(_coef(p), d, v, a, hah[:n], hah[n:])
        rhs = _f1(c, A_RHS)
        _csr_matvec(_csr(c, A_MC_P), hah, rhs, -1.0, False)
        _band_solve(_f2(c, A_BAND), _i1(c, A_PERM), rhs, work[b + 5 * n : b + 6 * n], _f1(c, A_TMP))
        work[HIST_VALID] = 1.0
        work[HIST_H] = p[P_H]

    @_jit.compiled_body
    def _finish_body(ctx):
        """0 after the end state of a pending step of the served size (or nothing pending), else 1."""
        c = _carray(ctx, (CTX_SIZE,), np.int64)
        work, p = _f1(c, A_WORK), _f1(c, A_PARAMS)
        if work[PENDING] != 0.0:
            if work[HIST_H] != p[P_H]:
                return 1
            _finish(c, work, p)
        return 0

    @_jit.compiled_body
    def _complete_body(ctx):
        """0 after :func:`_finish_body` and the history, for a state of the served step; else 1
        (nothing changed: a history kept for another step size is the caller's)."""
        c = _carray(ctx, (CTX_SIZE,), np.int64)
        work, p = _f1(c, A_WORK), _f1(c, A_PARAMS)
        if work[HIST_H] != p[P_H]:
            return 1
        if work[PENDING] != 0.0:
            _finish(c, work, p)
        if work[HIST_VALID] == 0.0:
            _history_into(c, work, p)
        return 0

    @_jitted
    def _same_bits(a, b):
        """Whether two float arrays hold the same bits (as ``np.array_equal`` of int64 views)."""
        ia, ib = a.view(np.int64), b.view(np.int64)
        for i in range(ia.shape[0]):
            if ia[i] != ib[i]:
                return False
        return True

    @_jitted
    def _factors(c, cache):
        """The factored map's views of the map array (``ContactFactors``) and its Jacobian rows."""
        K, f = c[I_K], c[I_FACTORED]
        kk = K * K
        return (ContactFactors(cache[f : f + 3 * kk].reshape(3, K, K), cache[f + 3 * kk : f + 4 * kk].reshape(K, K),
                               cache[f + 4 * kk : f + 4 * kk + K].view(np.int64),
                               cache[f + 4 * kk + K : f + 4 * kk + 5 * K]),
                cache[f + 4 * kk + 5 * K : f + 6 * kk + 5 * K].reshape(2 * K, K))

    @_jitted
    def _rail_inputs(c, work, buf):
        """The bridge's arrays, the state's history and the slots' axles (positions, speeds,
        masses and the irregularity under them: compiled, or given by the caller) of a step's map."""
        n, K = c[I_N], c[I_K]
        x = buf[:K]
        rr = _f2(c, A_RR)
        if c[I_RR_GIVEN] == 0:
            ip, ib, it = _f1(c, A_IRR_P), _f1(c, A_IRR_B), _f3(c, A_IRR_T)
            for j in range(K):
                rr[0, j], rr[1, j], rr[2, j] = evaluate_inlined(c[I_IRR], ip, ib, it, x[j])
        c[I_RR_GIVEN] = 0
        b = HEADER
        hist = History(work[b + 4 * n : b + 5 * n], work[b + 3 * n : b + 4 * n], work[b + 5 * n : b + 6 * n])
        bridge = BridgeArrays(_csr(c, A_MC_P), _f2(c, A_BAND), _i1(c, A_PERM), _f2(c, A_ZDD), _f2(c, A_ZT),
                              _csr(c, A_DECK_P))
        return bridge, hist, Axles(x, buf[K : 2 * K], _f1(c, A_MW), rr[0], rr[1], rr[2])

    @_jitted
    def _make_map(c, work, cache, p, buf, h):
        """The step's contact system factored (``partitioned_kernels.wheel_factors``) for the current
        history and slot positions and speeds into the map array, with the irregularity compiled
        (or given by the caller), and its Jacobian rows where the outputs have them; False if singular."""
        K = c[I_K]
        bridge, hist, axles = _rail_inputs(c, work, buf)
        cache[MAP_VALID] = 0.0
        f, J = _factors(c, cache)
        w = _map_work(c)
        if _wheel_factors(_coef(p), bridge, _deck(c, p), hist, axles, w, f) == SINGULAR:
            return False
        if c[A_JAC * SLOT] != 0:  # Q is free once H is made: the Jacobian's work space
            _wheel_jacobian(f, w.Q.reshape(3 * K * K)[: 2 * K * K].reshape(K, 2 * K), J)
        _key_map(c, work, cache, buf, h, FACTORED)
        cache[MAP_VALID] = 1.0
        return True

    @_jitted
    def _begin_step(c, work, p, buf, h):
        """Whether a step of ``h`` (s) from the value buffer's inputs is one to take here (the
        served size, finite inputs, nothing pending of another size); if so the pending end state
        and the history of this size are completed first (as the Python step does first)."""
        K = c[I_K]
        if h != p[P_H] or (work[PENDING] != 0.0 and work[HIST_H] != h):
            return False
        s = 0.0
        for i in range(3 * K):
            s += buf[i] * buf[i]
        if not np.isfinite(s):
            return False
        if work[PENDING] != 0.0:
            _finish(c, work, p)
        if work[HIST_VALID] == 0.0 or work[HIST_H] != h:
            _history_into(c, work, p)
        return True

    @_jitted
    def _map_key_holds(c, work, cache, buf, h, kind):
        """Whether the map array holds a map of ``kind`` for this step: its size, the slots'
        positions and speeds and the history itself (a restored state may bring another)."""
        n, K = c[I_N], c[I_K]
        m = MAP_HEADER
        return (cache[MAP_VALID] != 0.0 and cache[MAP_KIND] == kind and cache[MAP_H] == h
                and _same_bits(buf[: 2 * K], cache[m : m + 2 * K])
                and _same_bits(work[HEADER + 3 * n : HEADER + 6 * n], cache[m + 2 * K : m + 2 * K + 3 * n]))

    @_jitted
    def _key_map(c, work, cache, buf, h, kind):
        """The key of :func:`_map_key_holds` into the map array (valid once the map is made)."""
        n, K = c[I_N], c[I_K]
        m = MAP_HEADER
        for i in range(2 * K):
            cache[m + i] = buf[i]
        for i in range(3 * n):
            cache[m + 2 * K + i] = work[HEADER + 3 * n + i]
        cache[MAP_H] = h
        cache[MAP_KIND] = kind

    @_jitted
    def _end_step(c, work, t, h):
        """The flags of a step taken: time, pending end state, stale responses (here and in the
        front library)."""
        work[T] = t + h
        work[PENDING] = 1.0
        work[LAZY] = 1.0
        if c[A_CTL * SLOT] != 0:  # the front library's "lazy outputs stale"
            _carray(_pointer(c[A_CTL * SLOT]), (4,), np.int32)[1] = 1

    @_jit.compiled_body
    def _step_body(ctx, t, h):
        """0 after the outputs of a step of the served size, else 1.

        A pending end state and the history are completed first where they are of this step size
        (as the Python step does first); a step declined has changed nothing else.
        """
        c = _carray(ctx, (CTX_SIZE,), np.int64)
        work, cache, p, buf = _f1(c, A_WORK), _f1(c, A_CACHE), _f1(c, A_PARAMS), _f1(c, A_BUF)
        n, K = c[I_N], c[I_K]
        if not _begin_step(c, work, p, buf, h):
            return 1
        if not _map_key_holds(c, work, cache, buf, h, FACTORED):
            if (c[I_IRR] == UNSUPPORTED and c[I_RR_GIVEN] == 0) or not _make_map(c, work, cache, p, buf, h):
                return 1
        f, J = _factors(c, cache)
        out = buf[3 * K : 7 * K]
        _wheel_outputs(f, buf[2 * K : 3 * K], out)
        if c[A_JAC * SLOT] != 0:
            jac = _f2(c, A_JAC)
            for r in range(2 * K):
                for j in range(K):
                    jac[r, j] = J[r, j]
        w = HEADER + 6 * n
        for j in range(K):
            work[w + j] = buf[j]
            work[w + K + j] = out[3 * K + j]
        _end_step(c, work, t, h)
        return 0

    @_jit.compiled_body
    def _responses_body(ctx):
        """0 after the responses of the current state (the pending step finished), else 1."""
        c = _carray(ctx, (CTX_SIZE,), np.int64)
        work, p, buf = _f1(c, A_WORK), _f1(c, A_PARAMS), _f1(c, A_BUF)
        n, K = c[I_N], c[I_K]
        if work[PENDING] != 0.0:
            if work[HIST_H] != p[P_H]:
                return 1
            _finish(c, work, p)
        e = HEADER + 6 * n
        lo, nr = c[I_LAZY_FROM], c[I_NRESP]
        corr = Correction(_i1(c, A_C_ROWS), _f2(c, A_C_SPAN), _i1(c, A_C_COL), _f1(c, A_C_SIGN))
        _responses(_csr(c, A_R_P), corr, _f2(c, A_RESID), _deck(c, p), work[HEADER : HEADER + n], work[e : e + K],
                   work[e + K : e + 2 * K], _map_work(c), buf[lo : lo + nr])
        work[LAZY] = 0.0
        if c[A_CTL * SLOT] != 0:
            _carray(_pointer(c[A_CTL * SLOT]), (4,), np.int32)[1] = 0
        return 0


_CFUNCS: dict = {}  # name -> cfunc, compiled (or loaded from the cache) at the first use


def _cfunc_of(name: str):
    fn = _CFUNCS.get(name)
    if fn is None and _jit.available():
        if name == "step":
            fn = _cfunc(_types.int32(_types.voidptr, _types.float64, _types.float64), cache=True, nogil=True,
                       fastmath=_jit.FASTMATH)(_step_body)
        else:
            body = {"finish": _finish_body, "complete": _complete_body, "responses": _responses_body}[name]
            fn = _cfunc(_types.int32(_types.voidptr), cache=True, nogil=True, fastmath=_jit.FASTMATH)(body)
        _CFUNCS[name] = fn
    return fn


def available() -> bool:
    """Whether the served functions can be compiled here (numba)."""
    return _jit.available()


#: The served functions: ``int step(void *ctx, double t, double h)`` and ``int f(void *ctx)`` for the
#: others (the unilateral step, ``served_unilateral``, has the step's signature: :meth:`ServedBridge.bind`).
FUNCTIONS = ("step", "finish", "complete", "responses")
_STEP = ctypes.CFUNCTYPE(ctypes.c_int32, ctypes.c_void_p, ctypes.c_double, ctypes.c_double)
_CALL = ctypes.CFUNCTYPE(ctypes.c_int32, ctypes.c_void_p)


def _own_arrays(op, coef, deck, recorder, irr, K: int, m_w) -> dict:
    """The context's own arrays by slot: parameters, work space, responses, irregularity, ``m_w``."""
    n, n_dd = op.n, op.n_dd
    n_resp = recorder.R.shape[0]
    residual = recorder.residual if recorder.residual is not None else np.zeros((0, n_resp))
    w = MapWork.of(K, n_dd)
    m_w = np.ascontiguousarray(m_w, dtype=float)
    if m_w.shape != (K,):
        raise ValueError(f"m_w of shape {m_w.shape}: expected ({K},)")
    return {A_PARAMS: np.array([coef.h, deck.tol, *coef], dtype=float), A_DD: w.dd, A_S: w.S, A_WINDOW: w.window,
            A_U: w.u, A_Y: w.Y, A_YT: w.Yt, A_Q: w.Q, A_DV: w.dv, A_P3: w.P3, A_H: w.H, A_M: w.M, A_MRHS: w.rhs,
            A_RHS: np.zeros(n), A_TMP: np.zeros(n), A_CORR: np.zeros(n), A_MW: m_w.copy(), A_RR: np.zeros((3, K)),
            A_ON: np.zeros(K, dtype=np.int64), A_SRHS: np.zeros(K), A_RAIL: np.zeros(2 * K), A_TT: np.zeros((K, 2 * K)),
            A_SW: np.zeros(K, dtype=np.bool_), A_CH: np.zeros(K, dtype=np.bool_), A_START: np.zeros(K, dtype=np.bool_),
            A_AIRB: np.zeros(K, dtype=np.bool_), A_YU: np.zeros(4 * K),
            A_RESID: np.ascontiguousarray(residual, dtype=float), A_IRR_P: irr.params, A_IRR_B: irr.breaks,
            A_IRR_T: irr.table, "R": csr_arrays(recorder.R), "corr": Correction.of(recorder.correction)}


class ServedBridge:
    """The context of the served functions for one bridge instance, and their addresses.

    Parameters
    ----------
    stepper : BridgeStepper
        Of the served step size, compiled (``stepper.compiled``).
    recorder : ResponseRecorder
        The monitored responses (its ``R``, point-load correction and residual).
    work, cache : ndarray
        The state array (:class:`BridgeLayout`) and the map array (:class:`MapLayout`).
    buf : ndarray
        The value buffer: inputs ``x, v, F`` at ``[0, 3K)``, outputs ``z, zd, zdd, F_c`` at
        ``[3K, 7K)``, the responses at ``[lazy_from, lazy_from + n_resp)``.
    jac : ndarray (2K, K) or None
        The step Jacobian outputs (rows ``z, zd`` of ``A``), or None.
    ctl : ndarray of int32 (4,) or None
        The front library's control integers (the second: lazy outputs stale), or None.
    K, lazy_from : int
    m_w : ndarray (K,)
        Wheelset masses, kg.
    air_from : int
        Index in ``buf`` of the ``airborne`` outputs (K), for the unilateral step; -1: none (it declines).

    The arrays must stay in place while the context is used (this object keeps them alive).
    """

    def __init__(self, stepper, recorder, work, cache, buf, jac, ctl, K: int, lazy_from: int, m_w,
                 air_from: int = -1):
        args = stepper.compiled_arguments
        if args is None or not available():
            raise ValueError("served bridge functions need numba and a compiled bridge step")
        coef, bridge, deck = args
        n = stepper.op.n
        if work.shape != (BridgeLayout(n, K).size,) or cache.shape != (MapLayout(n, K).size,):
            raise ValueError("state or map array of another layout")
        n_resp = recorder.R.shape[0]
        if lazy_from + n_resp > buf.shape[0] or 7 * K > buf.shape[0]:
            raise ValueError("value buffer too short for the outputs and responses")
        irr = irregularity_arrays(stepper.irr)
        own = _own_arrays(stepper.op, coef, deck, recorder, irr, K, m_w)
        R, corr = own.pop("R"), own.pop("corr")
        arrays = {A_WORK: work, A_CACHE: cache, A_BUF: buf, A_JAC: jac, A_CTL: ctl,
                  A_MC_P: bridge.mc.indptr, A_MC_I: bridge.mc.indices, A_MC_D: bridge.mc.data, A_BAND: bridge.band,
                  A_PERM: bridge.perm, A_ZT: bridge.ZT, A_ZDD: bridge.Zdd, A_DECK_P: bridge.deck.indptr,
                  A_DECK_I: bridge.deck.indices, A_DECK_D: bridge.deck.data, A_ENDS: deck.ends, A_INDEX: deck.index,
                  A_DMAP: deck.dmap, A_R_P: R.indptr, A_R_I: R.indices, A_R_D: R.data, A_C_ROWS: corr.rows,
                  A_C_SPAN: corr.span, A_C_COL: corr.column, A_C_SIGN: corr.sign, **own}
        ctx = np.zeros(CTX_SIZE, dtype=np.int64)
        for i, a in arrays.items():
            _slot(ctx, i, a)
        ctx[I_N], ctx[I_K], ctx[I_LAZY_FROM], ctx[I_NRESP], ctx[I_DECK_N] = n, K, lazy_from, n_resp, deck.n
        ctx[I_IRR] = irr.kind
        ctx[I_FACTORED] = MapLayout(n, K).factored
        ctx[I_AIR_FROM], ctx[I_PASSES] = int(air_from), MAX_ACTIVE_SET_PASSES
        self.h = float(coef.h)
        #: Whether the step makes its map itself (the irregularity compiled), else it declines a new map.
        self.makes_maps = irr.kind != UNSUPPORTED
        self.ctx = ctx
        self._keep = (arrays, R, corr)
        self._calls: dict = {}  # ctypes callers, made at the first call (ustep is compiled only where used)

    @property
    def context(self) -> int:
        """Address of the context (``void *ctx`` of the functions)."""
        return int(self.ctx.ctypes.data)

    @staticmethod
    def address(name: str) -> int:
        """Address of the served function ``name`` (one of :data:`FUNCTIONS`)."""
        return int(_cfunc_of(name).address)

    def call(self, name: str, *args) -> int:
        """Call a served function from Python (the same machine code a C caller runs)."""
        fn = self._calls.get(name)
        if fn is None:
            fn = self._calls[name] = (_STEP if name == "step" else _CALL)(self.address(name))
        return fn(self.context, *args)

    def bind(self, name: str, address: int) -> None:
        """A step function of another module over this context (the step's signature), callable as ``name``."""
        self._calls[name] = _STEP(address)

    def step_with_irregularity(self, rr, t: float, h: float) -> int:
        """``step`` with the irregularity under the slots given (``rr``: ``r, r', r''``, each (K,);
        m, -, 1/m), for an irregularity the compiled step does not evaluate (a user's class)."""
        self._keep[0][A_RR][:] = rr
        self.ctx[I_RR_GIVEN] = 1
        try:
            return self.call("step", t, h)
        finally:
            self.ctx[I_RR_GIVEN] = 0
