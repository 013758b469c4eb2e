"""The active-set policy of unilateral contact, the same cases through every implementation.

Each case is one step of one wheel on a rigid rail (tests/contact_cases.py), and each expectation
is stated from the mechanics of the case, not from the code: a plastic impact's impulse, the
free flight of the average-acceleration rule, which way the wheel moves.
"""
from __future__ import annotations

import logging

import numpy as np
import pytest
from contact_cases import IMPLEMENTATIONS, one_wheel_step  # tests/contact_cases.py

M, H, F_CAR = 1000.0, 1e-3, 5.0e4  # kg, s, N: the cases' wheel, step and car force


@pytest.mark.parametrize("impl", IMPLEMENTATIONS)
def test_a_landing_step_is_the_law_plus_the_impulse_of_a_plastic_impact(impl):
    """Falling at 0.5 m/s from 0.2 mm above the rail, the wheel lands within the step; its force is
    the car's force at the rail plus ``m_w (0 - v) / h``, ``v`` the velocity the average-acceleration
    rule gives its free flight under that same force."""
    got = one_wheel_step(impl, (True, 2e-4, -0.5, -50.0), m=M, h=H, F0=F_CAR)
    assert not got.air and not got.unsettled and got.z == 0.0 and got.zd == 0.0
    v_free = -0.5 + H / 2 * (-50.0 + -F_CAR / M)  # the trapezoidal velocity of m zdd = -F_car
    assert got.force == pytest.approx(F_CAR + M * (0.0 - v_free) / H, rel=1e-12)


@pytest.mark.parametrize("impl", ["numpy", "compiled"])
def test_the_landing_row_carries_the_car_law_at_the_rail(impl):
    """With a car law that depends on the wheel's motion (``A_z``, ``A_zd``), the car's force in the
    impulse is the one at the rail, where the wheel ends the step (at rest: ``F_car = F0``)."""
    got = one_wheel_step(impl, (True, 2e-4, -0.5, -50.0), m=M, h=H, F0=F_CAR, A_z=2.0e5, A_zd=1.0e3)
    v_free = -0.5 + H / 2 * (-50.0 + -F_CAR / M)
    assert not got.air and got.force == pytest.approx(F_CAR + M * (0.0 - v_free) / H, rel=1e-12)


@pytest.mark.parametrize("impl", IMPLEMENTATIONS)
def test_a_wheel_below_the_rail_lands_only_when_coming_down(impl):
    rising = one_wheel_step(impl, (True, -1e-3, 1.0, 0.0))  # below, moving up: flies on
    assert rising.air and rising.force == 0.0 and rising.z < 0.0 < rising.zd
    falling = one_wheel_step(impl, (True, -1e-3, -1.0, 0.0))
    assert not falling.air and (falling.z, falling.zd) == (0.0, 0.0) and falling.force > 0.0


@pytest.mark.parametrize("impl", IMPLEMENTATIONS)
def test_a_wheel_above_the_rail_flies_on_even_when_coming_down(impl):
    got = one_wheel_step(impl, (True, 1e-2, -0.1, 0.0))  # 10 mm up, 0.1 m/s down: 1e-4 m in the step
    assert got.air and got.force == 0.0 and got.z > 0.0


@pytest.mark.parametrize("impl", IMPLEMENTATIONS)
def test_a_wheel_pressed_onto_the_rail_stays_and_a_tensile_one_leaves(impl):
    on = one_wheel_step(impl, (False, 0.0, 0.0, 0.0))  # pressed down by the car: stays
    assert not on.air and on.force == pytest.approx(F_CAR)
    # the rail dropping away at 100 m/s^2 (V^2 r'' with V = 30 m/s) under a wheel the car pushes
    # down at 50 m/s^2: it would have to pull the wheel down, so the wheel flies freely
    off = one_wheel_step(impl, (False, 0.0, 0.0, 0.0), rail=(0.0, 0.0, -100.0 / 30.0**2), F0=F_CAR, m=M, h=H)
    assert off.air and off.force == 0.0
    assert off.zd == pytest.approx(H / 2 * -F_CAR / M, rel=1e-12)  # free fall over the step


@pytest.mark.parametrize("impl", IMPLEMENTATIONS)
def test_at_a_jump_of_the_rail_curvature_the_wheel_switches_once(impl):
    """The rail's curvature jumps at the end of the step: its position and slope are still those
    of a flat rail, its acceleration (-100 m/s^2) beyond the car's push (-50 m/s^2). From the jump
    on the rail falls as -50 t^2, the free wheel as -25 t^2: the wheel leaves the rail and stays
    above it. Within the step it is released, and its free fall (-1.25e-5 m) ends below the rail's
    unmoved position: a policy that let it switch back would land it at once and flip for ever.
    The step keeps it in the air, settled."""
    got = one_wheel_step(impl, (False, 0.0, 0.0, 0.0), rail=(0.0, 0.0, -100.0 / 30.0**2), F0=F_CAR, m=M, h=H,
                         passes=3)
    assert got.air and got.force == 0.0 and not got.unsettled
    assert got.z == pytest.approx(-F_CAR / M * H**2 / 4, rel=1e-12)  # below the rail: released all the same


@pytest.mark.parametrize("impl", IMPLEMENTATIONS)
def test_a_step_that_runs_out_of_solves_is_reported(impl):
    """One solve allowed: the tensile wheel asks to leave after it, and the step says so."""
    got = one_wheel_step(impl, (False, 0.0, 0.0, 0.0), rail=(0.0, 0.0, -100.0 / 30.0**2), passes=1)
    assert got.unsettled and not got.air  # the last solve is kept


def test_unsettled_steps_are_logged_counted_and_summarised(caplog):
    from trainbridge.models.contact.laws import ContactEventRecorder

    rec = ContactEventRecorder(2, 0.01)
    with caplog.at_level(logging.WARNING, logger="trainbridge.models.contact.laws"):
        rec.add(np.zeros((3, 2), dtype=bool), np.ones((3, 2)), np.array([0, 1, 0], dtype=np.int8))
        rec.add(np.zeros((2, 2), dtype=bool), np.ones((2, 2)), np.array([0, 1], dtype=np.int8))
    ev = rec.result()
    assert ev.unsettled_steps == (2, 5) and ev.as_dict()["unsettled_steps"] == [2, 5]
    assert "step 2 (t = 0.02 s): the wheels in the air did not settle within 8 solves" in caplog.text
    assert "step 5 (t = 0.05 s)" in caplog.text


def test_the_rules_are_the_same_functions_for_scalars_and_arrays():
    from trainbridge.models.contact.rules import asks_to_switch, landing_factor

    air = np.array([False, False, True, True, True])
    switched = np.array([False, True, False, False, False])
    force = np.array([-1.0, -1.0, 0.0, 0.0, 0.0])
    z, zd = np.array([0.0, 0.0, -1.0, -1.0, 1.0]), np.array([0.0, 0.0, -1.0, 1.0, -1.0])
    got = asks_to_switch(air, switched, force, z, zd, np.zeros(5), np.zeros(5))
    assert got.tolist() == [True, False, True, False, False]
    assert [bool(asks_to_switch(*(a[i] for a in (air, switched, force, z, zd)), 0.0, 0.0)) for i in range(5)] == got.tolist()
    assert landing_factor(np.array([0.0, 2.0]), 0.1, 400.0, 20.0).tolist() == [1.0, 1.5]
