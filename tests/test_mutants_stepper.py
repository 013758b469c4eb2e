"""The vehicle stepper (vehicles/stepper) against an independent solution of the upper DOFs'
equation of motion: wheels driven along a prescribed rail motion, the upper DOFs integrated by
SciPy's adaptive Runge-Kutta at a tight tolerance, and the contact force of eq. (9) evaluated on
that solution.

The vehicle has two upper DOFs coupled to each other and three wheels coupled unevenly to them,
so that every block of eq. (8) (``M_uu``, ``C_uu``, ``K_uu``, ``C_ul``, ``K_ul``, ``C_lu``,
``K_lu``) is full and not symmetric where it need not be.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from trainbridge.models.vehicles.base import Vehicle
from trainbridge.models.vehicles.stepper import VehicleStepper
from trainbridge.models.vehicles.trains import TrainMatrices

# springs and dampers between DOFs (0, 1: upper; 2, 3, 4: wheels), N/m and N s/m
SPRINGS = {(0, 1): 4e5, (0, 2): 1.1e6, (0, 3): 0.7e6, (1, 3): 0.5e6, (1, 4): 0.9e6}
DAMPERS = {(0, 1): 3e3, (0, 2): 6e3, (0, 3): 2e3, (1, 3): 4e3, (1, 4): 5e3}
AMPLITUDE = np.array([2e-3, -1.5e-3, 1e-3])  # m
OMEGA = np.array([23.0, 41.0, 57.0])  # rad/s


def assembled(links: dict, n: int = 5) -> np.ndarray:
    """A spring (or damper) network's matrix: the sum of ``k (e_i - e_j)(e_i - e_j)^T``."""
    out = np.zeros((n, n))
    for (i, j), k in links.items():
        e = np.zeros(n)
        e[i], e[j] = 1.0, -1.0
        out += k * np.outer(e, e)
    return out


def vehicle() -> Vehicle:
    M_uu = np.array([[1200.0, 150.0], [150.0, 800.0]])  # a mass coupling as well
    return Vehicle(name="two-body", model="test", M_uu=M_uu, m_w=np.array([90.0, 110.0, 70.0]),
                   C=assembled(DAMPERS), K=assembled(SPRINGS), axle_offsets=np.array([0.0, 2.0, 5.0]),
                   static_loads=np.array([2e4, 3e4, 1.5e4]), length=6.0)


def rail(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``z = a (1 - cos w t)`` under each wheel and its derivatives: at rest at t = 0."""
    return (AMPLITUDE * (1.0 - np.cos(OMEGA * t)), AMPLITUDE * OMEGA * np.sin(OMEGA * t),
            AMPLITUDE * OMEGA ** 2 * np.cos(OMEGA * t))


def reference(v: Vehicle, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``q, q'`` at ``times`` from ``M_uu q'' = -(C_uu q' + K_uu q + C_ul zd + K_ul z)``, at rest at 0."""
    Minv = np.linalg.inv(v.M_uu)

    def rhs(t, y):
        q, qd = y[:2], y[2:]
        z, zd, _ = rail(t)
        return np.concatenate([qd, -Minv @ (v.C_uu @ qd + v.K_uu @ q + v.C_ul @ zd + v.K_ul @ z)])

    sol = solve_ivp(rhs, (0.0, times[-1]), np.zeros(4), method="DOP853", t_eval=times, rtol=1e-11, atol=1e-14)
    assert sol.success
    return sol.y[:2].T, sol.y[2:].T


def eq9(v: Vehicle, q, qd, t) -> np.ndarray:
    """The contact force of eq. (9), compression positive, N."""
    z, zd, zdd = rail(t)
    return v.static_loads + v.m_w * zdd + v.C_lu @ qd + v.C_ll @ zd + v.K_lu @ q + v.K_ll @ z


@pytest.mark.parametrize("integrator, tau", [("newmark", 1.0), ("wilson", 1.4)])
def test_the_stepper_integrates_the_upper_dofs_equation_of_motion(integrator, tau):
    v = vehicle()
    h, n = 2e-4, 1500
    st = VehicleStepper(TrainMatrices.of(v), h, integrator)
    state = st.initial_state()
    qs, forces = [], []
    for k in range(n):
        t_eval = (k + tau) * h  # the evaluation point of the step
        state, F = st.step(state, *rail(t_eval))
        qs.append(state[0])
        forces.append(F)
    times = h * np.arange(1, n + 1)
    q_ref, qd_ref = reference(v, times)
    scale = np.abs(q_ref).max()
    assert scale > 1e-4  # the wheels drive the upper DOFs by millimetres
    # second-order schemes at w h <= 0.012: errors of order 1e-5 of the motion
    np.testing.assert_allclose(np.array(qs), q_ref, rtol=0.0, atol=2e-3 * scale)
    if integrator == "newmark":  # the force at the end of each step, against eq. (9) on the reference
        F_ref = np.array([eq9(v, q, qd, t) for q, qd, t in zip(q_ref, qd_ref, times)])
        dyn = np.abs(F_ref - v.static_loads).max()
        np.testing.assert_allclose(np.array(forces), F_ref, rtol=0.0, atol=2e-3 * dyn)


def test_the_upper_dofs_settle_on_the_static_solution_of_a_raised_rail():
    """A rail raised by a constant amount and held there: the upper DOFs come to rest at
    ``q = -K_uu^-1 K_ul z``, and the wheels carry the static loads plus ``K_lu q + K_ll z``."""
    v = vehicle()
    blocks = TrainMatrices.of(v)
    st = VehicleStepper(blocks, 2e-3, "newmark")
    z = np.array([1e-3, 2e-3, -1e-3])
    state = st.initial_state()
    for _ in range(4000):  # 8 s: the slowest mode is damped by orders of magnitude
        state, F = st.step(state, z, np.zeros(3), np.zeros(3))
    q_static = -np.linalg.solve(v.K_uu, v.K_ul @ z)
    np.testing.assert_allclose(state[0], q_static, rtol=1e-6)
    np.testing.assert_allclose(F, v.static_loads + v.K_lu @ q_static + v.K_ll @ z, rtol=1e-9)
