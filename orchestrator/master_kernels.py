"""The FMI master's communication steps as one compiled call (numba): FMI calls by address.

:func:`steps` runs a run of whole steps of the master (:mod:`.master`) over FMI 2.0 slaves whose
C functions it calls through their addresses (:mod:`.fmi_calls`): per step the wheels' positions
set on the bridge, the states saved (iterating schemes), the Gauss-Seidel iteration of
:class:`~.coupling.lean.LeanCoupling` (restore, set, doStep, get of the bridge and of every
vehicle, the algebra of :func:`~.coupling.lean_kernels.iteration`, the Jacobians read where
Newton asks for them), the acceptance and the prediction, then the recording into preallocated
rows. The operations and FMI calls are those of the Python path, in the same order, so the
results are the same to the bit; :mod:`.master_compiled` prepares the arrays and turns a
stopping code into the Python path's error.

The arguments are grouped in tuples of arrays:

``fmi``: ``(fns, comps, states, refs, seg, timer)``: per slave (row 0 the bridge, then the
vehicles) the addresses of :data:`~.fmi_calls.SLOTS`, the component pointer and the saved
state's handle (0: none); all value references and the ``[start, end)`` of each group
(:data:`B_XV` ...); ``timer = (ctl, ts, spent, counts)`` times the FMI calls for a profile
when ``ctl = [address of clock_gettime, clock id]`` has an address (else 0: no timing):
``spent`` (2, 6) adds up the ns in each call of :data:`~.fmi_calls.SLOTS`, the bridge's (row 0)
and the vehicles', ``counts`` (2, 6) the calls.

``exb``: ``(offs, w_index, xv, xv_end, y, F, rec, work)``: the vehicles' first slots, where each
vehicle's rail motion sits in ``y``, and the master's buffers (:class:`~.master_exchange.Exchange`).

``ln``: ``(x, Ft, r, Jv, Jb, Jb_flat, M, piv, d, hist, state, opts, out, counters)``: the
arrays of :class:`~.coupling.lean.LeanCoupling`; ``counters`` holds the history's rows, whether
the vehicles' Jacobian was read, the prediction order and whether the scheme iterates.

``rec_out``: ``(R, Fc, X, A, iterations, converged, reached, deck)``: the rows of responses,
contact forces, slot positions and airborne flags (``A`` has no columns without unilateral
contact), the master's per-step arrays, the slots seen on the deck and ``deck = [lo, hi, on]``.
"""
from __future__ import annotations

import math

from trainbridge.fmus.interface import RAIL_SIGNALS
from trainbridge.models import jit as _jit

from . import fmi_calls as fc
from . import kernel_cache  # noqa: F401 (cached by the content of every kernel source)
from .coupling import lean_kernels as lk

#: Groups of value references in ``seg``: the bridge's, then four per vehicle from :data:`V0`.
B_XV, B_F, B_OUT, B_REC, B_J, V0 = 0, 1, 2, 3, 4, 5
V_IN, V_F, V_XV, V_J = 0, 1, 2, 3
#: Stopping codes of :func:`steps` (``info[I_CODE]``).
DONE, FMI_STATUS, BRIDGE_NON_FINITE, BAD_FORCE, RECORD_NON_FINITE, RESIDUAL_NON_FINITE, SINGULAR, AT_LIMIT = range(8)
#: Layout of ``info``: code, steps completed, rows written, then where a call failed (slave,
#: call of :data:`~.fmi_calls.SLOTS`, status, phase of :data:`SAVING` ...), the iterations
#: of the step and 1 if the step was accepted at the iteration limit (a warning to log).
I_CODE, I_DONE, I_ROWS, I_SLAVE, I_CALL, I_STATUS, I_PHASE, I_IT, I_WARN = range(9)
N_INFO = 9
#: Phases of a step, for the step and time a message names: saving, coupling, recording.
SAVING, COUPLING, RECORDING = 0, 1, 2
#: Rail signals per slot (z, zd).
N_RAIL = len(RAIL_SIGNALS)


def _compiled(fn):
    # no fastmath: the operations of the Python path with the same roundings
    return _jit.njit(cache=True, nogil=True)(fn) if _jit.njit is not None else fn


@_compiled
def _failed(status, info, slave, call, phase):
    """Whether ``status`` ends the step (fmi2Discard or worse); if so, say where in ``info``."""
    if status <= 1:
        return False
    info[I_SLAVE], info[I_CALL], info[I_STATUS], info[I_PHASE] = slave, call, status, phase
    info[I_CODE] = FMI_STATUS
    return True


@_compiled
def _clock(fmi):
    """The profile's clock, ns (0 when the calls are not timed)."""
    ctl, ts = fmi[5][0], fmi[5][1]
    if ctl[0] == 0:
        return 0
    fc.clock_call(ctl[0], ctl[1], ts)
    return ts[0] * 1_000_000_000 + ts[1]


@_compiled
def _spent(fmi, s, call, t0):
    """Add the time since ``t0`` (of :func:`_clock`) to slave ``s``'s ``call``."""
    ctl, _, spent, counts = fmi[5]
    if ctl[0] != 0:
        spent[min(s, 1), call] += _clock(fmi) - t0
        counts[min(s, 1), call] += 1


@_compiled
def clock_cost(timer, n):
    """The mean time of one reading of ``timer``'s clock over ``n`` readings, ns."""
    fmi = (0, 0, 0, 0, 0, timer)
    t0 = _clock(fmi)
    for _ in range(n - 1):
        _clock(fmi)
    return (_clock(fmi) - t0) / n


@_compiled
def _real(fmi, s, call, group, values, info, phase):
    """``call`` (:data:`~.fmi_calls.SET_REAL` or ``GET_REAL``) of slave ``s``'s value references of
    ``group`` with ``values``; whether it failed (then ``info`` says where)."""
    fns, comps, _, refs, seg, _ = fmi
    t0 = _clock(fmi)
    st = fc.real_call(fns[s, call], comps[s], refs[seg[group, 0] : seg[group, 1]], values)
    _spent(fmi, s, call, t0)
    return _failed(st, info, s, call, phase)


@_compiled
def _state(fmi, s, call):
    """``call`` (:data:`~.fmi_calls.SET_STATE`, ``GET_STATE`` or ``FREE_STATE``) of slave ``s``'s state."""
    fns, comps, states = fmi[0], fmi[1], fmi[2]
    t0 = _clock(fmi)
    if call == fc.SET_STATE:
        st = fc.state_call(fns[s, call], comps[s], states[s])
    else:
        st = fc.state_ref_call(fns[s, call], comps[s], states, s)
    _spent(fmi, s, call, t0)
    return st


@_compiled
def _restore_step(fmi, s, group, values, t, h, restore, info):
    """Restore slave ``s`` (if ``restore``), set ``values`` to ``group``, step it from ``t`` by ``h``."""
    fns, comps = fmi[0], fmi[1]
    if restore and _failed(_state(fmi, s, fc.SET_STATE), info, s, fc.SET_STATE, COUPLING):
        return False
    if _real(fmi, s, fc.SET_REAL, group, values, info, COUPLING):
        return False
    t0 = _clock(fmi)
    st = fc.step_call(fns[s, fc.DO_STEP], comps[s], t, h)
    _spent(fmi, s, fc.DO_STEP, t0)
    return not _failed(st, info, s, fc.DO_STEP, COUPLING)


@_compiled
def _save(fmi, info):
    """Every slave's state saved, the one saved before freed first (as :meth:`FmpySlave.save`)."""
    states = fmi[2]
    for s in range(states.shape[0]):
        if states[s] != 0:
            st = _state(fmi, s, fc.FREE_STATE)
            states[s] = 0
            if _failed(st, info, s, fc.FREE_STATE, SAVING):
                return False
        if _failed(_state(fmi, s, fc.GET_STATE), info, s, fc.GET_STATE, SAVING):
            states[s] = 0  # nothing saved, whatever the call left there
            return False
    return True


@_compiled
def _sum_squares(a):
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i] * a[i]
    return s


@_compiled
def _halves(fmi, exb, x, t, h, restore, max_force, info):
    """The bridge (forces ``x`` -> rail motion ``y``) and every vehicle (``y`` -> forces ``F``)."""
    offs, w_index, _, _, y, F, _, work = exb
    if not _restore_step(fmi, 0, B_F, x, t, h, restore, info) or _real(fmi, 0, fc.GET_REAL, B_OUT, y, info, COUPLING):
        return False
    if not math.isfinite(_sum_squares(y)):
        info[I_CODE] = BRIDGE_NON_FINITE
        return False
    nv = offs.shape[0] - 1
    for j in range(nv):
        n = N_RAIL * (offs[j + 1] - offs[j])
        for i in range(n):
            work[i] = y[w_index[N_RAIL * offs[j] + i]]
        if not _restore_step(fmi, j + 1, V0 + 4 * j + V_IN, work[:n], t, h, restore, info):
            return False
    for j in range(nv):
        if _real(fmi, j + 1, fc.GET_REAL, V0 + 4 * j + V_F, F[offs[j] : offs[j + 1]], info, COUPLING):
            return False
    for i in range(F.shape[0]):
        if not abs(F[i]) <= max_force:  # NaN fails it
            info[I_CODE] = BAD_FORCE
            return False
    return True


@_compiled
def _read_jacobians(fmi, exb, ln, info):
    """The vehicles' Jacobian into the block diagonal of ``Jv`` (once), the bridge's into ``Jb``."""
    offs, work = exb[0], exb[7]
    Jv, Jb_flat, counters = ln[3], ln[5], ln[13]
    K = offs[-1]
    if counters[1] == 0:
        for j in range(offs.shape[0] - 1):
            a, na = offs[j], offs[j + 1] - offs[j]
            block = work[: N_RAIL * na * na]
            if _real(fmi, j + 1, fc.GET_REAL, V0 + 4 * j + V_J, block, info, COUPLING):
                return False
            for q in range(N_RAIL):
                for r in range(na):
                    for c in range(na):
                        Jv[a + r, q * K + a + c] = block[(q * na + r) * na + c]
        counters[1] = 1
    return not _real(fmi, 0, fc.GET_REAL, B_J, Jb_flat, info, COUPLING)


@_compiled
def _couple(fmi, exb, ln, t, h, fail_at_limit, max_force, info):
    """One communication step's coupling as :meth:`LeanCoupling.step`; False if it stopped."""
    x, Ft, r, Jv, Jb, _, M, piv, d, hist, state, opts, out, counters = ln
    F = exb[5]
    iterates = counters[3] != 0
    it, code = 0, lk.UPDATED
    while code == lk.UPDATED:
        it += 1
        info[I_IT] = it
        if not _halves(fmi, exb, x, t, h, iterates and it > 1, max_force, info):
            return False
        for i in range(F.shape[0]):
            Ft[i] = F[i]
        if not iterates:
            code = lk.CONVERGED
            break
        code = lk.iteration(it, state, x, Ft, r, Jv, Jb, M, piv, d, opts, out)
        if code == lk.NEEDS_JACOBIAN:
            if not _read_jacobians(fmi, exb, ln, info):
                return False
            state[0] = lk.FRESH_JACOBIAN
            code = lk.iteration(it, state, x, Ft, r, Jv, Jb, M, piv, d, opts, out)
    if code == lk.NON_FINITE or code == lk.SINGULAR:
        info[I_CODE] = RESIDUAL_NON_FINITE if code == lk.NON_FINITE else SINGULAR
        return False
    if code != lk.CONVERGED:
        if fail_at_limit:
            info[I_CODE] = AT_LIMIT
            return False
        info[I_WARN] = 1
    counters[0] = lk.accept_and_predict(hist, counters[0], counters[2], Ft, x, state)
    return True


@_compiled
def _record(fmi, exb, rec_out, row, info):
    """Positions and speeds from the vehicles, the bridge's record, into row ``row``."""
    offs, xv, rec, work = exb[0], exb[2], exb[6], exb[7]
    R, Fc, X, A, _, _, reached, deck = rec_out
    K = offs[-1]
    for j in range(offs.shape[0] - 1):
        a, na = offs[j], offs[j + 1] - offs[j]
        if _real(fmi, j + 1, fc.GET_REAL, V0 + 4 * j + V_XV, work[: 2 * na], info, RECORDING):
            return False
        for i in range(na):
            xv[a + i] = work[i]
            xv[K + a + i] = work[na + i]
    if deck[2] != 0.0:
        for i in range(K):
            reached[i] = reached[i] or (xv[i] >= deck[0] and xv[i] <= deck[1])
    if _real(fmi, 0, fc.GET_REAL, B_REC, rec, info, RECORDING):
        return False
    if not math.isfinite(_sum_squares(rec)):
        info[I_CODE] = RECORD_NON_FINITE
        return False
    n_resp = R.shape[1]
    for i in range(K):
        Fc[row, i] = rec[i]
        X[row, i] = xv[i]
    for i in range(n_resp):
        R[row, i] = rec[K + i]
    for i in range(A.shape[1]):
        A[row, i] = rec[K + n_resp + i]
    return True


@_compiled
def steps(k0, k1, row0, h, fail_at_limit, max_force, fmi, exb, ln, rec_out, info):
    """Steps ``k0`` to ``k1 - 1`` (0-based; step ``k`` goes from ``k h`` to ``(k + 1) h``) into rows
    ``row0 ...``; stops early at a failure, after a step accepted at the iteration limit, or when
    the rows are full.

    Parameters
    ----------
    k0, k1 : int
    row0 : int
    h : float
        Communication step, s.
    fail_at_limit : bool
        ``on_nonconvergence = "fail"``: a step at the iteration limit stops before it is accepted.
    max_force : float
        The largest plausible wheelset force, N.
    fmi, exb, ln, rec_out : tuples
        See the module's docstring.
    info : ndarray of int64 (:data:`N_INFO`,)
        Out: the stopping code, the steps completed, the rows written and where it stopped.
    """
    offs, xv, xv_end = exb[0], exb[2], exb[3]
    iterations, converged = rec_out[4], rec_out[5]
    K = offs[-1]
    iterates = ln[13][3] != 0
    for i in range(N_INFO):
        info[i] = 0
    row = row0
    for k in range(k0, k1):
        t = k * h
        info[I_DONE] = k - k0  # steps completed so far
        for i in range(K):  # wheels at t + h: x + v h
            xv_end[i] = xv[K + i] * h
            xv_end[i] += xv[i]
            xv_end[K + i] = xv[K + i]
        if _real(fmi, 0, fc.SET_REAL, B_XV, xv_end, info, COUPLING):
            return
        if iterates and not _save(fmi, info):
            return
        if not _couple(fmi, exb, ln, t, h, fail_at_limit, max_force, info):
            return
        iterations[k + 1] = info[I_IT]
        converged[k + 1] = info[I_WARN] == 0
        if not _record(fmi, exb, rec_out, row, info):
            return
        row += 1
        info[I_ROWS] = row - row0
        info[I_DONE] = k + 1 - k0
        if info[I_WARN] != 0 or row == rec_out[0].shape[0]:
            return
