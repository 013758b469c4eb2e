"""Wheelsets that may leave the rail: unilateral contact on the bridge's side of a partitioned step.

With the wheelsets riding on the bridge (:meth:`~trainbridge.models.solvers.partitioned.BridgeStepper.wheel_map`)
the vehicles put forces ``F`` (N, compression positive) on the wheelsets and the bridge returns
the wheelsets' motion and the contact forces, an affine map of ``F`` within a step. With
unilateral contact (:mod:`~trainbridge.models.contact.laws`) each wheel is either

* **on the rail**: it follows the rail (eqs. 17-19) and ``F_c = F + m_w z''``, or
* **in the air**: ``F_c = 0`` and it moves under the car's force alone, ``m_w z'' = -F``, with the
  step's integrator applied to its own start-of-step state ``(z, z', z'')``:
  ``z' = cv z + hv``, ``z'' = ca z + ha``, so ``z = (-F / m_w - ha) / ca``.

A wheel landing in the step (a plastic impact) takes the rail's motion, and its contact force
carries the impulse that gives it the rail's velocity, ``m_w (zd_rail - v) / h`` with ``v`` the
velocity it would have flown on (its free flight under the same ``F``): the average-acceleration
rule spreads an end-of-step force over two steps, ``h`` in all.

For a given set of wheels in the air the map stays affine (:func:`restricted_map`): the wheels
on the rail solve the contact system among themselves, the others put no load on the bridge.
:func:`settle` chooses the set for the ``F`` it is given: from the previous step's set, release
the wheels on the rail whose contact force comes out tensile and put back the wheels in the air
that come out below the rail while coming down onto it, each wheel at most once a step, until
neither happens, at most :data:`~trainbridge.models.contact.laws.MAX_ACTIVE_SET_PASSES` solves (the
last one is kept).

A wheel's state (:data:`WheelSet`) is a plain tuple passed in and returned, as the bridge's.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.linalg.lapack import dgetrf as _dgetrf
from scipy.linalg.lapack import dgetri as _dgetri

from .laws import MAX_ACTIVE_SET_PASSES
from .rules import asks_to_switch, landing_factor, landing_impulse_rate

#: ``(airborne, z, zd, zdd)``: per wheel whether it is in the air (bool) and its displacement
#: (m, upward), velocity (m/s) and acceleration (m/s^2) at the end of the last step.
WheelSet = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]

#: ``(Qk, z0, zd0, e)`` of a step: ``Qk`` (3 na, na) the ``z, zd, zdd`` rows of the contact
#: compliance (m/N, ...), ``z0, zd0, e`` the rail motion under no contact force (m, m/s, m/s^2).
RailParts = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]

#: ``(A, b, R, r)`` of one active set: ``[z; zd; zdd; F_c] = A F + b`` (the wheels' motion and
#: contact forces) and ``R F + r`` the rail's elevation and velocity under every wheel (m, m/s).
ContactMap = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def resting_wheels(z: np.ndarray, zd: np.ndarray, zdd: np.ndarray) -> WheelSet:
    """Every wheel on the rail, with the rail's motion ``z, zd, zdd`` under it."""
    z = np.array(z, dtype=float)
    return np.zeros(z.shape, dtype=bool), z, np.array(zd, dtype=float), np.array(zdd, dtype=float)


def small_inverse(S: np.ndarray, what: str = "the wheelsets on the rail") -> np.ndarray:
    """``S^-1`` of a small dense matrix (LAPACK getrf and getri: a fraction of numpy's overhead).

    Raises LinAlgError naming the contact system of ``what`` if ``S`` is singular.
    """
    lu, piv, info = _dgetrf(S)
    if info == 0:
        S_inv, info = _dgetri(lu, piv)
    if info != 0:
        raise np.linalg.LinAlgError(f"singular contact system of {what}")
    return S_inv


def restricted_map(parts: RailParts, m_w: np.ndarray, airborne: np.ndarray, landing: np.ndarray,
                   flight: tuple[np.ndarray, np.ndarray], ca: float, cv: float, h: float) -> ContactMap:
    """The step's affine map of ``F`` (N) with the wheels ``airborne`` in the air.

    Parameters
    ----------
    parts : RailParts
        The rail's side of the step (``BridgeStepper.rail_parts``).
    m_w : ndarray (na,)
        Wheelset masses, kg (those in the air or landing > 0).
    airborne, landing : ndarray of bool (na,)
        The wheels in the air; the wheels on the rail that were in the air at the start of the step.
    flight : (hv, ha)
        The integrator's history of each wheel's own start-of-step state (m/s, m/s^2).
    ca, cv, h : float
        The integrator's coefficients (1/s^2, 1/s) and the step (s).

    Returns
    -------
    ContactMap
        Rows of a wheel on the rail as in ``wheel_map`` over the wheels on the rail only, with
        ``F_c = F + m_w zdd + lam (zd - v)`` (``lam = m_w / h`` landing, else 0; ``v = cv z' + hv``,
        ``z' = -F / (m_w ca) - ha / ca``); rows of a wheel in the air ``z = z'``, ``zd = cv z + hv``,
        ``zdd = ca z + ha``, ``F_c = 0``. ``R, r``: the rail's ``z, zd`` rows under every wheel,
        loaded by the wheels on the rail.
    """
    Qk, z0, zd0, e = parts
    na = len(m_w)
    hv, ha = flight
    on = np.flatnonzero(~airborne)
    A = np.zeros((4 * na, na))
    b = np.concatenate((z0, zd0, e, np.zeros(na)))
    if on.size:
        Qon = Qk[:, on]  # every wheel's rail motion per unit contact force of a wheel on the rail
        lam = np.where(landing[on], landing_impulse_rate(m_w[on], h), 0.0)
        S = m_w[on, None] * Qon[2 * na + on] + lam[:, None] * Qon[na + on]
        S += np.eye(on.size)
        S_inv = small_inverse(S)
        # the free flight's v = -cv F / (m_w ca) + hv - cv ha / ca, so lam v brings cv / (h ca) F
        D = S_inv * np.where(landing[on], landing_factor(m_w[on], h, ca, cv), 1.0)  # S^-1 diag(D)
        c = S_inv @ (m_w[on] * e[on] + lam * (zd0[on] - hv[on] + cv * ha[on] / ca))
        A[: 3 * na, on] = -(Qon @ D)
        b[: 3 * na] -= Qon @ c
        A[(3 * na + on)[:, None], on] = D
        b[3 * na + on] = c
    R, r = A[: 2 * na].copy(), b[: 2 * na].copy()  # before the rows of the wheels in the air are replaced
    air = np.flatnonzero(airborne)
    if air.size:
        dz = -1.0 / (m_w[air] * ca)  # d z / d F of a free wheelset
        bz = -ha[air] / ca
        for q in range(3):
            A[q * na + air] = 0.0
        A[air, air], b[air] = dz, bz
        A[na + air, air], b[na + air] = cv * dz, cv * bz + hv[air]
        A[2 * na + air, air], b[2 * na + air] = ca * dz, ca * bz + ha[air]
    return A, b, R, r


class ContactMaps:
    """The maps of one step by active set, each made when first asked for (derived data only).

    A partitioned master steps the bridge several times per step with other forces ``F``; the
    active set changes rarely, so each set's map is made once and reused. ``start`` is the set
    of wheels in the air at the start of the step (those now on the rail are landing).
    """

    def __init__(self, parts: RailParts, m_w: np.ndarray, start: np.ndarray, flight: tuple[np.ndarray, np.ndarray],
                 coefficients: tuple[float, float, float]):
        self.parts, self.m_w, self.start, self.flight, self.coefficients = parts, m_w, start, flight, coefficients
        self._maps: dict[bytes, ContactMap] = {}

    def __call__(self, airborne: np.ndarray) -> ContactMap:
        """The :data:`ContactMap` with the wheels ``airborne`` (bool, na) in the air."""
        key = airborne.tobytes()
        hit = self._maps.get(key)
        if hit is None:
            hit = self._maps[key] = restricted_map(self.parts, self.m_w, airborne, self.start & ~airborne,
                                                   self.flight, *self.coefficients)
        return hit


def _pass(maps: Callable[[np.ndarray], ContactMap], F: np.ndarray, airborne: np.ndarray, switched: np.ndarray,
          m_w: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One solve with the set ``airborne``: ``(A, y, change)``, ``change`` the wheels that ask to
    switch and have not switched yet in the step (``switched``)."""
    na = len(m_w)
    A, b, R, r = maps(airborne)
    y = A @ F + b
    rail = R @ F + r
    change = asks_to_switch(airborne, switched, y[3 * na :], y[:na], y[na : 2 * na], rail[:na], rail[na:])
    massless = change & ~airborne & (m_w == 0.0)
    if massless.any():
        k = int(np.flatnonzero(massless)[0])
        raise massless_wheel_error(k, x[k], y[3 * na + k])
    return A, y, change


def massless_wheel_error(k: int, x: float, force: float) -> ValueError:
    """The error of slot ``k`` (0-based) at ``x`` (m), a massless wheelset whose contact force
    ``force`` (N) turns tensile: it cannot fly on the bridge's side."""
    return ValueError(f"slot {k + 1} at x = {x:.6g} m: its contact force {force:.6g} N turns tensile, "
                      "but a massless wheelset cannot leave the rail: unilateral contact needs the wheelset's "
                      f"mass in the bridge FMU (m_w[{k + 1}] > 0)")


def settle(maps: Callable[[np.ndarray], ContactMap], F: np.ndarray, airborne: np.ndarray, m_w: np.ndarray,
           x: np.ndarray, passes: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """The active set for wheelset forces ``F`` (N) from the previous step's ``airborne``.

    ``maps`` gives the :data:`ContactMap` of a set (a :class:`ContactMaps`), ``x`` the wheel
    positions (m, for messages). The policy is :mod:`~trainbridge.models.contact.rules`'s: each
    wheel switches at most once (at a jump of the rail's curvature, the edge of a dip, a wheel
    released in a step may come out below the rail, whose position has barely moved yet; it is
    settled in the next step). After ``passes`` solves (default
    :data:`~trainbridge.models.contact.laws.MAX_ACTIVE_SET_PASSES`) the last one is kept.

    Returns ``(airborne, A, y, unsettled)``: the set kept, its map's ``A``, ``y = A F + b``
    (``[z; zd; zdd; F_c]``), and whether a wheel still asked to switch after the last solve
    (the caller reports it).

    Raises
    ------
    ValueError
        A massless wheel (``m_w = 0``) on the rail whose contact force comes out tensile: it cannot
        fly on the bridge's side (its motion would depend on the vehicle).
    """
    passes = MAX_ACTIVE_SET_PASSES if passes is None else passes
    switched = np.zeros_like(airborne)
    for it in range(passes):
        A, y, change = _pass(maps, F, airborne, switched, m_w, x)
        if not change.any():
            return airborne, A, y, False
        if it == passes - 1:
            break
        airborne, switched = airborne ^ change, switched | change
    return airborne, A, y, True
