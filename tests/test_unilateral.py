"""Unilateral wheel-rail contact in the coupled solver, against an event-driven solution.

The reference is independent of the solver: a sprung mass on a wheel crossing a smooth rail dip
on rigid track, integrated with scipy's adaptive Runge-Kutta between events (the contact force
reaching zero: lift-off; the wheel meeting the rail while coming down: landing, a plastic impact
that gives the wheel the rail's velocity). The solver runs the same vehicle over a beam
stiff and heavy enough to be rigid at this scale (its deflection under the wheel is 5e-12 m, the
dip 10 mm; a landing's impulse moves it at 1e-6 m/s: a light deck would ring under it).
"""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from trainbridge.models.bridge.linear import linearise
from trainbridge.models.bridge.responses import section_responses
from trainbridge.models.presets.beams import simple_beam
from trainbridge.models.solvers import coupled_kernels as kernels
from trainbridge.models.solvers.coupled import (
    CoupledOptions,
    CoupledSolver,
    Passage,
    solve_coupled,
    step_block,
)
from trainbridge.models.vehicles.registry import car_10dof, moving_mass, sprung_mass
from trainbridge.models.vehicles.trains import train_from_vehicles

G = 9.81
M_S, M_W, K_S = 5000.0, 1000.0, 1.0e6  # kg, kg, N/m
SPEED, START_X = 30.0, -1.0  # m/s, m
DIP_START, DIP_LENGTH, DIP_DEPTH = 9.25, 1.5, 0.01  # m


class Dip:
    """``r = -a/4 (1 - cos k s)^2`` over ``0 <= s = x - x_s <= L`` (``k = 2 pi / L``): a dip with
    continuous curvature whose steepest downward curvature, ``1.125 a k^2 / 2``, asks a wheel at
    30 m/s for 89 m/s^2 downward, more than the 59 m/s^2 its weight and the sprung mass's give it."""

    x_start, x_end = 0.0, 20.0

    def __init__(self, start=DIP_START, length=DIP_LENGTH, depth=DIP_DEPTH):
        self.s0, self.L, self.a = start, length, depth

    def evaluate(self, x):
        x = np.asarray(x, dtype=float)
        k = 2 * np.pi / self.L
        u = k * (x - self.s0)
        on = (u >= 0) & (u <= 2 * np.pi)
        c, s = np.cos(u), np.sin(u)
        r = -self.a / 4 * (1 - c) ** 2
        r1 = -self.a / 2 * k * (1 - c) * s
        r2 = -self.a / 2 * k * k * (s * s + c - c * c)
        return tuple(np.where(on, v, 0.0) for v in (r, r1, r2))


def event_driven(c_s: float, t_end: float):
    """The quarter car on rigid track: ``(t, F, flights)`` with the contact force on a fine grid
    (0 in the air) and ``[(lift_off, landing, landing_speed), ...]`` (s, s, m/s; speed of the
    wheel relative to the rail just before it lands)."""
    dip = Dip()
    rail = lambda t: [float(v) for v in dip.evaluate(START_X + SPEED * t)]  # noqa: E731

    def force(t, y):  # contact force with the wheel on the rail; y = (y_s, v_s)
        r, r1, r2 = rail(t)
        return M_W * SPEED**2 * r2 + (M_S + M_W) * G + K_S * (r - y[0]) + c_s * (SPEED * r1 - y[1])

    def on_rail(t, y):
        r, r1, _ = rail(t)
        return [y[1], (K_S * (r - y[0]) + c_s * (SPEED * r1 - y[1])) / M_S]

    def flying(t, y):  # y = (y_s, v_s, y_w, v_w)
        spring = K_S * (y[2] - y[0]) + c_s * (y[3] - y[1])
        return [y[1], spring / M_S, y[3], (-spring - (M_S + M_W) * G) / M_W]

    lift = lambda t, y: force(t, y)  # noqa: E731
    lift.terminal, lift.direction = True, -1
    land = lambda t, y: y[2] - rail(t)[0]  # noqa: E731
    land.terminal, land.direction = True, -1
    t0, y, air = 0.0, np.zeros(2), False
    ts, Fs, flights = [], [], []
    opts = dict(rtol=1e-11, atol=1e-13, max_step=2e-4, dense_output=True)
    while t0 < t_end:
        sol = solve_ivp(flying if air else on_rail, (t0, t_end), y, events=land if air else lift, method="DOP853",
                        **opts)
        grid = np.arange(np.ceil(t0 / 1e-5), np.floor(sol.t[-1] / 1e-5) + 1) * 1e-5
        ts.append(grid)
        Fs.append(np.zeros_like(grid) if air else np.array([force(t, sol.sol(t)) for t in grid]))
        if sol.status != 1:
            break
        t0, ye = sol.t_events[0][0], sol.y_events[0][0]
        r, r1, _ = rail(t0)
        if air:  # plastic impact: the wheel takes the rail's velocity
            flights[-1] += (t0, ye[3] - SPEED * r1)
            y = ye[:2].copy()
        else:
            flights.append((t0,))
            y = np.array([ye[0], ye[1], r, SPEED * r1])
        air = not air
    return np.concatenate(ts), np.concatenate(Fs), flights


def _beam_case(vehicles, c_s=0.0):
    s = simple_beam(20.0, 20, 2.0e11, 1.0e7, 1.0, 1.0e8)
    train = train_from_vehicles(vehicles if vehicles else [sprung_mass(M_S, M_W, K_S, c_s)])
    return (linearise(s, None), train, Dip(), Passage(SPEED, start_x=START_X),
            section_responses(s.section("mid"), ("deflection", "moment")))


@pytest.mark.parametrize("c_s", [0.0, 2.0e4])
def test_a_flight_over_a_dip_matches_the_event_driven_solution(c_s):
    dt = 1e-4
    run = solve_coupled(*_beam_case(None, c_s), CoupledOptions(dt=dt, contact="unilateral"))
    t_ref, F_ref, flights_ref = event_driven(c_s, run.t[-1])
    assert len(flights_ref) >= 1 and all(len(f) == 3 for f in flights_ref)  # the dip makes it fly and land
    flights = run.contact_events.flights
    assert len(flights) == len(flights_ref)
    for got, (lift, land, speed) in zip(flights, flights_ref):
        # the solver knows a flight to a step: it starts in the step where the force turns tensile
        assert lift - dt <= got.lift_off_s <= lift + 2 * dt
        assert land - dt <= got.landing_s <= land + 2 * dt
        # rigid contact: the landing force is the impulse m_w |speed| within the step (beside the
        # weight); 2.7 % above the reference at this step, 1.7 % at half of it (first order)
        impulse = got.landing_force_n * dt - (M_S + M_W) * G * dt
        assert abs(impulse - M_W * abs(speed)) < 0.05 * M_W * abs(speed)
    # the contact force between the events, away from the landing steps, to 0.1 % of the weight
    F = run.contact[:, 0]
    near = np.zeros(len(run.t), dtype=bool)
    for _, land, _ in flights_ref:
        near |= np.abs(run.t - land) < 5 * dt
    ref = np.interp(run.t, t_ref, F_ref)
    keep = ~near & (run.t <= t_ref[-1])
    assert np.abs(F[keep] - ref[keep]).max() < 1e-3 * (M_S + M_W) * G
    assert np.all(F >= 0.0)  # never tensile
    assert run.separation.occurred and abs(run.separation.first_time_s - flights[0].lift_off_s) < 1e-12


def _numpy_passage(solver):
    """The numpy steps of a unilateral passage, keeping the vehicle's and the wheel's motion and the
    rail's elevation under the wheel (the irregularity: the beam is rigid)."""
    h, train = solver.h, solver.train
    bstate, vstate = solver.op.initial_state(), solver.veh.initial_state()
    wheels = solver._wheels_at_rest(solver.passage.positions(train, 0.0))[:2]
    out = []
    for k in range(solver.n_steps):
        xs = solver.passage.positions(train, np.array([k * h + h]))
        blk = step_block(solver.bridge, solver.op, solver.veh, solver.passage.speed, xs, solver.irregularity)
        bstate, vstate, F, wheels = solver.step_unilateral(bstate, vstate, wheels, blk, 0, k)
        out.append((vstate[0][0], vstate[1][0], wheels[1][0][0], wheels[1][1][0], bool(wheels[0][0]), F[0],
                    float(solver.irregularity.evaluate(xs[0])[0][0])))
    return np.array(out)


def test_the_energy_balances_over_a_flight():
    """Undamped: in the air nothing works on the quarter car but gravity and its spring, and the
    average-acceleration rule keeps a linear system's energy exactly; from the second step in the
    air (the first still carries the rail's acceleration) to the last before landing."""
    solver = CoupledSolver(*_beam_case(None), CoupledOptions(dt=2e-4, kernel="numpy", contact="unilateral"))
    q, qd, z, zd, air, F, rail = _numpy_passage(solver).T
    air = air.astype(bool)
    delta0 = M_S * G / K_S  # static compression of the spring
    E = 0.5 * M_S * qd**2 + 0.5 * M_W * zd**2 + 0.5 * K_S * (delta0 + z - q) ** 2 + G * (M_S * q + M_W * z)
    starts = np.flatnonzero(air[1:] & ~air[:-1]) + 1
    assert len(starts) >= 1
    for s in starts:
        e = s + int(np.argmin(air[s:]))  # first step back on the rail
        assert e - s > 20  # a real flight
        flight = E[s + 1 : e]
        assert np.ptp(flight) < 1e-9 * abs(flight[0])
        assert np.all(F[s:e] == 0.0)
        # above the rail in the air (the beam's deflection, 5e-12 m, apart)
        assert np.all(z[s + 1 : e] > rail[s + 1 : e] - 1e-10) and np.ptp(z[s:e] - rail[s:e]) > 1e-4
    assert air.sum() > 40


@pytest.mark.skipif(not kernels.available(), reason="numba is not installed")
def test_compiled_and_numpy_unilateral_steps_agree_on_a_mixed_train():
    loco = car_10dof(m_v=40e3, I_v=2e6, m_f=3e3, I_f=3e3, m_w=1.8e3, k_1=1.2e6, c_1=4e4, k_2=1.0e6, c_2=6e4,
                     l_1=6.0, l_2=1.25, l_3=8.0)
    case = _beam_case([sprung_mass(M_S, M_W, K_S, 2e3, length=3.0), loco, moving_mass(2e4, length=3.0)])
    fast = solve_coupled(*case, CoupledOptions(dt=2e-4, contact="unilateral"))
    ref = solve_coupled(*case, CoupledOptions(dt=2e-4, kernel="numpy", contact="unilateral"))
    assert fast.contact_events.occurred
    assert [(f.axle, f.lift_off_s, f.landing_s) for f in fast.contact_events.flights] == \
        [(f.axle, f.lift_off_s, f.landing_s) for f in ref.contact_events.flights]
    assert np.abs(fast.contact - ref.contact).max() < 1e-8 * np.abs(ref.contact).max()
    assert np.abs(fast.responses - ref.responses).max(axis=0).max() < 1e-8 * np.abs(ref.responses).max()
    assert {f.axle for f in fast.contact_events.flights} >= {1}  # the light quarter car flies


@pytest.mark.parametrize("kernel", ["compiled", "numpy"])
def test_unilateral_contact_without_lift_off_is_the_bilateral_run(kernel):
    case = _beam_case(None)
    smooth = (case[0], case[1], Dip(depth=0.001), Passage(SPEED, start_x=START_X), case[4])
    uni = solve_coupled(*smooth, CoupledOptions(dt=2e-4, kernel=kernel, contact="unilateral"))
    bi = solve_coupled(*smooth, CoupledOptions(dt=2e-4, kernel=kernel))
    assert not uni.contact_events.occurred and bi.contact_events is None
    assert np.abs(uni.contact - bi.contact).max() < 1e-10 * np.abs(bi.contact).max()
    assert np.abs(uni.responses - bi.responses).max() < 1e-10 * np.abs(bi.responses).max()


def _reference_script():
    import importlib.util
    import sys

    spec = importlib.util.spec_from_file_location("bilateral_reference", Path(__file__).parent / "data" / "bilateral_reference.py")
    ref = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("bilateral_reference", ref)
    spec.loader.exec_module(ref)
    return ref


def test_bilateral_runs_are_unchanged_to_the_last_digit():
    """Against the runs of the version before unilateral contact was added
    (tests/data/bilateral_reference.py): bit for bit on a machine whose fingerprint (CPU, OpenBLAS
    kernels, numpy, scipy, numba and llvmlite versions) is the recording's, to the script's
    stated tolerance elsewhere."""
    data = np.load(Path(__file__).parent / "data" / "bilateral_reference.npz")
    ref = _reference_script()
    here, recorded = ref.fingerprint(), ref.recorded_fingerprint(data)
    same = kernels.available() and here == recorded
    if not same:
        differ = {k: (recorded.get(k), here.get(k)) for k in here if recorded.get(k) != here.get(k)}
        warnings.warn(f"bilateral reference compared to rtol = {ref.RTOL:g}, not bit for bit: the fingerprint "
                      f"differs (recorded, here): {differ}", stacklevel=1)
    for key, value in ref.cases().items():
        if same:
            np.testing.assert_array_equal(value, data[key], err_msg=key)
        else:
            scale = np.abs(data[key]).max()
            np.testing.assert_allclose(value, data[key], rtol=ref.RTOL, atol=ref.RTOL * scale, err_msg=key)


def test_the_reference_fingerprint_names_what_the_bits_depend_on(monkeypatch):
    ref = _reference_script()
    fp = ref.fingerprint()
    assert set(fp) == {"cpu_model", "numba_cpu", "openblas_numpy", "openblas_scipy", "numpy", "scipy", "numba",
                       "llvmlite"}
    assert fp["numpy"] == np.__version__ and fp["openblas_numpy"]  # numpy's wheels bundle OpenBLAS
    data = np.load(Path(__file__).parent / "data" / "bilateral_reference.npz")
    assert set(ref.recorded_fingerprint(data)) == set(fp)


def test_contact_options_are_checked():
    with pytest.raises(ValueError, match="contact = 'sticky': expected one of 'bilateral', 'unilateral'"):
        CoupledOptions(contact="sticky")
    with pytest.raises(ValueError, match="unilateral contact needs 'newmark'"):
        CoupledOptions(contact="unilateral", integrator="wilson")


def test_flights_are_counted_across_blocks_and_left_open_at_the_end():
    from trainbridge.models.contact.laws import ContactEventRecorder

    air = np.zeros((12, 2), dtype=bool)
    air[1:4, 0] = True   # steps 2-4 in the air, back on the rail at step 5
    air[9:, 0] = True    # steps 10-12: still in the air at the end
    air[3:7, 1] = True   # steps 4-7, across the block boundary below
    F = np.arange(24.0).reshape(12, 2) * 1e3
    rec = ContactEventRecorder(2, 0.01)
    rec.add(air[:5], F[:5])
    rec.add(air[5:], F[5:])
    ev = rec.result()
    got = [(f.axle, f.lift_off_s, f.landing_s, f.landing_force_n) for f in ev.flights]
    assert got == [(1, 0.02, 0.05, F[4, 0]), (2, pytest.approx(0.04), pytest.approx(0.08), F[7, 1]),
                   (1, pytest.approx(0.10), None, None)]
    assert ev.steps_in_air == (6, 4) and ev.time_in_air_s(1) == pytest.approx(0.06)
    axles = ev.per_axle()
    assert axles[0]["flights"] == 2 and axles[0]["largest_landing_force_kN"] == F[4, 0] / 1e3


@pytest.mark.parametrize("kernel", ["compiled", "numpy"])
def test_a_massless_wheelset_leaving_the_rail_is_refused(kernel):
    """A stiff suspension over the dip pulls a light wheel off the rail; with no mass its flight is
    undefined, so the coupled solver refuses it, as the bridge FMU does
    (models.contact.partitioned.settle, tests/test_mutants_contact.py)."""
    from trainbridge.models.solvers.coupled import UndefinedMotionError

    k_stiff = 1.0e7  # N/m: the sprung mass lags the dip and its spring pulls more than the weight
    case = _beam_case([sprung_mass(M_S, 0.0, k_stiff, 0.0)])
    with pytest.raises(UndefinedMotionError, match=r"step \d+ \(t = .*\): axle 1 at x = .* m leaves the rail, but a "
                                                    r"massless wheelset cannot"):
        solve_coupled(*case, CoupledOptions(dt=1e-4, contact="unilateral", kernel=kernel))
    light = solve_coupled(*_beam_case([sprung_mass(M_S, 1.0, k_stiff, 0.0)]),
                          CoupledOptions(dt=1e-4, contact="unilateral", kernel=kernel))
    assert len(light.contact_events.flights) >= 1  # the same wheel with 1 kg: it flies, and that is defined
