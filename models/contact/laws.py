"""Wheel-rail contact laws and what a passage records of a wheel's flights.

``bilateral`` (the paper's assumption, the default): every wheel follows the rail, and a tensile
contact force (the rail pulling the wheel down) is reported as a separation but kept.
``unilateral``: a wheel whose contact force would turn tensile leaves the rail. It flies freely
under its own weight and the suspension's force (contact force 0) until it meets the rail again;
the contact is rigid, so the landing is a plastic impact: the wheel takes the rail's velocity
within the landing step, and the landing force is that impulse spread over the step (it grows as
the step shrinks; the impulse, ``m_w`` times the relative speed, does not).

The solvers decide the set of wheels in contact in every step by an active set: a wheel in
contact whose force comes out tensile is released; a flying wheel that comes out below the rail
while coming down onto it is put back on it; the step is solved again until neither happens.
Each wheel switches at most once per step: at a jump of the rail's curvature (the edge of a
cosine dip) the end-of-step acceleration asks for lift-off while the rail's position has barely
moved, and both states of the wheel look wrong within that step; it is settled in the next one.
The solvers report per step which wheels were in the air; :class:`ContactEventRecorder` turns
that into flights.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np

from .rail import rail_acceleration, rail_acceleration_coefficients, rail_elevation, rail_velocity
from .rules import asks_to_switch, landing_factor, landing_impulse_rate

log = logging.getLogger(__name__)

#: The contact laws, default first.
CONTACT_LAWS = ("bilateral", "unilateral")

#: Active-set passes per step at most (each wheel switches at most once in a step, so a train's
#: passes end sooner; this bounds the work of a pathological one).
MAX_ACTIVE_SET_PASSES = 8


def check_contact(law: Any) -> str:
    """``law`` if it names a contact law, else ValueError with the choices."""
    if law not in CONTACT_LAWS:
        raise ValueError(f"contact = {law!r}: expected one of {', '.join(map(repr, CONTACT_LAWS))}")
    return law


@dataclass(frozen=True)
class Flight:
    """One flight of a wheel.

    Attributes
    ----------
    axle : int
        1-based, axle 1 leads.
    lift_off_s : float
        End of the first step the wheel spent in the air, s.
    landing_s : float or None
        End of the step in which it was back on the rail, s (None: still in the air at the end).
    landing_force_n : float or None
        Contact force of that step, N (the landing impulse over the step, and the step's
        ordinary contact force).
    landing_impulse_ns : float or None
        The impulse of the impact itself, ``m_w (zd_rail - v)``, N s (None where the solver does
        not report it: the co-simulation).
    """

    axle: int
    lift_off_s: float
    landing_s: float | None
    landing_force_n: float | None
    landing_impulse_ns: float | None = None

    @property
    def duration_s(self) -> float | None:
        """Time in the air, s (None while still in the air)."""
        return None if self.landing_s is None else self.landing_s - self.lift_off_s

    def as_dict(self) -> dict[str, Any]:
        return {"axle": self.axle, "lift_off_s": self.lift_off_s, "landing_s": self.landing_s,
                "duration_s": self.duration_s, "landing_force_kN": _kn(self.landing_force_n)}


def _kn(force_n: float | None) -> float | None:
    return None if force_n is None else force_n / 1e3


@dataclass(frozen=True)
class ContactEvents:
    """The flights of the wheels over a passage (unilateral contact).

    Attributes
    ----------
    law : str
    n_axles : int
    dt : float
        Step, s: a flight's times are known to a step.
    flights : tuple of Flight
        In the order they started.
    steps_in_air : tuple of int
        Steps each axle spent in the air.
    unsettled_steps : tuple of int
        Steps (1-based, step ``k`` ends at ``k dt``) whose active set had not settled after
        :data:`MAX_ACTIVE_SET_PASSES` solves (the last one was kept).
    """

    law: str
    n_axles: int
    dt: float
    flights: tuple[Flight, ...]
    steps_in_air: tuple[int, ...]
    unsettled_steps: tuple[int, ...] = ()

    @property
    def occurred(self) -> bool:
        return bool(self.flights)

    def time_in_air_s(self, axle: int) -> float:
        """Total time axle ``axle`` (1-based) spent in the air, s (a flight still on at the end
        counts to the end of the passage)."""
        return float(self.dt * self.steps_in_air[axle - 1])

    def per_axle(self) -> list[dict[str, Any]]:
        """Per axle: number of flights, time in the air (s), first lift-off (s), largest landing
        force (kN)."""
        out = []
        for a in range(1, self.n_axles + 1):
            mine = [f for f in self.flights if f.axle == a]
            forces = [f.landing_force_n for f in mine if f.landing_force_n is not None]
            out.append({"axle": a, "flights": len(mine), "time_in_air_s": self.time_in_air_s(a),
                        "first_lift_off_s": mine[0].lift_off_s if mine else None,
                        "largest_landing_force_kN": _kn(max(forces)) if forces else None})
        return out

    @property
    def impulse_reported(self) -> bool:
        """Whether the solver reported each landing's impulse ``m_w dv`` (the coupled solver does,
        the co-simulation does not)."""
        landed = [f for f in self.flights if f.landing_force_n is not None]
        return bool(landed) and all(f.landing_impulse_ns is not None for f in landed)

    def _force_dt_kns(self) -> list[float | None]:
        """Each flight's landing-step force x dt, kN s (None for a flight still in the air)."""
        return [None if f.landing_force_n is None else f.landing_force_n * self.dt / 1e3 for f in self.flights]

    def landing_impulses_kns(self) -> list[float | None]:
        """Each flight's landing impulse, kN s, in the flights' order: ``m_w dv`` (the impact alone)
        where the solver reports it, else the landing step's force x dt; None for a flight still
        in the air at the end."""
        if self.impulse_reported:
            return [_kn(f.landing_impulse_ns) for f in self.flights]
        return self._force_dt_kns()

    def largest_landing_kns(self) -> float:
        """The largest of :meth:`landing_impulses_kns`, kN s; 0 when no wheel landed."""
        return max((i for i in self.landing_impulses_kns() if i is not None), default=0.0)

    def as_dict(self) -> dict[str, Any]:
        """The summary's ``contact`` entry.

        Each flight's ``landing_impulse_kNs`` is ``m_w dv``, the impact alone, where the solver
        reports it, else the landing step's force x dt (``landing_impulse_measure`` says which);
        ``landing_force_x_dt_kNs`` lists the force x dt of every flight, in the flights' order.
        """
        reported = self.impulse_reported
        # rigid contact: the landing force is an impulse within one step
        force_dt = self._force_dt_kns()
        flights = [{**f.as_dict(), "landing_impulse_kNs": i} for f, i in zip(self.flights, self.landing_impulses_kns())]
        measure = ("m_w dv: the impact alone" if reported else
                   "the landing step's force x dt (this solver reports no m_w dv): the step's ordinary contact force included")
        return {"law": self.law, "lift_off": self.occurred, "dt_s": self.dt,
                "unsettled_steps": list(self.unsettled_steps),
                "units": {"time": "s", "force": "kN", "impulse": "kN s"},
                "note": "rigid contact: a landing is a plastic impact, its force the impulse spread over one step; "
                        "landing_impulse_kNs is m_w dv, the impact alone, where the solver reports it (the coupled "
                        "solver), else the force x dt; landing_force_x_dt_kNs the step's force x dt, its ordinary "
                        "contact force included",
                "landing_impulse_measure": measure, "landing_force_x_dt_kNs": force_dt,
                "axles": self.per_axle(), "flights": flights}


class ContactEventRecorder:
    """Flights from the per-step airborne flags of a passage, fed block by block.

    Parameters
    ----------
    n_axles : int
    dt : float
        Step, s (row ``k`` of the passage ends at ``k dt``).
    law : str
        The contact law the run used.
    """

    def __init__(self, n_axles: int, dt: float, law: str = "unilateral"):
        self.n_axles, self.dt, self.law = int(n_axles), float(dt), check_contact(law)
        self._air = np.zeros(self.n_axles, dtype=bool)  # at rest on the rail at t = 0
        self._since = np.zeros(self.n_axles, dtype=np.int64)
        self._steps = np.zeros(self.n_axles, dtype=np.int64)
        self._flights: list[Flight] = []
        self._unsettled: list[int] = []
        self._k = 0  # steps seen

    def add(self, airborne: np.ndarray, contact: np.ndarray, unsettled: np.ndarray | None = None,
            impulse: np.ndarray | None = None) -> None:
        """Take the next ``m`` steps of the passage.

        Parameters
        ----------
        airborne : ndarray of bool (m, na)
            Whether each wheel was in the air over each step.
        contact : ndarray (m, na)
            Contact forces at the end of each step, N.
        unsettled : ndarray of bool (m,), optional
            Steps whose active set had not settled within :data:`MAX_ACTIVE_SET_PASSES` solves:
            each is logged as a warning and counted.
        impulse : ndarray (m, na), optional
            Each wheel's landing impulse ``m_w (zd_rail - v)`` in each step, N s (what a landing
            flight records; without it, None).

        Further columns (spare slots of a co-simulation) are ignored.
        """
        if unsettled is not None:
            for c in np.flatnonzero(unsettled):
                k = self._k + int(c) + 1
                self._unsettled.append(k)
                log.warning("step %d (t = %.6g s): the wheels in the air did not settle within %d solves; the last "
                            "one is kept", k, k * self.dt, MAX_ACTIVE_SET_PASSES)
        air = np.asarray(airborne, dtype=bool)[:, : self.n_axles]
        F = np.asarray(contact, dtype=float)[:, : self.n_axles]
        prev = np.vstack((self._air[None, :], air))
        self._steps += air.sum(axis=0)
        for c, a in zip(*np.nonzero(prev[1:] != prev[:-1])):
            k = self._k + int(c) + 1
            if air[c, a]:
                self._since[a] = k
            else:
                J = None if impulse is None else float(impulse[c, a])
                self._flights.append(Flight(int(a) + 1, float(self._since[a] * self.dt), k * self.dt, float(F[c, a]), J))
        self._air = air[-1].copy() if len(air) else self._air
        self._k += len(air)

    def result(self) -> ContactEvents:
        """The flights so far (those still on end with ``landing_s = None``), by lift-off time."""
        open_ = [Flight(int(a) + 1, float(self._since[a] * self.dt), None, None) for a in np.flatnonzero(self._air)]
        flights = sorted(self._flights + open_, key=lambda f: (f.lift_off_s, f.axle))
        return ContactEvents(self.law, self.n_axles, self.dt, tuple(flights), tuple(int(s) for s in self._steps),
                             tuple(self._unsettled))


def active_set_solve(coef, A_z, A_zd, m_w, ca: float, cv: float, speed: float, h: float, F0, r, r1, r2, Q, P3,
                     air, hw, passes: int = MAX_ACTIVE_SET_PASSES):
    """One step's contact forces and wheel motions with unilateral contact (numpy, dense).

    With ``o`` the wheels in contact and ``a`` those in the air, the wheel motion is the rail's
    for ``o`` (``z = z0 - Gz F``, ``zd = zd0 - Gzd F``, ``zdd = zdd0 - Gzdd F``, eqs. 17-19 under
    ``d = d* - Keff^-1 N_b^T F``) and the wheel's own for ``a`` (``zd = cv z + hv``,
    ``zdd = ca z + ha``), and the contact law ``F = F0 + A_z z + A_zd zd + m_w zdd`` holds with
    ``F = 0`` in the air; the unknown of a wheel is its force in contact, its displacement in
    the air. A wheel landing in the step (a plastic impact: it takes the rail's velocity) adds
    ``m_w (zd - v) / h`` to its force: the impulse the rail receives (the average-acceleration
    rule spreads an end-of-step force over two steps, ``h`` in all). ``v`` is the velocity it
    would have flown on under the vehicle's force of this same solution, ``F_car = F0 + A_z z +
    A_zd zd``: ``v = cv z_free + hv`` with ``z_free = (-F_car / m_w - ha) / ca``, so its row is the
    law with ``F_car`` scaled by ``1 + cv / (h ca)`` (a bridge FMU, which sees only that force,
    finds the same).

    Parameters
    ----------
    coef : ContactCoefficients
        ``on_N`` of the step (the flying wheels' columns).
    A_z, A_zd, m_w : ndarray
        The condensed contact law (N/m, N s/m, kg).
    ca, cv, speed, h : float
        Integrator coefficients, train speed (m/s) and step (s).
    F0 : ndarray (na,)
        State part of the contact law, N.
    r, r1, r2 : ndarray (na,)
        Irregularity under the wheels (m) and its first (-) and second (1/m) derivatives in x.
    Q : ndarray (3, na, na)
        ``N_b, N_b', N_b''`` rows of ``Keff^-1 N_b^T``: the rail's displacement (m/N), slope
        (1/N) and curvature (1/(m N)) under each wheel per unit contact force of each wheel.
    P3 : ndarray (3, na, 3)
        The same rows applied to ``d*``, ``hv`` and ``ha`` of the step (m, m/s, m/s^2 and their
        slopes and curvatures).
    air : ndarray of bool (na,)
        Wheels in the air at the start of the step.
    hw : (ndarray, ndarray)
        ``(hv, ha)`` of each wheel's start-of-step motion (m/s, m/s^2).
    passes : int
        Solves at most (each wheel switches at most once).

    Returns
    -------
    F, (z, zd, zdd), air, unsettled
        Contact forces (N), each wheel's motion at the end of the step (m, m/s, m/s^2), the
        wheels in the air over the step, and whether a wheel still asked to switch after
        ``passes`` solves (the last one is kept; the caller reports it).
    """
    hv, ha = hw
    V, zeros = speed, np.zeros_like(Q[0])
    P0, P1, P2 = P3[0, :, 0], P3[1, :, 0], P3[2, :, 0]  # N_b, N_b', N_b'' of d*
    z0 = rail_elevation(P0, r)  # the rail under no contact force
    zd0 = rail_velocity(cv, P0, P1, P3[0, :, 1], V, r1)
    zdd0 = rail_acceleration(ca, cv, P0, P1, P2, P3[1, :, 1], P3[0, :, 2], V, r2)
    Gz = Q[0]  # and per unit contact force of each wheel
    Gzd = rail_velocity(cv, Q[0], Q[1], zeros, V, zeros)
    c0, c1, c2 = rail_acceleration_coefficients(ca, cv, V)
    Gzdd = c0 * Q[0] + c1 * Q[1] + c2 * Q[2]
    air = np.array(air, dtype=bool)
    switched = np.zeros_like(air)
    start, unsettled = air.copy(), False
    for it in range(passes):
        o, a = (~air).astype(float), air.astype(float)
        landing = start & ~air
        lam = np.where(landing, landing_impulse_rate(m_w, h), 0.0)
        g = np.where(landing, landing_factor(m_w, h, ca, cv), 1.0)  # the landing rows' F_car
        car = A_z @ (o[:, None] * Gz) + A_zd @ (o[:, None] * Gzd)
        T = g[:, None] * car + (m_w * o)[:, None] * Gzdd + lam[:, None] * Gzd
        own = g[:, None] * (coef.on_N - ca * np.diag(m_w)) + ca * np.diag(m_w)  # flying columns: -on_N
        S = np.diag(o) + T * o[None, :] - own * a[None, :]
        rhs = (g * (F0 + A_z @ (o * z0) + A_zd @ (o * zd0 + a * hv)) + m_w * (o * zdd0 + a * ha)
               + lam * (zd0 - hv + cv * ha / ca))
        X = np.linalg.solve(S, rhs)
        F = o * X
        rail = (z0 - Gz @ F, zd0 - Gzd @ F, zdd0 - Gzdd @ F)
        flip = asks_to_switch(air, switched, F, X, cv * X + hv, rail[0], rail[1])
        if not flip.any():
            break
        if it == passes - 1:
            unsettled = True
            break
        air, switched = air ^ flip, switched | flip
    own = (X, cv * X + hv, ca * X + ha)
    return F, tuple(np.where(air, w, rl) for w, rl in zip(own, rail)), air, unsettled
