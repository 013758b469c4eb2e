"""The largest landing impulse of a passage (a study's ``landing_kNs``) is the same measure as the
summary's flights: m_w dv where the solver reports it, else the landing step's force x dt."""
from __future__ import annotations

import pytest

from trainbridge.models.contact.laws import ContactEvents, Flight

DT = 0.002


def _events(impulses):
    flights = (Flight(1, 0.10, 0.12, 30.0e3, impulses[0]), Flight(2, 0.30, 0.34, 50.0e3, impulses[1]),
               Flight(1, 0.50, None, None, None))  # the last still in the air at the end
    return ContactEvents("unilateral", 2, DT, flights, (20, 20))


def test_with_m_w_dv_reported_the_largest_impact_is_taken_not_the_largest_force():
    ev = _events((400.0, 120.0))  # N s: the first landing hits harder although its step force is lower
    assert ev.largest_landing_kns() == pytest.approx(0.400)
    assert max(f["landing_impulse_kNs"] for f in ev.as_dict()["flights"] if f["landing_impulse_kNs"]) == \
        pytest.approx(ev.largest_landing_kns())


def test_without_it_the_step_force_times_dt():
    ev = _events((None, None))
    assert ev.largest_landing_kns() == pytest.approx(50.0e3 * DT / 1e3)


def test_no_landing_is_zero():
    ev = ContactEvents("unilateral", 1, DT, (Flight(1, 0.1, None, None, None),), (5,))
    assert ev.largest_landing_kns() == 0.0
