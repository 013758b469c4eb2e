"""Results of a passage (solvers/results) on made-up histories, against the definitions of the
docstrings worked out here by hand or by brute force: the first separation, the contact range on
the deck, the co-simulation's statistics, a recorder that keeps every k-th row.
"""
from __future__ import annotations

import numpy as np
import pytest

from trainbridge.models.bridge.linear import DECK_END_TOLERANCE
from trainbridge.models.solvers.results import (
    CouplingStats,
    Extremes,
    HistoryRecorder,
    PassageResult,
    Separation,
    detect_separation,
)

X_RANGE = (10.0, 60.0)  # deck extent, m


def test_a_separation_is_stated_as_a_dict():
    assert Separation(True, 0.25, 3).as_dict() == {"occurred": True, "first_time_s": 0.25, "axle": 3}
    assert Separation(False).as_dict() == {"occurred": False, "first_time_s": None, "axle": None}


def test_the_first_separation_is_the_earliest_row_then_the_leading_axle_on_the_deck():
    t = np.arange(5) * 0.1
    x = np.tile([[30.0, 20.0, 5.0]], (5, 1))  # the third axle is off the deck
    F = np.full((5, 3), 1e4)
    F[0, :] = -1.0  # row 0, the static state, is not checked
    F[:, 2] = 0.0  # off the deck: no separation
    assert detect_separation(t, x, F, X_RANGE) == Separation(False)
    F[2, 0] = 0.5  # a force of half a newton is contact still
    assert detect_separation(t, x, F, X_RANGE) == Separation(False)
    F[3, 1] = 0.0  # a zero force is a separation
    F[4, 0] = -5.0
    assert detect_separation(t, x, F, X_RANGE) == Separation(True, pytest.approx(0.3), 2)
    F[3, 0] = -1.0  # the same row: the leading axle first
    assert detect_separation(t, x, F, X_RANGE) == Separation(True, pytest.approx(0.3), 1)


@pytest.mark.parametrize("end", [0, 1])
def test_a_wheel_within_the_tolerance_of_a_deck_end_is_on_the_deck(end):
    t = np.array([0.0, 0.1])
    sign = -1.0 if end == 0 else 1.0
    F = np.array([[1.0], [-1.0]])
    near = np.array([[30.0], [X_RANGE[end] + sign * 0.5 * DECK_END_TOLERANCE]])
    assert detect_separation(t, near, F, X_RANGE).occurred
    far = np.array([[30.0], [X_RANGE[end] + sign * 2.0 * DECK_END_TOLERANCE]])
    assert not detect_separation(t, far, F, X_RANGE).occurred


def test_coupling_statistics_leave_out_the_static_row():
    stats = CouplingStats("jacobi", "aitken", 1e-6, np.array([99, 2, 4, 3]), np.array([False, False, True, True]))
    assert stats.as_dict() == {"scheme": "jacobi", "acceleration": "aitken", "tolerance": 1e-6,
                               "iterations_mean": 3.0, "iterations_max": 4, "nonconverged_steps": 1}


def passage(**kwargs) -> PassageResult:
    """A made-up passage of 4 steps (dt = 0.5 s), two axles, two responses."""
    t = np.arange(5) * 0.5
    responses = np.array([[0.0, 1.0], [2.0, -3.0], [1.0, 5.0], [-4.0, 0.0], [0.5, 0.5]])
    axle_x = np.array([[0.0, 5.0], [10.0, 5.0], [30.0, 10.0], [61.0, 40.0], [70.0, 60.0]])
    contact = np.array([[9.0, 9.0], [1.5, 100.0], [8.0, 3.0], [-50.0, 6.0], [-60.0, 2.0]])
    return PassageResult(t, responses, contact, axle_x, ["a", "b"], ["m", "N"], (10, 60), **kwargs)


def test_a_passage_derives_its_extremes_and_separation_from_its_rows():
    r = passage()
    assert r.response_keys == ("a", "b") and r.response_units == ("m", "N")
    assert r.x_range == (10.0, 60.0) and all(type(v) is float for v in r.x_range)
    assert r.complete and r.n_steps == 4 and r.method == "coupled"
    lo, hi = r.response_range
    np.testing.assert_array_equal(lo, [-4.0, -3.0])
    np.testing.assert_array_equal(hi, [2.0, 5.0])
    # on the deck [10, 60] m, ends included (1.5 N at 10 m, 2 N at 60 m); 61 and 70 m are off
    assert r.contact_range == (1.5, 8.0)
    assert r.separation == Separation(False)
    assert r.columns == {}


def test_a_passage_with_extremes_takes_them_over_its_rows():
    ext = Extremes(40, 10, np.array([-9.0, -8.0]), np.array([9.0, 8.0]), (1.0, 2.0), Separation(True, 1.5, 2))
    it = np.arange(5)
    stats = CouplingStats("gauss-seidel", "none", 1e-8, it, np.ones(5, dtype=bool))
    r = passage(extremes=ext, coupling=stats, status="partial", message="stopped")
    assert not r.complete and r.n_steps == 40
    assert r.response_range[0].tolist() == [-9.0, -8.0] and r.response_range[1].tolist() == [9.0, 8.0]
    assert r.contact_range == (1.0, 2.0) and r.separation == Separation(True, 1.5, 2)
    np.testing.assert_array_equal(r.columns["iterations"], it[::10])
    np.testing.assert_array_equal(passage(coupling=stats).columns["iterations"], it)


def test_a_passage_off_the_deck_has_no_contact_range_and_a_bad_status_is_refused():
    r = passage()
    off = PassageResult(r.t, r.responses, r.contact, r.axle_x + 100.0, r.response_keys, r.response_units, X_RANGE)
    assert off.contact_range is None
    with pytest.raises(ValueError) as err:
        passage(status="done")
    assert str(err.value) == "status = 'done': expected one of ('complete', 'partial')"


def made_up_history(n_steps: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows ``0..n_steps`` of responses (3), contact forces and positions of 2 axles (plus a
    spare column each), with a few separations on and off the deck."""
    rng = np.random.default_rng(seed)
    responses = rng.standard_normal((n_steps + 1, 3))
    axle_x = np.column_stack([np.linspace(0.0, 70.0, n_steps + 1), np.linspace(-5.0, 65.0, n_steps + 1),
                              np.full(n_steps + 1, 30.0)])
    contact = rng.uniform(1.0, 9.0, (n_steps + 1, 3))
    contact[:, 2] = -1.0  # the spare column: never read
    return responses, contact, axle_x


def brute_force(responses, contact, axle_x, dt):
    """Extremes over all rows, contact range on the deck, first separation (rows 1.., 2 axles)."""
    c, x = contact[:, :2], axle_x[:, :2]
    on = (x >= X_RANGE[0]) & (x <= X_RANGE[1])
    first = None
    for k in range(1, len(c)):
        for a in range(2):
            inside = X_RANGE[0] - DECK_END_TOLERANCE <= x[k, a] <= X_RANGE[1] + DECK_END_TOLERANCE
            if first is None and inside and c[k, a] <= 0.0:
                first = Separation(True, k * dt, a + 1)
    return (responses.min(axis=0), responses.max(axis=0), (c[on].min(), c[on].max()),
            first or Separation(False))


@pytest.mark.parametrize("every, blocks, lost", [(3, (1, 4, 5, 11), (5, 1)), (4, (2, 9, 10), (4, 0)),
                                                (5, (1, 20), None), (1, (3, 18), (15, 1)), (2, (8, 13), (3, 0))])
def test_a_recorder_keeps_every_kth_row_and_the_extremes_of_all(every, blocks, lost):
    n_steps, dt = 20, 0.01
    responses, contact, axle_x = made_up_history(n_steps, seed=every)
    axle_x[0, :2] = 30.0
    contact[0, :2] = -3.0  # the static row is never a separation, on the deck as it is
    contact[1, 0] = -2.0  # at 3.5 m, off the deck: no separation either
    if lost is not None:
        contact[lost] = 0.0
        contact[lost[0] + 2, lost[1]] = -1.0
    rec = HistoryRecorder(n_steps, 3, 2, X_RANGE, every, dt)
    rec.add(responses[:0], contact[:0], axle_x[:0])  # an empty block changes nothing
    start = 0
    for m in blocks:
        rec.add(responses[start:start + m], contact[start:start + m], axle_x[start:start + m])
        start += m
    assert start == n_steps + 1 and rec.n_steps == n_steps
    t, r, c, x = rec.histories()
    keep = np.arange(0, n_steps + 1, every)
    np.testing.assert_allclose(t, keep * dt, rtol=1e-15)
    np.testing.assert_array_equal(r, responses[keep])
    np.testing.assert_array_equal(c, contact[keep, :2])
    np.testing.assert_array_equal(x, axle_x[keep, :2])
    ext = rec.extremes()
    if every == 1:
        assert ext is None
        return
    lo, hi, rng, sep = brute_force(responses, contact, axle_x, dt)
    assert ext.n_steps == n_steps and ext.every == every
    np.testing.assert_array_equal(ext.response_min, lo)
    np.testing.assert_array_equal(ext.response_max, hi)
    assert ext.contact_range == rng and ext.separation == sep
    if lost is not None:
        assert ext.separation == Separation(True, pytest.approx(lost[0] * dt), lost[1] + 1)


def test_a_recorder_of_a_train_never_on_the_deck_has_no_contact_range():
    responses, contact, axle_x = made_up_history(6, seed=1)
    rec = HistoryRecorder(6, 3, 2, X_RANGE, 2, 0.1)
    rec.add(responses, contact, axle_x + 200.0)
    ext = rec.extremes()
    assert ext.contact_range is None and ext.separation == Separation(False)
    one = HistoryRecorder(6, 3, 2, X_RANGE, 2, 0.1)
    x_one = axle_x + 200.0
    x_one[3, 0] = 30.0  # one force on the deck: the range is that force
    one.add(responses, contact, x_one)
    assert one.extremes().contact_range == (contact[3, 0], contact[3, 0])
    assert HistoryRecorder(6, 3, 2, X_RANGE, 2, 0.1).histories()[0].size == 0
    with pytest.raises(ValueError) as err:
        HistoryRecorder(6, 3, 2, X_RANGE, 0, 0.1)
    assert str(err.value) == "every = 0: expected an integer >= 1"
