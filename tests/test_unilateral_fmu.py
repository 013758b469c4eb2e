"""Unilateral wheel-rail contact in the co-simulation: the bridge FMU lets wheels leave the rail.

The bridge's side of the step (``models.wheelsets``, ``BridgeStepper.step_unilateral``), the bridge
FMU's ``contact`` parameter and ``airborne`` outputs, and the iterating master over a rail dip that
throws a wheel off the rail: its flights against an event-driven solution of the same vehicle on
a rigid rail, its energy in flight, and the coupled solver's unilateral runs.
"""
from __future__ import annotations

import numpy as np
import pytest
import test_fmus as FM  # tests/test_fmus.py: the FMPy instance helpers
import test_master_fmu as MF  # tests/test_master_fmu.py: the iterative master's FMU folder
from scipy.integrate import solve_ivp

from trainbridge.fmus import build as B
from trainbridge.fmus import interface as I
from trainbridge.fmus.response_outputs import response_output
from trainbridge.models.bridge.linear import linearise
from trainbridge.models.bridge.operator import BridgeOperator
from trainbridge.models.contact.partitioned import resting_wheels
from trainbridge.models.presets.beams import simple_beam
from trainbridge.models.solvers.partitioned import BridgeStepper
from trainbridge.models.track.registry import make_irregularity
from trainbridge.orchestrator import master as M
from trainbridge.orchestrator import scenario as sc
from trainbridge.orchestrator.cosim import run_cosimulation
from trainbridge.orchestrator.coupling import CouplingConfig, CouplingEngine
from trainbridge.orchestrator.fmpy_slave import FmpyLoader
from trainbridge.orchestrator.fmu_system import scenario_system

open_fmu, fmu_dir = FM.open_fmu, MF.fmu_dir  # their fixtures, used here too

G = 9.81
#: The vehicle over the dip: a 10 t sprung mass on a 1 MN/m spring over a 1 t wheelset, at 30 m/s.
MS, MW, KS, SPEED = 10e3, 1e3, 1e6, 30.0
#: The cosine dip: 10 mm deep over 1 m, from x = 8 m of a stiff 20 m beam. It curves down at
#: 0.197 1/m, so the rail drops away at 178 m/s^2 at 30 m/s, more than the wheel can follow
#: (its load over its mass is 108 m/s^2): the wheel leaves the rail at the dip's edge.
DEPTH, LENGTH, X_DIP, SPAN = 0.01, 1.0, 8.0, 20.0
DT = 1e-3


def dip_profile(path) -> None:
    """The dip as a measured profile (x, r in m, every 5 mm; the ``file`` irregularity)."""
    x = np.linspace(0.0, SPAN, 4001)
    inside = (x >= X_DIP) & (x <= X_DIP + LENGTH)
    r = np.where(inside, -0.5 * DEPTH * (1.0 - np.cos(2 * np.pi * (x - X_DIP) / LENGTH)), 0.0)
    np.savetxt(path, np.c_[x, r], delimiter=",")


def dip_scenario(profile, contact: str = "unilateral", damping: float = 0.0) -> dict:
    raw = {"name": "dip",
           "bridge": {"preset": "simple_beam", "span": SPAN, "elements": 20, "E": 2e11, "I": 10.0, "A": 1.0,
                      "mass_per_length": 1000.0},
           "train": {"speed_kmh": SPEED * 3.6, "vehicles": [{"model": "sprung_mass", "mass": MS, "wheel_mass": MW,
                                                              "stiffness": KS, "damping": damping}]},
           "track": {"irregularity": {"kind": "file", "path": str(profile)}},
           "solver": {"dt": DT, "tolerance": 1e-10, "max_iterations": 50}, "output": {"plot": False}}
    s = sc.validate(raw)
    if contact == "unilateral":  # the resolved scenario holds the key only when it is not the default
        s["solver"]["contact"] = contact
    return s


@pytest.fixture(scope="module")
def profile(tmp_path_factory):
    path = tmp_path_factory.mktemp("dip") / "dip.csv"
    dip_profile(path)
    return path


@pytest.fixture(scope="module")
def unilateral_run(profile, fmu_dir):
    return run_cosimulation(dip_scenario(profile), "iterative", fmu_dir=fmu_dir)


# ---------------------------------------------------------------------------- the bridge's side
@pytest.fixture(scope="module")
def stepper():
    beam = linearise(simple_beam(SPAN, 20, 2e11, 10.0, 1.0, 1000.0), None)
    op = BridgeOperator(beam, DT)
    return op, BridgeStepper(op, make_irregularity({"kind": "sine", "amplitude": 0.002, "wavelength": 5.0}, 0, SPAN))


def _step_data(op, rng):
    state = tuple(rng.normal(size=(3, op.n)) * 1e-7)
    x, F, m_w = np.array([4.0, 6.5, 11.0]), rng.uniform(5e4, 9e4, 3), np.array([1e3, 0.0, 2e3])
    return state, op.history(state), x, F, m_w


def test_with_every_wheel_on_the_rail_the_step_is_the_bilateral_one(stepper):
    op, st = stepper
    state, hist, x, F, m_w = _step_data(op, np.random.default_rng(3))
    new, kin, Fc = st.step_with_wheels(state, hist, x, SPEED, F, m_w)
    wheels = resting_wheels(*(np.zeros(3),) * 3)
    new_u, kin_u, Fc_u, wheels_u = st.step_unilateral(state, hist, x, SPEED, F, m_w, wheels)
    np.testing.assert_allclose(Fc_u, Fc, rtol=1e-12)
    for a, b in zip((*kin_u, *new_u), (*kin, *new)):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-15)
    assert not wheels_u[0].any() and np.array_equal(wheels_u[1], kin_u[0])


def test_a_flying_wheel_loads_nothing_and_moves_on_its_own(stepper):
    """A wheel pulled up by its car (F < 0) flies: F_c = 0, m_w zdd = -F, Newmark on its own state,
    and its row of the map is d z / d F = -1 / (m_w ca) alone; the others feel no load from it."""
    op, st = stepper
    state, hist, x, F, m_w = _step_data(op, np.random.default_rng(4))
    F[0] = -2e4
    z0, zd0, zdd0 = np.array([1e-3, 0.0, 0.0]), np.array([0.05, 0.0, 0.0]), np.array([-3.0, 0.0, 0.0])
    _, kin, Fc, (air, z, zd, zdd) = st.step_unilateral(state, hist, x, SPEED, F, m_w, resting_wheels(z0, zd0, zdd0))
    assert air.tolist() == [True, False, False] and Fc[0] == 0.0
    assert zdd[0] == pytest.approx(-F[0] / MW, rel=1e-12)
    assert z[0] == pytest.approx(z0[0] + DT * zd0[0] + DT**2 / 4 * (zdd0[0] + zdd[0]), rel=1e-12)
    assert zd[0] == pytest.approx(zd0[0] + DT / 2 * (zdd0[0] + zdd[0]), rel=1e-12)
    rest = F.copy()
    rest[0] = 0.0  # what the others see: the same as a massless, unloaded wheel on the rail
    _, kin_b, Fc_b = st.step_with_wheels(state, hist, x, SPEED, rest, np.r_[0.0, m_w[1:]])
    np.testing.assert_allclose(Fc[1:], Fc_b[1:], rtol=1e-10)
    maps = st.contact_maps(hist, x, SPEED, m_w, resting_wheels(z0, zd0, zdd0))
    A = maps(air)[0]
    assert A[0, 0] == pytest.approx(-1.0 / (m_w[0] * op.ca), rel=1e-12) and not A[0, 1:].any()
    others = [q * 3 + i for q in range(4) for i in (1, 2)] + [9]  # the other wheels' rows and its F_c
    assert not A[others, 0].any()


def test_a_massless_wheel_cannot_fly(stepper):
    op, st = stepper
    state, hist, x, F, m_w = _step_data(op, np.random.default_rng(5))
    F[1] = -1e4  # slot 2 is massless
    with pytest.raises(ValueError, match=r"slot 2 at x = 6\.5 m.*unilateral contact needs the wheelset's mass in "
                                         r"the bridge FMU"):
        st.step_unilateral(state, hist, x, SPEED, F, m_w, resting_wheels(*(np.zeros(3),) * 3))


def test_newton_asks_a_piecewise_map_for_its_jacobian_at_every_update():
    """x~ = -0.5 x + 1 for x < 1 (a wheel in the air), -2 x + 2.5 above: the fixed point 2/3 is on the
    first piece, the prediction on the second. With the Jacobian of each iterate's piece Newton
    lands on it in three evaluations; the first piece's chord would not."""
    def second(y):
        return np.where(y < 1.0, -0.5 * y + 1.0, -2.0 * y + 2.5)

    engine = CouplingEngine(CouplingConfig(acceleration="newton", relative_tolerance=1e-12, max_iterations=10))
    last = {}

    def first(x):
        last["x"] = x.copy()
        return x

    engine.acceleration.jacobian_source = lambda: np.where(last["x"] < 1.0, -0.5, -2.0).reshape(1, 1)
    engine.acceleration.piecewise = True
    res = engine.step(first, second, np.array([3.0]), step_index=1, time=0.0)
    assert res.converged and res.iterations == 3
    assert res.x[0] == pytest.approx(2.0 / 3.0, rel=1e-12)


def test_the_new_variables_come_after_every_variable_of_interface_version_2():
    outs = [response_output("moment", "mid")]
    variables = I.bridge_variables(4, outs)
    new = [v.name for v in variables[-5:]]
    assert new == ["contact"] + [f"airborne[{k}]" for k in range(1, 5)]
    # the version before unilateral contact: 70 variables for 4 slots and one response, ending so
    names = [v.name for v in variables]
    assert len(names) == 70 + 5
    assert names[64:70] == ["dzd_dF[4,4]", "moment_mid", "reduction", "modes", "cutoff_hz", "static_correction"]
    assert "contact" not in I.bridge_parameter_values(0.005, [1e3], 2)  # bilateral: the default
    assert I.bridge_parameter_values(0.005, [1e3], 2, contact="unilateral")["contact"] == 1


# ------------------------------------------------------------------------- the dip, through FMUs
def event_driven_flights(rail, t_end: float) -> list[tuple[float, float]]:
    """Lift-off and landing times (s) of the sprung mass over a rigid rail ``rail(x) -> (r, r', r'')``.

    On the rail the wheel follows ``r(v t)`` and the contact force is ``(m_s + m_w) g + k (r - y) +
    m_w v^2 r''``; it lifts off when that reaches zero. In the air both masses are free under
    gravity and the spring; the wheel lands when it reaches the rail again (a plastic impact: it
    takes the rail's velocity). Displacements from the static equilibrium, upward.
    """
    def rail_at(t):
        r, r1, r2 = (float(a[0]) for a in rail(np.array([SPEED * t])))
        return r, SPEED * r1, SPEED**2 * r2

    def on_rail(t, s):
        return [s[1], KS * (rail_at(t)[0] - s[0]) / MS]

    def load(t, s):
        r, _, rdd = rail_at(t)
        return (MS + MW) * G + KS * (r - s[0]) + MW * rdd
    load.terminal, load.direction = True, -1

    def in_air(t, s):
        F = (MS + MW) * G + KS * (s[2] - s[0])  # the car on the wheelset
        return [s[1], (F - (MS + MW) * G) / MS, s[3], -F / MW]

    def gap(t, s):
        return s[2] - rail_at(t)[0]
    gap.terminal, gap.direction = True, -1

    opts = {"rtol": 1e-10, "atol": 1e-13, "max_step": 2e-4}
    t, s, flights = 0.0, [0.0, 0.0], []
    while True:
        sol = solve_ivp(on_rail, (t, t_end), s, events=load, **opts)
        if not sol.t_events[0].size:
            return flights
        t, (y, yd) = sol.t_events[0][0], sol.y_events[0][0]
        r, rd, _ = rail_at(t)
        start = solve_ivp(in_air, (t, t + 1e-6), [y, yd, r, rd], **opts)  # the gap opens from zero
        sol = solve_ivp(in_air, (t + 1e-6, t_end), start.y[:, -1], events=gap, **opts)
        if not sol.t_events[0].size:
            return flights + [(t, None)]
        flights.append((t, sol.t_events[0][0]))
        t, s = sol.t_events[0][0], sol.y_events[0][0][:2]


@pytest.mark.integration
def test_the_dip_throws_the_wheel_off_the_rail(profile, fmu_dir, unilateral_run):
    """Bilateral, the rail would pull the wheel down (a tensile contact force); unilateral, the wheel
    flies instead and the contact force never turns tensile."""
    bilateral = run_cosimulation(dip_scenario(profile, "bilateral"), "iterative", fmu_dir=fmu_dir)
    assert bilateral.contact.min() < -0.3 * MW * G * 10 and bilateral.contact_events is None
    uni = unilateral_run
    assert uni.contact.min() >= 0.0
    assert uni.contact_events.occurred and uni.contact_events.n_axles == 1
    assert uni.coupling.as_dict()["nonconverged_steps"] == 0


@pytest.mark.integration
def test_flights_match_an_event_driven_solution_on_a_rigid_rail(profile, unilateral_run):
    """Lift-off and landing within a step or two of the exact times (the co-simulation knows them
    at the ends of its steps; the beam is stiff enough to be a rigid rail here)."""
    rail = make_irregularity({"kind": "file", "path": str(profile)}, 0.0, SPAN).evaluate
    exact = event_driven_flights(rail, SPAN / SPEED)
    flights = unilateral_run.contact_events.flights
    assert len(exact) == len(flights) == 2
    for (lift, land), f in zip(exact, flights):
        assert lift - DT <= f.lift_off_s <= lift + 2 * DT
        assert land - DT <= f.landing_s <= land + 2 * DT
    assert exact[0][0] == pytest.approx(X_DIP / SPEED, abs=0.005 / SPEED)  # at the dip's edge (to a sample)


class _RecordingBridge:
    """A bridge slave that records, whenever the master saves its state (the start of each step),
    the accepted end of the step before: the wheel's ``z, zd``, the car's force ``F`` on it and
    ``airborne``."""

    def __init__(self, slave):
        self._slave, self.rows = slave, []
        self._vr = slave.vr(["z[1]", "zd[1]", "F[1]", "airborne[1]"])

    def __getattr__(self, name):
        return getattr(self._slave, name)

    def save(self, step=None, t=None):
        self.rows.append(self._slave.get_real(self._vr, np.zeros(4)).copy())
        self._slave.save(step, t)


@pytest.mark.integration
def test_energy_is_conserved_in_flight(profile, fmu_dir, monkeypatch):
    """Undamped, the vehicle in the air (sprung mass and wheelset) keeps its energy: the average-
    acceleration rule conserves it exactly, and the fixed point is the monolithic step."""
    bridges = []

    class Loader(FmpyLoader):
        def __call__(self, instance, workdir=None):
            slave = super().__call__(instance, workdir)
            if instance.name == "bridge":
                slave = _RecordingBridge(slave)
                bridges.append(slave)
            return slave

    monkeypatch.setattr(M, "FmpyLoader", Loader)
    run_cosimulation(dip_scenario(profile), "iterative", fmu_dir=fmu_dir)
    z, zd, F, air = np.array(bridges[0].rows).T
    y = z - (F - (MS + MW) * G) / KS  # the sprung mass, from the spring force
    yd = np.zeros_like(y)
    for k in range(1, len(y)):  # Newmark: y1 - y0 = h (yd0 + yd1) / 2
        yd[k] = 2.0 * (y[k] - y[k - 1]) / DT - yd[k - 1]
    s0 = MS * G / KS  # the spring's static compression
    E = 0.5 * MS * yd**2 + 0.5 * MW * zd**2 + 0.5 * KS * (s0 + z - y) ** 2 + G * (MS * y + MW * z)
    edges = np.flatnonzero(np.diff(np.r_[0.0, air, 0.0]))
    assert len(edges) == 4
    for a, b in zip(edges[::2], edges[1::2]):
        assert b - a >= 8
        assert np.ptp(E[a:b]) < 1e-6 * MW * G * DEPTH
    contact = E[edges[1] : edges[2]]  # on the rail between the flights the rail does work
    assert np.ptp(contact) > 1e-2 * MW * G * DEPTH


@pytest.mark.integration
def test_the_wheels_states_roll_back_with_the_bridge_fmu(profile, fmu_dir, open_fmu):
    """A wheel in flight is part of the FMU state: saved, restored and serialised states give the
    same steps bit for bit."""
    fmu = B.build_fmus(scenario_system(dip_scenario(profile)), fmu_dir, roles=False).bridge
    params = {"m_w[1]": MW, "contact": 1, "dt": FM.H}
    b = open_fmu(fmu, "bridge", params)
    inputs = {"x[1]": 5.0, "v[1]": SPEED, "F[1]": -2e4}  # pulled up by its car: in the air
    outs = ["z[1]", "zd[1]", "zdd[1]", "Fc[1]", "airborne[1]", "dz_dF[1,1]"]
    first, second, third, blob = FM._rollback(b, inputs, outs)
    assert first.tobytes() == second.tobytes() == third.tobytes()
    assert np.all(first[:, 4] == 1.0) and np.all(first[:, 3] == 0.0)
    np.testing.assert_allclose(first[:, 5], -FM.H**2 / (4 * MW), rtol=1e-12)
    fresh = open_fmu(fmu, "bridge2", params)
    fresh.fmu.setFMUstate(fresh.fmu.deSerializeFMUstate(blob))
    fresh.set(list(inputs), [val * (1 + 0.1 * np.sin(3)) for val in inputs.values()])
    fresh.step(3 * FM.H)
    assert fresh.get(outs).tobytes() == first[0].tobytes()


@pytest.mark.integration
def test_the_explicit_master_runs_unilateral_contact_too(profile, fmu_dir, unilateral_run):
    out = run_cosimulation(dip_scenario(profile), "explicit", fmu_dir=fmu_dir)
    assert out.contact.min() >= 0.0
    flights = out.contact_events.flights
    assert [f.lift_off_s for f in flights][:1] == [f.lift_off_s for f in unilateral_run.contact_events.flights][:1]


@pytest.mark.integration
def test_ssp_binds_the_contact_law_and_the_bridge_defaults_to_it(profile, tmp_path):
    """For other tools: the SSD binds ``contact = 1`` (Integer), and the bridge FMU built for the
    system starts with it, so a master that binds nothing runs unilateral contact too."""
    from fmpy import read_model_description

    from trainbridge.fmus import ssp as S

    ssp = B.build_system(scenario_system(dip_scenario(profile)), tmp_path)
    bound = {p.name: (p.type, p.value) for p in S.fmpy_parameter_set(ssp).parameters}
    assert bound["bridge.contact"] == ("Integer", "1")
    (fmu,) = tmp_path.glob(f"{I.BRIDGE_CLASS}_*.fmu")
    start = {v.name: v.start for v in read_model_description(str(fmu)).modelVariables}
    assert start["contact"] == "1"


# ---------------------------------------------------------------------- against the coupled solver
# Both take a landing wheel's impulse ``m_w (zd_rail - v) / h`` with ``v`` its free flight under the
# car's force of the step's own solution (all a partitioned bridge knows is that force).


def same_flights(a, b) -> bool:
    return [(f.axle, f.lift_off_s, f.landing_s) for f in a.flights] == [(f.axle, f.lift_off_s, f.landing_s)
                                                                          for f in b.flights]


def check_reproduces_coupled(s, it, tol=1e-6):
    from trainbridge.orchestrator.run import simulate

    ref = simulate(s, "coupled")
    assert ref.contact_events is not None and ref.contact_events.occurred
    assert same_flights(it.contact_events, ref.contact_events)
    scale = np.abs(ref.contact[0]).max()  # the static wheel load
    assert np.abs(it.contact - ref.contact).max() < tol * scale
    for j, key in enumerate(ref.response_keys):
        assert MF.rel_diff(it.responses[:, j], ref.responses[:, j]) < tol * 10, key
    assert it.coupling.as_dict()["nonconverged_steps"] == 0


@pytest.mark.integration
def test_iterative_master_reproduces_the_coupled_run_over_the_dip(profile, unilateral_run):
    check_reproduces_coupled(dip_scenario(profile), unilateral_run)


def paper_train_short(contact: str = "unilateral") -> dict:
    """The paper's train, undamped (case 3), at 115 km/h over the paper's sine on a 60 m beam: the
    locomotive's bounce (2.77 Hz) meets the sine's 2.78 Hz and its wheels leave the rail from
    0.86 s on, as on the paper bridge (where the bilateral study finds separation)."""
    raw = {"name": "paper_short",
           "bridge": {"preset": "simple_beam", "span": 60.0, "elements": 30, "E": 2e11, "I": 2.0, "A": 1.0,
                      "mass_per_length": 2e4},
           "train": {"speed_kmh": 115.0, "preset": "paper", "model": "car_10dof", "damping_case": 3},
           "track": {"irregularity": {"kind": "sine", "amplitude": 0.005, "wavelength": 11.5}},
           "solver": {"dt": 0.005, "tolerance": 1e-10}, "output": {"plot": False}}
    s = sc.validate(raw)
    if contact == "unilateral":
        s["solver"]["contact"] = contact
    return s


@pytest.mark.integration
def test_iterative_master_reproduces_the_coupled_run_of_the_paper_train(fmu_dir):
    s = paper_train_short()
    it = run_cosimulation(s, "iterative", fmu_dir=fmu_dir)
    assert it.contact.min() >= 0.0 and it.contact_events.flights[0].axle == 1
    assert it.coupling.as_dict()["iterations_max"] <= 4  # Newton with the Jacobian of the set each iteration
    check_reproduces_coupled(s, it)
