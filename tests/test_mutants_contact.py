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
    assert one == {"axle": 1, "flights": 2, "time_in_air_s": pytest.approx(0.05), "first_lift_off_s": pytest.approx(0.02),
                   "largest_landing_force_kN": pytest.approx(7.0)}
    assert two == {"axle": 2, "flights": 1, "time_in_air_s": pytest.approx(0.09), "first_lift_off_s": pytest.approx(0.04),
                   "largest_landing_force_kN": None}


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
