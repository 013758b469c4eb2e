"""The master's exchange with its slaves: value references, buffers and the two coupling halves.

:class:`Exchange` holds the slaves of one run (one bridge, the vehicles) with the value references
and preallocated buffers of every FMI call the master makes per step; its :meth:`Exchange.bridge_half`
and :meth:`Exchange.vehicle_half` are the two subsystems the coupling iterates.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from trainbridge.fmus.interface import (
    AIRBORNE_SIGNAL,
    BRIDGE_JACOBIAN,
    CONTACT_SIGNAL,
    RAIL_SIGNALS,
    VEHICLE_JACOBIAN,
    WHEEL_SIGNALS,
    jacobian_names,
    signal_names,
)

from .errors import FMUError

#: A wheelset force beyond this (N; some hundred thousand tonnes) is not a vehicle's but a fault.
MAX_WHEEL_FORCE_N = 1e9


class Exchange:
    """The slaves of one run with their value references and buffers: the two coupling halves.

    :meth:`bridge_half` maps the vehicles' wheelset forces at ``t + h`` to the rail motion under
    the wheels; :meth:`vehicle_half` maps rail motion to wheelset forces. Both restore their slaves
    first, so the coupling engine may call them repeatedly within one step. The contact forces
    (wheelset forces plus the wheelsets' inertia, which the bridge carries) are the bridge's.
    """

    def __init__(self, system: Any, bridge: Any, vehicles: list[Any]):
        self.bridge, self.vehicles, K = bridge, vehicles, system.n_slots
        self.K = K
        self.offs = np.concatenate([[0], np.cumsum(system.axles)]).astype(int)
        pos, force = WHEEL_SIGNALS[:2], WHEEL_SIGNALS[2:]
        self.b_xv = bridge.vr(signal_names(pos, K))  # set once per step, before the state is saved
        self.b_F = bridge.vr(signal_names(force, K))  # set every iteration
        self.b_out = bridge.vr(signal_names(RAIL_SIGNALS, K))
        # contact forces and responses (and the airborne flags) in one getReal per step
        self.unilateral = system.unilateral
        airborne = signal_names((AIRBORNE_SIGNAL,), K) if self.unilateral else []
        self.b_rec = bridge.vr(signal_names((CONTACT_SIGNAL,), K) + list(system.responses) + airborne)
        self.v_in = [s.vr(signal_names(RAIL_SIGNALS, na)) for s, na in zip(vehicles, system.axles)]
        self.v_F = [s.vr(signal_names(("F",), na)) for s, na in zip(vehicles, system.axles)]
        self.v_xv = [s.vr(signal_names(("x", "v"), na)) for s, na in zip(vehicles, system.axles)]
        n_rail = len(RAIL_SIGNALS)
        self.y_buf, self.F_buf = np.zeros(n_rail * K), np.zeros(K)
        self.F_views = [self.F_buf[a:b] for a, b in zip(self.offs[:-1], self.offs[1:])]  # made once: stable pointers
        n_resp = len(system.responses)
        self.rec_buf = np.zeros(len(self.b_rec))
        self.Fc, self.resp = self.rec_buf[:K], self.rec_buf[K : K + n_resp]
        self.airborne = self.rec_buf[K + n_resp :] if self.unilateral else None
        self.xv = np.zeros(2 * K)  # positions and speeds of every slot, from the vehicles
        self.tmp_xv = [np.zeros(2 * na) for na in system.axles]
        # rail motion under each vehicle: its z, zd blocks gathered from the bridge's by one take
        self.w_index = [np.concatenate([q * K + np.arange(a, b) for q in range(n_rail)])
                        for a, b in zip(self.offs[:-1], self.offs[1:])]
        self.tmp_w = [np.zeros(n_rail * na) for na in system.axles]
        self.xv_end = np.zeros(2 * K)  # slot positions and speeds at t + h
        self.x_end, self.v_end = self.xv_end[:K], self.xv_end[K:]
        self.k, self.t, self.h = 0, 0.0, 0.0  # the step being computed, its start time and size
        self.b_J, self.v_J = self._jacobian_references(system)
        self.Jb = np.zeros(len(RAIL_SIGNALS) * K * K)
        self.Jv: np.ndarray | None = None  # (K, 2K) d F / d [z; zd], read at the first use

    def _jacobian_references(self, system: Any):
        """Value references of the step Jacobian outputs, or ``(None, None)`` if a slave lacks them."""
        self.without_jacobian = []  # the slaves that lack them, by name (for the log)
        names = [(self.bridge, jacobian_names(BRIDGE_JACOBIAN, self.K))]
        names += [(s, jacobian_names(VEHICLE_JACOBIAN, na)) for s, na in zip(self.vehicles, system.axles)]
        refs = []
        for slave, wanted in names:
            try:
                refs.append(slave.vr(wanted))
            except (FMUError, KeyError):
                self.without_jacobian.append(slave.name)
        if self.without_jacobian:
            return None, None
        return refs[0], refs[1:]

    @property
    def has_jacobian(self) -> bool:
        """Whether every slave offers its step Jacobian outputs (:data:`BRIDGE_JACOBIAN`, ...)."""
        return self.b_J is not None

    def vehicle_jacobian(self) -> np.ndarray:
        """``d F / d [z; zd]`` (K, 2K) of the vehicles, block-diagonal, from their step Jacobian outputs.

        Constant while the step size is: read once, after a step of ``h``.
        """
        if self.Jv is None:
            K, n_rail = self.K, len(RAIL_SIGNALS)
            Jv = np.zeros((K, n_rail * K))
            for j, (s, vr) in enumerate(zip(self.vehicles, self.v_J)):
                a, b = self.offs[j], self.offs[j + 1]
                na = b - a
                blocks = s.get_real(vr, np.zeros(len(vr)), self.k, self.t).reshape(n_rail, na, na)
                for q in range(n_rail):
                    Jv[a:b, q * K + a : q * K + b] = blocks[q]
            self.Jv = Jv
        return self.Jv

    def bridge_jacobian(self, out: np.ndarray) -> np.ndarray:
        """``d [z; zd] / d F`` of the bridge's current step into ``out`` (2 K K,), one getReal."""
        return self.bridge.get_real(self.b_J, out, self.k, self.t)

    def interface_jacobian(self) -> np.ndarray:
        """``d F~ / d F`` (K, K) of the current step: the vehicles' ``d F / d [z; zd]`` times the
        bridge's ``d [z; zd] / d F``, from the slaves' step Jacobian outputs."""
        Jb = self.bridge_jacobian(self.Jb).reshape(len(RAIL_SIGNALS) * self.K, self.K)
        return self.vehicle_jacobian() @ Jb

    def read_positions(self, step: int, t: float) -> None:
        K = self.K
        for j, s in enumerate(self.vehicles):
            buf, a, b = self.tmp_xv[j], self.offs[j], self.offs[j + 1]
            s.get_real(self.v_xv[j], buf, step, t)
            self.xv[a:b], self.xv[K + a:K + b] = buf[: b - a], buf[b - a:]

    def read_forces(self, step: int, t: float) -> np.ndarray:
        """The wheelset forces of every slot (N), in a buffer reused by the next call.

        Raises
        ------
        FMUError
            A force that is not finite or beyond :data:`MAX_WHEEL_FORCE_N`, naming the vehicle, the
            variable and the step.
        """
        for j, s in enumerate(self.vehicles):
            s.get_real(self.v_F[j], self.F_views[j], step, t)
        self.check_forces(step, t)
        return self.F_buf

    def check_forces(self, step: int, t: float) -> None:
        """Raise :class:`FMUError` for the first wheelset force read that is not finite or beyond
        :data:`MAX_WHEEL_FORCE_N`, naming the vehicle, the variable and the step."""
        if not float(np.max(np.abs(self.F_buf))) <= MAX_WHEEL_FORCE_N:  # one check for all vehicles (NaN fails it)
            for j, F in enumerate(self.F_views):
                bad = np.flatnonzero(~(np.abs(F) <= MAX_WHEEL_FORCE_N))
                if bad.size:
                    i = int(bad[0])
                    raise FMUError(self.vehicles[j].name, f"fmi2GetReal F[{i + 1}]", "non-finite or absurd output",
                                   step, t, f"F[{i + 1}] = {F[i]!r} N, expected a finite wheelset force of at most "
                                            f"{MAX_WHEEL_FORCE_N:.0e} N")

    def read_record(self, step: int, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The contact forces of every slot (N) and the responses, from the bridge (one getReal)."""
        self.bridge.get_real(self.b_rec, self.rec_buf, step, t)
        return self.resp, self.Fc

    def read_responses(self, step: int, t: float) -> np.ndarray:
        return self.read_record(step, t)[0]

    def read_contact(self, step: int, t: float) -> np.ndarray:
        """The contact forces of every slot, from the bridge (N)."""
        return self.read_record(step, t)[1]

    def begin_step(self, k: int, t: float, h: float) -> None:
        """Step ``k`` (1-based) from ``t``: wheels at ``t + h`` predicted as ``x + v h`` (exact at constant speed).

        The slot positions and speeds are set on the bridge here, before its state is saved: they
        are the same in every iteration of the step, which then sets only the forces.
        """
        K = self.K
        self.k, self.t, self.h = k, t, h
        np.multiply(self.xv[K:], h, out=self.x_end)
        self.x_end += self.xv[:K]
        self.v_end[:] = self.xv[K:]
        self.bridge.set_real(self.b_xv, self.xv_end, k, t)

    def bridge_half(self, F: np.ndarray) -> np.ndarray:
        """Wheelset forces at ``t + h`` -> rail motion under the wheels (blocks of :data:`RAIL_SIGNALS`)."""
        k, t, b = self.k, self.t, self.bridge
        b.restore(k, t)
        b.set_real(self.b_F, F, k, t)
        b.do_step(t, self.h, k)
        y = b.get_real(self.b_out, self.y_buf, k, t)
        if not math.isfinite(float(np.dot(y, y))):
            raise FMUError(b.name, "fmi2GetReal z", "non-finite output", k, t)
        return y

    def vehicle_half(self, y: np.ndarray) -> np.ndarray:
        """Rail motion at ``t + h`` -> wheelset forces of every slot."""
        k, t, h = self.k, self.t, self.h
        for s, vr, index, w in zip(self.vehicles, self.v_in, self.w_index, self.tmp_w):
            np.take(y, index, out=w)
            s.restore(k, t)
            s.set_real(vr, w, k, t)
            s.do_step(t, h, k)
        return self.read_forces(k, t)
