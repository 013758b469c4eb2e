"""One wheel, one step, every implementation of the unilateral active set.

A wheel of mass ``m`` on a rigid rail (no bridge), pressed down by a car whose force on it is
``F_car = F0 + A_z z + A_zd zd`` (N; constant when ``A_z = A_zd = 0``), over one step of the
average-acceleration rule. The rail's motion at the end of the step is ``(r, V r', V^2 r'')``.
The same case runs through the coupled numpy step (``laws.active_set_solve``), the coupled
compiled step (``compiled.active_set_step``) and the bridge FMU's side of a partitioned step
(``partitioned.settle``, whose input is the car's force itself: only with ``A_z = A_zd = 0``), and
that side compiled (``unilateral_kernels.settle``, the bridge FMU's where numba is).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

IMPLEMENTATIONS = ("numpy", "compiled", "fmu", "fmu-compiled")


class Outcome(NamedTuple):
    force: float  # contact force, N
    z: float  # the wheel's displacement (m) and velocity (m/s) at the end of the step
    zd: float
    air: bool  # in the air at the end of the step
    unsettled: bool  # the active set had not settled within the solves allowed


def one_wheel_step(impl: str, start, rail=(0.0, 0.0, 0.0), m=1000.0, h=1e-3, F0=5.0e4, A_z=0.0, A_zd=0.0,
                   speed=30.0, passes=8) -> Outcome:
    """The end of one step of ``impl`` from ``start = (air, z, zd, zdd)`` of the wheel.

    ``rail = (r, r', r'')``: the irregularity under the wheel at the end of the step (m, -, 1/m).
    """
    from trainbridge.models.integrators import make_integrator

    nm = make_integrator("newmark")
    ca, cv = nm.coefficients(h)
    air, z, zd, zdd = start
    one = np.ones(1)
    r, r1, r2 = (np.array([float(v)]) for v in rail)
    hw = nm.history(z * one, zd * one, zdd * one, h)
    if impl.startswith("fmu"):
        side = _fmu if impl == "fmu" else _fmu_compiled
        return side(np.array([bool(air)]), hw, (ca, cv, h), (r, r1, r2), m * one, F0 * one, speed, passes)
    Az, Azd, m_w, F0a = np.array([[A_z]]), np.array([[A_zd]]), m * one, F0 * one
    on = (Az + cv * Azd + ca * np.diag(m_w), speed * Azd + (2 * speed * cv) * np.diag(m_w),
          speed * speed * np.diag(m_w))  # the law's blocks on N_b, N_b', N_b'' (ContactCoefficients)
    Q, P3 = np.zeros((3, 1, 1)), np.zeros((3, 1, 3))  # a rigid rail: no deck motion
    if impl == "numpy":
        from trainbridge.models.solvers.coupled_terms import ContactCoefficients

        F, motion, air_end, unsettled = active_set_numpy(ContactCoefficients(*on), Az, Azd, m_w, ca, cv, speed, h,
                                                         F0a, r, r1, r2, Q, P3, np.array([bool(air)]), hw, passes)
        return Outcome(float(F[0]), float(motion[0][0]), float(motion[1][0]), bool(air_end[0]), bool(unsettled))
    return _compiled(on, (Az, Azd, m_w, F0a), nm, (ca, cv, h, speed), (r, r1, r2), start, passes)


def active_set_numpy(*args):
    from trainbridge.models.contact.laws import active_set_solve

    return active_set_solve(*args)


def _compiled(on, law_arrays, nm, consts, rail, start, passes) -> Outcome:
    from trainbridge.models.contact.compiled import (
        CSR,
        SETTLED,
        SINGULAR,
        ContactLaw,
        StepCoefficients,
        StepContact,
        active_set_step,
        active_set_work,
    )

    ca, cv, h, speed = consts
    Az, Azd, m_w, F0a = law_arrays
    one, nil = np.ones(1), np.zeros(1)
    cols = [nm.history(*(one if i == j else nil for j in range(3)), h) for i in range(3)]
    coef = StepCoefficients(ca, cv, speed, h, *(float(c[1][0]) for c in cols), *(float(c[0][0]) for c in cols))
    B = np.hstack(on)[0]
    law = ContactLaw(CSR(np.array([0, 3]), np.array([0, 1, 2]), B.copy()), Az, Azd, m_w)
    step = StepContact(F0a, *rail, np.zeros((3, 1, 1)), np.zeros((3, 1, 3)))
    air8 = np.array([int(start[0])], dtype=np.int8)
    motion = np.array([[start[1]], [start[2]], [start[3]]], dtype=float)
    F, z, zd = np.zeros(1), np.zeros(1), np.zeros(1)
    status = active_set_step(law, coef, step, air8, motion, active_set_work(1, passes), F, z, zd)
    assert status != SINGULAR
    return Outcome(float(F[0]), float(z[0]), float(zd[0]), bool(air8[0]), status != SETTLED)


def _fmu(air, hw, coefficients, rail, m_w, F, speed, passes) -> Outcome:
    import trainbridge.models.contact.partitioned as side

    r, r1, r2 = rail
    parts = (np.zeros((3, 1)), r, speed * r1, speed * speed * r2)  # a rigid rail: no compliance
    maps = side.ContactMaps(parts, m_w, air, hw, coefficients)
    kept, side.MAX_ACTIVE_SET_PASSES = side.MAX_ACTIVE_SET_PASSES, passes
    try:
        airborne, _, y, unsettled = side.settle(maps, F, air, m_w, np.zeros(1))
    finally:
        side.MAX_ACTIVE_SET_PASSES = kept
    return Outcome(float(y[3]), float(y[0]), float(y[1]), bool(airborne[0]), bool(unsettled))


def _fmu_compiled(air, hw, coefficients, rail, m_w, F, speed, passes) -> Outcome:
    from trainbridge.models.solvers import unilateral_kernels as uk
    from trainbridge.models.solvers.kernel_args import ContactFactors, Flight, FlightCoefficients, SettleWork

    r, r1, r2 = rail
    f = ContactFactors(np.zeros((3, 1, 1)), np.empty((1, 1)), np.empty(1, dtype=np.int64),
                       np.concatenate((r, speed * r1, speed * speed * r2, [0.0])))  # a rigid rail
    airborne, y, J, w = air.copy(), np.empty(4), np.empty((2, 1)), SettleWork.of(1)
    flight, coef = Flight(m_w, air.copy(), hw[0], hw[1]), FlightCoefficients(*coefficients)
    code = uk.settle(f, flight, coef, F, airborne, y, w, passes)
    assert code in (uk.SETTLED, uk.UNSETTLED)
    uk.set_jacobian(f, flight, coef, airborne, J, w)
    ca, cv, _ = coefficients
    dz = -1.0 / (m_w[0] * ca)
    assert J.tolist() == ([[dz], [cv * dz]] if airborne[0] else [[0.0], [0.0]])  # the rigid rail's: none
    return Outcome(float(y[3]), float(y[0]), float(y[1]), bool(airborne[0]), code == uk.UNSETTLED)
