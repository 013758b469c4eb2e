"""The master's logic against in-process subsystems (no FMUs): the models' own steppers behind
the Slave interface. The iterative fixed point must be the coupled solution."""
from __future__ import annotations

import ctypes

import numpy as np
import pytest

from trainbridge.models.bridge.linear import linearise
from trainbridge.models.bridge.operator import BridgeOperator
from trainbridge.models.bridge.responses import section_responses
from trainbridge.models.presets.beams import simple_beam
from trainbridge.models.solvers.coupled import CoupledOptions, Passage, ResponseRecorder, solve_coupled
from trainbridge.models.solvers.partitioned import BridgeStepper
from trainbridge.models.track.registry import make_irregularity
from trainbridge.models.vehicles.registry import moving_mass, sprung_mass
from trainbridge.models.vehicles.stepper import VehicleBlocks, VehicleStepper
from trainbridge.models.vehicles.trains import train_from_vehicles
from trainbridge.orchestrator.coupling import CouplingConfig
from trainbridge.orchestrator.master import Instance, Master, MasterOptions, System


class _Mock:
    """Slave interface over a dict of named real variables; subclasses implement ``_step``."""

    can_roll_back = True

    def __init__(self, name, names):
        self.name = name
        self.index = {n: i for i, n in enumerate(names)}
        self.values = np.zeros(len(names))
        self.saved = None

    def vr(self, names):
        return (ctypes.c_uint * len(names))(*[self.index[n] for n in names])

    def start(self, t0):
        self._init()

    def set_real(self, vr, values, step=None, t=None):
        self.values[list(vr)] = values

    def get_real(self, vr, out, step=None, t=None):
        out[:] = self.values[list(vr)]
        return out

    def save(self, step=None, t=None):
        self.saved = (self.values.copy(), self.state)

    def restore(self, step=None, t=None):
        if self.saved is not None:  # an explicit master never saves
            self.values, self.state = self.saved[0].copy(), self.saved[1]

    def close(self):
        pass


class MockBridge(_Mock):
    """The bridge of interface version 2: it carries the wheelsets (masses ``m_w``)."""

    def __init__(self, op, irr, rec, m_w):
        K = len(m_w)
        self.K, self.op, self.stepper, self.rec, self.m_w = K, op, BridgeStepper(op, irr), rec, m_w
        names = [f"{p}[{k}]" for p in ("x", "v", "F", "z", "zd", "zdd", "Fc") for k in range(1, K + 1)] + ["resp"]
        super().__init__("bridge", names)

    def _init(self):
        self.state = self.op.initial_state()
        self.values[: self.K] = -1e9

    def do_step(self, t, h, step):
        K = self.K
        x, v, F = self.values[:K], self.values[K : 2 * K], self.values[2 * K : 3 * K]
        self.state, kin, Fc = self.stepper.step_with_wheels(self.state, self.op.history(self.state), x, v[0], F,
                                                            self.m_w)
        self.values[3 * K : 7 * K] = np.concatenate([*kin, Fc])


class MockVehicle(_Mock):
    def __init__(self, vehicle, h, x0, speed):
        self.na, self.st, self.x0, self.speed = vehicle.n_axles, VehicleStepper(VehicleBlocks.of(vehicle), h), x0, speed
        names = [f"{p}[{i}]" for p in ("x", "v", "F", "z", "zd") for i in range(1, self.na + 1)]
        super().__init__("vehicle", names)
        self.offsets = vehicle.axle_offsets - vehicle.axle_offsets[0]
        self.time = 0.0

    def _init(self):
        self.state = (self.st.initial_state(), 0.0)
        na = self.na
        self.values[:na] = self.x0 - self.offsets
        self.values[na : 2 * na] = self.speed
        self.values[2 * na : 3 * na] = self.st.b.static_loads

    def do_step(self, t, h, step):
        na = self.na
        z, zd = (self.values[(3 + j) * na : (4 + j) * na] for j in range(2))
        vs, F = self.st.step(self.state[0], z, zd, np.zeros(na))  # the force on the wheelsets (no inertia)
        self.state = (vs, t + h)
        self.values[:na] = self.x0 + self.speed * (t + h) - self.offsets
        self.values[2 * na : 3 * na] = F


def run_both(vehicle, config, dt=1e-3, n_el=20, mass=2303.0):
    L = 25.0
    s = simple_beam(L, n_el, 2.87e9, 2.9, 1.0e3, mass)
    b = linearise(s, None)
    irr = make_irregularity({"kind": "sine", "amplitude": 0.002, "wavelength": 5.0}, 0, L)
    V = 97 / 3.6  # no step lands exactly on the deck end, where the two rounding paths may differ
    tr = train_from_vehicles([vehicle])
    resp = section_responses(s.section("mid"), ("deflection",))
    ref = solve_coupled(b, tr, irr, Passage(V), resp, CoupledOptions(dt=dt))
    op = BridgeOperator(b, dt)
    rec = ResponseRecorder(b, resp)

    def factory(inst, workdir):
        if inst.name == "bridge":
            return MockBridge(op, irr, rec, np.asarray(tr.m_w))
        return MockVehicle(vehicle, dt, 0.0, V)

    system = System(Instance("bridge", None), [Instance("car", None)], [vehicle.n_axles], [])
    out = Master(system, config, MasterOptions(dt=dt, t_end=ref.t[-1]), slave_factory=factory).run()
    return ref, out


def test_iterative_fixed_point_is_the_coupled_solution():
    cfg = CouplingConfig(scheme="gauss-seidel", acceleration="aitken", relative_tolerance=1e-12, max_iterations=100)
    ref, out = run_both(sprung_mass(5750.0, 500.0, 1595e3, 2000.0), cfg)
    scale = np.abs(ref.contact).max()
    assert np.abs(out.contact - ref.contact).max() / scale < 1e-6
    assert out.iterations[1:].mean() > 1


def test_heavy_moving_mass_needs_no_acceleration():
    """A moving mass much heavier than a light, finely meshed beam's nodal mass: with its mass on
    the bridge's side (interface version 2) no inertia crosses the interface, so plain fixed-point
    iteration converges at once; the accelerations give the same fixed point."""
    heavy = moving_mass(40000.0)
    for acc, opts in (("none", {}), ("aitken", {}), ("iqn-ils", {"reuse": 4})):
        cfg = CouplingConfig(scheme="gauss-seidel", acceleration=acc, acceleration_options=opts,
                             relative_tolerance=1e-10, max_iterations=100)
        ref, out = run_both(heavy, cfg, n_el=40, mass=500.0)
        assert np.abs(out.contact - ref.contact).max() / np.abs(ref.contact).max() < 1e-6
        assert out.iterations[1:].max() <= 2


def test_explicit_master_lags_but_stays_close():
    cfg = CouplingConfig(scheme="explicit", acceleration="none")
    ref, out = run_both(sprung_mass(5750.0, 0.0, 1595e3, 0.0), cfg)
    err = np.abs(out.contact - ref.contact).max() / np.abs(ref.contact).max()
    assert 1e-6 < err < 0.05
    assert np.all(out.iterations[1:] == 1)


@pytest.mark.parametrize("vehicle", [sprung_mass(5750.0, 1000.0, 1595e3, 2000.0), moving_mass(20000.0)],
                         ids=["sprung mass, 1 t wheel", "20 t moving mass"])
def test_explicit_master_is_stable_with_wheel_mass(vehicle):
    """Without iteration, vehicles with wheel mass stay stable and close to the coupled solution:
    the wheelsets' inertia is on the bridge's side, only suspension forces lag a step."""
    cfg = CouplingConfig(scheme="explicit", acceleration="none")
    ref, out = run_both(vehicle, cfg)
    err = np.abs(out.contact - ref.contact).max() / np.ptp(ref.contact)
    assert err < 0.05  # one step of lag in the suspension forces only
    assert np.all(out.iterations[1:] == 1)
