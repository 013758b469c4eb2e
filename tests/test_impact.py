"""Impact factors, eq. (31): the static envelope of a train against the closed forms of a simple beam."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from trainbridge.models.bridge.linear import linearise
from trainbridge.models.bridge.responses import Response
from trainbridge.models.bridge.structure import Support
from trainbridge.models.eurocode.impact import StaticEnvelope, impact_factors, static_envelope
from trainbridge.models.presets.beams import simple_beam
from trainbridge.models.vehicles.registry import moving_force
from trainbridge.models.vehicles.trains import train_from_vehicles

L, NE, E, I = 25.0, 20, 3.0e10, 2.0
XS = L / 4  # node 5: the end of element 4
B = 0.9 * L  # axle spacing: the two axles are never both near the section


@pytest.fixture(scope="module")
def bridge():
    return linearise(simple_beam(L, NE, E, I, 5.0, 1.0e4), None)


def two_axles(front: float, rear: float):
    """Two moving forces B apart; the leading one at the train's front end."""
    return train_from_vehicles([moving_force(front), moving_force(rear, length=2 * B)])


RESP = [Response("moment", "q", 4, 1.0), Response("shear", "q", 4, 1.0), Response("deflection", "mid", 9, 1.0)]


def static_at_quarter(P: float) -> tuple[float, float]:
    """Moment and shear just left of L/4 under a load P at L/4 (simple beam): both peak there."""
    a, b = XS, L - XS
    return P * a * b / L, P * b / L


def test_heavy_rear_axle_governs_with_the_front_axle_off_the_bridge(bridge):
    """The governing position has the leading axle past the deck end, at L/4 + B."""
    env = static_envelope(bridge, two_axles(1.0e5, 3.0e5), RESP, ds=0.05)
    np.testing.assert_allclose(env.value[:2], static_at_quarter(3.0e5), rtol=1e-9)
    np.testing.assert_allclose(env.front_x[:2], XS + B, atol=1e-9)
    assert env.keys == ["moment:q", "shear:q", "deflection:mid"]
    np.testing.assert_array_equal(env.sense, [1.0, 1.0, -1.0])
    np.testing.assert_allclose(env.magnitude[:2], static_at_quarter(3.0e5), rtol=1e-9)
    # the midspan deflection peaks with the rear axle at midspan: P L^3 / (48 E I)
    assert env.value[2] == pytest.approx(-3.0e5 * L**3 / (48 * E * I), rel=1e-9)


def test_heavy_front_axle_governs_with_the_rear_axle_not_yet_on(bridge):
    env = static_envelope(bridge, two_axles(3.0e5, 1.0e5), RESP, ds=0.05)
    np.testing.assert_allclose(env.value[:2], static_at_quarter(3.0e5), rtol=1e-9)
    np.testing.assert_allclose(env.front_x[:2], XS, atol=1e-9)


def test_default_step_finds_the_peak_between_metre_marks(bridge):
    """L/4 = 6.25 m: a coarse step (1 m) would miss the peak of the moment's influence line."""
    env = static_envelope(bridge, train_from_vehicles([moving_force(2.0e5)]), RESP)
    np.testing.assert_allclose(env.value[:2], static_at_quarter(2.0e5), rtol=1e-9)


def test_a_step_that_does_not_divide_the_span_still_reaches_the_deck_end(bridge):
    """Shear just left of the right support: its influence line is -a / L up to the support, so
    the governing load position is the last grid point on the deck (24.9 m for a 0.3 m step)."""
    P = 2.0e5
    env = static_envelope(bridge, train_from_vehicles([moving_force(P)]), [Response("shear", "end", NE - 1, 1.0)], ds=0.3)
    assert env.value[0] == pytest.approx(-P * 24.9 / L, rel=1e-9)
    assert env.front_x[0] == pytest.approx(24.9, abs=1e-9)


def test_axles_off_the_deck_carry_nothing_even_past_an_overhang():
    """Supports four elements in from each end: loads on the overhang tips have an effect, and an
    axle beyond a tip none. Tip deflection under a tip load P: P c^2 (c + l) / (3 E I), the
    governing one for overhangs this long (a load in the span lifts the tip less)."""
    s0 = simple_beam(L, NE, E, I, 5.0, 1.0e4)
    s = dataclasses.replace(s0, supports=(Support(4, (True, True, False)), Support(NE - 4, (False, True, False))))
    b = linearise(s, None)
    c, span = 4 * L / NE, L - 8 * L / NE
    P = 3.0e5
    # two equal axles further apart than the deck is long: one is always off the deck
    far = train_from_vehicles([moving_force(P), moving_force(P, length=2.4 * L)])
    env = static_envelope(b, far, [Response("deflection", "tip", 0, 0.0), Response("deflection", "tip2", NE - 1, 1.0)])
    np.testing.assert_allclose(env.value, -P * c**2 * (c + span) / (3 * E * I), rtol=1e-9)


def test_impact_factor_is_relative_excess_of_the_dynamic_peak_in_the_static_sense():
    env = StaticEnvelope(["m", "d", "z"], np.array([4.0e5, -2.0e-3, 0.0]), np.array([1.0, 2.0, 3.0]))
    hist = np.array([[1.0e5, 1.0e-3, 0.0],  # columns in another order than the envelope's keys
                     [2.0e5, -2.6e-3, 1.0],
                     [-9.0e5, 5.0e-3, 0.0]])
    out = impact_factors(env, hist[:, [1, 0, 2]], ["d", "m", "z"])
    assert out["m"] == {"R_s": 4.0e5, "R_d": 2.0e5, "I": pytest.approx(-0.5)}
    assert out["d"]["R_s"] == pytest.approx(2.0e-3) and out["d"]["R_d"] == pytest.approx(2.6e-3)
    assert out["d"]["I"] == pytest.approx(0.3)
    # no static effect: the factor is undefined, not an error
    assert out["z"]["R_s"] == 0.0 and math.isnan(out["z"]["I"])


def test_impact_of_one_moving_force_grows_with_speed_as_the_modal_solution():
    """One undamped force crossing a simple span at speed parameters alpha = v / (2 f1 L) of 0.1
    to 0.5: the impact factor of the midspan deflection, the program's against the span's own five
    sine modes solved here (Fryba 1972, a moving force), to 0.5 % of 1 + I. From alpha = 0.2 on it
    grows with speed (below, the phase of the free vibration the force leaves makes no such rule:
    alpha = 0.1 gives 0.096, 0.2 gives 0.065)."""
    from scipy.integrate import solve_ivp

    from trainbridge.models.bridge.responses import section_responses
    from trainbridge.models.solvers.coupled import CoupledOptions, Passage, solve_coupled
    from trainbridge.models.track.registry import make_irregularity

    m, P = 1.0e4, 1.0e5
    s = simple_beam(L, NE, E, I, 5.0, m)
    b = linearise(s, None)
    resp = section_responses(s.section("mid"), ("deflection",))
    train = train_from_vehicles([moving_force(P)])
    env = static_envelope(b, train, resp)
    n = np.arange(1, 6)
    w = (n * np.pi / L) ** 2 * np.sqrt(E * I / m)
    f1 = w[0] / (2 * np.pi)
    static = P * L ** 3 / (48 * E * I)
    got, expected = [], []
    for alpha in (0.1, 0.2, 0.3, 0.4, 0.5):
        v = 2 * alpha * f1 * L
        h = solve_coupled(b, train, make_irregularity({"kind": "none"}, 0, L), Passage(v, tail=0.2), resp,
                          CoupledOptions(dt=1e-4))
        got.append(impact_factors(env, h.responses, [r.key for r in resp])["deflection:mid"]["I"])

        def rhs(t, y):
            x = v * t
            f = -2.0 * P / (m * L) * np.sin(n * np.pi * x / L) * (x <= L)
            return np.concatenate([y[5:], f - w ** 2 * y[:5]])

        sol = solve_ivp(rhs, (0, h.t[-1]), np.zeros(10), t_eval=h.t, rtol=1e-10, atol=1e-14, method="DOP853",
                        max_step=L / v / 200)
        expected.append(np.abs(np.sin(n * np.pi / 2) @ sol.y[:5]).max() / static - 1.0)
    np.testing.assert_allclose(1 + np.array(got), 1 + np.array(expected), rtol=5e-3)
    assert np.all(np.diff(got[1:]) > 0.05), got  # grows with speed, by more than 0.05 a step
    assert expected[-1] > 0.5  # alpha = 0.5: a dynamic increment of more than half the static deflection
