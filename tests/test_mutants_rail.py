"""The rail motion under the wheels (contact/rail, eqs. 17-19) on a deck whose deflection,
velocity and acceleration are cubics along x, which the Hermite interpolation reproduces, so that
``z = w + r``, ``z' = w_t + v (w_x + r')`` and ``z'' = w_tt + 2 v w_xt + v^2 (w_xx + r'')`` hold
exactly at any wheel position.
"""
from __future__ import annotations

import numpy as np
import pytest

from trainbridge.models.bridge.linear import linearise
from trainbridge.models.contact.rail import rail_motion, wheel_kinematics
from trainbridge.models.presets.beams import simple_beam
from trainbridge.models.track.irregularity import SineIrregularity

L = 30.0  # m


def cubic(scale: float) -> np.poly1d:
    """``scale x (L - x) (x + 7)``: a cubic that vanishes at both supports (m, m/s or m/s^2)."""
    return scale * np.poly1d([-1.0, L - 7.0, 7.0 * L, 0.0])


def state_of(bridge, field: np.poly1d) -> np.ndarray:
    """Reduced DOFs holding ``field`` and its slope at every deck node (0 along x)."""
    out = np.zeros(bridge.n)
    slope = field.deriv()
    for k, (xa, xb) in enumerate(bridge.deck_ends):
        for dof, value in zip(bridge.deck_index[k], (field(xa), slope(xa), field(xb), slope(xb))):
            if dof < bridge.n:
                out[dof] = value
    return out


@pytest.mark.parametrize("speed", [0.0, 42.0])
def test_the_rail_motion_under_wheels_on_a_cubic_deck(speed):
    b = linearise(simple_beam(L, 6, 3e10, 2.0, 1.0, 1e4), None)
    w, wt, wtt = cubic(1e-5), cubic(-3e-4), cubic(2e-3)
    d, v, a = (state_of(b, f) for f in (w, wt, wtt))
    irr = SineIrregularity(0.002, 7.0, 0.0, L, 0.4)
    x = np.array([0.0, 3.3, 11.0, 17.25, 29.9])
    r = irr.evaluate(x)
    pts = b.deck_interpolation(x)
    z, zd, zdd = wheel_kinematics(pts, d, v, a, speed, r)
    np.testing.assert_allclose(z, w(x) + r[0], rtol=1e-10, atol=1e-16)
    np.testing.assert_allclose(zd, wt(x) + speed * (w.deriv()(x) + r[1]), rtol=1e-10, atol=1e-15)
    want = wtt(x) + 2 * speed * wt.deriv()(x) + speed**2 * (w.deriv(2)(x) + r[2])
    np.testing.assert_allclose(zdd, want, rtol=1e-9, atol=1e-13)
    # the same from the DOFs under each wheel
    de, ve, ae = (np.append(s, 0.0)[pts.index] for s in (d, v, a))
    for got, ref in zip(rail_motion(pts.N, pts.dN, pts.d2N, de, ve, ae, speed, r), (z, zd, zdd)):
        np.testing.assert_array_equal(got, ref)
