"""The deck acceleration of a passage against the closed form of a resonant train of forces."""
from __future__ import annotations

import numpy as np
import pytest

from trainbridge.models.bridge.linear import Damping, linearise
from trainbridge.models.bridge.modal_bridge import Reduction
from trainbridge.models.bridge.responses import section_responses
from trainbridge.models.presets.beams import simple_beam
from trainbridge.models.solvers.coupled import CoupledOptions, Passage, solve_coupled
from trainbridge.models.solvers.deck_acceleration import LIMITS_M_S2
from trainbridge.models.track.registry import make_irregularity
from trainbridge.models.vehicles.registry import moving_force
from trainbridge.models.vehicles.trains import train_from_vehicles

L, EI, m, P, D, N_FORCES = 20.0, 3.0e10, 15000.0, 170e3, 18.0, 10
ZETA = 0.01  # the damping ratio asked of modes 1 and 2


def omega(n):
    """Circular frequency of bending mode ``n`` of the simple span, rad/s."""
    return (n * np.pi / L) ** 2 * np.sqrt(EI / m)


def requested_ratio(n):
    """Damping ratio of mode ``n`` under Rayleigh damping of ZETA at modes 1 and 2, by hand:
    alpha = 2 zeta w1 w2 / (w1 + w2), beta = 2 zeta / (w1 + w2), zeta_n = alpha / (2 w_n) + beta w_n / 2."""
    w1, w2 = omega(1), omega(2)
    alpha, beta = 2 * ZETA * w1 * w2 / (w1 + w2), 2 * ZETA / (w1 + w2)
    return alpha / (2 * omega(n)) + beta * omega(n) / 2


def closed_form_mode(t, n, v, zeta, t_enter):
    """Modal coordinate, velocity and acceleration of mode ``n`` (shape sin(n pi x / L), modal mass
    m L / 2) under one downward force P entering at ``t_enter`` (Fryba 1972; damped, exact)."""
    w = omega(n)
    wd = w * np.sqrt(1 - zeta ** 2)
    Om = n * np.pi * v / L
    F = 2 * P / (m * L)
    T = L / v
    delta = (w ** 2 - Om ** 2) ** 2 + (2 * zeta * w * Om) ** 2
    A, B = F * (w ** 2 - Om ** 2) / delta, -F * 2 * zeta * w * Om / delta  # q_p = A sin + B cos
    C1 = -B
    C2 = (zeta * w * C1 - A * Om) / wd

    def forced(tau):
        e = np.exp(-zeta * w * tau)
        q = A * np.sin(Om * tau) + B * np.cos(Om * tau) + e * (C1 * np.cos(wd * tau) + C2 * np.sin(wd * tau))
        qd = (A * Om * np.cos(Om * tau) - B * Om * np.sin(Om * tau)
              + e * ((C2 * wd - zeta * w * C1) * np.cos(wd * tau) - (C1 * wd + zeta * w * C2) * np.sin(wd * tau)))
        return q, qd

    tau = t - t_enter
    q, qd = np.zeros_like(t), np.zeros_like(t)
    on = (tau >= 0) & (tau <= T)
    q[on], qd[on] = forced(tau[on])
    after = tau > T
    qT, qdT = forced(np.array([T]))
    s = tau[after] - T
    e = np.exp(-zeta * w * s)
    q[after] = e * (qT * np.cos(wd * s) + (qdT + zeta * w * qT) / wd * np.sin(wd * s))
    qd[after] = e * (qdT * np.cos(wd * s) - (zeta * w * qdT + w ** 2 * qT) / wd * np.sin(wd * s))
    f = np.where(on, F * np.sin(Om * np.clip(tau, 0, T)), 0.0)
    return q, qd, f - 2 * zeta * w * qd - w ** 2 * q


@pytest.fixture(scope="module")
def resonance():
    s = simple_beam(L, 20, EI, 1.0, 1.0e3, m)
    b = linearise(s, None, Damping(ratios=(ZETA, ZETA)))
    n0 = (np.pi / L) ** 2 * np.sqrt(EI / m) / (2 * np.pi)
    v = n0 * D  # the first resonance of a train of forces every D
    train = train_from_vehicles([moving_force(P, length=D) for _ in range(N_FORCES)])
    args = (b, train, make_irregularity({"kind": "none"}, 0, L), Passage(v, tail=0.5),
            section_responses(s.section("mid"), ("deflection",)))
    return b, v, train, args


def test_deck_acceleration_at_resonance_against_the_closed_form(resonance):
    """Ten forces every 18 m at v = n0 D over a 20 m span (1 % damping): the largest midspan
    acceleration with the modes up to the Eurocode cutoff (here f3: modes 1-3) against the
    exact modal solution of those modes, to 1 %; each mode's damping from the requested 1 %."""
    b, v, train, args = resonance
    h = solve_coupled(*args, CoupledOptions(dt=2.5e-4))
    acc = h.deck_acceleration
    assert acc.modes == 3 and acc.cutoff_hz == pytest.approx(9 * (np.pi / L) ** 2 * np.sqrt(EI / m) / (2 * np.pi), rel=1e-3)
    t = h.t
    a_mid = np.zeros_like(t)
    for n in (1, 2, 3):
        zeta = requested_ratio(n)  # 0.01, 0.01, 0.0189
        for x0 in train.axle_offsets:  # axle k enters when the leading axle is x0 past the entrance
            a_mid += np.sin(n * np.pi / 2) * closed_form_mode(t, n, v, zeta, x0 / v)[2]
    expected = np.abs(a_mid).max()
    mid = int(np.argmin(np.abs(acc.x - L / 2)))
    assert acc.peak[mid] == pytest.approx(expected, rel=1e-2)
    assert acc.peak.max() < 1.1 * acc.peak[mid]  # mode 1 governs; modes 2 and 3 shift the peak a little
    assert acc.peak[0] == 0.0 and acc.peak[-1] == 0.0  # the supports
    assert expected > 3.5  # a resonance worth checking: above the ballasted-track limit


def test_the_modal_bridge_gives_the_same_deck_acceleration(resonance):
    _, _, _, args = resonance
    fe = solve_coupled(*args, CoupledOptions(dt=1e-3)).deck_acceleration
    modal = solve_coupled(*args, CoupledOptions(dt=1e-3, reduction=Reduction("modal", modes=6))).deck_acceleration
    np.testing.assert_allclose(modal.peak, fe.peak, rtol=0, atol=1e-3 * fe.peak.max())


def test_summary_and_figure_report_the_deck_acceleration_with_its_limits(tmp_path, monkeypatch):
    """The summary carries the peak along the deck; the figure plots it and the two limits."""
    from cli_runs import run_summary  # tests/cli_runs.py

    from trainbridge.orchestrator.report import figures

    drawn = []
    encode = figures.png_bytes
    monkeypatch.setattr(figures, "png_bytes", lambda fig, dpi=120: drawn.append(fig) or encode(fig, dpi))

    path = tmp_path / "beam.toml"
    path.write_text('[bridge]\npreset = "simple_beam"\nspan = 20.0\nE = 3.0e10\nI = 1.0\nmass_per_length = 15000.0\n'
                    '[bridge.damping]\ndamping_ratios = [0.01, 0.01]\n'
                    '[train]\npreset = "hslm_a1"\nspeed_kmh = 360.0\n[solver]\ndt = 0.001\n')
    acc = run_summary(path, tmp_path / "o")["deck_acceleration"]
    assert acc["limits_m_s2"] == LIMITS_M_S2 == {"ballasted": 3.5, "direct_fastening": 5.0}
    assert acc["ballasted_ok"] == (acc["max_m_s2"] <= 3.5) and len(acc["along_deck"]["x_m"]) == 21
    assert (tmp_path / "o" / "deck_acceleration.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    (ax,) = next(f for f in drawn if f.axes[0].get_ylabel() == "vertical acceleration (m/s²)").axes
    peak, *limits = ax.get_lines()
    along = acc["along_deck"]
    assert list(peak.get_xdata()) == along["x_m"] and list(peak.get_ydata()) == along["max_m_s2"]
    assert max(peak.get_ydata()) == acc["max_m_s2"]
    assert [(ln.get_ydata()[0], ln.get_linestyle()) for ln in limits] == [(3.5, "--"), (5.0, ":")]


def test_the_load_meter_of_a_passages_forces_is_the_closed_form(resonance):
    """The co-simulation's meter (:class:`LoadMeter`, compiled rows) fed the passage's axle
    positions and forces gives the closed form's peak as the coupled meter does, blocks of any
    size alike, and steps its modes as a numpy Newmark step of the same loads does."""
    from trainbridge.models.integrators import make_integrator
    from trainbridge.models.solvers.deck_acceleration import LoadMeter, deck_acceleration_of_loads

    b, v, train, args = resonance
    dt = 2.5e-4
    h = solve_coupled(*args, CoupledOptions(dt=dt))
    x, F = np.asarray(h.axle_x), np.asarray(h.contact)
    whole = deck_acceleration_of_loads(b, dt, x, F)
    np.testing.assert_allclose(whole.peak, h.deck_acceleration.peak, rtol=0, atol=1e-6 * whole.peak.max())
    meter = LoadMeter(b, dt)
    for lo in range(0, len(x), 97):  # blocks of rows, the first holding row 0 (at rest)
        meter.add(x[lo : lo + 97], F[lo : lo + 97])
    np.testing.assert_array_equal(meter.result().peak, whole.peak)
    # its modes against a numpy Newmark step of the loads Phi^T N_b^T F, row by row
    ref = LoadMeter(b, dt)
    scheme = make_integrator("newmark")
    q = qd = qdd = np.zeros(len(ref.w2))
    peak = np.zeros(len(ref.x))
    for k in range(1, 400):
        pts = b.deck_interpolation(x[k])
        f = sum(pts.N[a, j] * F[k, a] * ref.shapes[pts.index[a, j]] for a in range(x.shape[1]) for j in range(4))
        hv, ha = scheme.history(q, qd, qdd, dt)
        q = -(ha + ref.c * hv + f) / ref.keff
        qd, qdd = ref.cv * q + hv, ref.ca * q + ha
        peak = np.maximum(peak, np.abs(ref.B @ qdd))  # B: (deck nodes, modes)
    ref.add(x[:400], F[:400])
    np.testing.assert_allclose(ref.state[2], qdd, rtol=1e-10, atol=1e-12 * np.abs(qdd).max())
    np.testing.assert_allclose(ref.peak, peak, rtol=1e-10)


def test_the_load_meter_takes_row_zero_as_the_bridge_at_rest(resonance):
    """Row 0 is the start (the bridge at rest): its loads are not stepped, whatever they are, in
    the first block only; the result names the deck nodes, the cutoff and the modes followed."""
    from trainbridge.models.solvers.deck_acceleration import LoadMeter, deck_nodes

    b, v, train, args = resonance
    dt = 1e-3
    x = np.linspace(2.0, 18.0, 60)[:, None] * np.ones((1, 2))  # two axles on the span from the start
    F = np.full_like(x, 1.0e5)

    def peaks(first_F, split):
        meter = LoadMeter(b, dt)
        F0 = F.copy()
        F0[0] = first_F
        meter.add(x[:split], F0[:split])
        meter.add(x[split:], F0[split:])
        return meter.result()

    loaded, unloaded = peaks(5.0e5, 10), peaks(0.0, 10)
    np.testing.assert_array_equal(loaded.peak, unloaded.peak)  # row 0 never stepped
    assert loaded.peak.max() > 0.0
    one_row_first = peaks(0.0, 1)  # a first block of row 0 alone: the next block's first row is stepped
    np.testing.assert_allclose(one_row_first.peak, unloaded.peak, rtol=1e-12)
    stepped = LoadMeter(b, dt)
    stepped.add(x[:1], F[:1])
    stepped.add(x[:1], np.full((1, 2), 5.0e5))  # a later block's first row is a step
    assert stepped.peak.max() > 0.0
    r = loaded
    np.testing.assert_array_equal(r.x, deck_nodes(b)[0])
    assert r.cutoff_hz > 0 and r.modes == 3
