"""The vehicle models' interface: argument checks and their messages, DOF names, defaults,
read-only storage, and small closed-form checks of the simplified models.

Expected values are written by hand (messages as documented by the constructors, closed forms
of the sprung-mass models of section 5.3 of Au, Wang & Cheung 2001), not taken from the code.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import re
from fractions import Fraction

import numpy as np
import pytest

from trainbridge.models.presets.paper import locomotive
from trainbridge.models.vehicles import registry as vehicles
from trainbridge.models.vehicles import simple as simple_vehicles
from trainbridge.models.vehicles.registry import (
    CarParameters,
    Vehicle,
    car_10dof,
    contact_force,
    moving_force,
    moving_force_4axle,
    moving_mass,
    moving_mass_4axle,
    natural_frequencies,
    sprung_2axle,
    sprung_4axle,
    sprung_mass,
)

G = 9.81
CAR_DOFS = ("y_v", "th_v", "y_f1", "th_f1", "y_f2", "th_f2")
ARRAY_FIELDS = ("M_uu", "m_w", "C", "K", "axle_offsets", "static_loads")

# A car with round numbers (SI) so that hand values are exact enough to read.
CAR = {
    "m_v": 40000.0, "I_v": 2.0e6, "m_f": 3000.0, "I_f": 3000.0, "m_w": 1500.0,
    "k_1": 6.0e5, "c_1": 4.0e4, "k_2": 1.2e6, "c_2": 2.0e4,
    "l_1": 18.0, "l_2": 2.5, "l_3": 25.0,
}


def _unit(k: float = 1.0e6, m: float = 2000.0, mw: float = 500.0, **over) -> dict:
    """Fields of a one-unit sprung mass on one wheel (DOFs [y_s, z]) as plain lists."""
    base = dict(
        name="unit", model="test", M_uu=[[m]], m_w=[mw], C=[[0.0, 0.0], [0.0, 0.0]],
        K=[[k, -k], [-k, k]], axle_offsets=[1.0], static_loads=[(m + mw) * G], length=2.0,
    )
    base.update(over)
    return base


def _plain(msg: str) -> str:
    """A message with numpy scalar reprs (``np.int64(2)``) written as plain numbers (``2``)."""
    return re.sub(r"np\.\w+\(([^()]*)\)", r"\1", msg)


def _error(call, *args, **kwargs) -> str:
    with pytest.raises(ValueError) as info:
        call(*args, **kwargs)
    return _plain(str(info.value))


# ---------------------------------------------------------------------------------------------
# Vehicle: storage
# ---------------------------------------------------------------------------------------------


def test_every_array_of_a_vehicle_is_a_read_only_float_copy():
    inputs = {
        "M_uu": np.array([[2000.0]]), "m_w": np.array([500.0]),
        "C": np.array([[3.0e3, -3.0e3], [-3.0e3, 3.0e3]]), "K": np.array([[1.0e6, -1.0e6], [-1.0e6, 1.0e6]]),
        "axle_offsets": np.array([1.0]), "static_loads": np.array([24525.0]),
    }
    v = Vehicle(**_unit(**{k: a.copy() for k, a in inputs.items()}))
    # every field but the scalars and names is an array: the list above is complete
    assert {f.name for f in dataclasses.fields(Vehicle)} - set(ARRAY_FIELDS) == {
        "name", "model", "length", "upper_names"}
    for key in ARRAY_FIELDS:
        arr = getattr(v, key)
        assert isinstance(arr, np.ndarray) and arr.dtype == np.float64, key
        assert not arr.flags.writeable, key
        with pytest.raises(ValueError):
            arr[(0,) * arr.ndim] = 1.0
        np.testing.assert_array_equal(arr, inputs[key])
    # changing the caller's arrays afterwards does not reach the vehicle
    source = {k: a.copy() for k, a in inputs.items()}
    v = Vehicle(**_unit(**source))
    for key, arr in source.items():
        arr[...] = 7.0
        np.testing.assert_array_equal(getattr(v, key), inputs[key])


def test_lists_integers_and_scalars_are_normalised():
    v = Vehicle(**_unit(M_uu=[[2000]], m_w=[500], K=[[10, -10], [-10, 10]], C=[[0, 0], [0, 0]],
                        axle_offsets=1, static_loads=24525, length=2))
    for key in ARRAY_FIELDS:
        assert getattr(v, key).dtype == np.float64, key
    assert v.axle_offsets.shape == (1,) and v.static_loads.shape == (1,)
    assert type(v.length) is float and v.length == 2.0
    # one upper DOF: a scalar mass is the 1 x 1 mass matrix
    s = Vehicle(**_unit(M_uu=2000.0))
    assert s.M_uu.shape == (1, 1) and s.n_upper == 1
    # no upper DOFs: an empty list is the 0 x 0 mass matrix
    e = Vehicle(name="mass", model="test", M_uu=[], m_w=[10.0], C=[[0.0]], K=[[0.0]], axle_offsets=[0.0],
                static_loads=[98.1], length=0.0)
    assert e.M_uu.shape == (0, 0) and e.n_upper == 0 and e.upper_names == ()


def test_upper_dof_names_default_and_given():
    k = [[1.0, 0.0, -1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 1.0]]
    two = dict(M_uu=np.diag([1.0, 2.0]), C=np.zeros((3, 3)), K=k)
    assert Vehicle(**_unit(**two)).upper_names == ("q1", "q2")
    assert Vehicle(**_unit(**two, upper_names=["heave", "pitch"])).upper_names == ("heave", "pitch")
    msg = _error(Vehicle, **_unit(**two, upper_names=("heave",)))
    assert msg == "upper_names = ('heave',): expected 2 strings (one per upper DOF)"
    msg = _error(Vehicle, **_unit(**two, upper_names=("heave", 2)))
    assert msg == "upper_names = ('heave', 2): expected 2 strings (one per upper DOF)"


# ---------------------------------------------------------------------------------------------
# Vehicle: checks and their messages
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("over", "message"),
    [
        ({"name": ""}, "name = '': expected a non-empty string"),
        ({"name": 5}, "name = 5: expected a non-empty string"),
        ({"model": ""}, "model = '': expected a non-empty string"),
        ({"model": None}, "model = None: expected a non-empty string"),
        ({"m_w": []}, "m_w = []: expected at least one axle"),
        ({"M_uu": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]}, "M_uu: expected shape (2, 2), got shape (2, 3)"),
        ({"M_uu": [[math.nan]]}, "M_uu: expected finite entries, got array([[nan]])"),
        ({"m_w": [math.inf]}, "m_w: expected finite entries, got array([inf])"),
        ({"C": np.zeros((3, 3))}, "C: expected shape (2, 2), got shape (3, 3)"),
        ({"K": np.zeros((1, 1))}, "K: expected shape (2, 2), got shape (1, 1)"),
        ({"K": "stiff"}, "K: expected a real array of shape (2, 2), got 'stiff'"),
        ({"axle_offsets": [0.5, 1.5]}, "axle_offsets: expected shape (1,), got shape (2,)"),
        ({"static_loads": [1.0, 2.0]}, "static_loads: expected shape (1,), got shape (2,)"),
        ({"length": -1.0}, "length = -1.0: expected a number >= 0"),
        ({"M_uu": [[-2000.0]]}, "M_uu: expected non-negative diagonal masses, got array([-2000.])"),
        ({"m_w": [-500.0]}, "m_w = array([-500.]): expected wheel masses >= 0"),
        ({"axle_offsets": [-0.1]}, "axle_offsets = array([-0.1]): expected offsets in [0, length = 2.0] m"),
        ({"axle_offsets": [2.1]}, "axle_offsets = array([2.1]): expected offsets in [0, length = 2.0] m"),
    ],
)
def test_vehicle_messages_name_the_field_and_value(over, message):
    assert _error(Vehicle, **_unit(**over)) == message


def test_masses_and_offsets_at_their_bounds_are_accepted():
    # a massless upper DOF (a node between springs) and light masses are allowed
    k = [[2.0, -1.0, -1.0], [-1.0, 1.0, 0.0], [-1.0, 0.0, 1.0]]
    v = Vehicle(**_unit(M_uu=np.diag([0.0, 0.5]), C=np.zeros((3, 3)), K=k))
    np.testing.assert_array_equal(np.diag(v.M_uu), [0.0, 0.5])
    # an axle at the very rear end, also with round-off above the length
    assert Vehicle(**_unit(axle_offsets=[2.0])).axle_offsets[0] == 2.0
    assert Vehicle(**_unit(axle_offsets=[2.0 * (1 + 1e-13)])).n_axles == 1
    assert Vehicle(**_unit(axle_offsets=[0.0])).axle_offsets[0] == 0.0


@pytest.mark.parametrize("scale", [1.0e-3, 1.0, 1.0e7])
def test_symmetry_tolerance_is_relative_to_the_largest_entry(scale):
    def stiffness(rel: float) -> np.ndarray:
        k = scale * np.array([[1.0, -1.0], [-1.0, 1.0]])
        k[0, 1] *= 1.0 + rel
        return k

    # round-off of assembled products is accepted at any scale ...
    Vehicle(**_unit(K=stiffness(1e-13)))
    Vehicle(**_unit(C=stiffness(1e-13)))
    # ... a real asymmetry (1e-8 of the largest entry) is not
    for key in ("K", "C"):
        msg = _error(Vehicle, **_unit(**{key: stiffness(1e-8)}))
        assert msg.startswith(f"{key}: expected a symmetric matrix")


def test_symmetry_message_reports_the_worst_entry_and_its_transpose():
    k = np.array([[4.0, -1.0, -2.0], [-1.0, 4.0, -1.0], [-2.5, -1.0, 4.0]])
    msg = _error(Vehicle, **_unit(M_uu=np.eye(2), C=np.zeros((3, 3)), K=k))
    assert msg == ("K: expected a symmetric matrix, but entry (0, 2) = -2.0 differs from "
                   "its transpose entry -2.5")
    m = np.array([[1.0, 0.25], [0.0, 1.0]])
    msg = _error(Vehicle, **_unit(M_uu=m, C=np.zeros((3, 3)), K=np.zeros((3, 3))))
    assert msg == ("M_uu: expected a symmetric matrix, but entry (0, 1) = 0.25 differs from "
                   "its transpose entry 0.0")
    c = np.array([[1.0, -1.0], [-0.75, 1.0]])
    msg = _error(Vehicle, **_unit(C=c))
    assert msg == ("C: expected a symmetric matrix, but entry (0, 1) = -1.0 differs from "
                   "its transpose entry -0.75")


# ---------------------------------------------------------------------------------------------
# contact force and natural frequencies
# ---------------------------------------------------------------------------------------------


def test_contact_force_shapes_and_messages():
    car = car_10dof(**CAR)
    msg = _error(contact_force, car, np.zeros(5), np.zeros(5), np.zeros(4), np.zeros(4), np.zeros(4))
    assert msg == "q: expected last dimension 6, got shape (5,)"
    msg = _error(contact_force, car, np.zeros(6), np.zeros(6), np.zeros(3), np.zeros(3), np.zeros(3))
    assert msg == "z: expected last dimension 4, got shape (3,)"
    # a moving mass (no upper DOFs): F = m g + m zdd, one value per axle and per state
    mm = moving_mass(1000.0)
    f = contact_force(mm, [], [], [0.0], [0.0], [2.0])
    assert f.shape == (1,) and f[0] == pytest.approx(1000.0 * (G + 2.0), rel=1e-15)
    zdd = np.arange(6.0).reshape(2, 3, 1)
    f = contact_force(mm, np.zeros((2, 3, 0)), np.zeros((2, 3, 0)), np.zeros((2, 3, 1)), np.zeros((2, 3, 1)), zdd)
    assert f.shape == (2, 3, 1)
    np.testing.assert_allclose(f, 1000.0 * (G + zdd), rtol=1e-15)


def test_contact_force_takes_exact_fractions_as_floats():
    # F = (m + m_w) g + m_w zdd - c (qd - zd) - k (q - z) of a 2-DOF sprung mass
    m, mw, k, c = 5750.0, 800.0, 1.595e6, 1.0e3
    v = sprung_mass(m, mw, k, c)
    q, qd, z, zd, zdd = Fraction(1, 100), Fraction(1, 5), Fraction(1, 250), Fraction(1, 10), Fraction(3)
    f = contact_force(v, [q], [qd], [z], [zd], [zdd])
    assert isinstance(f, np.ndarray) and f.dtype == np.float64 and f.shape == (1,)
    assert f[0] == pytest.approx((m + mw) * G + mw * 3.0 - c * (0.2 - 0.1) - k * (0.01 - 0.004), rel=1e-12)


def test_natural_frequencies_without_upper_dofs_and_with_light_masses():
    nf = natural_frequencies(moving_mass(1000.0))
    assert isinstance(nf, np.ndarray) and nf.shape == (0,)
    assert natural_frequencies(moving_force(1.0e4)).shape == (0,)
    # a 0.5 kg sprung mass on 200 N/m: sqrt(k/m) = 20 rad/s on rigid track
    v = sprung_mass(0.5, 0.25, 200.0)
    np.testing.assert_allclose(natural_frequencies(v), [20.0 / (2 * math.pi)], rtol=1e-12)
    # free wheel: k (1/m + 1/m_w) = 1200 1/s^2
    np.testing.assert_allclose(natural_frequencies(v, on_rigid_track=False), [0.0, math.sqrt(1200.0) / (2 * math.pi)],
                               rtol=1e-10, atol=1e-6)


def test_natural_frequencies_need_positive_masses():
    # the classic sprung mass has a massless wheel: no free-wheel eigenproblem
    v = sprung_mass(5750.0, 0.0, 1.595e6)
    assert natural_frequencies(v)[0] == pytest.approx(math.sqrt(1.595e6 / 5750.0) / (2 * math.pi), rel=1e-12)
    msg = _error(natural_frequencies, v, on_rigid_track=False)
    assert msg == ("vehicle 'sprung_mass': mass matrix is not positive definite "
                   "(diagonal array([5750.,    0.])); natural frequencies need positive masses")
    neg = Vehicle(**_unit(M_uu=[[0.0]], name="node"))
    msg = _error(natural_frequencies, neg)
    assert msg.startswith("vehicle 'node': mass matrix is not positive definite (diagonal array([0.]))")


# ---------------------------------------------------------------------------------------------
# single-axle models
# ---------------------------------------------------------------------------------------------


def test_single_axle_defaults_names_and_dofs():
    s = sprung_mass(2000.0, 500.0, 1.0e6)
    assert (s.name, s.model, s.upper_names) == ("sprung_mass", "sprung_mass", ("y_s",))
    assert s.length == 0.0 and s.axle_offsets[0] == 0.0
    np.testing.assert_array_equal(s.C, np.zeros((2, 2)))  # undamped by default
    mm = moving_mass(1000.0)
    assert (mm.name, mm.model, mm.upper_names, mm.length) == ("moving_mass", "moving_mass", (), 0.0)
    assert mm.axle_offsets[0] == 0.0
    mf = moving_force(1.0e4)
    assert (mf.name, mf.model, mf.upper_names, mf.length) == ("moving_force", "moving_force", (), 0.0)
    assert sprung_mass(2000.0, 500.0, 1.0e6, name="probe").name == "probe"
    assert moving_mass(1000.0, name="m").name == "m" and moving_force(1.0, name="f").name == "f"


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: sprung_mass(0.0, 500.0, 1e6), "mass = 0.0: expected a number > 0"),
        (lambda: sprung_mass(2000.0, -1.0, 1e6), "wheel_mass = -1.0: expected a number >= 0"),
        (lambda: sprung_mass(2000.0, 500.0, 0.0), "stiffness = 0.0: expected a number > 0"),
        (lambda: sprung_mass(2000.0, 500.0, 1e6, -3.0), "damping = -3.0: expected a number >= 0"),
        (lambda: sprung_mass(2000.0, 500.0, 1e6, length=-2.0), "length = -2.0: expected a number >= 0"),
        (lambda: sprung_mass(2000.0, 500.0, 1e6, g=0.0), "g = 0.0: expected a number > 0"),
        (lambda: sprung_mass(2000.0, 500.0, 1e6, rayleigh_alpha=-0.1),
         "rayleigh_alpha = -0.1: expected a number >= 0"),
        (lambda: sprung_mass(2000.0, 500.0, 1e6, rayleigh_beta=-0.2), "rayleigh_beta = -0.2: expected a number >= 0"),
        (lambda: moving_mass(-5.0), "mass = -5.0: expected a number > 0"),
        (lambda: moving_mass(5.0, length=-1.0), "length = -1.0: expected a number >= 0"),
        (lambda: moving_mass(5.0, g=-9.81), "g = -9.81: expected a number > 0"),
        (lambda: moving_force("heavy"), "force = 'heavy': expected a finite real number"),
        (lambda: moving_force(5.0, length=-1.0), "length = -1.0: expected a number >= 0"),
        (lambda: moving_force(5.0, g=0.0), "g = 0.0: expected a number > 0"),
    ],
)
def test_single_axle_messages(call, message):
    assert _error(call) == message


def test_sprung_mass_rayleigh_damping():
    m, mw, k = 2000.0, 500.0, 1.0e6
    mass = np.diag([m, mw])
    stiff = k * np.array([[1.0, -1.0], [-1.0, 1.0]])
    both = sprung_mass(m, mw, k, 5.0e3, rayleigh_alpha=0.3, rayleigh_beta=0.002)  # damping ignored
    np.testing.assert_allclose(both.C, 0.3 * mass + 0.002 * stiff, rtol=1e-15)
    only_alpha = sprung_mass(m, mw, k, 5.0e3, rayleigh_alpha=0.3)
    np.testing.assert_allclose(only_alpha.C, 0.3 * mass, rtol=1e-15)
    only_beta = sprung_mass(m, mw, k, 5.0e3, rayleigh_beta=0.002)
    np.testing.assert_allclose(only_beta.C, 0.002 * stiff, rtol=1e-15)
    dashpot = sprung_mass(m, mw, k, 5.0e3)
    np.testing.assert_allclose(dashpot.C, 5.0e3 * np.array([[1.0, -1.0], [-1.0, 1.0]]), rtol=1e-15)


def test_sprung_units_without_damping():
    m_uu, k, c = simple_vehicles._sprung_units(
        np.array([100.0, 200.0]), np.array([10.0, 20.0]), np.array([3.0, 5.0]), None, None)
    np.testing.assert_array_equal(m_uu, np.diag([100.0, 200.0]))
    np.testing.assert_array_equal(
        k, [[3.0, 0.0, -3.0, 0.0], [0.0, 5.0, 0.0, -5.0], [-3.0, 0.0, 3.0, 0.0], [0.0, -5.0, 0.0, 5.0]])
    assert c.shape == (4, 4) and np.all(c == 0.0)


# ---------------------------------------------------------------------------------------------
# simplified car models (section 5.3)
# ---------------------------------------------------------------------------------------------


def test_sprung_models_names_and_frequencies():
    k_axle = 1.0 / (2.0 / CAR["k_1"] + 1.0 / CAR["k_2"])  # README: (2/k_1 + 1/k_2)^-1
    m_s = (CAR["m_v"] + 2 * CAR["m_f"]) / 4.0
    s4, s2 = sprung_4axle(CAR), sprung_2axle(CAR)
    assert s4.upper_names == ("y_s1", "y_s2", "y_s3", "y_s4") and s2.upper_names == ("y_s1", "y_s2")
    assert (s4.name, s4.model, s2.name, s2.model) == ("car", "sprung_4axle", "car", "sprung_2axle")
    np.testing.assert_allclose(np.diag(s4.K_uu), k_axle, rtol=1e-15)
    # each sprung mass on rigid track: sqrt(k/m), the same for the 2-axle model (2 k on 2 m)
    f0 = math.sqrt(k_axle / m_s) / (2 * math.pi)
    np.testing.assert_allclose(natural_frequencies(s4), [f0] * 4, rtol=1e-12)
    np.testing.assert_allclose(natural_frequencies(s2), [f0] * 2, rtol=1e-12)
    # static loads: R_w = m_v g/4 + m_f g/2 + m_w g per axle, twice that per 2-axle wheel
    r_w = CAR["m_v"] * G / 4 + CAR["m_f"] * G / 2 + CAR["m_w"] * G
    np.testing.assert_allclose(s4.static_loads, [r_w] * 4, rtol=1e-14)
    np.testing.assert_allclose(s2.static_loads, [2 * r_w] * 2, rtol=1e-14)
    assert sprung_4axle(CAR, name="coach").name == "coach"


def test_series_damping_with_a_missing_dashpot_is_undamped():
    # c_1 = 0: the secondary path has no dashpot, so no damping reaches the sprung mass
    for model in (sprung_4axle, sprung_2axle):
        v = model({**CAR, "c_1": 0.0})
        np.testing.assert_array_equal(v.C, np.zeros_like(v.C))
        assert np.all(np.diag(v.K_uu) > 0.0)


def test_moving_models_of_a_car_have_no_upper_dofs():
    r_w = CAR["m_v"] * G / 4 + CAR["m_f"] * G / 2 + CAR["m_w"] * G
    for model, key in ((moving_mass_4axle, "moving_mass_4axle"), (moving_force_4axle, "moving_force_4axle")):
        v = model(CAR)
        assert (v.n_upper, v.upper_names, v.model, v.name) == (0, (), key, "car")
        np.testing.assert_allclose(v.static_loads, [r_w] * 4, rtol=1e-14)
        assert natural_frequencies(v).shape == (0,)


# ---------------------------------------------------------------------------------------------
# the 10-DOF car and its parameters
# ---------------------------------------------------------------------------------------------


def test_car_dof_names_defaults_and_options():
    car = car_10dof(**CAR)
    assert car.upper_names == CAR_DOFS
    assert (car.name, car.model) == ("car", "car_10dof")
    assert car_10dof(**CAR, name="loco").name == "loco"
    assert vehicles.car_10dof_from(CAR, name="coach").name == "coach"
    heavy = car_10dof(**CAR, g=9.0)
    r_w = CAR["m_v"] * 9.0 / 4 + CAR["m_f"] * 9.0 / 2 + CAR["m_w"] * 9.0
    np.testing.assert_allclose(heavy.static_loads, [r_w] * 4, rtol=1e-14)


def test_car_logs_when_rayleigh_replaces_a_dashpot(caplog):
    logger = "trainbridge.models.vehicles.car10dof"
    with caplog.at_level(logging.INFO, logger=logger):
        car_10dof(**{**CAR, "c_1": 0.0}, rayleigh_beta=0.002, name="loco")
    assert [r.getMessage() for r in caplog.records if r.name == logger] == [
        "car 'loco': Rayleigh damping given, c_1 and c_2 ignored"]
    caplog.clear()
    with caplog.at_level(logging.INFO, logger=logger):
        car_10dof(**{**CAR, "c_1": 0.0, "c_2": 0.0}, rayleigh_beta=0.002)
    assert [r for r in caplog.records if r.name == logger] == []


@pytest.mark.parametrize(
    ("over", "message"),
    [
        ({"m_w": -1.0}, "m_w = -1.0: expected a number >= 0"),
        ({"c_1": -2.0}, "c_1 = -2.0: expected a number >= 0"),
        ({"c_2": -3.0}, "c_2 = -3.0: expected a number >= 0"),
        ({"name": ""}, "name = '': expected a non-empty string"),
        ({"name": 7}, "name = 7: expected a non-empty string"),
        ({"l_2": 19.0, "l_3": 40.0},
         "l_2 = 19.0: expected an axle base <= bogie-centre distance l_1 = 18.0 m "
         "(otherwise the bogies overlap and the axle order changes)"),
        ({"l_3": 20.0},
         "l_3 = 20.0: expected an overall length >= l_1 + l_2 = 20.5 m so that all axles lie under the body"),
    ],
)
def test_car_parameter_messages(over, message):
    assert _error(CarParameters, **{**CAR, **over}) == message


def test_car_geometry_at_its_bounds_is_accepted():
    # axle base equal to the bogie distance, body exactly as long as its axle span
    p = CarParameters(**{**CAR, "l_1": 10.0, "l_2": 10.0, "l_3": 20.0})
    np.testing.assert_allclose(p.axle_offsets, [0.0, 10.0, 10.0, 20.0])
    p = CarParameters(**{**CAR, "l_3": 20.5})
    np.testing.assert_allclose(p.axle_offsets, [0.0, 2.5, 18.0, 20.5])


def test_car_parameters_need_a_mapping():
    assert _error(CarParameters.from_mapping, [1, 2]) == "car_params = [1, 2]: expected a mapping of car parameters"
    assert CarParameters.from_mapping(locomotive()).name == "locomotive"


# ---------------------------------------------------------------------------------------------
# registry
# ---------------------------------------------------------------------------------------------


def test_registry_rejects_a_factory_that_returns_no_vehicle():
    msg = _error(vehicles.build_vehicle, lambda params: 42, {})
    assert re.fullmatch(r"model <function .*<lambda> at 0x[0-9a-f]+> returned int, expected a Vehicle", msg)
    msg = _error(vehicles.build_vehicle, "moving_mass", {"weight": 1.0})
    assert msg.startswith("params for model 'moving_mass': ")
