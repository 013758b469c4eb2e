"""The coupled solver's numpy step, its failure reports and its options, held to physics and to
their documented contracts.

Most tests of the coupled solver run the compiled step; the numpy step
(:meth:`~trainbridge.models.solvers.coupled.CoupledSolver.step`, the reference the compiled one
was written against) is checked here on its own: against the compiled step on a train that
exercises every term of the contact system, and against closed forms of a quasi-static passage.
"""
from __future__ import annotations

import pickle

import numpy as np
import pytest

from trainbridge.models.bridge.linear import Damping, linearise
from trainbridge.models.bridge.responses import section_responses
from trainbridge.models.presets.beams import simple_beam
from trainbridge.models.solvers import coupled
from trainbridge.models.solvers import coupled_kernels as kernels
from trainbridge.models.solvers import kinematics
from trainbridge.models.solvers.coupled import (
    CoupledOptions,
    CoupledSolver,
    Passage,
    SolverDivergedError,
    solve_coupled,
)
from trainbridge.models.track.registry import make_irregularity
from trainbridge.models.vehicles.registry import car_10dof, moving_force, moving_mass, sprung_mass
from trainbridge.models.vehicles.trains import train_from_vehicles

G = 9.81
L, E, I, MU = 25.0, 2.87e9, 2.9, 2303.0  # the Yang & Yau (1997) beam


def _beam(ratio=0.0, n_el=10):
    s = simple_beam(L, n_el, E, I, 1.0e3, MU)
    damping = Damping(ratios=(ratio, ratio)) if ratio else None
    return s, linearise(s, None, damping) if damping else linearise(s, None)


def _mixed_train():
    """A quarter car with a wheelset and suspension damping, a 10-DOF car and a moving mass."""
    car = car_10dof(m_v=40e3, I_v=2e6, m_f=3e3, I_f=3e3, m_w=1.8e3, k_1=1.2e6, c_1=4e4, k_2=1.0e6, c_2=6e4,
                    l_1=6.0, l_2=1.25, l_3=8.0)
    return train_from_vehicles([sprung_mass(5750.0, 1000.0, 1.595e6, 2.0e4, length=3.0), car,
                                moving_mass(2.0e4, length=3.0)])


def _case(beam, train, irr=None, speed=27.0):
    s, b = beam
    irr = irr or make_irregularity({"kind": "sine", "amplitude": 0.002, "wavelength": 5.0}, 0, L)
    return (b, train, irr, Passage(speed), section_responses(s.section("mid"), ("deflection", "moment", "shear")))


@pytest.fixture(scope="module")
def beam():
    return _beam()


def test_a_diverged_run_survives_pickling_with_its_step_time_and_cause():
    """A study worker sends the error to its parent by pickle: the copy is the same error."""
    err = SolverDivergedError(17, 0.085, "non-finite contact forces")
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is SolverDivergedError
    assert (back.step, back.time_s, back.what) == (17, 0.085, "non-finite contact forces")
    assert str(back) == str(err) == "integration diverged at step 17 (t = 0.0850 s): non-finite contact forces"


@pytest.mark.skipif(not kernels.available(), reason="numba is not installed")
def test_the_numpy_step_is_the_compiled_step_on_a_mixed_train_over_a_sine(beam):
    """Both steps solve the same contact system (eqs. 17-30); on a train with a wheelset, a
    10-DOF car and a moving mass over a sine irregularity they agree to rounding: contact forces,
    the midspan deflection, moment and shear, and the deck's largest acceleration."""
    case = _case(beam, _mixed_train())
    fast = solve_coupled(*case, CoupledOptions(dt=1e-3))
    ref = solve_coupled(*case, CoupledOptions(dt=1e-3, kernel="numpy"))
    assert np.abs(ref.contact).max() > 1e5  # the check is not vacuous
    np.testing.assert_allclose(fast.contact, ref.contact, rtol=0, atol=1e-8 * np.abs(ref.contact).max())
    for j in range(3):
        scale = np.abs(ref.responses[:, j]).max()
        assert scale > 0
        np.testing.assert_allclose(fast.responses[:, j], ref.responses[:, j], rtol=0, atol=1e-8 * scale)
    np.testing.assert_allclose(fast.deck_acceleration.peak, ref.deck_acceleration.peak, rtol=1e-7)


def test_the_numpy_step_of_a_slow_heavy_car_is_the_static_beam():
    """At 1 m/s on a damped beam the passage is quasi-static: the midspan deflection under a
    sprung mass of weight P at ``a`` is the simple beam's ``P a (3 L^2 - 4 a^2) / (48 E I)``
    (``a <= L/2``), the moment ``P a / 2``, and the contact force the weight."""
    s, b = _beam(0.05, n_el=20)
    P = 5750.0 * G
    h = solve_coupled(b, train_from_vehicles([sprung_mass(5750.0, 0.0, 1.595e6, 0.0)]),
                      make_irregularity({"kind": "none"}, 0, L), Passage(1.0),
                      section_responses(s.section("mid"), ("deflection", "moment")),
                      CoupledOptions(dt=0.02, kernel="numpy"))
    a = h.axle_x[:, 0]
    first_half = (a > 2.0) & (a < L / 2)
    static = -P * a * (3 * L**2 - 4 * a**2) / (48 * E * I)
    np.testing.assert_allclose(h.responses[first_half, 0], static[first_half], atol=2e-3 * abs(static).max())
    np.testing.assert_allclose(h.responses[first_half, 1], P * a[first_half] / 2, atol=2e-3 * P * L / 4)
    np.testing.assert_allclose(h.contact[1:, 0], P, rtol=2e-3)


def _failing_after(n, error):
    """A stand-in for a solve that succeeds ``n`` times, then fails as ``error()`` says."""
    calls = {"n": 0}

    def fail(real):
        def wrapped(*args, **kwargs):
            calls["n"] += 1
            if calls["n"] > n:
                return error(*args)
            return real(*args, **kwargs)

        return wrapped

    return fail


def test_a_singular_contact_system_of_the_numpy_step_names_its_step_and_time(beam, monkeypatch):
    """LAPACK reports a singular ``S F = rhs`` of step k (from 0) by ``info > 0``: the run stops
    with the step's number k + 1 (1-based, as every divergence) at its end, (k + 1) h."""
    def singular(S, rhs):
        return None, None, np.zeros_like(rhs), 1

    monkeypatch.setattr(coupled, "_dgesv", _failing_after(6, singular)(coupled._dgesv))
    with pytest.raises(SolverDivergedError) as err:
        solve_coupled(*_case(beam, train_from_vehicles([moving_mass(1e4)])), CoupledOptions(dt=2e-3, kernel="numpy"))
    assert (err.value.step, err.value.what) == (7, "singular contact system")
    assert err.value.time_s == pytest.approx(7 * 2e-3, rel=1e-12)


def test_a_singular_contact_system_of_the_unilateral_step_names_its_step_and_time(beam, monkeypatch):
    """The active-set solve's singular matrix (numpy's LinAlgError) ends the run the same way."""
    def singular(*args):
        raise np.linalg.LinAlgError("Singular matrix")

    monkeypatch.setattr(coupled, "active_set_solve", _failing_after(4, singular)(coupled.active_set_solve))
    with pytest.raises(SolverDivergedError) as err:
        solve_coupled(*_case(beam, train_from_vehicles([moving_mass(1e4)])),
                      CoupledOptions(dt=2e-3, kernel="numpy", contact="unilateral"))
    assert (err.value.step, err.value.what) == (5, "singular contact system")
    assert err.value.time_s == pytest.approx(5 * 2e-3, rel=1e-12)
    assert err.value.__cause__ is None and err.value.__suppress_context__


def test_the_wheels_start_on_the_rail_of_the_deck_at_rest(beam):
    """At t = 0 every wheel is on the rail with the irregularity's motion under it (eqs. 17-19 of
    an undeformed deck): ``z = r``, ``zd = v r'``, ``zdd = v^2 r''``; none is in the air."""
    speed = 27.0
    irr = make_irregularity({"kind": "sine", "amplitude": 0.002, "wavelength": 5.0}, 0, L)
    solver = CoupledSolver(*_case(beam, train_from_vehicles([moving_mass(1e4, length=3.0)] * 3), irr, speed),
                           CoupledOptions(dt=1e-3, contact="unilateral"))
    x0 = np.array([1.3, 4.3, 7.3])
    wheels = solver._wheels_at_rest(x0)
    r, r1, r2 = irr.evaluate(x0)
    assert np.abs(r1).max() > 1e-3  # the check is not vacuous
    np.testing.assert_allclose(wheels.motion, [r, speed * r1, speed**2 * r2], rtol=1e-12)
    assert wheels.motion.dtype == float and wheels.motion.flags.c_contiguous
    assert wheels.air.dtype == np.int8 and not wheels.air.any()
    # the flags of a block, as the kernels' arguments state them (int8)
    assert wheels.air_out.shape == (coupled.BLOCK_STEPS, 3) and wheels.unsettled.shape == (coupled.BLOCK_STEPS,)
    assert wheels.air_out.dtype == np.int8 and wheels.unsettled.dtype == np.int8


@pytest.mark.skipif(not kernels.available(), reason="numba is not installed")
@pytest.mark.parametrize("contact, row", [("bilateral", 5), ("unilateral", 5), ("bilateral", 0)])
def test_a_singular_contact_system_of_the_compiled_step_names_its_step_and_time(beam, contact, row):
    """The compiled block returns the row of its first singular step (from 0; -1 for none): the
    run stops with that step's 1-based number counted from the passage's start, and its time."""
    solver = CoupledSolver(*_case(beam, train_from_vehicles([moving_mass(1e4)])),
                           CoupledOptions(dt=1e-3, contact=contact))
    real, calls = solver._compiled[0], []

    class Kernels:  # the compiled module, whose second block reports its row ``row`` singular
        def __getattr__(self, name):
            return getattr(real, name)

        def _block(self, name, *args):
            calls.append(name)
            bad = getattr(real, name)(*args)
            return row if len(calls) == 2 else bad

        def bilateral_block(self, *args):
            return self._block("bilateral_block", *args)

        def unilateral_block(self, *args):
            return self._block("unilateral_block", *args)

    solver._compiled = (Kernels(), *solver._compiled[1:])
    with pytest.raises(SolverDivergedError) as err:
        solver.run()
    assert calls == [f"{contact}_block"] * 2
    step = coupled.BLOCK_STEPS + row + 1
    assert (err.value.step, err.value.what) == (step, "singular contact system")
    assert err.value.time_s == pytest.approx(step * 1e-3, rel=1e-12)


# -- the deck acceleration of EN 1990 A2.4.4.2.1 (solvers/deck_acceleration) -------------------

def test_the_deck_nodes_run_along_the_deck_with_the_supports_restrained(beam):
    """The simple beam's 11 nodes every 2.5 m; the vertical DOFs of the two supports are
    restrained (numbered ``n``), those between are free and distinct."""
    from trainbridge.models.solvers.deck_acceleration import deck_nodes

    _, b = beam
    x, dof = deck_nodes(b)
    np.testing.assert_allclose(x, np.linspace(0.0, L, 11), atol=1e-12)
    assert dof[0] == dof[-1] == b.n
    inner = dof[1:-1]
    assert np.all(inner < b.n) and len(set(inner.tolist())) == 9


def test_the_summary_entry_of_the_deck_acceleration_by_hand():
    """The largest value and where; 'ok' is at or below each limit (3.5 m/s^2 ballasted, 5 direct
    fastening); an incomplete set of modes says so in its note."""
    from trainbridge.models.solvers.deck_acceleration import DeckAcceleration

    x = np.array([0.0, 5.0, 10.0, 15.0])
    at_limit = DeckAcceleration(x=x, peak=np.array([0.0, 2.0, 3.5, 1.0]), cutoff_hz=30.0, modes=3).as_dict()
    assert at_limit["max_m_s2"] == 3.5 and at_limit["x_m"] == 10.0
    assert at_limit["ballasted_ok"] is True and at_limit["direct_fastening_ok"] is True
    assert at_limit["limits_m_s2"] == {"ballasted": 3.5, "direct_fastening": 5.0}
    assert at_limit["along_deck"] == {"x_m": [0.0, 5.0, 10.0, 15.0], "max_m_s2": [0.0, 2.0, 3.5, 1.0]}
    assert at_limit["cutoff_hz"] == 30.0 and at_limit["modes"] == 3 and at_limit["complete"] is True
    assert "30 Hz, 1.5 f0 and f3" in at_limit["note"] and "only" not in at_limit["note"]
    over = DeckAcceleration(x=x, peak=np.array([0.0, 5.0 + 1e-9, 4.0, 0.0]), cutoff_hz=30.0, modes=1,
                            complete=False).as_dict()
    assert over["x_m"] == 5.0 and over["ballasted_ok"] is False and over["direct_fastening_ok"] is False
    assert over["complete"] is False and "own modes only" in over["note"]
    between = DeckAcceleration(x=x, peak=np.array([0.0, 4.0, 0.0, 0.0]), cutoff_hz=30.0, modes=3).as_dict()
    assert between["ballasted_ok"] is False and between["direct_fastening_ok"] is True


def _full_operator(b, reduction=None):
    from trainbridge.models.bridge.modal_bridge import Reduction, make_operator
    from trainbridge.models.integrators import make_integrator

    return make_operator(b, 1e-3, make_integrator("newmark"), reduction or Reduction())


def test_the_meter_projects_full_model_accelerations_on_the_code_modes(beam):
    """A deck accelerating in one mode shape below the cutoff, ``a = Phi_k s(t)``, gives its
    modal acceleration ``s`` back (mass-normalised modes), so each node's peak is
    ``|Phi_k(node)| max |s|``; a mode above the cutoff is orthogonal to those kept and reads 0."""
    from trainbridge.models.bridge.modal import natural_modes
    from trainbridge.models.solvers.deck_acceleration import DeckAccelerationMeter, deck_nodes

    _, b = beam
    meter = DeckAccelerationMeter(b, _full_operator(b))
    f, phi = natural_modes(b.K, b.M, 12)
    keep = f <= meter.cutoff_hz * (1 + 1e-9)  # the cutoff is f3 itself here
    assert 1 <= keep.sum() < len(f) and meter.modes == keep.sum()  # the check is not vacuous
    _, dof = deck_nodes(b)
    free = dof < b.n
    s = np.array([0.3, -2.5, 1.0])  # the mode's acceleration in three steps, m/s^2 per unit
    k_in, k_out = int(np.flatnonzero(keep)[-1]), int(np.flatnonzero(~keep)[0])
    meter.add(np.outer(s[:2], phi[:, k_in]))
    meter.add(np.outer(s[2:], phi[:, k_in]))  # a second block: the maxima run on
    want = np.zeros(len(dof))
    want[free] = 2.5 * np.abs(phi[dof[free], k_in])
    res = meter.result()
    np.testing.assert_allclose(res.peak, want, rtol=1e-9, atol=1e-12 * want.max())
    assert res.modes == meter.modes and res.cutoff_hz == meter.cutoff_hz and res.complete
    above = DeckAccelerationMeter(b, _full_operator(b))
    above.add(np.outer(s, phi[:, k_out]))
    assert above.result().peak.max() < 1e-9 * want.max()


def test_a_modal_bridge_with_too_few_modes_meters_its_own_and_says_so(beam, caplog):
    """One mode kept where the cutoff asks for more: the meter follows that mode only, marks the
    result incomplete and logs a warning with both counts and the cutoff; a modal state's
    accelerations are the modes' own."""
    from trainbridge.models.bridge.modal_bridge import ModalBasis, Reduction
    from trainbridge.models.solvers.deck_acceleration import DeckAccelerationMeter

    _, b = beam
    code = ModalBasis.of(b, Reduction("modal"))
    assert len(code.freq_hz) >= 2
    op = _full_operator(b, Reduction("modal", modes=1))
    with caplog.at_level("WARNING", logger="trainbridge.models.solvers.deck_acceleration"):
        meter = DeckAccelerationMeter(b, op)
    assert (f"deck acceleration from the modal bridge's 1 modes only: EN 1990 A2.4.4.2.1 asks for the "
            f"{len(code.freq_hz)} modes up to {code.cutoff_hz:.1f} Hz") in caplog.text
    assert meter.modes == 1 and not meter.result().complete
    meter.add(np.array([[2.0], [-3.0]]))
    np.testing.assert_allclose(meter.result().peak.max(), 3.0 * np.abs(op.basis.shapes[:, 0]).max(), rtol=1e-9)
    every = DeckAccelerationMeter(b, _full_operator(b, Reduction("modal", modes=len(code.freq_hz) + 2)))
    assert every.modes == len(code.freq_hz) and every.result().complete


# -- the kinematics of a passage (solvers/kinematics) ------------------------------------------

def _two_cars():
    return train_from_vehicles([moving_force(1e5, length=10.0), moving_force(1e5, length=10.0)])


def test_a_passage_lasts_until_its_last_axle_has_left_plus_its_tail():
    """The last axle starts ``start_x - wheelbase`` and must travel to the deck end: at 20 m/s
    over a 25 m deck from 5 m before it, with a 10 m wheelbase, 40 m in 2 s, plus the tail."""
    tr = _two_cars()
    assert tr.wheelbase == pytest.approx(10.0)
    p = Passage(20.0, start_x=-5.0, tail=0.25)
    assert p.duration(tr, 25.0) == pytest.approx(2.25, rel=1e-15)
    # a duration of a whole number of steps: one step more, so the last axle ends past the end
    h = 0.05
    assert p.n_steps(tr, 25.0, h) == 46 and Passage(20.0, start_x=-5.0).n_steps(tr, 25.0, h) == 41
    assert Passage(20.0, start_x=-5.0).n_steps(tr, 25.0, 0.03) == 67  # floor(2 / 0.03) + 1
    last = Passage(20.0, start_x=-5.0)
    n = last.n_steps(tr, 25.0, h)
    assert last.positions(tr, n * h)[-1] > 25.0 >= last.positions(tr, (n - 1) * h)[-1]


def test_axle_positions_and_speeds_of_a_train_at_several_times():
    axle_positions, axle_speeds = kinematics.axle_positions, kinematics.axle_speeds
    tr = _two_cars()
    x = axle_positions(tr, [[0.0, 0.5]], 8.0, x_front0=-2.0)
    assert x.shape == (1, 2, 2)
    np.testing.assert_allclose(x[0], [[-2.0, -12.0], [2.0, -8.0]], rtol=1e-15)
    np.testing.assert_array_equal(Passage(8.0, start_x=-2.0).positions(tr, 0.5), x[0, 1])
    assert axle_positions(tr, 1.0, 0.0).tolist() == [0.0, -10.0]  # a train at rest stays
    v = axle_speeds(tr, np.zeros((3, 4)), 12.5)
    assert v.shape == (3, 4, 2) and np.all(v == 12.5)
    assert axle_speeds(tr, 2.0, 0).shape == (2,)


@pytest.mark.parametrize("call, message", [
    (lambda tr: Passage(0.0), "speed must be positive, got 0.0 m/s"),
    (lambda tr: Passage(float("nan")), "speed must be positive, got nan m/s"),
    (lambda tr: Passage(-3.0), "speed must be positive, got -3.0 m/s"),
    (lambda tr: kinematics.axle_positions(tr, [0.0, np.inf], 1.0),
     "t = array([ 0., inf]): expected finite times in s"),
    (lambda tr: kinematics.axle_positions(tr, 0.0, "fast"),
     "speed = 'fast': expected a real number (m/s)"),
    (lambda tr: kinematics.axle_positions(tr, 0.0, -1.0),
     "speed = -1.0: expected a finite speed >= 0 m/s (the train moves in +x)"),
    (lambda tr: kinematics.axle_speeds(tr, 0.0, np.inf),
     "speed = inf: expected a finite speed >= 0 m/s (the train moves in +x)"),
    (lambda tr: kinematics.axle_positions(tr, 0.0, 1.0, "here"),
     "x_front0 = 'here': expected a real position in m"),
    (lambda tr: kinematics.axle_positions(tr, 0.0, 1.0, np.nan),
     "x_front0 = nan: expected a finite position in m"),
])
def test_kinematics_refuse_bad_input_in_one_sentence(call, message):
    with pytest.raises(ValueError) as err:
        call(_two_cars())
    assert str(err.value) == message


# -- what a coupled run returns (solvers/coupled: run, ResponseRecorder) ---------------------

@pytest.mark.parametrize("kernel", ["compiled", "numpy"])
def test_a_run_keeping_every_fourth_step_is_the_full_run_thinned(beam, kernel):
    """``record_every = 4`` keeps rows 0, 4, 8, ... of the run that keeps every step, bit for bit,
    and the extremes, contact range and step count of every step; no deck meter: no result."""
    case = _case(beam, train_from_vehicles([sprung_mass(5750.0, 1000.0, 1.595e6, 2.0e4)]))
    full = solve_coupled(*case, CoupledOptions(dt=1e-3, kernel=kernel))
    thin = solve_coupled(*case, CoupledOptions(dt=1e-3, kernel=kernel, record_every=4, deck_acceleration=False))
    np.testing.assert_array_equal(thin.t, full.t[::4])
    np.testing.assert_array_equal(thin.responses, full.responses[::4])
    np.testing.assert_array_equal(thin.contact, full.contact[::4])
    np.testing.assert_array_equal(thin.axle_x, full.axle_x[::4])
    assert thin.n_steps == full.n_steps and len(full.t) % 4 != 1  # the last step is not a kept row
    for a, b in zip(thin.response_range, full.response_range):
        np.testing.assert_array_equal(a, b)
    assert thin.contact_range == full.contact_range
    assert thin.deck_acceleration is None and full.deck_acceleration is not None
    assert thin.contact_events is None and full.contact_events is None  # bilateral contact


def test_a_run_starts_from_the_static_state_and_names_what_it_monitored(beam):
    """Row 0: t = 0, the axles at their start, the static wheel loads, a bridge at rest (the
    dead-load state: every response 0 with the train still off the deck); the result carries the
    responses' keys and units, the deck extent, and no description of a full model."""
    s, b = beam
    train = train_from_vehicles([sprung_mass(5750.0, 1000.0, 1.595e6, 2.0e4, length=4.0)] * 2)
    resp = section_responses(s.section("mid"), ("deflection", "moment"))
    h = solve_coupled(b, train, make_irregularity({"kind": "none"}, 0, L), Passage(27.0, start_x=-0.5), resp,
                      CoupledOptions(dt=2e-3))
    assert h.t[0] == 0.0 and h.t[1] == pytest.approx(2e-3)
    np.testing.assert_allclose(h.axle_x[0], -0.5 - train.axle_offsets, rtol=1e-15)
    np.testing.assert_array_equal(h.contact[0], train.static_loads)
    assert not h.responses[0].any()
    assert h.response_keys == tuple(r.key for r in resp) and h.response_units == tuple(r.unit for r in resp)
    assert h.x_range == b.x_range and h.bridge_model is None and h.method == "coupled"


@pytest.mark.parametrize("kernel", ["compiled", "numpy"])
def test_one_mode_with_the_static_correction_gives_the_static_moment_of_a_slow_force(kernel):
    """At 1 m/s on a damped beam the response is static: one mode alone misses most of the
    midspan moment under the force, the correction of the truncated modes restores ``P a / 2``
    (``a <= L / 2``) and the deflection ``P a (3 L^2 - 4 a^2) / (48 E I)``; the result names the basis."""
    from trainbridge.models.bridge.modal_bridge import Reduction

    s, b = _beam(0.05, n_el=20)
    P = 1.0e5
    args = (b, train_from_vehicles([moving_force(P)]), make_irregularity({"kind": "none"}, 0, L), Passage(1.0),
            section_responses(s.section("mid"), ("deflection", "moment")))
    h = solve_coupled(*args, CoupledOptions(dt=0.02, kernel=kernel, reduction=Reduction("modal", modes=1)))
    bare = solve_coupled(*args, CoupledOptions(dt=0.02, kernel=kernel,
                                               reduction=Reduction("modal", modes=1, static_correction=False)))
    a = h.axle_x[:, 0]
    half = (a > 2.0) & (a < L / 2)
    np.testing.assert_allclose(h.responses[half, 1], P * a[half] / 2, atol=3e-3 * P * L / 4)
    static = -P * a * (3 * L**2 - 4 * a**2) / (48 * E * I)
    np.testing.assert_allclose(h.responses[half, 0], static[half], atol=3e-3 * abs(static).max())
    assert np.abs(bare.responses[half, 1] - P * a[half] / 2).max() > 0.05 * P * L / 4
    assert h.bridge_model == {"reduction": "modal", "modes": 1, "highest_hz": pytest.approx(4.778, rel=1e-3),
                              "cutoff_hz": pytest.approx(4.778, rel=1e-3), "static_correction": True}


def test_wilsons_method_steps_with_numpy_whatever_is_asked_and_says_why(beam, caplog):
    """The compiled step is Newmark's: asked of Wilson's method, the solver takes the numpy step
    and says so in the debug log."""
    with caplog.at_level("DEBUG", logger="trainbridge.models.solvers.coupled"):
        solver = CoupledSolver(*_case(beam, train_from_vehicles([moving_mass(1e4)])),
                               CoupledOptions(dt=1e-3, integrator="wilson", kernel="compiled"))
    assert solver._compiled is None
    assert [r.getMessage() for r in caplog.records if r.name == coupled.__name__ and r.levelname == "DEBUG"] == [
        "coupled step: numpy (the compiled step needs numba, Newmark and a band factor)"]


class _BrokenTrack:
    """A smooth rail up to ``x_bad``, then no value (NaN): a wheel there gets no contact force."""

    x_start, x_end = 0.0, L

    def __init__(self, x_bad):
        self.x_bad = x_bad

    def evaluate(self, x):
        x = np.asarray(x, dtype=float)
        r = np.where(x > self.x_bad, np.nan, 0.0)
        return r, r.copy(), r.copy()


@pytest.mark.parametrize("kernel", ["compiled", "numpy"])
def test_non_finite_contact_forces_stop_the_run_at_their_first_step(beam, kernel):
    """The wheel reaches the rail without value at 10 m: at 27 m/s and h = 1 ms the end of step
    k is at 27 k mm, so step 371 (in the second block of steps) is the first without a force."""
    s, b = beam
    args = (b, train_from_vehicles([moving_mass(1e4)]), _BrokenTrack(10.0), Passage(27.0),
            section_responses(s.section("mid"), ("deflection",)))
    with pytest.raises(SolverDivergedError) as err:
        solve_coupled(*args, CoupledOptions(dt=1e-3, kernel=kernel))
    assert (err.value.step, err.value.what) == (371, "non-finite contact forces")
    assert err.value.time_s == pytest.approx(0.371, rel=1e-12)


@pytest.mark.parametrize("kernel", ["compiled", "numpy"])
def test_the_divergence_bound_names_the_first_step_whose_displacement_reaches_it(beam, kernel):
    """A force crossing the beam: the largest |DOF| of every step's state, from the numpy steps
    one by one, first reaches a bound set between two steps of the second block of steps; the
    run stops with that step (1-based) and its time."""
    from trainbridge.models.solvers.coupled import step_block

    s, b = beam
    args = (b, train_from_vehicles([moving_force(1e5)]), make_irregularity({"kind": "none"}, 0, L), Passage(27.0),
            section_responses(s.section("mid"), ("deflection",)))
    ref = CoupledSolver(*args, CoupledOptions(dt=1e-3, kernel="numpy"))
    h, train = ref.h, ref.train
    bstate, vstate = ref.op.initial_state(), ref.veh.initial_state()
    top = []
    for k in range(400):
        xs = ref.passage.positions(train, np.array([(k + 1) * h]))
        blk = step_block(ref.bridge, ref.op, ref.veh, ref.passage.speed, xs, ref.irregularity)
        bstate, vstate, _ = ref.step(bstate, vstate, blk, 0, k)
        top.append(np.abs(bstate[0]).max())
    top = np.array(top)
    first = next(k for k in range(300, 400) if top[k] > 1.001 * top[:k].max())  # a new largest value
    bound = 0.5 * (top[:first].max() + top[first])
    with pytest.raises(SolverDivergedError) as err:
        solve_coupled(*args, CoupledOptions(dt=1e-3, kernel=kernel, divergence_bound=bound))
    assert err.value.step == first + 1 and err.value.time_s == pytest.approx((first + 1) * h, rel=1e-12)
    assert err.value.what == f"bridge displacement beyond {bound} m or non-finite"


@pytest.mark.parametrize("integrator", ["newmark", "wilson"])
def test_every_row_holds_the_axles_where_they_are_at_its_time(beam, integrator):
    """Row k is the state at t = k h, with the axles at ``start + v t`` behind the leading one;
    Wilson's method, whose step is solved at t + theta h, reports the end of the step too, and
    its forces there are the quasi-static weight of a slow train."""
    s, b = beam
    train = train_from_vehicles([moving_mass(1e4, length=4.0)] * 2)
    h = solve_coupled(b, train, make_irregularity({"kind": "none"}, 0, L), Passage(2.0, start_x=-1.0),
                      section_responses(s.section("mid"), ("deflection",)),
                      CoupledOptions(dt=5e-3, integrator=integrator))
    np.testing.assert_allclose(h.t, np.arange(len(h.t)) * 5e-3, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(h.axle_x, -1.0 + 2.0 * h.t[:, None] - train.axle_offsets[None, :], rtol=0, atol=1e-12)
    np.testing.assert_allclose(h.contact, 1e4 * G, rtol=1e-2)  # the mass crossing the nodes of an undamped beam


def test_the_wall_time_of_a_run_is_the_time_it_took(beam):
    """The result's wall time is positive and no longer than the call that produced it."""
    import time

    t0 = time.perf_counter()
    h = solve_coupled(*_case(beam, train_from_vehicles([moving_mass(1e4)])), CoupledOptions(dt=2e-3))
    elapsed = time.perf_counter() - t0
    assert 0.0 < h.wall_time_s <= elapsed


def test_the_options_name_their_integrator_and_refuse_an_unknown_kernel():
    """Wilson's method gets the options' theta (its step is solved at t + theta h); an unknown
    kernel is refused with the choices, Wilson's method with unilateral contact with the reason."""
    from trainbridge.models.solvers.coupled import integrator_for

    wilson = integrator_for(CoupledOptions(integrator="wilson", wilson_theta=1.6))
    assert wilson.theta == 1.6 and wilson.tau == pytest.approx(1.6)
    assert integrator_for(CoupledOptions()).tau == 1.0
    with pytest.raises(ValueError) as err:
        CoupledOptions(kernel="gpu")
    assert str(err.value) == "kernel = 'gpu': expected one of compiled, numpy"
    with pytest.raises(ValueError) as err:
        CoupledOptions(contact="unilateral", integrator="wilson")
    assert str(err.value) == ("integrator = 'wilson': unilateral contact needs 'newmark' (a flying wheel is "
                              "integrated at the end of the step)")


@pytest.mark.skipif(not kernels.available(), reason="numba is not installed")
def test_a_train_longer_than_the_deck_steps_alike_with_numpy_and_compiled(beam):
    """Four masses 8.2 m apart span 24.6 m of the 25 m deck: with the first near the exit and the
    last near the entrance the window of deck DOFs under the train is the whole deck, and both
    steps still agree to rounding."""
    case = _case(beam, train_from_vehicles([moving_mass(2e4, length=8.2)] * 4))
    fast = solve_coupled(*case, CoupledOptions(dt=2e-3))
    ref = solve_coupled(*case, CoupledOptions(dt=2e-3, kernel="numpy"))
    on = (ref.axle_x >= 0.0) & (ref.axle_x <= L)
    assert on.all(axis=1).any()  # some steps have every axle on the deck
    np.testing.assert_allclose(fast.contact, ref.contact, rtol=0, atol=1e-8 * np.abs(ref.contact).max())
    assert np.all(np.abs(fast.responses - ref.responses) <= 1e-8 * np.abs(ref.responses).max(axis=0))
