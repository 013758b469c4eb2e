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
