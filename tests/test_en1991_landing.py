"""The landing impulse of unilateral contact, m_w dv, against an event-driven reference.

The reference is computed here, apart from the solver: a quarter car (sprung mass on a spring
over a wheel) on rigid track through a smooth dip, integrated with scipy's DOP853 between the
events (lift-off when the contact force reaches zero, landing when the wheel meets the rail
coming down onto it), the landing a plastic impact of impulse ``m_w (v_rail - v_wheel)``. The
solver runs the car over a beam so stiff and heavy that it is rigid at this scale. A gentle
landing (a shallow dip) and a hard one (a deep dip), each within 2 % at dt = 0.1 ms, with the
compiled and the numpy step; the landing step's force x dt, the old measure, is off by more.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from trainbridge.models.bridge.linear import linearise
from trainbridge.models.bridge.responses import section_responses
from trainbridge.models.presets.beams import simple_beam
from trainbridge.models.solvers.coupled import CoupledOptions, Passage, solve_coupled
from trainbridge.models.vehicles.registry import sprung_mass
from trainbridge.models.vehicles.trains import train_from_vehicles

G = 9.81
M_S, M_W, K_S, C_S = 4000.0, 1500.0, 2.0e6, 1.0e4  # kg, kg, N/m, N s/m
V, X0 = 25.0, -0.5                                  # m/s, m: the wheel's start
DIP_AT, DIP_LEN = 5.0, 1.2                          # m


class Dip:
    """``r = -a/4 (1 - cos k s)^2`` on ``0 <= s = x - DIP_AT <= DIP_LEN``, ``k = 2 pi / DIP_LEN``;
    its largest downward curvature ``1.125 a k^2 / 2`` asks the wheel at V for ``V^2`` times it."""

    x_start, x_end = 0.0, 20.0

    def __init__(self, depth: float):
        self.a = depth

    def evaluate(self, x):
        x = np.asarray(x, dtype=float)
        k = 2 * np.pi / DIP_LEN
        u = k * (x - DIP_AT)
        on = (u >= 0) & (u <= 2 * np.pi)
        c, s = np.cos(u), np.sin(u)
        values = (-self.a / 4 * (1 - c) ** 2, -self.a / 2 * k * (1 - c) * s, -self.a / 2 * k * k * (s * s + c - c * c))
        return tuple(np.where(on, v, 0.0) for v in values)


def reference_impulses(depth: float, t_end: float) -> list[float]:
    """The impulse of every landing, ``m_w |v_wheel - v_rail|`` (N s), event by event."""
    dip = Dip(depth)

    def rail(t):
        r, r1, r2 = dip.evaluate(X0 + V * t)
        return float(r), float(V * r1), float(V * V * r2)  # elevation, velocity, acceleration in time

    def contact(t, y):  # on the rail, y = (z_s, v_s): the wheel follows the rail
        r, rd, rdd = rail(t)
        return M_W * rdd + (M_S + M_W) * G + K_S * (r - y[0]) + C_S * (rd - y[1])

    def on_rail(t, y):
        r, rd, _ = rail(t)
        return [y[1], (K_S * (r - y[0]) + C_S * (rd - y[1])) / M_S]

    def flying(t, y):  # y = (z_s, v_s, z_w, v_w)
        spring = K_S * (y[2] - y[0]) + C_S * (y[3] - y[1])
        return [y[1], spring / M_S, y[3], -spring / M_W - (M_S + M_W) * G / M_W]

    def lifts(t, y):
        return contact(t, y)

    def lands(t, y):
        return y[2] - rail(t)[0]

    lifts.terminal = lands.terminal = True
    lifts.direction = lands.direction = -1
    # positions from the static equilibrium on the flat rail (the spring's static force, M_S G,
    # is in the weights above), at rest
    t, y, air, out = 0.0, np.zeros(2), False, []
    while t < t_end:
        sol = solve_ivp(flying if air else on_rail, (t, t_end), y, events=lands if air else lifts, method="DOP853",
                        rtol=1e-11, atol=1e-13, max_step=1e-4)
        if sol.status != 1:
            break
        t, ye = sol.t_events[0][0], sol.y_events[0][0]
        r, rd, _ = rail(t)
        if air:  # a plastic impact: the wheel takes the rail's velocity
            out.append(M_W * abs(ye[3] - rd))
            if contact(t, ye[:2]) < 0.0:  # the rail would have to pull it down: it flies on at once
                y = np.array([ye[0], ye[1], r, rd])
                continue
            y = ye[:2].copy()
        else:
            y = np.array([ye[0], ye[1], r, rd])
        air = not air
    return out


def solver_run(depth: float, kernel: str, dt: float = 1e-4):
    s = simple_beam(20.0, 20, 2.0e11, 1.0e7, 1.0, 1.0e8)  # rigid at this scale
    train = train_from_vehicles([sprung_mass(M_S, M_W, K_S, C_S)])
    return solve_coupled(linearise(s, None), train, Dip(depth), Passage(V, start_x=X0),
                         section_responses(s.section("mid"), ("deflection",)),
                         CoupledOptions(dt=dt, contact="unilateral", kernel=kernel))


@pytest.mark.parametrize("depth, kind", [(0.006, "gentle"), (0.03, "hard")])
@pytest.mark.parametrize("kernel", ["compiled", "numpy"])
def test_landing_impulse_against_the_event_driven_reference(depth, kind, kernel):
    run = solver_run(depth, kernel)
    ref = reference_impulses(depth, float(run.t[-1]))
    flights = run.contact_events.flights
    assert len(ref) >= 1 and len(flights) == len(ref)
    first = ref[0]
    # N s: landing at 0.4 and 3.3 m/s relative to the rail (1.5 t wheel)
    assert (first < 1000.0) if kind == "gentle" else (first > 3000.0)
    for f, J in zip(flights, ref):
        assert f.landing_impulse_ns == pytest.approx(J, rel=0.02)
    if kind == "gentle":  # the old measure, the landing step's force x dt, carries the step's
        old = flights[0].landing_force_n * run.contact_events.dt  # ordinary contact force too
        assert abs(old / first - 1) > 2 * abs(flights[0].landing_impulse_ns / first - 1)


def test_the_impulse_converges_with_the_step_and_the_force_times_dt_does_not():
    depth = 0.006
    ref = reference_impulses(depth, 1.0)[0]
    err = {}
    for dt in (4e-4, 2e-4, 1e-4):
        f = solver_run(depth, "compiled", dt).contact_events.flights[0]
        err[dt] = (abs(f.landing_impulse_ns / ref - 1), f.landing_force_n * dt / ref - 1)
    assert err[1e-4][0] < 0.02
    assert err[1e-4][1] > 0.02  # force x dt converges at first order only (3.3 % at 0.1 ms)
    assert all(abs(j) < f for j, f in err.values())
