"""Vehicle and train models against the physics of Au, Wang & Cheung (2001), Appendix A.

The expected matrices are written entry by entry from the equations of motion (A20)-(A29), not
from the code under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from trainbridge.models.presets.paper import carriage, locomotive, table3_rayleigh
from trainbridge.models.presets.vehicle_specs import (
    VehicleSpec,
    paper_train_specs,
    train_from_specs,
    vehicle_from_spec,
)
from trainbridge.models.solvers import kinematics
from trainbridge.models.vehicles import registry as vehicles
from trainbridge.models.vehicles import trains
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


@pytest.fixture()
def params() -> dict:
    """A random but physically sensible 10-DOF car parameter set (SI)."""
    rng = np.random.default_rng(20010101)
    l_2 = rng.uniform(2.0, 4.0)
    l_1 = rng.uniform(8.0, 18.0)
    return {
        "m_v": rng.uniform(2e4, 9e4), "I_v": rng.uniform(1e6, 3e6),
        "m_f": rng.uniform(2e3, 1e4), "I_f": rng.uniform(2e3, 2e5), "m_w": rng.uniform(1e3, 5e3),
        "k_1": rng.uniform(5e5, 5e7), "c_1": rng.uniform(1e4, 1e5),
        "k_2": rng.uniform(1e6, 1e7), "c_2": rng.uniform(1e4, 1e5),
        "l_1": l_1, "l_2": l_2, "l_3": l_1 + l_2 + rng.uniform(1.0, 8.0),
    }


def expected_matrices(p: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M, C, K of the 10-DOF car from equations (A20)-(A29).

    DOF order [y_v, th_v, y_f1, th_f1, y_f2, th_f2, y_1, y_2, y_3, y_4]. Each row is one
    equation; each entry the coefficient of that DOF. (A27) is printed with +k_2 l_2/2 th_f1 in
    the paper; its free-body derivation (A7 with A15: -f_2 = -k_2 (y_f1 + th_f1 l_2/2 - y_2))
    gives -k_2 l_2/2, consistent with its own damping term and with (A38).
    """
    m_v, I_v, m_f, I_f, m_w = p["m_v"], p["I_v"], p["m_f"], p["I_f"], p["m_w"]
    l1, l2 = p["l_1"], p["l_2"]
    M = np.diag([m_v, I_v, m_f, I_f, m_f, I_f, m_w, m_w, m_w, m_w])

    def pattern(a1: float, a2: float) -> np.ndarray:
        # a1 = k_1 or c_1 (secondary), a2 = k_2 or c_2 (primary)
        rows = {
            # (A20)  m_v y_v'' + 2 a1 y_v - a1 (y_f1 + y_f2) = 0
            0: {0: 2 * a1, 2: -a1, 4: -a1},
            # (A21)  I_v th_v'' + a1 l1^2/2 th_v + a1 l1/2 (y_f1 - y_f2) = 0
            1: {1: a1 * l1**2 / 2, 2: a1 * l1 / 2, 4: -a1 * l1 / 2},
            # (A22)
            2: {0: -a1, 1: a1 * l1 / 2, 2: a1 + 2 * a2, 6: -a2, 7: -a2},
            # (A23)
            3: {3: a2 * l2**2 / 2, 6: a2 * l2 / 2, 7: -a2 * l2 / 2},
            # (A24)
            4: {0: -a1, 1: -a1 * l1 / 2, 4: a1 + 2 * a2, 8: -a2, 9: -a2},
            # (A25)
            5: {5: a2 * l2**2 / 2, 8: a2 * l2 / 2, 9: -a2 * l2 / 2},
            # (A26)-(A29), wheel equations; (A27) with the corrected sign
            6: {2: -a2, 3: a2 * l2 / 2, 6: a2},
            7: {2: -a2, 3: -a2 * l2 / 2, 7: a2},
            8: {4: -a2, 5: a2 * l2 / 2, 8: a2},
            9: {4: -a2, 5: -a2 * l2 / 2, 9: a2},
        }
        out = np.zeros((10, 10))
        for i, row in rows.items():
            for j, v in row.items():
                out[i, j] = v
        return out

    return M, pattern(p["c_1"], p["c_2"]), pattern(p["k_1"], p["k_2"])


# ---------------------------------------------------------------------------------------------
# 10-DOF car
# ---------------------------------------------------------------------------------------------


def test_car_10dof_matrices_equal_appendix_a(params):
    car = car_10dof(**params)
    M, C, K = expected_matrices(params)
    assert car.n_upper == 6 and car.n_axles == 4
    np.testing.assert_allclose(car.mass_matrix(), M, rtol=1e-14, atol=0)
    np.testing.assert_allclose(car.K, K, rtol=1e-14, atol=1e-9)
    np.testing.assert_allclose(car.C, C, rtol=1e-14, atol=1e-9)
    np.testing.assert_array_equal(car.K, car.K.T)
    np.testing.assert_array_equal(car.C, car.C.T)
    # block accessors are the partition of eq. (8)
    np.testing.assert_allclose(car.K_ul, K[:6, 6:])
    np.testing.assert_allclose(car.K_lu, K[6:, :6])
    np.testing.assert_allclose(car.C_ll, np.diag([params["c_2"]] * 4))
    np.testing.assert_allclose(car.K_ll, np.diag([params["k_2"]] * 4))
    np.testing.assert_allclose(car.M_uu, M[:6, :6])
    np.testing.assert_allclose(car.m_w, [params["m_w"]] * 4)


def test_car_static_loads_eq2(params):
    car = car_10dof(**params)
    r_w = params["m_v"] * G / 4 + params["m_f"] * G / 2 + params["m_w"] * G
    np.testing.assert_allclose(car.static_loads, [r_w] * 4, rtol=1e-14)
    weight = (params["m_v"] + 2 * params["m_f"] + 4 * params["m_w"]) * G
    assert car.total_weight == pytest.approx(weight, rel=1e-14)


def test_car_natural_frequencies(params):
    car = car_10dof(**params)
    M, _, K = expected_matrices(params)
    # independent route: eigenvalues of M^-1 K by the general (non-symmetric) solver
    lam = np.sort(np.linalg.eigvals(np.linalg.solve(M[:6, :6], K[:6, :6])).real)
    np.testing.assert_allclose(natural_frequencies(car), np.sqrt(lam) / (2 * math.pi), rtol=1e-9)
    # free wheels: four zero-stiffness modes (car heave and pitch, and each bogie pitching
    # with its wheelsets about its centre, where the secondary spring acts at one point)
    free = natural_frequencies(car, on_rigid_track=False)
    assert free[:4] == pytest.approx([0.0] * 4, abs=1e-3)
    assert free[4] > 0.1


def test_car_rigid_body_motions_cost_no_spring_force(params):
    """Geometry: xi rearward from the centre, positive rotation raises the rear (A8-A13)."""
    car = car_10dof(**params)
    l1, l2, l3 = params["l_1"], params["l_2"], params["l_3"]
    xi = np.array([-l1 / 2 - l2 / 2, -l1 / 2 + l2 / 2, l1 / 2 - l2 / 2, l1 / 2 + l2 / 2])
    np.testing.assert_allclose(car.axle_offsets, l3 / 2 + xi)
    assert np.all(np.diff(car.axle_offsets) > 0)  # axle 1 leads
    heave = np.array([1.0, 0, 1.0, 0, 1.0, 0, 1.0, 1.0, 1.0, 1.0])
    theta = 1e-3
    pitch = np.array([0.0, theta, -l1 / 2 * theta, theta, l1 / 2 * theta, theta, *(xi * theta)])
    for motion in (heave, pitch):
        np.testing.assert_allclose(car.K @ motion, 0.0, atol=1e-6 * np.max(np.abs(car.K)))
        np.testing.assert_allclose(car.C @ motion, 0.0, atol=1e-6 * np.max(np.abs(car.C)))


def test_car_rayleigh_option(params):
    alpha, beta = 0.37, 0.0042
    car = car_10dof(**params, rayleigh_alpha=alpha, rayleigh_beta=beta)
    M, _, K = expected_matrices(params)
    np.testing.assert_allclose(car.C, alpha * M + beta * K, rtol=1e-13, atol=1e-9)
    only_beta = car_10dof(**params, rayleigh_beta=beta)
    np.testing.assert_allclose(only_beta.C, beta * K, rtol=1e-13, atol=1e-9)


def test_contact_force_eq9(params):
    car = car_10dof(**params)
    M, C, K = expected_matrices(params)
    rng = np.random.default_rng(7)
    q, qd = rng.normal(size=6) * 1e-3, rng.normal(size=6) * 1e-2
    z, zd, zdd = rng.normal(size=4) * 1e-3, rng.normal(size=4) * 1e-2, rng.normal(size=4)
    r_w = params["m_v"] * G / 4 + params["m_f"] * G / 2 + params["m_w"] * G
    # wheel rows of eq. (A26)-(A29): m_w y'' + (C qd_all + K q_all)[wheel rows] = f_c
    full_d, full_v = np.concatenate([q, z]), np.concatenate([qd, zd])
    f_c = params["m_w"] * zdd + (C @ full_v)[6:] + (K @ full_d)[6:]
    np.testing.assert_allclose(contact_force(car, q, qd, z, zd, zdd), r_w + f_c, rtol=1e-12)
    # at rest on rigid smooth track the contact force is the static load
    np.testing.assert_allclose(contact_force(car, np.zeros(6), np.zeros(6), np.zeros(4), np.zeros(4), np.zeros(4)), r_w)
    # batched evaluation over leading dimensions
    batch = contact_force(car, np.tile(q, (3, 1)), np.tile(qd, (3, 1)), np.tile(z, (3, 1)), np.tile(zd, (3, 1)), np.tile(zdd, (3, 1)))
    np.testing.assert_allclose(batch, np.tile(r_w + f_c, (3, 1)), rtol=1e-12)


def test_car_input_validation(params):
    with pytest.raises(ValueError, match="m_v"):
        car_10dof(**{**params, "m_v": -1.0})
    with pytest.raises(ValueError, match="l_3"):
        car_10dof(**{**params, "l_3": params["l_1"]})
    with pytest.raises(ValueError, match="k_2"):
        car_10dof(**{**params, "k_2": float("nan")})
    with pytest.raises(ValueError, match="rayleigh_beta"):
        car_10dof(**params, rayleigh_beta=-0.1)
    with pytest.raises(ValueError, match="unknown keys"):
        CarParameters.from_mapping({**params, "m_vv": 1.0})
    with pytest.raises(ValueError, match="missing keys"):
        CarParameters.from_mapping({k: v for k, v in params.items() if k != "k_1"})


def test_car_parameters_as_a_dict_are_every_symbol_of_table_2(params):
    """``as_dict`` inverts ``from_mapping``: every symbol, its value, nothing else."""
    import dataclasses

    cp = CarParameters.from_mapping(params)
    d = cp.as_dict()
    assert list(d) == [f.name for f in dataclasses.fields(CarParameters)]
    assert all(d[key] == value for key, value in params.items())
    assert CarParameters.from_mapping(d) == cp


def test_vehicle_validation():
    k = np.array([[1.0, -1.0], [-1.0, 1.0]])
    good = dict(name="x", model="m", M_uu=[[1.0]], m_w=[1.0], C=np.zeros((2, 2)), K=k,
                axle_offsets=[0.0], static_loads=[1.0], length=0.0)
    Vehicle(**good)
    with pytest.raises(ValueError, match="K: expected a symmetric"):
        Vehicle(**{**good, "K": np.array([[1.0, -1.0], [-0.5, 1.0]])})
    with pytest.raises(ValueError, match="C: expected shape"):
        Vehicle(**{**good, "C": np.zeros((3, 3))})
    with pytest.raises(ValueError, match="m_w"):
        Vehicle(**{**good, "m_w": [-1.0]})
    with pytest.raises(ValueError, match="static_loads"):
        Vehicle(**{**good, "static_loads": [np.inf]})
    with pytest.raises(ValueError, match="axle_offsets"):
        Vehicle(**{**good, "axle_offsets": [2.0], "length": 1.0})
    v = Vehicle(**good)
    with pytest.raises(ValueError):
        v.K[0, 0] = 5.0  # stored read-only


# ---------------------------------------------------------------------------------------------
# Presets
# ---------------------------------------------------------------------------------------------


def test_presets_table2_si_and_table3():
    loco, car = locomotive(), carriage()
    assert loco["m_v"] == pytest.approx(90958.0) and loco["I_v"] == pytest.approx(2.88e6)
    assert loco["k_1"] == pytest.approx(5.5e7) and loco["k_2"] == pytest.approx(1.071e7)
    assert loco["I_f"] == pytest.approx(226300.0) and loco["l_3"] == 23.1
    assert car["m_v"] == pytest.approx(34000.0) and car["I_f"] == pytest.approx(3470.0)
    assert car["k_1"] == pytest.approx(5.5e5) and car["k_2"] == pytest.approx(1e6)
    assert (loco["rayleigh_alpha"], loco["rayleigh_beta"]) == (0.0005, 0.0025)
    assert (car["rayleigh_alpha"], car["rayleigh_beta"]) == (0.0015, 0.0075)
    assert table3_rayleigh("locomotive", 2) == pytest.approx((0.00025, 0.00125))
    assert table3_rayleigh("carriage", 3) == (0.0, 0.0)
    with pytest.raises(ValueError, match="damping_case"):
        table3_rayleigh("carriage", 4)
    with pytest.raises(ValueError, match="kind"):
        table3_rayleigh("tender", 1)
    # Table 3 quotes 2.76 Hz as the locomotive's first frequency: body bounce on rigid track.
    assert natural_frequencies(car_10dof(**loco))[0] == pytest.approx(2.76, abs=0.02)


# ---------------------------------------------------------------------------------------------
# Single-axle and simplified models
# ---------------------------------------------------------------------------------------------


def test_sprung_mass_two_dof_closed_form():
    m, mw, k = 5750.0, 800.0, 1595e3
    v = sprung_mass(m, mw, k, 1e3)
    # wheel fixed: single oscillator; Yang & Yau's vehicle is 2.65 Hz
    assert natural_frequencies(v) == pytest.approx([math.sqrt(k / m) / (2 * math.pi)], rel=1e-12)
    assert natural_frequencies(v)[0] == pytest.approx(2.65, abs=0.01)
    # wheel free: two-mass oscillator, omega^2 = 0 and k (1/m + 1/m_w)
    free = natural_frequencies(v, on_rigid_track=False)
    assert free[0] == pytest.approx(0.0, abs=1e-6)
    assert free[1] == pytest.approx(math.sqrt(k * (1 / m + 1 / mw)) / (2 * math.pi), rel=1e-10)
    assert v.static_loads == pytest.approx([(m + mw) * G])
    # contact force: F = R + m_w zdd - c (qd - zd) - k (q - z)
    f = contact_force(v, [0.01], [0.2], [0.004], [0.1], [3.0])
    assert f == pytest.approx([(m + mw) * G + mw * 3.0 - 1e3 * (0.2 - 0.1) - k * (0.01 - 0.004)])


def test_moving_mass_and_force():
    mm = moving_mass(1234.0)
    assert (mm.n_upper, mm.n_axles) == (0, 1)
    assert contact_force(mm, [], [], [0.01], [0.2], [2.0]) == pytest.approx([1234.0 * G + 1234.0 * 2.0])
    mf = moving_force(5e4, length=10.0)
    assert mf.axle_offsets == pytest.approx([5.0])
    assert contact_force(mf, [], [], [0.01], [0.2], [2.0]) == pytest.approx([5e4])
    assert mf.m_w == pytest.approx([0.0])
    with pytest.raises(ValueError, match="mass"):
        moving_mass(0.0)
    with pytest.raises(ValueError, match="force"):
        moving_force("heavy")


@pytest.mark.parametrize("preset", [locomotive, carriage])
@pytest.mark.parametrize(
    "factory", [car_10dof, sprung_4axle, sprung_2axle, moving_mass_4axle, moving_force_4axle]
)
def test_simplified_models_keep_car_weight(preset, factory):
    p = preset()
    v = factory(**p) if factory is car_10dof else factory(p)
    weight = (p["m_v"] + 2 * p["m_f"] + 4 * p["m_w"]) * G
    assert v.total_weight == pytest.approx(weight, rel=1e-13)
    assert v.length == p["l_3"]
    expected_axles = 2 if factory is sprung_2axle else 4
    assert v.n_axles == expected_axles


def test_simplified_model_shapes_and_positions():
    p = locomotive()
    car = car_10dof(**p)
    s4, s2 = sprung_4axle(p), sprung_2axle(p)
    assert (s4.n_upper, s4.n_axles) == (4, 4)
    assert (s2.n_upper, s2.n_axles) == (2, 2)
    np.testing.assert_allclose(s4.axle_offsets, car.axle_offsets)
    np.testing.assert_allclose(s2.axle_offsets, p["l_3"] / 2 + np.array([-1, 1]) * p["l_1"] / 2)
    np.testing.assert_allclose(moving_mass_4axle(p).m_w, (p["m_v"] + 2 * p["m_f"] + 4 * p["m_w"]) / 4)
    np.testing.assert_allclose(s4.M_uu, np.eye(4) * (p["m_v"] + 2 * p["m_f"]) / 4)
    np.testing.assert_allclose(s2.m_w, [2 * p["m_w"]] * 2)


def test_sprung_models_have_the_cars_static_stiffness(params):
    """Same total vertical static stiffness as the 10-DOF car's body bounce (section 5.3)."""
    car = car_10dof(**params)
    w = (params["m_v"] + 2 * params["m_f"]) * G  # the car's sprung weight, put on the body
    # 10-DOF car on rigid track (z = 0): K_uu q = f with the whole sprung weight on y_v
    q = np.linalg.solve(car.K_uu, np.array([-w, 0, 0, 0, 0, 0]))
    body = q[0]
    # the same result by hand: secondary pair (2 k_1) in series with four primaries (4 k_2)
    assert body == pytest.approx(-w * (1 / (2 * params["k_1"]) + 1 / (4 * params["k_2"])), rel=1e-10)
    for model, n in ((sprung_4axle, 4), (sprung_2axle, 2)):
        v = model(params)
        gravity = -np.diag(v.M_uu) * G
        deflection = np.linalg.solve(v.K_uu, gravity)
        np.testing.assert_allclose(deflection, body, rtol=1e-10)
        assert np.sum(np.diag(v.K_uu)) * (1 / (2 * params["k_1"]) + 1 / (4 * params["k_2"])) == pytest.approx(1.0)
        assert v.n_upper == n


def test_simplified_damping():
    p = locomotive()
    alpha, beta = p["rayleigh_alpha"], p["rayleigh_beta"]
    s4 = sprung_4axle(p)
    np.testing.assert_allclose(s4.C, alpha * s4.mass_matrix() + beta * s4.K, rtol=1e-13)
    no_rayleigh = {k: v for k, v in p.items() if not k.startswith("rayleigh")}
    no_rayleigh.update(c_1=4e4, c_2=2e4)
    s4c = sprung_4axle(no_rayleigh)
    c_axle = 1.0 / (2 / 4e4 + 1 / 2e4)
    np.testing.assert_allclose(np.diag(s4c.C_uu), c_axle)
    np.testing.assert_allclose(np.diag(s4c.C_ul), -c_axle)
    np.testing.assert_allclose(np.diag(sprung_2axle(no_rayleigh).C_uu), 2 * c_axle)
    assert np.all(moving_mass_4axle(p).C == 0) and np.all(moving_force_4axle(p).K == 0)


def test_registry():
    p = carriage()
    for key in vehicles.CAR_MODELS:
        assert vehicles.build_vehicle(key, p).model == key
    v = vehicles.build_vehicle("sprung_mass", {"mass": 100.0, "wheel_mass": 10.0, "stiffness": 1e4})
    assert v.n_axles == 1
    assert vehicles.get_vehicle_model(sprung_4axle) is sprung_4axle
    with pytest.raises(ValueError, match="model"):
        vehicles.get_vehicle_model("bicycle")
    with pytest.raises(ValueError, match="params"):
        vehicles.build_vehicle("moving_mass", {"weight": 1.0})


# ---------------------------------------------------------------------------------------------
# Trains
# ---------------------------------------------------------------------------------------------


def test_paper_train_geometry():
    tr = train_from_specs(paper_train_specs())
    lo, ca = locomotive(), carriage()
    assert tr.n_vehicles == 8 and tr.n_axles == 32 and tr.n_upper == 48
    assert tr.length == pytest.approx(23.1 + 7 * 26.575)
    np.testing.assert_allclose(tr.vehicle_offsets, np.r_[0.0, 23.1 + 26.575 * np.arange(7)])
    off = tr.axle_offsets
    assert off[0] == 0.0
    # leading axle behind the train's front: overhang l3/2 - l1/2 - l2/2 of the locomotive
    assert tr.front_axle_offset == pytest.approx(lo["l_3"] / 2 - lo["l_1"] / 2 - lo["l_2"] / 2)
    d = np.diff(off)
    # within the locomotive: l2, l1 - l2, l2
    np.testing.assert_allclose(d[:3], [lo["l_2"], lo["l_1"] - lo["l_2"], lo["l_2"]])
    # locomotive rear axle to first carriage axle: both overhangs
    gap = (lo["l_3"] / 2 - lo["l_1"] / 2 - lo["l_2"] / 2) + (ca["l_3"] / 2 - ca["l_1"] / 2 - ca["l_2"] / 2)
    assert d[3] == pytest.approx(gap)
    # within each carriage and between carriages
    for i in range(7):
        j = 4 + 4 * i
        np.testing.assert_allclose(d[j : j + 3], [ca["l_2"], ca["l_1"] - ca["l_2"], ca["l_2"]])
        if i < 6:
            assert d[j + 3] == pytest.approx(ca["l_3"] - ca["l_1"] - ca["l_2"])
    np.testing.assert_array_equal(tr.axle_vehicle, np.repeat(np.arange(8), 4))
    assert tr.axle_slices[2] == slice(8, 12) and tr.upper_slices[2] == slice(12, 18)
    r_w = [lo["m_v"] * G / 4 + lo["m_f"] * G / 2 + lo["m_w"] * G, ca["m_v"] * G / 4 + ca["m_f"] * G / 2 + ca["m_w"] * G]
    np.testing.assert_allclose(tr.static_loads, np.repeat([r_w[0]] + [r_w[1]] * 7, 4))


def test_axle_positions_and_models():
    tr = train_from_specs(paper_train_specs("sprung_2axle", damping_case=2))
    assert tr.n_axles == 16 and tr.n_upper == 16
    x = kinematics.axle_positions(tr, [0.0, 2.0], speed=10.0)
    assert x.shape == (2, 16)
    assert x[0, 0] == 0.0 and x[1, 0] == pytest.approx(10.0 * 2)
    np.testing.assert_allclose(x[1] - x[1, 0], -tr.axle_offsets)
    assert kinematics.axle_positions(tr, 1.0, 5.0, x_front0=-3.0).shape == (16,)
    passage = kinematics.Passage(5.0, start_x=-3.0)
    np.testing.assert_array_equal(passage.positions(tr, 1.0), kinematics.axle_positions(tr, 1.0, 5.0, x_front0=-3.0))
    np.testing.assert_allclose(kinematics.axle_speeds(tr, [1.0, 2.0], 10.0), 10.0)
    with pytest.raises(ValueError, match="speed"):
        kinematics.axle_positions(tr, 0.0, -1.0)
    # damping case 2 halves the Table 3 constants
    loco = tr.vehicles[0]
    alpha, beta = 0.00025, 0.00125
    np.testing.assert_allclose(loco.C, alpha * loco.mass_matrix() + beta * loco.K, rtol=1e-12)
    solo = train_from_specs(paper_train_specs("moving_force_4axle", n_carriages=0))
    assert solo.n_axles == 4 and solo.n_upper == 0 and solo.length == pytest.approx(23.1)
    assert solo.total_weight == pytest.approx((90958 + 2 * 10175 + 4 * 4522) * G)
    for model in ("car_10dof", "sprung_4axle", "moving_mass_4axle", "moving_force_4axle"):
        assert vehicles.build_vehicle(model, carriage()).n_axles == 4
    with pytest.raises(ValueError, match="model"):
        vehicles.build_vehicle("tram", carriage())
    with pytest.raises(ValueError, match="damping_case"):
        train_from_specs(paper_train_specs(damping_case=0))


def test_vehicle_specs_build_through_the_registry():
    # a preset, explicit car data and a single-axle model give the registry's vehicles exactly
    loco = vehicle_from_spec(VehicleSpec("sprung_4axle", preset="locomotive", damping_case=2, g=9.8))
    ref = vehicles.build_vehicle("sprung_4axle", locomotive(2, g=9.8))
    np.testing.assert_array_equal(loco.C, ref.C)
    np.testing.assert_array_equal(loco.static_loads, ref.static_loads)
    data = {k: v for k, v in carriage().items() if k not in ("g", "name")}
    car = vehicle_from_spec(VehicleSpec.from_table({"model": "car_10dof", **data}))
    np.testing.assert_array_equal(car.K, vehicles.car_10dof(**data).K)
    spec = VehicleSpec.from_table({"model": "sprung_mass", "mass": 100.0, "wheel_mass": 10.0, "stiffness": 1e4}, g=9.0)
    assert vehicle_from_spec(spec).static_loads[0] == 110.0 * 9.0
    assert hash(spec) == hash(VehicleSpec.from_table({"model": "sprung_mass", "mass": 100.0, "wheel_mass": 10.0,
                                                      "stiffness": 1e4}, g=9.0))
    # equal specs share one vehicle; the solitary locomotive is the train without carriages
    tr = train_from_specs(paper_train_specs("moving_mass_4axle"))
    assert tr.vehicles[1] is tr.vehicles[7] and tr.vehicles[0] is not tr.vehicles[1]
    assert len(paper_train_specs(n_carriages=0)) == 1
    with pytest.raises(ValueError, match="model"):
        VehicleSpec("tram")
    with pytest.raises(ValueError, match="car model"):
        VehicleSpec("sprung_mass", preset="locomotive")
    with pytest.raises(ValueError, match="preset"):
        VehicleSpec("car_10dof", preset="tender")
    with pytest.raises(ValueError, match="n_carriages"):
        paper_train_specs(n_carriages=-1)
    with pytest.raises(ValueError, match="params"):
        vehicle_from_spec(VehicleSpec("moving_mass", params={"weight": 1.0}))


def test_train_contact_force_and_matrices():
    tr = train_from_specs(paper_train_specs())
    n_u, n_a = tr.n_upper, tr.n_axles
    mats = trains.train_matrices(tr)
    f = vehicles.wheel_force(mats, np.zeros(n_u), np.zeros(n_u), np.zeros(n_a), np.zeros(n_a), np.zeros(n_a))
    np.testing.assert_allclose(f, tr.static_loads)
    assert mats.K_uu.shape == (48, 48) and mats.K_ul.shape == (48, 32)
    np.testing.assert_allclose(mats.K_ul[6:12, 4:8], tr.vehicles[1].K_ul)
    assert np.all(mats.K_ul[:6, 4:] == 0.0)
    # a uniform rail lift moves every car rigidly: with q following it, forces stay static
    lift = 0.003
    q = np.concatenate([np.array([lift, 0, lift, 0, lift, 0]) for _ in tr.vehicles])
    f = vehicles.wheel_force(mats, q, np.zeros(n_u), np.full(n_a, lift), np.zeros(n_a), np.zeros(n_a))
    np.testing.assert_allclose(f, tr.static_loads, rtol=1e-12)


def test_train_validation():
    v = moving_force(1.0, length=2.0)
    with pytest.raises(ValueError, match="vehicle_offsets"):
        trains.Train(vehicles=(v, v), vehicle_offsets=np.array([0.0]))
    with pytest.raises(ValueError, match="vehicle_offsets"):
        trains.Train(vehicles=(v, v), vehicle_offsets=np.array([0.0, -1.0]))
    with pytest.raises(ValueError, match="vehicles"):
        trains.train_from_vehicles([])
    tr = trains.train_from_vehicles([v, v, v])
    np.testing.assert_allclose(tr.axle_offsets, [0.0, 2.0, 4.0])
    assert tr.front_axle_offset == 1.0 and tr.length == 6.0
