"""The bridge's side of a partitioned train-bridge step.

:class:`BridgeStepper`: the bridge loaded by the contact forces at the end of the step returns
  the rail motion under each wheel (eqs. 17-19); with the wheelsets on its side, bilateral
  (:meth:`~BridgeStepper.step_with_wheels`) or unilateral contact
  (:meth:`~BridgeStepper.step_unilateral`: wheels may leave the rail, :mod:`~trainbridge.models.contact.partitioned`).

The vehicles' side is :class:`~trainbridge.models.vehicles.stepper.VehicleStepper`. Both use the
same integrator and step, so iterating the two to a fixed point within a step gives
exactly the monolithic solution of :mod:`trainbridge.models.solvers.coupled`. The FMUs wrap these classes.
States are plain tuples of arrays, passed in and returned: nothing is stored between steps.
"""
from __future__ import annotations

import logging
from typing import NamedTuple

import numpy as np

from ..bridge.deck_table import DeckTable, WheelPoints
from ..contact.laws import MAX_ACTIVE_SET_PASSES
from ..contact.partitioned import ContactMaps, RailParts, WheelSet, massless_wheel_error, settle, small_inverse
from ..contact.rail import rail_acceleration, rail_elevation, rail_motion, rail_velocity
from ..jit import Bound
from .kernel_args import Axles, History

log = logging.getLogger(__name__)

#: Implementations of the bridge's step (the same algebra; compiled where it can be).
KERNELS = ("compiled", "numpy")


def _compiled_arguments(op):
    """``(kernels, coefficients, BridgeArrays, DeckArrays)`` of the compiled step of ``op``, or None
    where it does not apply (no numba, not Newmark, no band factor)."""
    from ..jit import available
    from .kernel_args import bridge_arrays, compiles, deck_arrays, step_coefficients

    if not (available() and compiles(op, op.scheme)):
        log.debug("partitioned bridge step: numpy (the compiled step needs numba, Newmark and a band factor)")
        return None
    from . import partitioned_kernels as kernels  # numba is imported only by a step that uses it

    bound = _Kernels(Bound(kernels.history), Bound(kernels.wheel_map), Bound(kernels.finish), Bound(kernels.rail_parts))
    return bound, step_coefficients(op.scheme, op, 0.0), bridge_arrays(op), deck_arrays(op.bridge, op.dmap)


class _Kernels(NamedTuple):
    """The compiled functions of the step, bound (:class:`~trainbridge.models.jit.Bound`)."""

    history: Bound
    wheel_map: Bound
    finish: Bound
    rail_parts: Bound


def _writeable(*arrays: np.ndarray) -> tuple[bool, ...]:
    """The key of a bound call: which arrays are writeable (numba types read-only ones apart)."""
    return tuple(a.flags.writeable for a in arrays)


def _floats(a) -> np.ndarray:
    """``a`` as a C-contiguous float64 array (itself when it is one)."""
    return np.ascontiguousarray(a, dtype=np.float64)


class BridgeStepper:
    """Step the bridge under given contact forces; return the rail motion under the wheels.

    Parameters
    ----------
    op : BridgeOperator or ModalOperator
        The full FE model, or its modes (:mod:`~trainbridge.models.bridge.modal_bridge`): states are
        then modal and reach the deck only through ``op.deck_values``.
    irregularity : object
        With ``evaluate(x) -> (r, r', r'')``.
    kernel : {"compiled", "numpy"}
        The history, the wheel map and the end state as compiled loops
        (:mod:`~trainbridge.models.solvers.partitioned_kernels`, where numba, Newmark and a band
        factor allow it) or as the numpy reference.

    Notes
    -----
    The deck under the wheels (:class:`~trainbridge.models.bridge.deck_table.WheelPoints`), the
    irregularity there and the wheel-mass terms are kept for the last positions seen: a
    partitioned master steps the bridge several times per step at the same positions. This cache
    is derived data only (a pure function of ``x``), not state.
    """

    def __init__(self, op, irregularity, kernel: str = "compiled"):
        if kernel not in KERNELS:
            raise ValueError(f"kernel {kernel!r}: expected one of {KERNELS}")
        self.op = op
        self.irr = irregularity
        self.table = DeckTable.of(op.bridge, op.dmap)
        self._key = None
        self._pts = None
        self._wheels = None
        self._irr_key, self._irr = None, None
        self._rows: dict[int, np.ndarray] = {}  # flat row offsets of W by number of wheels
        self._Zcore = np.ascontiguousarray(op.Zfull[:, : op.n_dd])
        self._compiled = _compiled_arguments(op) if kernel == "compiled" else None
        self._settle_work: dict = {}
        self._settle_args = None
        self._work: dict[int, object] = {}  # MapWork by number of wheels

    @property
    def compiled(self) -> bool:
        """Whether the history, the wheel map and the end state run compiled."""
        return self._compiled is not None

    @property
    def compiled_arguments(self):
        """``(StepCoefficients, BridgeArrays, DeckArrays)`` of the compiled step, or None (numpy)."""
        return None if self._compiled is None else self._compiled[1:]

    def history(self, state) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(hv, ha, d_star)`` of ``state``: the operator's history (compiled where it can be)."""
        if self._compiled is None:
            return self.op.history(state)
        kernels, coef, bridge, _ = self._compiled
        d, v, a = (_floats(s) for s in state)
        return kernels.history(_writeable(d, v, a), coef, bridge, d, v, a)

    def _irregularity(self, x: np.ndarray):
        """``(r, r', r'')`` under the wheels at ``x``, kept for the last positions seen."""
        key = x.tobytes()
        if key != self._irr_key:
            self._irr, self._irr_key = self.irr.evaluate(x), key
        return self._irr

    def irregularity_under(self, x) -> np.ndarray:
        """``r, r', r''`` under the wheels at ``x`` (m): (3, na), in m, -, 1/m."""
        return np.array(self._irregularity(np.asarray(x, dtype=float)), dtype=float)

    def _map_work(self, na: int):
        w = self._work.get(na)
        if w is None:
            from .kernel_args import MapWork

            w = self._work[na] = MapWork.of(na, self.op.n_dd)
        return w

    def _points(self, x: np.ndarray):
        """``(WheelPoints, (r, r', r''))`` at ``x``, kept for the last positions seen."""
        key = x.tobytes()
        if key != self._key:
            self._pts = (self.table.at(x), self.irr.evaluate(x))
            self._key = key
            self._wheels = None  # the wheel-mass terms of these positions, made when first needed
        return self._pts

    def _wheel_terms(self, pts: WheelPoints) -> tuple[np.ndarray, np.ndarray]:
        """``(W, Q)`` of the current positions: ``W`` (3 na, window) holds ``N_b, N_b', N_b''`` on
        the window (blocks of ``na`` rows), ``Q = W Keff^-1 N_b^T`` (3 na, na) the same rows of
        the contact compliance."""
        if self._wheels is None:
            na, w = pts.local.shape[0], pts.width
            base = self._rows.get(na)
            if base is None:
                base = self._rows[na] = np.arange(3 * na).reshape(3, na, 1)
            W = np.bincount((base * w + pts.local).ravel(), weights=pts.S.ravel(), minlength=3 * na * w)
            W = W.reshape(3 * na, w)
            Q = W @ (self.op.Zdd[pts.lo : pts.hi, pts.lo : pts.hi] @ W[:na].T)
            self._wheels = (W, Q)
        return self._wheels

    def step(self, state, history, x, speed, F):
        """One step with contact forces ``F`` (N) at positions ``x`` (m) at the evaluation point.

        ``speed`` is the train speed (m/s); ``history`` is the operator's ``history`` of ``state``
        (computed once per step and reused by every iteration of a partitioned master).

        Returns
        -------
        new_state : tuple
            Bridge state at the end of the step.
        kinematics : tuple of ndarray
            ``(z, zd, zdd)`` at the evaluation point.
        """
        pts, irr = self._points(np.asarray(x, dtype=float))
        d_t, v_t, a_t = self._end_motion(history, x, F)
        if self.op.modal:  # modal states: the deck's values on the window, then each wheel's four
            on = self._deck(pts, d_t, v_t, a_t)[pts.local]  # (na, 4, 3)
            at_wheels = (on[..., 0], on[..., 1], on[..., 2])
        else:
            idx = pts.index
            at_wheels = (d_t[idx], v_t[idx], a_t[idx])
        kin = rail_motion(*pts.S, *at_wheels, speed, irr)
        return self.op.scheme.finish(*state, d_t, v_t, a_t, self.op.h), kin

    def _deck(self, pts: WheelPoints, *vectors: np.ndarray) -> np.ndarray:
        """Deck-space values of state vectors on the window of ``pts``, (width, len(vectors))."""
        if self.op.modal:  # one product with the window's mode shapes
            return self.op.deck_values(np.column_stack(vectors), pts.lo, pts.hi)
        dofs = self.op.deck_dofs[pts.lo : pts.hi]
        return np.column_stack([v[dofs] for v in vectors])

    def _end_motion(self, history, x, F):
        """The state's displacement, velocity and acceleration at the evaluation point under ``F`` (N)
        (of the DOFs, or of the modes)."""
        op = self.op
        hv, ha, d_star = history
        pts, _ = self._points(np.asarray(x, dtype=float))
        u = np.bincount(pts.local.ravel(), weights=(pts.S[0] * F[:, None]).ravel(), minlength=pts.width)
        d_t = d_star - self._Zcore[:, pts.lo : pts.hi] @ u  # the wheels push the deck down: load -N^T F
        return d_t, op.cv * d_t + hv, op.ca * d_t + ha

    def finish(self, state, history, x, F_c):
        """The bridge state at the end of a step taken with contact forces ``F_c`` (N) at ``x`` (m).

        The full-length half of :meth:`step` (its kinematics apart): with the ``F_c`` of
        :meth:`wheel_map` it is the state :meth:`step_with_wheels` returns.
        """
        if self._compiled is not None:
            kernels, coef, bridge, deck = self._compiled
            hist = History(*(_floats(h) for h in history))
            x, F_c = _floats(x), _floats(F_c)
            return kernels.finish(_writeable(*hist, x, F_c), coef, bridge, deck, hist, x, F_c, self._map_work(len(x)))
        d_t, v_t, a_t = self._end_motion(history, x, F_c)
        return self.op.scheme.finish(*state, d_t, v_t, a_t, self.op.h)

    def step_with_wheels(self, state, history, x, speed, F, m_w):
        """One step with the wheelsets' mass carried by the bridge (moving masses at the contacts).

        ``F`` (N) is what the vehicles put on their wheelsets (their suspension forces, static
        part included), ``speed`` the train speed or each wheel's (m/s), ``m_w`` the wheelset
        masses (kg); the wheel-rail contact force adds the wheelsets' inertia,
        ``F_c = F + m_w z''`` with ``z''`` of eq. (19). It is solved for exactly: with the
        integrator's ``d' = cv d + hv``, ``d'' = ca d + ha`` and ``d = d* - Keff^-1 N_b^T F_c``,

            (I + m_w (ca Q0 + 2 v cv Q1 + v^2 Q2)) F_c = F + m_w (G d* + N_b ha + 2 v N_b' hv + v^2 r'')

        (``Qq`` the ``N_b, N_b', N_b''`` rows of ``Keff^-1 N_b^T``, ``G = ca N_b + 2 v cv N_b' +
        v^2 N_b''``): the mass terms of eqs. (22), (25) and (28) on the bridge's side.

        Returns
        -------
        new_state, kinematics
            As :meth:`step`.
        F_c : ndarray (na,)
            Contact forces, N, compression positive.
        """
        m_w = np.asarray(m_w, dtype=float)
        if not np.any(m_w):
            new, kin = self.step(state, history, x, speed, F)
            return new, kin, np.array(F, dtype=float)
        A, b = self.wheel_map(history, x, speed, m_w)  # the one statement of the mass terms
        z, zd, zdd, F_c = np.split(A @ np.asarray(F, dtype=float) + b, 4)
        return self.finish(state, history, x, F_c), (z, zd, zdd), F_c

    def wheel_map(self, history, x, speed, m_w) -> tuple[np.ndarray, np.ndarray]:
        """The answer of :meth:`step_with_wheels` within one step as an affine map of ``F``.

        The bridge is linear: for a given state (its ``history``), positions ``x`` (m), speeds
        (m/s) and wheelset masses ``m_w`` (kg), the kinematics and the contact forces are affine
        in the wheelset forces ``F`` (N),

            [z; zd; zdd; F_c] = A F + b,   A (4 na, na), b (4 na,),

        so that an iterating master's later iterations cost one small product. With ``Hq`` the
        rows of the contact compliance (:meth:`_wheel_terms`) and ``H = ca Q0 + 2 v cv Q1 + v^2 Q2``:
        ``F_c = S^-1 (F + m_w e)`` with ``S = I + m_w H`` and ``e`` the rail acceleration ``z''``
        under no contact force, then ``z = z0 - Q0 F_c``, ``zd = zd0 - (cv Q0 + v Q1) F_c``,
        ``zdd = e - H F_c`` (eqs. 17-19 on the deck window). The full-length state follows from
        ``F_c`` by :meth:`finish`.
        """
        m_w = np.asarray(m_w, dtype=float)
        na = len(m_w)
        if self._compiled is not None:
            return self._compiled_map(history, np.asarray(x, dtype=float), speed, m_w)
        Qk, z0, zd0, e = self.rail_parts(history, x, speed, m_w)
        S = m_w[:, None] * Qk[2 * na :]
        S += self._eye(na)
        S_inv = small_inverse(S, "the wheelset masses")
        c = S_inv @ (m_w * e)
        A = np.empty((4 * na, na))
        np.matmul(Qk, S_inv, out=A[: 3 * na])
        np.negative(A[: 3 * na], out=A[: 3 * na])
        A[3 * na :] = S_inv
        b = np.concatenate((z0, zd0, e, c))
        b[: 3 * na] -= Qk @ c
        return A, b

    def _compiled_map(self, history, x, speed, m_w) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`wheel_map` by :func:`~trainbridge.models.solvers.partitioned_kernels.wheel_map`."""
        kernels, coef, bridge, deck = self._compiled
        na = len(m_w)
        V = speed if isinstance(speed, np.ndarray) and speed.shape == m_w.shape else np.full(na, float(speed))
        r, r1, r2 = self._irregularity(x)
        A, b = np.empty((4 * na, na)), np.empty(4 * na)
        axles = Axles(*(_floats(a) for a in (x, V, m_w, r, r1, r2)))
        hist = History(*(_floats(h) for h in history))
        key = _writeable(*hist, *axles)
        if kernels.wheel_map(key, coef, bridge, deck, hist, axles, self._map_work(na), A, b) != 0:
            raise np.linalg.LinAlgError("singular contact system of the wheelset masses")
        return A, b

    def _compiled_parts(self, history, x, V, m_w) -> RailParts:
        """:meth:`rail_parts` by :func:`~trainbridge.models.solvers.partitioned_kernels.rail_parts`."""
        kernels, coef, bridge, deck = self._compiled
        na = len(m_w)
        r, r1, r2 = self._irregularity(x)
        H, b = np.empty((3, na, na)), np.empty(3 * na)
        axles = Axles(*(_floats(a) for a in (x, V, m_w, r, r1, r2)))
        hist = History(*(_floats(h) for h in history))
        kernels.rail_parts(_writeable(*hist, *axles), coef, bridge, deck, hist, axles, self._map_work(na), H, b)
        return H.reshape(3 * na, na), b[:na], b[na : 2 * na], b[2 * na :]

    def rail_parts(self, history, x, speed, m_w) -> RailParts:
        """The rail's side of :meth:`wheel_map` (see there), before the wheelsets' contact system.

        Parameters
        ----------
        history : tuple
            The operator's ``history`` of the step's start state.
        x : ndarray (na,)
            Wheel positions, m.
        speed : float or ndarray (na,)
            Train speed or each wheel's, m/s.
        m_w : ndarray (na,)
            Wheelset masses, kg (their number sets ``na``).

        Returns
        -------
        RailParts
            ``(Qk, z0, zd0, e)``: ``Qk`` (3 na, na) the ``z, zd, zdd`` rows of the contact
            compliance (m/N, m/(N s), m/(N s^2)) and ``z0, zd0, e`` the rail motion under no
            contact force (m, m/s, m/s^2).
        """
        op = self.op
        m_w = np.asarray(m_w, dtype=float)
        na = len(m_w)
        V = speed if isinstance(speed, np.ndarray) and speed.shape == m_w.shape else np.full(na, float(speed))
        if self._compiled is not None:
            return self._compiled_parts(history, np.asarray(x, dtype=float), V, m_w)
        hv, ha, d_star = history
        pts, (r, r1, r2) = self._points(np.asarray(x, dtype=float))
        W, Q = self._wheel_terms(pts)
        P = W @ self._deck(pts, d_star, hv, ha)  # (3 na, 3): N_b, N_b', N_b'' of d*, hv, ha
        P0, P1, P2 = P[:na, 0], P[na : 2 * na, 0], P[2 * na :, 0]  # N_b, N_b', N_b'' of d*
        z0 = rail_elevation(P0, r)
        zd0 = rail_velocity(op.cv, P0, P1, P[:na, 1], V, r1)
        e = rail_acceleration(op.ca, op.cv, P0, P1, P2, P[na : 2 * na, 1], P[:na, 2], V, r2)
        Q0, Q1, Q2 = Q[:na], Q[na : 2 * na], Q[2 * na :]  # per unit contact force: no history, no irregularity
        Vc, zeros = V[:, None], np.zeros_like(Q0)
        Qk = np.concatenate((Q0, rail_velocity(op.cv, Q0, Q1, zeros, Vc, zeros),
                             rail_acceleration(op.ca, op.cv, Q0, Q1, Q2, zeros, zeros, Vc, zeros)))
        return Qk, z0, zd0, e

    def contact_maps(self, history, x, speed, m_w, wheels: WheelSet) -> ContactMaps:
        """The step's affine maps of ``F`` by active set (unilateral contact, :mod:`~trainbridge.models.contact.partitioned`).

        ``wheels`` is the wheelsets' state at the start of the step; the other arguments are
        those of :meth:`wheel_map`. A wheel in the air moves by the integrator applied to its
        own state, so the scheme must end its step at its evaluation point (Newmark).
        """
        op = self.op
        if op.scheme.tau != 1.0:
            raise ValueError(f"unilateral contact needs an integrator evaluated at the end of the step (newmark), "
                             f"not {op.scheme.name!r}")
        m_w = np.asarray(m_w, dtype=float)
        flight = op.scheme.history(wheels[1], wheels[2], wheels[3], op.h)
        return ContactMaps(self.rail_parts(history, x, speed, m_w), m_w, wheels[0], flight, (op.ca, op.cv, op.h))

    def settle(self, maps: ContactMaps, F, x, jacobian: bool = True, passes: int = MAX_ACTIVE_SET_PASSES):
        """The active set of a unilateral step for the wheelset forces ``F`` (N) and its outputs.

        ``maps`` is :meth:`contact_maps`'s (its rail parts, masses, start set and flight), ``x``
        the wheel positions (m, for messages), ``passes`` the solves allowed. Compiled where the step is
        (:func:`~trainbridge.models.solvers.unilateral_kernels.settle`: one LU per pass, no map
        formed), else :func:`~trainbridge.models.contact.partitioned.settle` over the maps.

        Returns
        -------
        airborne, y, J, unsettled
            The set kept, ``y = [z; zd; zdd; F_c]`` (4 na), ``d[z; zd]/dF`` (2 na, na; None
            unless ``jacobian``) and whether a wheel still asked to switch after the last solve.

        Raises
        ------
        ValueError
            A massless wheel whose contact force turns tensile.
        numpy.linalg.LinAlgError
            A singular contact system.
        """
        F = np.ascontiguousarray(F, dtype=float)
        if self._compiled is None:
            airborne, A, y, unsettled = settle(maps, F, maps.start, maps.m_w, x, passes)
            return airborne, y, (A[: 2 * len(F)].copy() if jacobian else None), unsettled
        uk, args, w, key = self._settle_arguments(maps, len(F))
        _, f, flight, coef, jacobians = args
        na = len(F)
        airborne, y = flight.start.copy(), np.empty(4 * na)
        code = uk.bound_settle(key, f, flight, coef, F, airborne, y, w, int(passes))
        if code == uk.SINGULAR:
            raise np.linalg.LinAlgError("singular contact system of the wheelsets on the rail")
        if code <= uk.MASSLESS:
            k = uk.MASSLESS - code
            raise massless_wheel_error(k, x[k], y[3 * na + k])
        J = None
        if jacobian:  # of the set kept: the same for every iteration of the step that keeps it
            J = jacobians.get(airborne.tobytes())
            if J is None:
                J = jacobians[airborne.tobytes()] = np.empty((2 * na, na))
                uk.bound_jacobian(key, f, flight, coef, airborne, J, w)
        return airborne, y, J, code == uk.UNSETTLED

    def _settle_arguments(self, maps: ContactMaps, na: int):
        """The compiled settle's arguments of ``maps`` (made once per step's maps), its work space
        and the key of its bound calls."""
        from . import unilateral_kernels as uk
        from .kernel_args import ContactFactors, Flight, FlightCoefficients, SettleWork

        args = self._settle_args
        if args is None or args[0] is not maps:
            Qk, z0, zd0, e = maps.parts
            lu, piv = np.empty((na, na)), np.empty(na, dtype=np.int64)
            f = ContactFactors(_floats(Qk).reshape(3, na, na), lu, piv, np.concatenate((z0, zd0, e, np.zeros(na))))
            hv, ha = maps.flight
            flight = Flight(_floats(maps.m_w), np.ascontiguousarray(maps.start, dtype=np.bool_), _floats(hv),
                            _floats(ha))
            coef = FlightCoefficients(*(float(c) for c in maps.coefficients))
            work = self._settle_work.get(na)
            if work is None:
                work = self._settle_work[na] = SettleWork.of(na)
            # holds maps: its id is not reused
            args = self._settle_args = (maps, f, flight, coef, {}, work, _writeable(*f, *flight))
        return uk, args[:5], args[5], args[6]

    def step_unilateral(self, state, history, x, speed, F, m_w, wheels: WheelSet):
        """:meth:`step_with_wheels` with unilateral contact: a wheel may leave the rail and fly.

        ``wheels`` (:data:`~trainbridge.models.contact.partitioned.WheelSet`) is the wheelsets'
        state at the start of the step; the active set is chosen for ``F`` by
        :func:`~trainbridge.models.contact.partitioned.settle`; a set that did not settle is logged
        as a warning.

        Returns
        -------
        new_state, kinematics, F_c
            As :meth:`step_with_wheels`; the kinematics are each wheel's own motion (the rail's
            for a wheel on it), ``F_c = 0`` for a wheel in the air.
        wheels : WheelSet
            At the end of the step.
        """
        F = np.asarray(F, dtype=float)
        x = np.asarray(x, dtype=float)
        maps = self.contact_maps(history, x, speed, m_w, wheels)
        airborne, _, y, unsettled = settle(maps, F, wheels[0], maps.m_w, x)
        if unsettled:
            log.warning("bridge step with the wheels at x = %s m: the wheels in the air did not settle within %d "
                        "solves; the last one is kept", np.array2string(x, precision=4), MAX_ACTIVE_SET_PASSES)
        z, zd, zdd, F_c = np.split(y, 4)
        return self.finish(state, history, x, F_c), (z, zd, zdd), F_c, (airborne, z, zd, zdd)

    def _eye(self, n: int) -> np.ndarray:
        eye = getattr(self, "_eye_n", None)
        if eye is None or eye.shape[0] != n:
            eye = self._eye_n = np.eye(n)
            eye.setflags(write=False)
        return eye
