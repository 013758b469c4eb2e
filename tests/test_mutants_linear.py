"""The linear bridge (bridge/linear) of a simply supported beam against closed forms: its
frequencies ``f_n = n^2 pi / (2 L^2) sqrt(EI / m)``, Rayleigh damping ``C = alpha M + beta K``
from either form of ``Damping``, the deck's Hermite interpolation reproducing a cubic deflection
exactly, and the code check's one ratio fitted at f1 and at the cutoff of EN 1991-2.
"""
from __future__ import annotations

import dataclasses
import logging

import numpy as np
import pytest

from trainbridge.models.bridge.damping import eurocode_cutoff_hz
from trainbridge.models.bridge.linear import DECK_END_TOLERANCE, Damping, build_bridge, linearise
from trainbridge.models.presets.beams import continuous_beam, simple_beam

L, E, I, A, MASS = 20.0, 3.0e10, 0.8, 1.0, 12000.0  # m, Pa, m^4, m^2, kg/m


def closed_form_hz(n):
    return n ** 2 * np.pi / (2 * L ** 2) * np.sqrt(E * I / MASS)


@pytest.fixture(scope="module")
def beam():
    return simple_beam(L, 24, E, I, A, MASS)


def test_the_beams_frequencies_are_the_closed_forms_and_it_is_undamped_by_default(beam):
    b = linearise(beam, None)
    bending = [f for f in b.frequencies_hz if min(abs(f - closed_form_hz(k)) for k in (1, 2, 3, 4)) < 0.01 * f]
    np.testing.assert_allclose(bending[:3], closed_form_hz(np.arange(1, 4)), rtol=1e-4)
    assert len(b.frequencies_hz) == 20 and np.all(np.diff(b.frequencies_hz) >= 0)
    assert b.rayleigh == (0.0, 0.0) and b.C.nnz == 0 and b.modal_ratio is None
    assert b.n == b.K.shape[0] == b.M.shape[0] and b.x_range == (0.0, L)
    assert b.deck_ends.shape == (24, 2) and np.allclose(b.deck_ends[:, 1] - b.deck_ends[:, 0], L / 24)
    np.testing.assert_array_equal(b.coords, beam.coords)
    np.testing.assert_array_equal(b.cable_modulus, beam.E)
    assert b.cable_modulus.dtype == float
    state_free, state = build_bridge(beam)
    assert state is None and np.allclose(state_free.frequencies_hz, b.frequencies_hz)


def test_rayleigh_damping_from_constants_or_from_two_ratios(beam):
    b = linearise(beam, None, Damping(rayleigh=(0.3, 2e-4)))
    assert b.rayleigh == (0.3, 2e-4)
    np.testing.assert_allclose(b.C.toarray(), 0.3 * b.M.toarray() + 2e-4 * b.K.toarray(), rtol=1e-12, atol=1e-6)
    r = linearise(beam, None, Damping(ratios=(0.02, 0.03)))
    f1, f2 = r.frequencies_hz[:2]
    alpha, beta = r.rayleigh
    for f, zeta in ((f1, 0.02), (f2, 0.03)):  # zeta = alpha / (2 w) + beta w / 2 at both
        w = 2 * np.pi * f
        assert alpha / (2 * w) + beta * w / 2 == pytest.approx(zeta, rel=1e-10)
    assert Damping().constants(np.array([1.0, 2.0])) == (0.0, 0.0)
    assert Damping(rayleigh=(1.0, 2.0), ratios=(0.01, 0.01)).constants(np.array([1.0, 3.0])) != (1.0, 2.0)
    with pytest.raises(ValueError) as err:
        linearise(beam, None, Damping(ratios=(0.5, 0.001)))
    assert str(err.value).startswith("damping gives negative Rayleigh constants (alpha=")
    assert str(err.value).endswith("choose damping ratios that are consistent with the two lowest frequencies")


def test_the_deck_interpolation_reproduces_a_cubic_deflection_and_drops_what_is_off_the_deck(beam):
    b = linearise(beam, None)
    c = np.array([1e-3, -2e-4, 3e-5, -1e-6])  # v(x) = c0 + c1 x + c2 x^2 + c3 x^3

    def v(x):
        return c[0] + c[1] * x + c[2] * x ** 2 + c[3] * x ** 3

    d = np.zeros(b.n + 1)
    for k, (i, j) in enumerate(beam.conn[beam.deck_elements]):
        for node, col in ((i, 0), (j, 2)):
            x = beam.coords[node, 0]
            d[b.deck_index[k, col]] = v(x)
            d[b.deck_index[k, col + 1]] = c[1] + 2 * c[2] * x + 3 * c[3] * x ** 2
    d[b.n] = 0.0  # restrained DOFs (the supports' vertical ones): their values are not read
    x = np.array([0.0, 0.3, 5.55, 10.0, 13.37, L, L + 0.5 * DECK_END_TOLERANCE, -1.0, L + 1.0])
    pts = b.deck_interpolation(x)
    on = pts.on
    np.testing.assert_array_equal(on, [True] * 7 + [False, False])
    vals = np.sum(pts.N * d[pts.index], axis=1)
    # at the supports v is restrained (the index is n): the beam's own deflection there is not c0
    free = (pts.index[:, [0, 2]] < b.n).all(axis=1)
    np.testing.assert_allclose(vals[free & on], v(x[free & on]), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(np.sum(pts.dN * d[pts.index], axis=1)[free & on],
                               (c[1] + 2 * c[2] * x + 3 * c[3] * x ** 2)[free & on], rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(np.sum(pts.d2N * d[pts.index], axis=1)[free & on],
                               (2 * c[2] + 6 * c[3] * x)[free & on], rtol=1e-9, atol=1e-15)
    assert (pts.index[~on] == b.n).all() and not pts.N[~on].any() and not pts.dN[~on].any()
    assert not pts.d2N[~on].any()
    np.testing.assert_array_equal(pts.element[[0, 3, 5]], [0, 11, 23])  # 10 m: the end of element 11
    # the supports' vertical DOFs are restrained, their rotations free
    assert b.deck_index[0, 0] == b.n and b.deck_index[0, 1] < b.n and b.deck_index[-1, 2] == b.n
    assert b.deck_index[-1, 3] < b.n and (b.deck_index[1:-1] < b.n).all()


def test_a_code_ratio_is_fitted_at_the_first_bending_mode_and_the_cutoff(beam, caplog):
    with caplog.at_level(logging.WARNING, logger="trainbridge.models.bridge.linear"):
        b = linearise(beam, None, Damping(ratio=0.02), n_modes=6)
    f1 = closed_form_hz(1)
    fc = eurocode_cutoff_hz(closed_form_hz(np.arange(1, 4)))
    alpha, beta = b.rayleigh
    for f in (f1, fc):
        w = 2 * np.pi * f
        assert alpha / (2 * w) + beta * w / 2 == pytest.approx(0.02, rel=1e-3)
    assert len(b.frequencies_hz) == 6 and b.modal_ratio is None
    text = caplog.records[-1].getMessage()
    assert text.startswith("damping ratio 0.02 fitted by Rayleigh damping at ") and "the bending modes up to the cutoff get" in text
    assert text.count("%") == sum(f <= fc * (1 + 1e-9) for f in closed_form_hz(np.arange(1, 8)))
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="trainbridge.models.bridge.linear"):
        m = linearise(beam, None, Damping(ratio=0.02, modal=True), n_modes=6)
    assert m.modal_ratio == 0.02 and not caplog.records  # a modal bridge damps each mode by the ratio itself
    assert m.rayleigh == pytest.approx(b.rayleigh)


def test_a_short_model_grows_its_eigensolution_until_three_bending_modes():
    """Two spans of 6 elements, asked for 2 modes: the fit needs the third bending mode."""
    s = continuous_beam([8.0, 8.0], 6, E, I, A, MASS, name="two")
    b = linearise(s, None, Damping(ratio=0.02), n_modes=2)
    assert len(b.frequencies_hz) == 2
    full = linearise(s, None, n_modes=12)  # its lowest mode (24.7 Hz) is axial
    alpha, beta = b.rayleigh
    w = 2 * np.pi * full.frequencies_hz
    fitted = np.flatnonzero(np.isclose(alpha / (2 * w) + beta * w / 2, 0.02, rtol=1e-9))
    # the first bending mode and the third, the cutoff (max(30, 1.5 f0, f3) = f3 here)
    assert fitted.tolist() == [1, 5] and full.frequencies_hz[5] > 1.5 * full.frequencies_hz[1]


# -- the deck's checks and what linearise reports ------------------------------------------------

def _refusal(structure) -> str:
    with pytest.raises(ValueError) as err:
        linearise(structure, None)
    return str(err.value)


def test_a_straight_horizontal_deck_at_any_height_is_accepted_and_a_kinked_one_refused(beam):
    """The deck may lie at any height (here 12 m up) and a node may sit within 1e-9 m of the line;
    a node 1 um off it makes the deck kinked, refused in full."""
    up = dataclasses.replace(beam, coords=beam.coords + [0.0, 12.0])
    np.testing.assert_allclose(linearise(up, None).frequencies_hz, linearise(beam, None).frequencies_hz, rtol=1e-9)
    for node, dy in ((7, 1e-6), (0, -1e-6), (24, 1e-6)):  # inside, at the first node, at the last
        kinked = beam.coords.copy()
        kinked[node, 1] += dy
        assert _refusal(dataclasses.replace(beam, coords=kinked)) == (
            "the deck must be a straight horizontal line of beam elements")
    almost = beam.coords.copy()
    almost[7, 1] += 5e-10  # rounding, not a kink
    linearise(dataclasses.replace(beam, coords=almost), None)


def test_deck_elements_out_of_order_or_pointing_left_are_refused_in_full(beam):
    expected = "deck elements must be ordered along +x, each from left to right"
    deck = beam.deck_elements
    assert _refusal(dataclasses.replace(beam, deck_elements=deck[::-1].copy())) == expected  # right to left
    assert _refusal(dataclasses.replace(beam, deck_elements=np.r_[deck[:3], deck[2:]])) == expected  # one twice
    conn = beam.conn.copy()
    conn[deck[-1]] = conn[deck[-1]][::-1]  # the last element from right to left (the order of left ends holds)
    assert _refusal(dataclasses.replace(beam, conn=conn)) == expected


def test_linearise_logs_the_size_the_first_frequency_and_the_rayleigh_constants(beam, caplog):
    with caplog.at_level(logging.INFO, logger="trainbridge.models.bridge.linear"):
        b = linearise(beam, None, Damping(rayleigh=(0.3, 2e-4)))
    (record,) = [r for r in caplog.records if r.name == "trainbridge.models.bridge.linear"]
    assert record.levelno == logging.INFO
    assert record.getMessage() == (f"linear bridge simple_beam: {b.n} DOFs, f1 = {closed_form_hz(1):.4f} Hz, "
                                   "Rayleigh alpha 0.3 beta 0.0002")


@pytest.mark.parametrize("ratios", [(0.5, 0.001), (0.001, 0.5)])  # beta < 0; alpha < 0
def test_ratios_that_need_a_negative_rayleigh_constant_are_refused_with_both_constants(beam, ratios):
    """The constants of ``zeta = alpha / (2 w) + beta w / 2`` at the two lowest modes, solved here
    from the undamped model's frequencies: one of them is negative, and the message names both."""
    w = 2 * np.pi * linearise(beam, None).frequencies_hz[:2]
    alpha, beta = np.linalg.solve(np.column_stack([1 / (2 * w), w / 2]), ratios)
    assert min(alpha, beta) < 0 < max(alpha, beta)
    with pytest.raises(ValueError) as err:
        linearise(beam, None, Damping(ratios=ratios))
    assert str(err.value) == (f"damping gives negative Rayleigh constants (alpha={alpha:.4g}, beta={beta:.4g}); "
                              "choose damping ratios that are consistent with the two lowest frequencies")
    assert linearise(beam, None, Damping(rayleigh=(0.0, 0.0))).rayleigh == (0.0, 0.0)  # zero is not negative


def test_the_deck_line_is_the_first_deck_nodes_height_give_or_take_1e_9_m(beam):
    """Nodes 0.8 nm above and below the first deck node (1.6 nm apart) and one exactly 1 nm off it
    are on the line; 1 nm is the tolerance, measured from the first node of the first deck element."""
    y = np.zeros(len(beam.coords))
    y[1], y[7], y[12] = 0.8e-9, -0.8e-9, 1e-9
    linearise(dataclasses.replace(beam, coords=np.column_stack([beam.coords[:, 0], y])), None)
    y[12] = 1.2e-9
    assert _refusal(dataclasses.replace(beam, coords=np.column_stack([beam.coords[:, 0], y]))) == (
        "the deck must be a straight horizontal line of beam elements")


def test_points_within_the_tolerance_past_a_deck_end_are_on_it_at_that_end(beam):
    """``DECK_END_TOLERANCE`` past either end, inclusive, a point is on the deck and interpolated
    at the end itself (the shape functions of the end, not of a point off the element); twice
    as far it is off."""
    b = linearise(beam, None)
    x0, x1 = b.x_range
    tol = DECK_END_TOLERANCE
    pts = b.deck_interpolation(np.array([x0 - tol, x1 + tol, x0 - 0.5 * tol, x1 + 0.5 * tol, x0 - 2 * tol, x1 + 2 * tol]))
    np.testing.assert_array_equal(pts.on, [True, True, True, True, False, False])
    at_ends = b.deck_interpolation(np.array([x0, x1, x0, x1]))
    for name in ("N", "dN", "d2N", "index", "element"):
        np.testing.assert_array_equal(getattr(pts, name)[:4], getattr(at_ends, name), err_msg=name)
    np.testing.assert_array_equal(at_ends.N[0], [1.0, 0.0, 0.0, 0.0])  # v_i alone at the left end ...
    np.testing.assert_array_equal(at_ends.N[1], [0.0, 0.0, 1.0, 0.0])  # ... v_j alone at the right end


def test_build_bridge_hands_the_mode_count_and_the_dead_load_state_to_the_linear_model(beam):
    """A beam: no dead-load state unless asked; a deck on two inclined stays: the deformed geometry
    and the stays' Ernst modulus (below E: an inclined stay sags under its own weight) of its
    dead-load state, the beams' own E."""
    from test_mutants_statics import two_stay_deck

    b, state = build_bridge(beam, n_modes=6)
    assert state is None and len(b.frequencies_hz) == 6
    s = two_stay_deck(False)
    b, state = build_bridge(s, n_modes=5)
    assert state is not None and len(b.frequencies_hz) == 5
    np.testing.assert_array_equal(b.coords, state.coords)
    assert np.abs(state.coords - s.coords).max() > 1e-6  # the deck has moved under its weight
    np.testing.assert_array_equal(b.cable_modulus, state.cable_modulus)
    assert np.all((0 < b.cable_modulus[6:]) & (b.cable_modulus[6:] < s.E[6:]))
    np.testing.assert_array_equal(b.cable_modulus[:6], s.E[:6])


def _counting(monkeypatch):
    """Record the mode count of every eigensolution :func:`linearise` asks for."""
    from trainbridge.models.bridge import linear

    counts, solve = [], linear.natural_modes

    def spy(K, M, count=10):
        counts.append(count)
        return solve(K, M, count)

    monkeypatch.setattr(linear, "natural_modes", spy)
    return counts


@pytest.mark.parametrize("n_modes, counts", [
    (4, [4]),  # 5.55, 22.2 Hz, axial 39.5 Hz, 50.0 Hz: three bending modes in four
    (3, [3, 6]),  # two bending modes in three: doubled once
    (30, [30]),  # more than asked for the fit: every frequency asked for is returned
])
def test_the_code_fit_doubles_its_eigensolution_until_it_holds_three_bending_modes(beam, monkeypatch, n_modes, counts):
    asked = _counting(monkeypatch)
    b = linearise(beam, None, Damping(ratio=0.02), n_modes=n_modes)
    assert asked == counts
    assert len(b.frequencies_hz) == n_modes
    alpha, beta = b.rayleigh
    for f in (closed_form_hz(1), closed_form_hz(3)):  # f1 and the cutoff (f3 = 50 Hz > 30 Hz, 1.5 f1)
        w = 2 * np.pi * f
        assert alpha / (2 * w) + beta * w / 2 == pytest.approx(0.02, rel=1e-3)


def test_a_model_with_two_bending_modes_fits_at_them_after_asking_for_every_mode(monkeypatch):
    """Two elements: of the six DOFs' modes only the two symmetric bending ones move the deck's one
    free vertical DOF; the fit asks for every mode once (no more exist) and uses those two, the
    cutoff being the higher (f3 is the highest there is, above 30 Hz and 1.5 f1)."""
    s = simple_beam(L, 2, E, I, A, MASS)
    asked = _counting(monkeypatch)
    b = linearise(s, None, Damping(ratio=0.02), n_modes=2)
    n = b.n
    assert n == 6 and asked == [2, 4, 6]
    full = linearise(s, None, n_modes=n)
    moves = [f for f, shape in zip(*_dense_modes(full)) if abs(shape[b.deck_index[0, 2]]) > 1e-6]
    assert len(moves) == 2 and moves[1] > max(30.0, 1.5 * moves[0])
    alpha, beta = b.rayleigh
    for f in moves:
        w = 2 * np.pi * f
        assert alpha / (2 * w) + beta * w / 2 == pytest.approx(0.02, rel=1e-9)


def _dense_modes(b):
    """Every frequency (Hz) and mass-normalised mode shape of ``b``, by SciPy's dense eigh."""
    import scipy.linalg as sla

    w2, phi = sla.eigh(b.K.toarray(), b.M.toarray())
    return np.sqrt(w2) / (2 * np.pi), phi.T


def test_the_full_models_code_damping_warning_names_each_bending_modes_ratio(beam, caplog):
    """The warning in full: the ratio, f1 and the cutoff, and each bending mode up to the cutoff
    with ``alpha / (2 w) + beta w / 2``, the modes found here by SciPy's dense solver and picked
    out by the beam's closed-form frequencies."""
    with caplog.at_level(logging.WARNING, logger="trainbridge.models.bridge.linear"):
        b = linearise(beam, None, Damping(ratio=0.02), n_modes=6)
    freq, _ = _dense_modes(b)
    bending = [f for f in freq if min(abs(f - closed_form_hz(k)) for k in range(1, 9)) < 1e-3 * f]
    fc = max(30.0, 1.5 * bending[0], bending[2])
    alpha, beta = b.rayleigh
    kept = [f for f in bending if f <= fc * (1 + 1e-9)]
    ratios = [alpha / (4 * np.pi * f) + beta * np.pi * f for f in kept]
    assert len(kept) == 3
    (record,) = caplog.records
    assert record.levelno == logging.WARNING
    assert record.getMessage() == (
        f"damping ratio 0.02 fitted by Rayleigh damping at {bending[0]:.3f} Hz and the cutoff {fc:.3f} Hz: "
        "the bending modes up to the cutoff get " + ", ".join(f"{100 * z:.3g} % ({f:.2f} Hz)" for f, z in zip(kept, ratios)))
