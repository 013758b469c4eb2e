"""Trains (vehicles/trains), vehicles known by their axles alone (vehicles/external), the vehicle
stepper (vehicles/stepper) and the beam and vehicle presets (presets/beams, presets/vehicle_specs),
against definitions worked out here: the axle layout of coupled vehicles, block-diagonal
matrices, the stepper's affine contact force against eq. (9), each refusal in full.
"""
from __future__ import annotations

import numpy as np
import pytest

from trainbridge.models.checks import ModelInputError
from trainbridge.models.presets.beams import continuous_beam, simple_beam
from trainbridge.models.presets.vehicle_specs import VehicleSpec, paper_train_specs, train_from_specs
from trainbridge.models.vehicles.base import wheel_force
from trainbridge.models.vehicles.external import external_vehicle, is_external, refuse_external
from trainbridge.models.vehicles.simple import moving_force, sprung_mass
from trainbridge.models.vehicles.stepper import VehicleStepper
from trainbridge.models.vehicles.trains import Train, TrainMatrices, train_from_vehicles, train_matrices


def message(fn, *args, **kwargs) -> str:
    with pytest.raises(ValueError) as err:
        fn(*args, **kwargs)
    return str(err.value)


def two_cars() -> tuple:
    """A sprung mass of 4 m (axle at 2 m) and an external two-axle vehicle of 10 m."""
    a = sprung_mass(1000.0, 100.0, 1e6, 2e3, length=4.0)
    b = external_vehicle("fmu car", [0.0, 6.0], [5e4, 5e4], [300.0, 200.0], length=10.0)
    return a, b


def test_coupled_vehicles_place_their_axles_behind_the_leading_one():
    a, b = two_cars()
    t = train_from_vehicles([a, b])
    np.testing.assert_array_equal(t.vehicle_offsets, [0.0, 4.0])
    assert t.n_vehicles == 2 and t.n_axles == 3 and t.n_upper == 1
    assert t.front_axle_offset == 2.0 and t.length == 14.0
    np.testing.assert_allclose(t.axle_offsets, [0.0, 2.0, 8.0])
    assert t.wheelbase == 8.0
    np.testing.assert_allclose(t.static_loads, [1100.0 * 9.81, 5e4, 5e4])
    assert t.total_weight == pytest.approx(1100.0 * 9.81 + 1e5)
    np.testing.assert_array_equal(t.m_w, [100.0, 300.0, 200.0])
    assert t.axle_vehicle.tolist() == [0, 1, 1]
    assert t.axle_slices == (slice(0, 1), slice(1, 3)) and t.upper_slices == (slice(0, 1), slice(1, 1))
    assert not t.vehicle_offsets.flags.writeable


def test_a_train_refuses_what_is_not_a_train_in_full():
    a, b = two_cars()
    assert message(Train, (), [0.0]) == "vehicles = (): expected at least one vehicle"
    assert message(train_from_vehicles, []) == "vehicles = (): expected at least one vehicle"
    assert message(Train, (a, "b"), [0.0, 1.0]) == "vehicles[1] = 'b': expected a Vehicle"
    assert message(Train, (a, b), ["x", 1]) == "vehicle_offsets = ['x', 1]: expected real numbers"
    assert message(Train, (a, b), [0.0]) == "vehicle_offsets: expected 2 entries (one per vehicle), got 1"
    for bad in ([1.0, 4.0], [0.0, -1.0], [0.0, np.nan]):
        text = message(Train, (a, b), bad)
        assert text.startswith("vehicle_offsets = array(") and text.endswith(
            "expected finite, non-decreasing offsets starting at 0 m")
    text = message(Train, (b, a), [0.0, 0.0])  # the sprung car's axle at 2 m, before b's at 6 m
    assert text.startswith("axles are not ordered front to back (distances behind the front array([0., 6., 2.])")
    assert text.endswith("order the vehicles and their axles from the front")
    Train((a, a), [0.0, 0.0])  # equal distances are in order


def test_the_train_matrices_are_the_vehicles_blocks_on_the_diagonal():
    a = sprung_mass(1000.0, 100.0, 1e6, 2e3)
    f = moving_force(5e4)
    c = sprung_mass(800.0, 50.0, 2e6, 1e3)
    t = train_from_vehicles([a, f, c])
    m = train_matrices(t)
    for name in ("M_uu", "C_uu", "K_uu", "C_ul", "K_ul", "C_lu", "K_lu", "C_ll", "K_ll"):
        blocks = [getattr(v, name) for v in (a, f, c)]
        rows = sum(b.shape[0] for b in blocks)
        cols = sum(b.shape[1] for b in blocks)
        want = np.zeros((rows, cols))
        r = k = 0
        for b in blocks:
            want[r:r + b.shape[0], k:k + b.shape[1]] = b
            r, k = r + b.shape[0], k + b.shape[1]
        np.testing.assert_array_equal(getattr(m, name), want, err_msg=name)
    np.testing.assert_array_equal(m.static_loads, t.static_loads)
    one = TrainMatrices.of(a)
    assert one.M_uu.dtype == float and one.M_uu.shape == (1, 1) and one.K_lu.shape == (1, 1)
    copy = TrainMatrices.of(m)
    assert copy.K_uu is not m.K_uu and np.array_equal(copy.K_uu, m.K_uu)


def test_an_external_vehicle_has_axles_and_loads_and_no_matrices():
    v = external_vehicle("ext", (0.0, 2.5, 9.0), (1e4, 2e4, 3e4))
    assert is_external(v) and not is_external(sprung_mass(1.0, 0.0, 1.0))
    assert v.n_axles == 3 and v.n_upper == 0 and v.length == 9.0
    np.testing.assert_array_equal(v.m_w, [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(v.static_loads, [1e4, 2e4, 3e4])
    assert v.static_loads.dtype == float and v.axle_offsets.dtype == float
    assert not v.K.any() and not v.C.any() and v.K.shape == (3, 3)
    assert external_vehicle("one", [0], [1e4], [7], length=3).length == 3.0
    assert external_vehicle("one", [0], [1e4]).length == 0.0
    a, _ = two_cars()
    with pytest.raises(ModelInputError) as err:
        refuse_external([a, v], "coupled solver")
    assert str(err.value) == ("vehicle 2 ('ext') is known by its axles alone (its dynamics are in its FMU): the "
                              "coupled solver needs every vehicle's matrices; run it on the FMUs (method 'iterative' "
                              "or 'explicit')")
    with pytest.raises(ModelInputError, match="vehicle 1 \\('ext'\\)"):
        train_matrices(train_from_vehicles([v]))
    refuse_external([a], "coupled solver")


@pytest.mark.parametrize("integrator", ["newmark", "wilson"])
def test_the_stepper_force_is_eq_9_at_the_new_state(integrator):
    """Step two sprung masses over wheels following a given motion; the returned force is the
    contact force of eq. (9) at the evaluation point, and the force is affine in the motion."""
    t = train_from_vehicles([sprung_mass(1000.0, 100.0, 1e6, 2e3), sprung_mass(700.0, 60.0, 3e5, 1e3)])
    blocks = train_matrices(t)
    h = 0.002
    st = VehicleStepper(blocks, h, integrator)
    assert (st.n_upper, st.n_axles) == (2, 2) and st.h == h
    state = st.initial_state()
    assert all(s.shape == (2,) and not s.any() for s in state)
    state[0][0] = 1.0
    assert state[1][0] == 0.0  # three arrays
    state = st.initial_state()
    rng = np.random.default_rng(2)
    for _ in range(5):
        z, zd, zdd = 1e-3 * rng.standard_normal((3, 2))
        new, F = st.step(state, z, zd, zdd)
        if integrator == "newmark":  # the evaluation point is the end of the step
            np.testing.assert_allclose(F, wheel_force(blocks, new[0], new[1], z, zd, zdd), rtol=1e-9)
            np.testing.assert_allclose(st.contact_force(new, z, zd, zdd), F, rtol=1e-12)
        F0, *_ = st.affine(state)
        np.testing.assert_allclose(F, F0 + st.A_z @ z + st.A_zd @ zd + blocks.m_w * zdd, rtol=1e-12)
        _, F2 = st.step(state, 2 * z, 2 * zd, 2 * zdd)
        np.testing.assert_allclose(F2 - F, F - F0, rtol=1e-9, atol=1e-9 * np.abs(F).max())
        state = new


def test_a_stepper_of_wheels_alone_is_the_wheels_inertia_and_the_static_load():
    t = train_from_vehicles([external_vehicle("e", [0.0, 3.0], [1e4, 2e4], [100.0, 50.0])])
    st = VehicleStepper(TrainMatrices.of(t.vehicles[0]), 0.01)
    assert st.Ku_inv.shape == (0, 0)
    _, F = st.step(st.initial_state(), np.zeros(2), np.zeros(2), np.array([1.0, -2.0]))
    np.testing.assert_allclose(F, [1e4 + 100.0, 2e4 - 100.0])


def test_beams_are_meshed_supported_and_sectioned_as_stated():
    s = continuous_beam((10.0, 15.0), (2, 3), 2e11, 1e-3, 1e-2, 100.0)
    np.testing.assert_allclose(s.coords[:, 0], [0.0, 5.0, 10.0, 15.0, 20.0, 25.0])
    assert not s.coords[:, 1].any() and s.n_elements == 5 and s.kind == ("beam",) * 5
    assert [(p.node, p.fixed) for p in s.supports] == [(0, (True, True, False)), (2, (False, True, False)),
                                                       (5, (False, True, False))]
    # span 1 (2 elements): the middle is node 1, the end of element 0; span 2 (3): the middle of element 3
    assert [(m.name, m.element, m.xi) for m in s.sections] == [("mid1", 0, 1.0), ("support1", 1, 1.0),
                                                              ("mid2", 3, 0.5)]
    np.testing.assert_array_equal(s.E, 2e11)
    np.testing.assert_array_equal(s.I, 1e-3)
    np.testing.assert_array_equal(s.A, 1e-2)
    np.testing.assert_array_equal(s.mass_per_length, 100.0)
    assert s.deck_elements.tolist() == [0, 1, 2, 3, 4] and not s.cable_no.any() and s.name == "continuous_beam"
    b = simple_beam(12.0, 4, 1.0, 2.0, 3.0, 4.0)
    assert b.name == "simple_beam" and [(m.name, m.element, m.xi) for m in b.sections] == [("mid", 1, 1.0)]
    assert continuous_beam([7.0], np.int64(3), 1.0, 1.0, 1.0, 1.0).n_elements == 3


@pytest.mark.parametrize("args, text", [
    (((), 2), "spans must list at least one span length"),
    (((10.0, -1.0), 2), "spans[1] must be a positive finite number, got -1.0"),
    (((10.0, "a"), 2), "spans[1] must be a positive finite number, got 'a'"),
    (((10.0, np.inf), 2), "spans[1] must be a positive finite number, got inf"),
    (((10.0, 5.0), (2,)), "elements has 1 entries, expected one per span (2)"),
    (((10.0,), 0), "elements per span must be a positive integer, got 0"),
    (((10.0,), (True,)), "elements per span must be a positive integer, got True"),
    (((10.0,), (2.0,)), "elements per span must be a positive integer, got 2.0"),
])
def test_a_beam_refuses_bad_spans_and_meshes_in_full(args, text):
    assert message(continuous_beam, *args, 1.0, 1.0, 1.0, 1.0) == text


def test_a_beam_refuses_bad_sections_by_name():
    for k, key in enumerate(("E", "I", "A", "mass_per_length")):
        values = [1.0, 1.0, 1.0, 1.0]
        values[k] = 0.0
        assert message(continuous_beam, (5.0,), 2, *values) == f"{key} must be a positive finite number, got 0.0"


def test_vehicle_specs_refuse_in_full_and_share_equal_vehicles():
    assert message(VehicleSpec, "bus").startswith("model = 'bus': expected one of [")
    assert message(VehicleSpec, "car_10dof", preset="tram") == (
        "preset = 'tram': expected one of ['carriage', 'locomotive'] or None")
    assert message(VehicleSpec, "sprung_mass", preset="carriage").startswith(
        "preset = 'carriage': a preset needs a car model, one of [")
    assert message(VehicleSpec, "car_10dof", preset="carriage", params={"m_c": 1.0}) == (
        "params = {'m_c': 1.0}: expected none with preset = 'carriage'")
    for bad in (-1, True, 1.5):
        assert message(paper_train_specs, n_carriages=bad) == f"n_carriages = {bad!r}: expected an integer >= 0"
    spec = VehicleSpec("sprung_mass", params={"mass": 1000.0, "wheel_mass": 0.0, "stiffness": 1e6}, g=9.0)
    assert spec.params == (("mass", 1000.0), ("wheel_mass", 0.0), ("stiffness", 1e6))
    assert spec.parameters == {"mass": 1000.0, "wheel_mass": 0.0, "stiffness": 1e6, "g": 9.0}
    table = VehicleSpec.from_table({"model": "sprung_mass", "mass": 1000.0, "wheel_mass": 0.0, "stiffness": 1e6}, g=9.0)
    assert table == spec
    pre = VehicleSpec.from_table({"model": "car_10dof", "preset": "carriage", "damping_case": 3}, g=9.5)
    assert (pre.preset, pre.damping_case, pre.g, pre.params) == ("carriage", 3, 9.5, ())
    train = train_from_specs([spec, spec])
    assert train.vehicles[0] is train.vehicles[1] and train.static_loads[0] == pytest.approx(9000.0)
    specs = paper_train_specs("car_10dof", 2, n_carriages=2, g=9.0)
    assert [s.preset for s in specs] == ["locomotive", "carriage", "carriage"]
    assert all(s.damping_case == 2 and s.g == 9.0 and s.model == "car_10dof" for s in specs)
    assert paper_train_specs(n_carriages=0) == (VehicleSpec("car_10dof", preset="locomotive"),)


def test_the_shared_argument_checks_name_the_argument_in_full():
    from trainbridge.models.checks import nonnegative, positive, real

    assert real("x", "2.5") == 2.5 and type(real("x", np.float32(1.5))) is float
    assert positive("x", 1e-300) == 1e-300 and nonnegative("x", 0) == 0.0
    for fn, value, text in ((real, "a", "x = 'a': expected a finite real number"),
                            (real, None, "x = None: expected a finite real number"),
                            (real, float("inf"), "x = inf: expected a finite real number"),
                            (positive, 0.0, "x = 0.0: expected a number > 0"),
                            (positive, float("nan"), "x = nan: expected a finite real number"),
                            (nonnegative, -1e-300, "x = -1e-300: expected a number >= 0")):
        with pytest.raises(ModelInputError) as err:
            fn("x", value)
        assert str(err.value) == text


def test_an_external_vehicle_without_axles_is_refused_by_name():
    """No axles: the vehicle is refused for having none (not an index error on its span)."""
    for offsets in ([], np.zeros(0)):
        with pytest.raises(ValueError, match="m_w = .*: expected at least one axle"):
            external_vehicle("empty", offsets, [])
    v = external_vehicle("nested", [[0.0], [4.0]], [1e4, 2e4], [[100.0], [50.0]])
    np.testing.assert_array_equal(v.axle_offsets, [0.0, 4.0])  # any layout of na numbers
    np.testing.assert_array_equal(v.m_w, [100.0, 50.0])
    assert v.length == 4.0 and v.upper_names == ()
