"""What a passage records of its wheels' flights, and the contact law's options, against hand
counts of a small flight history.

The history of :func:`_two_axle_history` (step 0.01 s): axle 1 leaves in step 2 and lands in
step 5 with 3 kN, leaves again in step 9 and lands in step 11 with 7 kN; axle 2 leaves in step 4
and is still in the air at the end (step 12).
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from trainbridge.models.contact.laws import (
    CONTACT_LAWS,
    MAX_ACTIVE_SET_PASSES,
    ContactEventRecorder,
    Flight,
    check_contact,
)
from trainbridge.models.solvers import coupled_kernels as kernels

DT = 0.01


def _two_axle_history():
    air = np.zeros((12, 2), dtype=bool)
    air[1:4, 0] = True  # steps 2-4 in the air, on the rail at step 5
    air[8:10, 0] = True  # steps 9-10, on the rail at step 11
    air[3:, 1] = True  # steps 4-12: still in the air at the end
    F = np.full((12, 2), 50.0e3)
    F[air] = 0.0
    F[4, 0], F[10, 0] = 3.0e3, 7.0e3  # the landing steps' forces (the impulse over the step)
    return air, F


def _events(blocks=(5, 12)):
    air, F = _two_axle_history()
    rec = ContactEventRecorder(2, DT)
    k0 = 0
    for k1 in blocks:
        rec.add(air[k0:k1], F[k0:k1])
        k0 = k1
    return rec.result()


def test_flights_of_a_hand_counted_history_block_by_block():
    """Lift-off at the end of the first step in the air (step k ends at k dt), landing at the end
    of the landing step, with that step's force; the open flight ends with None; sorted by
    lift-off; the same whatever the blocks the steps come in."""
    for blocks in [(12,), (5, 12), (1, 2, 3, 9, 12), tuple(range(1, 13))]:
        ev = _events(blocks)
        got = [(f.axle, f.lift_off_s, f.landing_s, f.landing_force_n) for f in ev.flights]
        assert got == [(1, pytest.approx(0.02), pytest.approx(0.05), 3.0e3),
                       (2, pytest.approx(0.04), None, None),
                       (1, pytest.approx(0.09), pytest.approx(0.11), 7.0e3)], blocks
        assert ev.steps_in_air == (5, 9) and ev.occurred and ev.n_axles == 2 and ev.dt == DT


def test_a_flight_lasts_from_lift_off_to_landing_and_reports_kilonewtons():
    f = Flight(1, 0.25, 0.40, 12.5e3)
    assert f.duration_s == pytest.approx(0.15)
    assert f.as_dict() == {"axle": 1, "lift_off_s": 0.25, "landing_s": 0.40, "duration_s": pytest.approx(0.15),
                           "landing_force_kN": 12.5}
    still = Flight(2, 0.3, None, None)
    assert still.duration_s is None
    assert still.as_dict() == {"axle": 2, "lift_off_s": 0.3, "landing_s": None, "duration_s": None,
                               "landing_force_kN": None}


def test_per_axle_summary_is_the_sum_of_its_flights():
    """Per axle: the number of flights, the time in the air (steps times dt: an open flight counts
    to the end), the first lift-off and the largest landing force in kN (None without landing)."""
    ev = _events()
    assert ev.time_in_air_s(1) == pytest.approx(5 * DT) and ev.time_in_air_s(2) == pytest.approx(9 * DT)
    one, two = ev.per_axle()
    assert one == {"axle": 1, "flights": 2, "time_in_air_s": pytest.approx(0.05),
                   "first_lift_off_s": pytest.approx(0.02), "largest_landing_force_kN": pytest.approx(7.0)}
    assert two == {"axle": 2, "flights": 1, "time_in_air_s": pytest.approx(0.09),
                   "first_lift_off_s": pytest.approx(0.04), "largest_landing_force_kN": None}


def test_a_passage_without_flights_says_so():
    rec = ContactEventRecorder(3, DT)
    rec.add(np.zeros((4, 3), dtype=bool), np.full((4, 3), 1e4))
    ev = rec.result()
    assert not ev.occurred and ev.flights == () and ev.steps_in_air == (0, 0, 0)
    assert [a["flights"] for a in ev.per_axle()] == [0, 0, 0]
    assert all(a["first_lift_off_s"] is None and a["largest_landing_force_kN"] is None for a in ev.per_axle())
    d = ev.as_dict()
    assert d["lift_off"] is False and d["flights"] == [] and d["law"] == "unilateral"


def test_the_summary_entry_holds_every_flight_with_its_impulse():
    """The landing impulse is the landing force times the step (kN s); the entry is JSON."""
    ev = _events()
    d = ev.as_dict()
    assert json.loads(json.dumps(d)) == d
    assert d["law"] == "unilateral" and d["lift_off"] is True and d["dt_s"] == DT
    assert d["units"] == {"time": "s", "force": "kN", "impulse": "kN s"}
    assert d["unsettled_steps"] == [] and d["axles"] == ev.per_axle()
    assert [f["landing_impulse_kNs"] for f in d["flights"]] == [pytest.approx(3.0 * DT), None, pytest.approx(7.0 * DT)]
    for f, g in zip(d["flights"], ev.flights):
        assert {k: v for k, v in f.items() if k != "landing_impulse_kNs"} == g.as_dict()
    assert "plastic impact" in d["note"] and "landing_impulse_kNs" in d["note"]


def test_a_recorder_takes_extra_columns_and_empty_blocks():
    """Spare slots of a co-simulation (columns past the train's axles) are ignored; a block of no
    steps changes nothing."""
    air, F = _two_axle_history()
    rec = ContactEventRecorder(2, DT)
    rec.add(np.zeros((0, 3), dtype=bool), np.zeros((0, 3)))
    wide_air = np.hstack((air, np.ones((12, 1), dtype=bool)))
    rec.add(wide_air[:6], np.hstack((F, np.zeros((12, 1))))[:6])
    rec.add(np.zeros((0, 3), dtype=bool), np.zeros((0, 3)))
    rec.add(wide_air[6:], np.hstack((F, np.zeros((12, 1))))[6:])
    assert rec.result() == _events()


def test_the_law_is_checked_and_the_bilateral_law_can_be_recorded():
    assert CONTACT_LAWS == ("bilateral", "unilateral") and MAX_ACTIVE_SET_PASSES >= 2
    assert check_contact("unilateral") == "unilateral" and check_contact("bilateral") == "bilateral"
    for bad in ("Unilateral", "", None, 1):
        with pytest.raises(ValueError, match=f"^contact = {bad!r}: expected one of 'bilateral', 'unilateral'$"):
            check_contact(bad)
    assert ContactEventRecorder(1, 0.5, law="bilateral").result().law == "bilateral"
    with pytest.raises(ValueError, match="contact = 'sticky'"):
        ContactEventRecorder(1, 0.5, law="sticky")


# -- the bridge's side of a partitioned step (contact/partitioned) ------------------------------

H = 1e-3
CA, CV = 4.0 / H**2, 2.0 / H  # average acceleration: zdd = ca z + ha, zd = cv z + hv


def _compliant_rail(na=3, seed=3):
    """A flexible rail under ``na`` wheels: ``(Qk, z0, zd0, e)`` with a symmetric positive
    compliance ``C`` (m/N) whose velocity and acceleration rows are ``cv C`` and ``ca C``."""
    rng = np.random.default_rng(seed)
    B = rng.normal(size=(na, na))
    C = 1e-8 * (B @ B.T + na * np.eye(na))
    Qk = np.vstack((C, CV * C, CA * C))
    z0, zd0, e = rng.normal(scale=1e-3, size=na), rng.normal(scale=1e-2, size=na), rng.normal(scale=1.0, size=na)
    return (Qk, z0, zd0, e), rng


def _check_map(parts, m_w, air, landing, flight, F):
    """The wheels' motion and contact forces of ``restricted_map`` satisfy the equations of the
    module's docstring, written out wheel by wheel."""
    from trainbridge.models.contact.partitioned import restricted_map

    Qk, z0, zd0, e = parts
    na = len(m_w)
    hv, ha = flight
    A, b, R, r = restricted_map(parts, m_w, air, landing, flight, CA, CV, H)
    y = A @ F + b
    z, zd, zdd, Fc = y[:na], y[na : 2 * na], y[2 * na : 3 * na], y[3 * na :]
    on = ~air
    rail = np.concatenate((z0, zd0, e)) - Qk[:, on] @ Fc[on]  # loaded by the wheels on the rail
    np.testing.assert_allclose(R @ F + r, rail[: 2 * na], rtol=1e-10, atol=1e-15)
    for k in range(na):
        if air[k]:  # free flight: no contact force, the car's force alone accelerates the wheel
            assert Fc[k] == 0.0
            assert z[k] == pytest.approx((-F[k] / m_w[k] - ha[k]) / CA, rel=1e-12)
            assert zd[k] == pytest.approx(CV * z[k] + hv[k], rel=1e-12)
            assert m_w[k] * zdd[k] == pytest.approx(-F[k], rel=1e-9)
            continue
        assert (z[k], zd[k], zdd[k]) == pytest.approx((rail[k], rail[na + k], rail[2 * na + k]), rel=1e-10, abs=1e-15)
        expected = F[k] + m_w[k] * zdd[k]
        if landing[k]:  # plastic impact: the impulse that takes the free flight's v to the rail's
            v = CV * (-F[k] / (m_w[k] * CA) - ha[k] / CA) + hv[k]
            expected += m_w[k] / H * (zd[k] - v)
        assert Fc[k] == pytest.approx(expected, rel=1e-9)
    return y


@pytest.mark.parametrize("air, landing", [([False, False, False], [False, False, False]),
                                          ([False, False, True], [False, True, False]),
                                          ([True, False, True], [False, False, False]),
                                          ([False, True, False], [True, False, False]),
                                          ([True, True, True], [False, False, False])])
def test_the_contact_map_of_an_active_set_on_a_flexible_rail(air, landing):
    parts, rng = _compliant_rail()
    m_w = np.array([1000.0, 1800.0, 600.0])
    flight = (rng.normal(scale=1e-2, size=3), rng.normal(scale=1.0, size=3))
    F = np.array([6.0e4, 8.5e4, 4.0e4]) + rng.normal(scale=1e3, size=3)
    y = _check_map(parts, m_w, np.array(air), np.array(landing), flight, F)
    assert np.all(np.isfinite(y))


def test_contact_maps_are_made_once_per_set_with_the_landing_wheels_of_the_step():
    from trainbridge.models.contact.partitioned import ContactMaps, restricted_map

    parts, rng = _compliant_rail()
    m_w = np.array([1000.0, 1800.0, 600.0])
    flight = (rng.normal(size=3), rng.normal(size=3))
    start = np.array([True, False, True])
    maps = ContactMaps(parts, m_w, start, flight, (CA, CV, H))
    for air in ([False, False, True], [True, True, False], [False, False, False]):
        air = np.array(air)
        got = maps(air)
        assert maps(air.copy()) is got  # the same set: the same map
        want = restricted_map(parts, m_w, air, start & ~air, flight, CA, CV, H)
        for g, w in zip(got, want):
            np.testing.assert_array_equal(g, w)


def test_a_small_inverse_is_the_inverse_and_a_singular_one_is_named():
    from trainbridge.models.contact.partitioned import resting_wheels, small_inverse

    S = np.array([[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]])
    np.testing.assert_allclose(small_inverse(S) @ S, np.eye(3), atol=1e-14)
    with pytest.raises(np.linalg.LinAlgError, match="^singular contact system of the wheelsets on the rail$"):
        small_inverse(np.ones((2, 2)))
    with pytest.raises(np.linalg.LinAlgError, match="^singular contact system of slot 3$"):
        small_inverse(np.zeros((1, 1)), "slot 3")
    air, z, zd, zdd = resting_wheels([1, 2], [3, 4], [5, 6])
    assert air.dtype == bool and not air.any() and air.shape == (2,)
    assert all(a.dtype == float for a in (z, zd, zdd))
    assert (z.tolist(), zd.tolist(), zdd.tolist()) == ([1.0, 2.0], [3.0, 4.0], [5.0, 6.0])


def test_a_tensile_massless_wheelset_is_refused_by_slot_position_and_force():
    """A wheelset without mass cannot fly on the bridge's side: the message names the slot
    (1-based), its position and its contact force."""
    from trainbridge.models.contact.partitioned import ContactMaps, settle

    parts = (np.zeros((6, 2)), np.zeros(2), np.zeros(2), np.array([-20.0, -20.0]))  # a rigid rail falling at 20 m/s^2
    m_w = np.array([1000.0, 0.0])
    air = np.zeros(2, dtype=bool)
    maps = ContactMaps(parts, m_w, air, (np.zeros(2), np.zeros(2)), (CA, CV, H))
    settled, _, y, unsettled = settle(maps, np.array([5.0e4, 1.0e3]), air, m_w, np.array([1.0, 3.5]))
    # on the rail F_c = F + m_w zdd: slot 1 loses the 20 kN its wheelset's fall takes, slot 2 nothing
    assert not settled.any() and not unsettled and y[6:].tolist() == pytest.approx([3.0e4, 1.0e3])
    with pytest.raises(ValueError, match=r"^slot 2 at x = 3.5 m: its contact force -250 N turns tensile, but a "
                                         r"massless wheelset cannot leave the rail: unilateral contact needs the "
                                         r"wheelset's mass in the bridge FMU \(m_w\[2\] > 0\)$"):
        settle(maps, np.array([5.0e4, -250.0]), air, m_w, np.array([1.0, 3.5]))


def test_a_flying_wheel_below_a_raised_rail_and_coming_down_lands_on_it():
    """A wheel at rest at z = 0 that left the rail flies under the car's 50 kN: at the end of the
    step it would be at ``-F / (m ca)`` and falling. The rail is a 10 mm bump at rest above it, so
    the wheel lands and takes the rail's motion; a bump of -10 mm would leave it flying."""
    from trainbridge.models.contact.partitioned import ContactMaps, settle

    m_w, F = np.array([1000.0]), np.array([5.0e4])
    flight = (np.zeros(1), np.zeros(1))  # Newmark's history of the state at rest: hv = ha = 0
    for bump, lands in ((0.01, True), (-0.01, False)):
        parts = (np.zeros((3, 1)), np.array([bump]), np.zeros(1), np.zeros(1))
        maps = ContactMaps(parts, m_w, np.array([True]), flight, (CA, CV, H))
        air, _, y, unsettled = settle(maps, F, np.array([True]), m_w, np.zeros(1))
        assert bool(air[0]) is not lands and not unsettled
        if lands:
            assert (y[0], y[1]) == pytest.approx((bump, 0.0), abs=1e-15)
            # the impulse taking it from its free-flight velocity to the rail's, over the step
            v = CV * (-F[0] / (m_w[0] * CA))
            assert y[3] == pytest.approx(F[0] + m_w[0] / H * (0.0 - v), rel=1e-12)
        else:
            assert y[0] == pytest.approx(-F[0] / (m_w[0] * CA), rel=1e-12) and y[3] == 0.0


# -- the unilateral numpy step on a flexible deck (contact/laws: active_set_solve) -----------

def _flexible_case(amplitude, m_w=500.0):
    """The Yang & Yau beam (25 m, 4.8 Hz; midspan deflection 2.2 mm under the car) and a sprung
    mass on a wheelset over a sine irregularity of wavelength 2 m."""
    from trainbridge.models.bridge.linear import linearise
    from trainbridge.models.bridge.responses import section_responses
    from trainbridge.models.presets.beams import simple_beam
    from trainbridge.models.solvers.coupled import Passage
    from trainbridge.models.track.registry import make_irregularity
    from trainbridge.models.vehicles.registry import sprung_mass
    from trainbridge.models.vehicles.trains import train_from_vehicles

    s = simple_beam(25.0, 20, 2.87e9, 2.9, 1.0e3, 2303.0)
    irr = make_irregularity({"kind": "sine", "amplitude": amplitude, "wavelength": 2.0}, 0, 25.0)
    return (linearise(s, None), train_from_vehicles([sprung_mass(5750.0, m_w, 1.595e6, 2.0e3)]), irr,
            Passage(100 / 3.6), section_responses(s.section("mid"), ("deflection", "moment")))


def test_unilateral_steps_without_lift_off_are_the_bilateral_steps_on_a_flexible_deck():
    """A wheel that never leaves the rail is the paper's bilateral wheel: the numpy unilateral
    step gives the bilateral run where the deck deflects (the rail under the wheel is the
    deck's deflection, slope and curvature under the contact force, eqs. 17-19)."""
    from trainbridge.models.solvers.coupled import CoupledOptions, solve_coupled

    case = _flexible_case(1e-4)
    uni = solve_coupled(*case, CoupledOptions(dt=5e-4, kernel="numpy", contact="unilateral"))
    bi = solve_coupled(*case, CoupledOptions(dt=5e-4, kernel="numpy"))
    assert not uni.contact_events.occurred
    assert np.abs(bi.responses[:, 0]).max() > 1e-3  # a deck that moves
    np.testing.assert_allclose(uni.contact, bi.contact, rtol=0, atol=1e-9 * np.abs(bi.contact).max())
    np.testing.assert_allclose(uni.responses, bi.responses, rtol=0, atol=1e-9 * np.abs(bi.responses).max())


@pytest.mark.skipif(not kernels.available(), reason="numba is not installed")
def test_wheels_flying_over_a_flexible_deck_agree_with_the_compiled_step():
    """A 30 mm sine makes the light wheelset fly again and again while the deck deflects: the
    numpy active set (the reference) and the compiled one find the same flights and forces."""
    from trainbridge.models.solvers.coupled import CoupledOptions, solve_coupled

    case = _flexible_case(0.03)
    ref = solve_coupled(*case, CoupledOptions(dt=5e-4, kernel="numpy", contact="unilateral"))
    fast = solve_coupled(*case, CoupledOptions(dt=5e-4, contact="unilateral"))
    flights = ref.contact_events.flights
    assert len(flights) >= 3 and np.all(ref.contact >= 0.0)
    assert [(f.axle, f.lift_off_s, f.landing_s) for f in fast.contact_events.flights] == \
        [(f.axle, f.lift_off_s, f.landing_s) for f in flights]
    np.testing.assert_allclose(fast.contact, ref.contact, rtol=0, atol=1e-7 * np.abs(ref.contact).max())
    np.testing.assert_allclose(fast.responses, ref.responses, rtol=0, atol=1e-7 * np.abs(ref.responses).max())


def test_an_unsettled_step_is_logged_in_one_full_sentence(caplog):
    """The warning names the step (1-based, across blocks), its end time, the solves allowed,
    and that the last solve was kept."""
    rec = ContactEventRecorder(1, 0.002)
    rec.add(np.zeros((4, 1), dtype=bool), np.ones((4, 1)))
    with caplog.at_level("WARNING", logger="trainbridge.models.contact.laws"):
        rec.add(np.zeros((3, 1), dtype=bool), np.ones((3, 1)), np.array([0, 0, 1], dtype=np.int8))
    assert [r.getMessage() for r in caplog.records if r.name == "trainbridge.models.contact.laws"] == [
        f"step 7 (t = 0.014 s): the wheels in the air did not settle within {MAX_ACTIVE_SET_PASSES} solves; "
        "the last one is kept"]
    assert rec.result().unsettled_steps == (7,)


def test_a_run_counts_the_steps_whose_active_set_did_not_settle(monkeypatch):
    """With one solve allowed per step, every step in which a wheel asks to switch after it is
    unsettled: the passage's events list exactly those steps (1-based), as the solves said."""
    from trainbridge.models.solvers import coupled
    from trainbridge.models.solvers.coupled import CoupledOptions, solve_coupled

    real, flags = coupled.active_set_solve, []

    def one_solve(*args):
        out = real(*args, passes=1)
        flags.append(bool(out[3]))
        return out

    monkeypatch.setattr(coupled, "active_set_solve", one_solve)
    run = solve_coupled(*_flexible_case(0.03), CoupledOptions(dt=5e-4, kernel="numpy", contact="unilateral"))
    expected = tuple(k + 1 for k, unsettled in enumerate(flags) if unsettled)
    assert len(flags) == run.n_steps and len(expected) >= 2
    assert run.contact_events.unsettled_steps == expected
