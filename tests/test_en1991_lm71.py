"""LM71 and SW/0, SW/2 (EN 1991-2 §6.3) on the influence lines of the FE model of a simply supported span.

The references are worked by hand from the load model (four 250 kN axles every 1.6 m in a 6.4 m
zone, 80 kN/m outside it over the unfavourable parts; SW: two lengths of q a gap c apart) and the
influence lines of a simply supported span, not by the code under test.
"""
from __future__ import annotations

import numpy as np
import pytest
from trainbridge.models.bridge.linear import linearise
from trainbridge.models.bridge.responses import Response, influence_lines
from trainbridge.models.eurocode import lm71
from trainbridge.models.presets.beams import simple_beam


def _lines(L: float):
    """The FE influence lines of the midspan moment and the shear just right of the left support."""
    s = simple_beam(L, 20, 3.5e10, 1.2, 1.0, 15000.0)
    bridge = linearise(s, None)
    mid = next(p for p in s.sections if p.name == "mid")
    responses = [Response("moment", "mid", mid.element, mid.xi), Response("shear", "end", 0, 0.0)]
    # a point just inside the support: the shear's influence line jumps there from 0 to 1
    x = np.unique(np.concatenate([np.linspace(0.0, L, round(L / 0.01) + 1), [1e-7]]))
    return x, influence_lines(bridge, responses, x)


def midspan_moment_kNm(L: float) -> float:
    """LM71's midspan moment of a simply supported span L >= 8 m, kN m.

    Influence line L/4 - |u|/2 (u from midspan). With the peak between the middle axles the axle
    sum is flat, 250 (4 L/4 - (0.8 + 0.8 + 2.4 + 2.4)/2) = 250 (L - 3.2), while moving the zone
    off-centre uncovers more of the line to the 80 kN/m: the worst is a middle axle at midspan
    (zone from -2.4 to +4.0 m), where the zone covers 0.6 L - 1.44 + L - 4 = 1.6 L - 5.44 of the
    line's area L^2/8. One step further an outer axle crosses the peak: -250 + 80 * 0.8 < 0.
    """
    return 250.0 * (L - 3.2) + 80.0 * (L ** 2 / 8.0 - (1.6 * L - 5.44))


def support_shear_kN(L: float) -> float:
    """LM71's shear at the support of a simply supported span, kN: influence line 1 - x/L, the
    first axle at the support (axles at 0, 1.6, 3.2, 4.8 m), 80 kN/m from 5.6 m to L."""
    return 250.0 * (4.0 - (0 + 1.6 + 3.2 + 4.8) / L) + 80.0 * (L - 5.6) ** 2 / (2.0 * L)


@pytest.mark.parametrize("L", [10.0, 20.0, 35.0])
@pytest.mark.parametrize("alpha", [1.0, 1.33])
def test_lm71_midspan_moment_and_support_shear_against_the_closed_form(L, alpha):
    x, il = _lines(L)
    moment = lm71.lm71_effect(x, il[0], alpha)
    shear = lm71.lm71_effect(x, il[1], alpha)
    assert abs(moment.value) / 1e3 == pytest.approx(alpha * midspan_moment_kNm(L), rel=1e-3)
    assert abs(shear.value) / 1e3 == pytest.approx(alpha * support_shear_kN(L), rel=1e-3)
    assert moment.value > 0  # sagging
    assert abs(moment.position_m - L / 2) == pytest.approx(0.8, abs=0.02)  # a middle axle at midspan
    assert moment.alpha == alpha


def test_the_distributed_load_goes_only_where_it_is_unfavourable():
    # a line that is positive on [0, 10] and negative on [10, 30]: the 80 kN/m must not load the
    # negative part, so the effect is that of the positive triangle alone
    x = np.linspace(0.0, 30.0, 3001)
    il = np.where(x <= 10.0, np.minimum(x, 10.0 - x), -(x - 10.0) * (30.0 - x) / 100.0)
    positive = lm71.lm71_effect(x, np.where(il > 0, il, 0.0)).value
    assert lm71.lm71_effect(x, il).value <= positive
    # the negative part is the larger: the effect takes that sense
    big = lm71.lm71_effect(x, np.where(x <= 10.0, 0.1 * il, il))
    assert big.value < 0


@pytest.mark.parametrize("L", [10.0, 20.0])
def test_sw2_and_sw0_cover_a_short_span_with_one_loaded_length(L):
    # SW/2's 25 m length covers the whole span: q L^2 / 8; SW/0's 15 m does for L = 10 m
    x, il = _lines(L)
    sw2 = lm71.sw_effect(x, il[0], lm71.SW2, alpha=1.33)
    assert sw2.value / 1e3 == pytest.approx(150.0 * L ** 2 / 8.0, rel=1e-3)
    assert sw2.alpha == 1.0  # SW/2 is not multiplied by alpha
    if L <= 15.0:
        sw0 = lm71.sw_effect(x, il[0], lm71.SW0, alpha=1.33)
        assert sw0.value / 1e3 == pytest.approx(1.33 * 133.0 * L ** 2 / 8.0, rel=1e-3)


def test_sw0_with_its_gap_on_a_long_span():
    # L = 40 m, midspan moment: two 15 m lengths 5.3 m apart, placed symmetrically about midspan
    # (the line is symmetric and concave on each side): the gap from 17.35 to 22.65 m is unloaded,
    # the loads cover 2.35..17.35 and 22.65..37.65 m. Area of the line over [2.35, 17.35]:
    # int x/2 dx = (17.35^2 - 2.35^2) / 4, twice.
    L = 40.0
    x = np.linspace(0.0, L, 4001)
    il = np.minimum(x, L - x) / 2.0
    expected = 133.0 * 2 * (17.35 ** 2 - 2.35 ** 2) / 4.0
    assert lm71.sw_effect(x, il, lm71.SW0).value / 1e3 == pytest.approx(expected, rel=1e-3)


@pytest.mark.parametrize("alpha", [0.5, 2.0, float("nan"), True])
def test_alpha_out_of_range_is_named(alpha):
    x = np.linspace(0.0, 10.0, 11)
    with pytest.raises(ValueError, match="alpha = .*expected a classification factor from 0.75 to 1.46"):
        lm71.lm71_effect(x, np.minimum(x, 10 - x), alpha)


def test_governing_takes_the_largest_magnitude():
    a = lm71.StaticEffect("LM71", -5.0, 1.0, 1.0)
    b = lm71.StaticEffect("SW/0", 4.0, 2.0, 1.0)
    assert lm71.governing([a, b]) is a
