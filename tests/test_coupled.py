"""The coupled solver against closed forms and independent solutions."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from trainbridge.models.bridge.linear import linearise
from trainbridge.models.bridge.responses import Response, point_load_correction, section_responses
from trainbridge.models.presets.beams import simple_beam
from trainbridge.models.solvers.coupled import (
    CoupledOptions,
    Passage,
    SolverDivergedError,
    solve_coupled,
)
from trainbridge.models.track.registry import make_irregularity
from trainbridge.models.vehicles.registry import moving_force, moving_mass, sprung_mass
from trainbridge.models.vehicles.trains import train_from_vehicles

# Yang & Yau (1997) / Biggs (1964) bridge and vehicle
L, E, I, m = 25.0, 2.87e9, 2.9, 2303.0
Mv, kv = 5750.0, 1595e3
V = 100 / 3.6
G = 9.81


@pytest.fixture(scope="module")
def beam():
    s = simple_beam(L, 20, E, I, 1.0e3, m)
    return s, linearise(s, None)


def run(beam, vehicle, dt, irr=None, integrator="newmark"):
    s, b = beam
    irr = irr or make_irregularity({"kind": "none"}, 0, L)
    return solve_coupled(b, train_from_vehicles([vehicle]), irr, Passage(V), section_responses(s.section("mid"), ("deflection", "moment")),
                         CoupledOptions(dt=dt, integrator=integrator))


def modal_reference(n_modes=12, sprung=True, t_end=L / V):
    """Independent solution: modal superposition of the beam, scipy's adaptive integrator."""
    wn = np.array([(n * np.pi / L) ** 2 * np.sqrt(E * I / m) for n in range(1, n_modes + 1)])
    n = np.arange(1, n_modes + 1)

    def contact(t, y):
        q = y[:n_modes]
        yc = np.sum(q * np.sin(n * np.pi * V * t / L))
        return Mv * G + kv * (yc - y[2 * n_modes]) if sprung else Mv * G

    def rhs(t, y):
        q, qd = y[:n_modes], y[n_modes : 2 * n_modes]
        F = contact(t, y)
        qdd = -wn**2 * q - 2.0 / (m * L) * F * np.sin(n * np.pi * V * t / L)
        out = np.concatenate([qd, qdd])
        if sprung:
            yc = np.sum(q * np.sin(n * np.pi * V * t / L))
            out = np.concatenate([out, [y[-1], kv * (yc - y[2 * n_modes]) / Mv]])
        return out

    y0 = np.zeros(2 * n_modes + (2 if sprung else 0))
    t = np.linspace(0, t_end, 4001)
    sol = solve_ivp(rhs, (0, t_end), y0, t_eval=t, rtol=1e-11, atol=1e-14, method="DOP853")
    mid = np.sum(sol.y[:n_modes] * np.sin(n * np.pi / 2)[:, None], axis=0)
    F = np.array([contact(tt, sol.y[:, k]) for k, tt in enumerate(sol.t)])
    return sol.t, mid, F


def test_moving_force_against_fryba(beam):
    h = run(beam, moving_force(Mv * G), 2e-4)
    t = h.t
    y = np.zeros_like(t)
    on = t <= L / V
    for n in range(1, 60, 2):  # Fryba (1972): series over the modes, odd ones at midspan
        wn = (n * np.pi / L) ** 2 * np.sqrt(E * I / m)
        Om = n * np.pi * V / L
        y -= 2 * Mv * G / (m * L) * np.where(on, (np.sin(Om * t) - Om / wn * np.sin(wn * t)) / (wn**2 - Om**2), 0) * np.sin(n * np.pi / 2)
    assert h.responses[on, 0].min() == pytest.approx(y[on].min(), rel=2e-3)
    np.testing.assert_allclose(h.responses[on, 0], y[on], atol=5e-3 * abs(y.min()))
    # static check: the midspan moment peak never falls below the static P L / 4 by much
    assert h.responses[:, 1].max() > 0.95 * Mv * G * L / 4


def test_sprung_mass_against_modal_solution(beam):
    t_ref, mid_ref, F_ref = modal_reference()
    h = run(beam, sprung_mass(Mv, 0.0, kv, 0.0), 2.5e-4)
    on = h.t <= L / V
    assert h.responses[on, 0].min() == pytest.approx(mid_ref.min(), rel=5e-3)
    assert h.contact[on, 0].max() == pytest.approx(F_ref.max(), rel=1e-2)
    assert h.contact[on, 0].min() == pytest.approx(F_ref.min(), rel=1e-2)


def damped_beam(ratio=0.05):
    from trainbridge.models.bridge.linear import Damping

    s = simple_beam(L, 20, E, I, 1.0e3, m)
    return s, linearise(s, None, Damping(ratios=(ratio, ratio)))


def test_slow_sprung_mass_gives_the_published_static_deflection():
    """At walking pace (speed parameter ~0.004) on a damped beam the passage is quasi-static.

    The midspan deflection peak is the published static deflection of this bridge under the
    vehicle weight, 2.206 mm (Yang & Yau 1997), the moment peak P L / 4, the contact force the weight.
    """
    s, b = damped_beam()
    h = solve_coupled(b, train_from_vehicles([sprung_mass(Mv, 0.0, kv, 0.0)]), make_irregularity({"kind": "none"}, 0, L),
                      Passage(1.0), section_responses(s.section("mid"), ("deflection", "moment")), CoupledOptions(dt=0.01))
    assert h.responses[:, 0].min() == pytest.approx(-2.206e-3, rel=1e-3)
    assert h.responses[:, 1].max() == pytest.approx(Mv * G * L / 4, rel=1e-3)
    np.testing.assert_allclose(h.contact[:, 0], Mv * G, rtol=1e-3)


def test_newmark_is_second_order_on_a_moving_mass():
    """Error ratio ~4 per halving of dt (max error over the passage against a dt/64 reference).

    A little stiffness-proportional damping (1.5 % at the fundamental) keeps the unresolved
    high bending modes of the mesh from polluting the comparison; undamped, those modes make
    the ratio wander between 2 and 4 at these steps.
    """
    from trainbridge.models.bridge.linear import Damping

    s = simple_beam(L, 20, E, I, 1.0e3, m)
    b = linearise(s, None, Damping(rayleigh=(0.0, 1e-3)))
    tr = train_from_vehicles([moving_mass(20000.0)])
    irr = make_irregularity({"kind": "none"}, 0, L)
    rs = section_responses(s.section("mid"), ("deflection",))

    def go(dt):
        return solve_coupled(b, tr, irr, Passage(V), rs, CoupledOptions(dt=dt))

    ref = go(2.0**-14)
    errs = []
    for p in (6, 7, 8):
        h = go(2.0**-p)
        stride = 2 ** (14 - p)
        n = min(len(h.t), len(ref.t[::stride]))
        on = h.t[:n] <= L / V
        errs.append(np.abs(h.responses[:n, 0] - ref.responses[::stride][:n, 0])[on].max())
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    assert all(3.6 < r < 4.4 for r in ratios), ratios


def test_wilson_theta_agrees_with_newmark(beam):
    a = run(beam, sprung_mass(Mv, 0.0, kv, 0.0), 5e-4)
    b = run(beam, sprung_mass(Mv, 0.0, kv, 0.0), 5e-4, integrator="wilson")
    assert b.responses[:, 0].min() == pytest.approx(a.responses[:, 0].min(), rel=1e-2)


def test_separation_is_detected_and_run_continues(beam):
    irr = make_irregularity({"kind": "sine", "amplitude": 0.03, "wavelength": 2.0}, 0, L)
    h = run(beam, sprung_mass(Mv, 500.0, kv, 0.0), 5e-4, irr=irr)
    assert h.separation.occurred and h.separation.axle == 1
    assert 0 < h.separation.first_time_s < L / V
    assert h.t[-1] >= L / V


def test_divergence_is_caught(beam):
    s, b = beam
    import dataclasses

    from trainbridge.models.bridge.linear import LinearBridge

    bad = dataclasses.replace(b, C=(-50.0 * b.M).tocsc())  # negative damping
    with pytest.raises(SolverDivergedError, match="diverged at step"):
        solve_coupled(bad, train_from_vehicles([moving_force(1e5)]), make_irregularity({"kind": "none"}, 0, L),
                      Passage(V, tail=5.0), section_responses(s.section("mid"), ("deflection",)), CoupledOptions(dt=1e-3))


# Sections at a node, seen from both elements that meet there: the recorder corrects the end of
# the element carrying the wheel (the other end is exact: its element is unloaded).
LE = L / 20


def node_sections(node):
    return [Response("moment", "left", node - 1, 1.0), Response("moment", "right", node, 0.0),
            Response("shear", "left", node - 1, 1.0), Response("shear", "right", node, 0.0)]


def on_adjacent_elements(x, xs):
    """Wheel strictly inside one of the two elements at the node at ``xs`` (not at a node)."""
    return (np.abs(x - xs) < LE) & (np.abs(x - xs) > 1e-6)


@pytest.mark.parametrize("node", [10, 6])
def test_nodal_section_forces_of_a_slow_moving_force_are_the_static_closed_form(node):
    """Quasi-static passage: moment and shear at a node against the simple beam's closed form.

    With the wheel on an element next to the section the uncorrected nodal values are off by the
    fixed-end forces of that element (~3 % of P L / 4 for the moment, up to P for the shear).
    """
    s, b = damped_beam()
    P = Mv * G
    xs = node * LE
    h = solve_coupled(b, train_from_vehicles([moving_force(P)]), make_irregularity({"kind": "none"}, 0, L),
                      Passage(1.0), node_sections(node), CoupledOptions(dt=0.01))
    a = h.axle_x[:, 0]
    near = on_adjacent_elements(a, xs)
    assert near.sum() > 200
    M_static = np.where(a < xs, P * a * (L - xs) / L, P * xs * (L - a) / L)
    V_static = np.where(a < xs, -P * a / L, P * (L - a) / L)  # V = dM/dx at the section
    for col in (0, 1):
        np.testing.assert_allclose(h.responses[near, col], M_static[near], atol=1e-3 * P * L / 4)
        np.testing.assert_allclose(h.responses[near, 2 + col], V_static[near], atol=5e-3 * P)


@pytest.mark.parametrize("vehicle", [moving_force(Mv * G), moving_mass(Mv)], ids=["force", "mass"])
def test_nodal_section_forces_at_speed_are_continuous_and_corrected(beam, vehicle):
    """At 100 km/h the two sides of a node agree (no load acts at the node itself; the elements'
    own inertia is a small remainder), and each side differs from the plain interpolated
    value just inside its element by the point-load correction times the contact force."""
    s, b = beam
    node, P = 10, Mv * G
    xs = node * LE
    inner = [Response("moment", "in_left", node - 1, 1.0 - 1e-9), Response("moment", "in_right", node, 1e-9)]
    h = solve_coupled(b, train_from_vehicles([vehicle]), make_irregularity({"kind": "none"}, 0, L), Passage(V),
                      node_sections(node) + inner, CoupledOptions(dt=5e-4))
    a, F = h.axle_x[:, 0], h.contact[:, 0]
    near = on_adjacent_elements(a, xs)
    r = h.responses[near]
    np.testing.assert_allclose(r[:, 0], r[:, 1], atol=2e-3 * P * L / 4)
    np.testing.assert_allclose(r[:, 2], r[:, 3], atol=3e-2 * P)
    corr = point_load_correction(b, node_sections(node)[:2], a[near])
    assert np.abs(corr[0]).max() > 0.1 * LE  # the check is not vacuous: the correction is large here
    np.testing.assert_allclose(r[:, 0], r[:, 4] + corr[0] * F[near], atol=1e-6 * P * L / 4)
    np.testing.assert_allclose(r[:, 1], r[:, 5] + corr[1] * F[near], atol=1e-6 * P * L / 4)


def wheeled_modal_reference(m_w, c, amplitude, wavelength, n_modes=16, t_end=L / V):
    """Independent solution of a damped sprung mass on a wheelset of mass ``m_w`` running over a
    sine irregularity ``r = A sin(2 pi x / lambda)`` on the undamped beam, by modal superposition.

    The wheel follows the rail, ``y_w = sum q_n phi_n(x) + r(x)``, so its inertia couples the
    modes: ``(m L / 2 I + m_w phi phi^T) q'' = -phi (R + m_w (2 v phi'.q' + v^2 phi''.q + v^2 r'') +
    k (y_w - y_s) + c (y_w' - y_s')) - m L / 2 omega^2 q``, with ``R = (M_v + m_w) g``; the body
    obeys ``M_v y_s'' = k (y_w - y_s) + c (y_w' - y_s')``. The contact force is the bracket.
    """
    n = np.arange(1, n_modes + 1)
    wn = (n * np.pi / L) ** 2 * np.sqrt(E * I / m)
    kx, kr = n * np.pi / L, 2 * np.pi / wavelength
    M0 = m * L / 2

    def parts(t, y):
        q, qd, ys, ysd = y[:n_modes], y[n_modes : 2 * n_modes], y[-2], y[-1]
        x = V * t
        phi, dphi, d2phi = np.sin(kx * x), kx * np.cos(kx * x), -kx**2 * np.sin(kx * x)
        r, r1, r2 = amplitude * np.sin(kr * x), amplitude * kr * np.cos(kr * x), -amplitude * kr**2 * np.sin(kr * x)
        yw, ywd = phi @ q + r, phi @ qd + V * (dphi @ q) + V * r1
        suspension = kv * (yw - ys) + c * (ywd - ysd)
        rest = (Mv + m_w) * G + m_w * (2 * V * (dphi @ qd) + V * V * (d2phi @ q) + V * V * r2) + suspension
        return phi, q, qd, rest, suspension

    def rhs(t, y):
        phi, q, qd, rest, suspension = parts(t, y)
        qdd = np.linalg.solve(M0 * np.eye(n_modes) + m_w * np.outer(phi, phi), -phi * rest - M0 * wn**2 * q)
        return np.concatenate([qd, qdd, [y[-1], suspension / Mv]])

    def contact(t, y):
        phi, _, _, rest, _ = parts(t, y)
        return rest + m_w * (phi @ rhs(t, y)[n_modes : 2 * n_modes])

    t = np.linspace(0, t_end, 4001)
    sol = solve_ivp(rhs, (0, t_end), np.zeros(2 * n_modes + 2), t_eval=t, rtol=1e-10, atol=1e-13, method="DOP853")
    mid = np.sum(sol.y[:n_modes] * np.sin(n * np.pi / 2)[:, None], axis=0)
    return sol.t, mid, np.array([contact(tt, sol.y[:, k]) for k, tt in enumerate(sol.t)])


@pytest.mark.parametrize("integrator", ["newmark", "wilson"])
def test_damped_sprung_mass_with_wheel_over_a_sine_against_modal_solution(beam, integrator):
    """Every term of the contact system: the wheelset's inertia (eqs. 22, 25, 28), the suspension
    damping through the rail velocity, and the irregularity's r, r', r'' (eqs. 29-30)."""
    m_w, c, A, lam = 1000.0, 2.0e4, 0.002, 5.0
    t_ref, mid_ref, F_ref = wheeled_modal_reference(m_w, c, A, lam)
    irr = make_irregularity({"kind": "sine", "amplitude": A, "wavelength": lam}, 0, L)
    h = run(beam, sprung_mass(Mv, m_w, kv, c), 2.5e-4, irr, integrator=integrator)
    on = (h.t > 0) & (h.t < L / V - 1e-9)
    mid = np.interp(h.t[on], t_ref, mid_ref)
    F = np.interp(h.t[on], t_ref, F_ref)
    np.testing.assert_allclose(h.responses[on, 0], mid, atol=1e-2 * np.abs(mid_ref).max())
    # the wheelset's inertia sees the curvature of the Hermite deck, which jumps at the nodes:
    # the FE contact force carries those jumps (a few % of the range at a node), the modes do not
    np.testing.assert_allclose(h.contact[on, 0], F, atol=4e-2 * np.ptp(F_ref))
    assert np.sqrt(np.mean((h.contact[on, 0] - F) ** 2)) < 1.5e-2 * np.ptp(F_ref)


def test_the_passage_ends_when_the_last_axle_has_left(beam):
    """The run stops at the first step at which the last axle is past the deck end."""
    h = run(beam, sprung_mass(Mv, 0.0, kv, 0.0), 1e-3)
    last = h.axle_x[:, -1]
    assert last[-1] > L and last[-2] <= L


def test_result_says_how_it_was_obtained_and_progress_is_reported(beam):
    """The result names its method and wall time; progress reaches the last step, block by block."""
    s, b = beam
    calls = []
    h = solve_coupled(b, train_from_vehicles([moving_force(1e5)]), make_irregularity({"kind": "none"}, 0, L),
                      Passage(V), section_responses(s.section("mid"), ("deflection",)), CoupledOptions(dt=1e-3),
                      progress=lambda k, n: calls.append((k, n)))
    assert h.method == "coupled" and h.status == "complete" and h.wall_time_s > 0
    n = h.n_steps
    assert calls[-1] == (n, n) and all(m == n for _, m in calls)
    assert [k for k, _ in calls] == sorted({min(n, k0 + 256) for k0 in range(0, n, 256)})


def test_divergence_names_the_first_step_beyond_the_bound(beam):
    """The reported step is the first at which the bridge leaves the bound, found independently
    by the same run with a bound no displacement reaches."""
    s, b = beam
    import dataclasses

    bad = dataclasses.replace(b, C=(-50.0 * b.M).tocsc())  # negative damping: grows without limit
    args = (bad, train_from_vehicles([moving_force(1e5)]), make_irregularity({"kind": "none"}, 0, L),
            Passage(V, tail=0.3), section_responses(s.section("mid"), ("deflection",)))
    free = solve_coupled(*args, CoupledOptions(dt=1e-3, divergence_bound=1e300))
    mid = np.abs(free.responses[:, 0])
    bound = 0.5 * mid.max()
    with pytest.raises(SolverDivergedError) as err:
        solve_coupled(*args, CoupledOptions(dt=1e-3, divergence_bound=bound))
    # the midspan deflection is one DOF of the bridge: the first step beyond the bound is at or before it
    first_mid = int(np.flatnonzero(mid >= bound)[0])
    assert 0 < err.value.step <= first_mid and err.value.time_s == pytest.approx(err.value.step * 1e-3)
    assert f"beyond {bound} m" in str(err.value)


def test_the_solve_is_logged_with_its_step_count(beam, caplog):
    s, b = beam
    with caplog.at_level("INFO", logger="trainbridge.models.solvers.coupled"):
        h = solve_coupled(b, train_from_vehicles([moving_force(1e5)]), make_irregularity({"kind": "none"}, 0, L),
                          Passage(V), section_responses(s.section("mid"), ("deflection",)), CoupledOptions(dt=1e-3))
    line = next(r.getMessage() for r in caplog.records if r.name == "trainbridge.models.solvers.coupled")
    assert line.startswith(f"coupled solve: {h.n_steps} steps of 0.001 s in ") and line.endswith(" us/step)")
    per_step = float(line.rsplit("(", 1)[1].split()[0])
    assert per_step == pytest.approx(1e6 * h.wall_time_s / h.n_steps, rel=0.01, abs=0.1)
