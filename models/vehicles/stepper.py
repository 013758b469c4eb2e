"""Vehicles stepped on their own, driven by the rail motion under their wheels.

:class:`VehicleStepper` takes the rail motion under the wheels at the end of a step
(``z, zd, zdd``) and returns the contact forces (eq. 9 with A20-A29 of Au, Wang & Cheung 2001).
The coupled solver condenses the vehicles with it, and the vehicle FMUs step with it. States are
plain tuples of arrays, passed in and returned: nothing is stored between steps.
"""
from __future__ import annotations

import math

import numpy as np

from .. import jit as _jit
from ..integrators import make_integrator
from .base import wheel_force
from .trains import TrainMatrices

#: The blocks of eq. (8) for one vehicle or a whole train (block-diagonal), SI units.
VehicleBlocks = TrainMatrices


class VehicleStepper:
    """Step vehicles whose wheels follow a prescribed vertical motion.

    With the wheel motion at the evaluation point of the step the upper DOFs solve
    ``(K_uu + ca M_uu + cv C_uu) q = -M_uu ha - C_uu hv - C_ul zd - K_ul z`` and the contact force is
    affine in the wheel motion: ``F = F0 + A_z z + A_zd zd + m_w zdd``.

    Parameters
    ----------
    blocks : VehicleBlocks
    h : float
        Step, s.
    integrator : str or object
        ``"newmark"`` (default) or ``"wilson"`` or an integrator instance.
    """

    def __init__(self, blocks: VehicleBlocks, h: float, integrator="newmark"):
        self.b = blocks
        self.h = float(h)
        self.scheme = make_integrator(integrator)
        ca, cv = self.scheme.coefficients(self.h)
        self.ca, self.cv = ca, cv
        nu = blocks.M_uu.shape[0]
        if nu:
            Ku = blocks.K_uu + ca * blocks.M_uu + cv * blocks.C_uu
            self.Ku_inv = np.linalg.inv(Ku)
        else:
            self.Ku_inv = np.zeros((0, 0))
        self.P = (cv * blocks.C_lu + blocks.K_lu) @ self.Ku_inv  # (na, nu)
        self.A_z = blocks.K_ll - self.P @ blocks.K_ul
        self.A_zd = blocks.C_ll - self.P @ blocks.C_ul
        self.n_upper, self.n_axles = nu, len(blocks.m_w)

    def initial_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """At rest in static equilibrium on rigid smooth track."""
        z = np.zeros(self.n_upper)
        return z, z.copy(), z.copy()

    def affine(self, state) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(F0, hu, hv, ha)``: the state-dependent part of the contact force and the histories."""
        q, qd, qdd = state
        hv, ha = self.scheme.history(q, qd, qdd, self.h)
        hu = -(self.b.M_uu @ ha + self.b.C_uu @ hv)
        F0 = self.b.static_loads + self.b.C_lu @ hv + self.P @ hu
        return F0, hu, hv, ha

    def step(self, state, z, zd, zdd):
        """Advance one step with the wheel motion at the evaluation point; return ``(state, F)``.

        ``F`` (N, compression positive) is the contact force at the evaluation point.
        """
        F0, hu, hv, ha = self.affine(state)
        F = F0 + self.A_z @ z + self.A_zd @ zd + self.b.m_w * zdd
        q_t = self.Ku_inv @ (hu - self.b.C_ul @ zd - self.b.K_ul @ z)
        new = self.scheme.finish(*state, q_t, self.cv * q_t + hv, self.ca * q_t + ha, self.h)
        return new, F

    def contact_force(self, state, z, zd, zdd) -> np.ndarray:
        """Contact force (N) of a state with the given wheel motion (eq. 9)."""
        q, qd, _ = state
        return wheel_force(self.b, q, qd, z, zd, zdd)


# --- the affine step of a consist of identical cars (the vehicle FMUs) ---------------------------
def affine_map(blocks: VehicleBlocks, h: float, integrator="newmark") -> np.ndarray:
    """The step map ``T (3 nu + 2 na + 1, na + 3 nu)`` of one car for step ``h`` (s).

    Row ``j < 3 nu`` is the response (forces, then ``q, qd, qdd``) to a unit state component,
    row ``3 nu + j`` to a unit ``z`` then ``zd`` component (no wheelset inertia: ``z'' = 0``,
    the bridge carries it), the last row the static loads (times the constant 1). Probed from
    :class:`VehicleStepper` with the static loads set apart.

    Raises
    ------
    ValueError
        If the map is not finite.
    """
    import dataclasses

    st = VehicleStepper(dataclasses.replace(blocks, static_loads=np.zeros_like(blocks.static_loads)), h, integrator)
    nu, na = st.n_upper, st.n_axles
    T = np.zeros((3 * nu + 2 * na + 1, na + 3 * nu))
    zero_u, zero_a = np.zeros(nu), np.zeros(na)
    for j in range(3 * nu):  # response to a unit state component
        e = np.zeros(3 * nu)
        e[j] = 1.0
        new, F = st.step((e[:nu], e[nu : 2 * nu], e[2 * nu :]), zero_a, zero_a, zero_a)
        T[j] = np.concatenate([F, *new])
    for j in range(2 * na):  # response to a unit wheel motion component
        e = np.zeros(2 * na)
        e[j] = 1.0
        new, F = st.step((zero_u, zero_u.copy(), zero_u.copy()), e[:na], e[na:], zero_a)
        T[3 * nu + j] = np.concatenate([F, *new])
    T[-1, :na] = blocks.static_loads
    if not np.all(np.isfinite(T)):
        raise ValueError(f"the vehicle's step map for h = {h!r} s is not finite")
    return T


def _affine_step(work, T, Y, w_in, F_out, x_out, n_upper, x_end, offsets):
    """One step of ``n`` identical cars by their affine map ``T``, over preallocated arrays.

    A linear one-step scheme makes a car's forces and end state affine in its state at ``t``
    and its wheel motion at ``t + h``: ``[F | q, qd, qdd](t + h) = [q, qd, qdd (t) | z, zd | 1] T``.

    Parameters
    ----------
    work : ndarray (rows, 3 nu + 2 na + 1)
        One row per car (rows >= n; spare rows are stepped too): the state part (the first
        ``3 nu`` columns) is updated in place, the wheel-motion part is overwritten from
        ``w_in``, the last column holds 1.
    T : ndarray (3 nu + 2 na + 1, na + 3 nu)
        The car's step map.
    Y : ndarray (rows, na + 3 nu)
        Work: the product.
    w_in : ndarray (2 n na,)
        ``z`` (m) then ``zd`` (m/s) of every axle, in train order.
    F_out : ndarray (n na,)
        Out: the cars' forces on their wheelsets, N.
    x_out : ndarray (n na,)
        Out: the axle positions ``x_end - offsets``, m.
    n_upper : int
        Upper DOFs of a car (``nu``).
    x_end : float
        Position of the leading axle at ``t + h``, m.
    offsets : ndarray (n na,)
        Distances of the axles behind the leading one, m.

    Returns
    -------
    bool
        False (and nothing changed) if an input is not finite.
    """
    s = 0.0
    for i in range(w_in.shape[0]):
        s += w_in[i] * w_in[i]
    if not math.isfinite(s):
        return False
    N, nu = F_out.shape[0], n_upper
    rows, cols = work.shape
    m = T.shape[1]
    na = m - 3 * nu
    n = N // na
    for c in range(n):
        for q in range(2):
            for a in range(na):
                work[c, 3 * nu + q * na + a] = w_in[q * N + c * na + a]
    for c in range(rows):
        for j in range(m):
            Y[c, j] = 0.0
        for k in range(cols):
            v = work[c, k]
            for j in range(m):
                Y[c, j] += v * T[k, j]
    for c in range(n):
        for a in range(na):
            F_out[c * na + a] = Y[c, a]
    for c in range(rows):
        for j in range(3 * nu):
            work[c, j] = Y[c, na + j]
    for i in range(N):
        x_out[i] = x_end - offsets[i]
    return True


def affine_step_reference(work, T, Y, w_in, F_out, x_out, n_upper, x_end, offsets):
    """:func:`affine_step` in numpy (one BLAS product): the reference, and the path without numba."""
    if not math.isfinite(float(np.dot(w_in, w_in))):
        return False
    N, nu = F_out.shape[0], n_upper
    na = T.shape[1] - 3 * nu
    n = N // na
    work[:n, 3 * nu : 3 * nu + 2 * na] = w_in.reshape(2, n, na).transpose(1, 0, 2).reshape(n, 2 * na)
    np.matmul(work, T, out=Y)
    F_out[:] = Y[:n, :na].ravel()
    work[:, : 3 * nu] = Y[:, na:]
    np.subtract(x_end, offsets, out=x_out)
    return True


#: The compiled :func:`_affine_step` (``models.jit``), or the numpy reference where numba is missing.
affine_step = _jit.jit(_affine_step) if _jit.available() else affine_step_reference


# --- the affine step served without Python (the vehicle FMUs' front library) ---------------------
#: Layout of the context of :func:`served_step`: an int64 array of addresses and sizes.
CTX_WORK, CTX_ROWS, CTX_COLS, CTX_T, CTX_T_ROWS, CTX_T_COLS, CTX_Y, CTX_W_IN, CTX_F, CTX_X, CTX_N, CTX_NU, \
    CTX_OFFSETS, CTX_PARAMS = range(14)
CTX_SIZE = 14


def step_context(work, T, Y, w_in, F_out, x_out, n_upper, offsets, params) -> np.ndarray:
    """The context of :func:`served_step` for the arrays of :func:`affine_step` (int64 array).

    ``params`` is a float64 array ``(x0, speed, h)``: the leading axle's start position (m), the
    speed (m/s) and the one step size (s) the map ``T`` is for. The arrays must stay alive and in
    place while the context is used (the caller keeps them).
    """
    for a in (work, T, Y, w_in, F_out, x_out, offsets, params):
        if a.dtype != np.float64 or not a.flags.c_contiguous:
            raise ValueError("step_context needs C-contiguous float64 arrays")
    ctx = np.zeros(CTX_SIZE, dtype=np.int64)
    ctx[CTX_WORK], ctx[CTX_ROWS], ctx[CTX_COLS] = work.ctypes.data, work.shape[0], work.shape[1]
    ctx[CTX_T], ctx[CTX_T_ROWS], ctx[CTX_T_COLS] = T.ctypes.data, T.shape[0], T.shape[1]
    ctx[CTX_Y], ctx[CTX_W_IN], ctx[CTX_F], ctx[CTX_X] = Y.ctypes.data, w_in.ctypes.data, F_out.ctypes.data, \
        x_out.ctypes.data
    ctx[CTX_N], ctx[CTX_NU] = F_out.shape[0], n_upper
    ctx[CTX_OFFSETS], ctx[CTX_PARAMS] = offsets.ctypes.data, params.ctypes.data
    return ctx


if _jit.available():
    from numba import carray as _carray
    from numba import cfunc as _cfunc
    from numba import types as _types

    _pointer = _jit.pointer


@_jit.compiled_body
def _served(ctx, t, h):
    """Body of :func:`served_step`: 0 after :func:`affine_step` of ``t + h``, 1 (nothing changed)
    for another step size or non-finite inputs."""
    c = _carray(ctx, (CTX_SIZE,), np.int64)
    p = _carray(_pointer(c[CTX_PARAMS]), (3,), np.float64)
    if h != p[2]:
        return 1
    rows, N = c[CTX_ROWS], c[CTX_N]
    work = _carray(_pointer(c[CTX_WORK]), (rows, c[CTX_COLS]), np.float64)
    T = _carray(_pointer(c[CTX_T]), (c[CTX_T_ROWS], c[CTX_T_COLS]), np.float64)
    Y = _carray(_pointer(c[CTX_Y]), (rows, c[CTX_T_COLS]), np.float64)
    w_in = _carray(_pointer(c[CTX_W_IN]), (2 * N,), np.float64)
    F = _carray(_pointer(c[CTX_F]), (N,), np.float64)
    x = _carray(_pointer(c[CTX_X]), (N,), np.float64)
    offsets = _carray(_pointer(c[CTX_OFFSETS]), (N,), np.float64)
    ok = affine_step(work, T, Y, w_in, F, x, c[CTX_NU], p[0] + p[1] * (t + h), offsets)
    return 0 if ok else 1


_SERVED = []  # the cfunc, compiled (or loaded from the cache) at the first use


def served_step() -> int | None:
    """Address of ``int step(void *ctx, double t, double h)``: :func:`affine_step` over the arrays
    of a :func:`step_context`, for a C caller (the FMUs' front library), or None without numba."""
    if not _SERVED:
        _SERVED.append(_cfunc(_types.int32(_types.voidptr, _types.float64, _types.float64), cache=True,
                              nogil=True)(_served) if _jit.available() else None)
    fn = _SERVED[0]
    return None if fn is None else int(fn.address)
