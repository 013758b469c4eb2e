"""The FMU layer: interface, builds, rollback, agreement with the models, coupling, FMI masters.

Tests that build FMUs are marked ``integration``; they share one module-scoped build (a simple
beam with the Yang & Yau sprung mass, every vehicle FMU type, and the paper's bridge).
"""
from __future__ import annotations

import json
import logging
import shutil
import subprocess
import sys
import textwrap
import zipfile
from contextlib import ExitStack
from dataclasses import replace
from ctypes import byref
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from fmu_sources import build_script_fmu, third_party_sprung_mass  # tests/fmu_sources.py

from trainbridge.fmus import build as B
from trainbridge.fmus import instances as IN
from trainbridge.fmus import interface as I
from trainbridge.fmus.response_outputs import response_output
from trainbridge.fmus import resources as RS
from trainbridge.fmus import ssp as S
from trainbridge.fmus import vendor
from trainbridge.models.bridge.operator import BridgeOperator
from trainbridge.models.bridge.responses import PointLoadCorrection, response_matrix
from trainbridge.models.presets.vehicle_specs import VehicleSpec, vehicle_from_spec
from trainbridge.models.solvers.coupled import CoupledOptions, solve_coupled
from trainbridge.models.solvers.partitioned import BridgeStepper
from trainbridge.models.presets.paper import carriage
from trainbridge.models.vehicles import registry as V
from trainbridge.models.vehicles.stepper import VehicleBlocks, VehicleStepper
from trainbridge.models.vehicles.trains import train_from_vehicles, train_matrices
from trainbridge.orchestrator import scenario as sc
from trainbridge.orchestrator.cosim import run_cosimulation
from trainbridge.orchestrator.factory import (
    make_bridge,
    make_passage,
    make_track,
    make_train,
    monitored_responses,
    train_specs,
)
from trainbridge.orchestrator.fmu_system import scenario_system
from trainbridge.orchestrator.spec import Entries, FmuSpec, Scenario

log = logging.getLogger(__name__)

H = 0.005  # s
SPEED = 100.0 / 3.6  # m/s
BEAM = {"preset": "simple_beam", "span": 25.0, "elements": 20, "E": 2.87e9, "I": 2.9, "A": 1.0e3,
        "mass_per_length": 2303.0}  # Yang & Yau (1997) / Biggs (1964)
SPRUNG = {"model": "sprung_mass", "mass": 5750.0, "stiffness": 1595e3}
SINE = {"kind": "sine", "amplitude": 0.0005, "wavelength": 6.25}
WHEEL = dict(SPRUNG, wheel_mass=1500.0)  # the same car on a heavy wheelset, kg


def beam_scenario(name: str = "beam", vehicles=(SPRUNG,), irregularity=SINE) -> Scenario:
    return Scenario.of(sc.validate({"name": name, "bridge": BEAM, "train": {"speed_kmh": 100.0, "vehicles": list(vehicles)},
                        "track": {"irregularity": irregularity}, "solver": {"dt": H}}))


def train_instances(scenario: Scenario, consist: bool = True) -> list[B.VehicleInstance]:
    """The vehicle instances of a scenario's train (as ``fmu_inputs`` gives them, no bridge)."""
    t, user = scenario.train, scenario.fmus
    return B.vehicle_instances(train_specs(scenario), make_train(scenario), speed=float(t.speed_kmh) / 3.6,
                               start_x=t.start_x, dt=scenario.solver.dt, external_models=set(user.vehicles.keys()),
                               pinned_names=set(user.parameters.keys()), consist=consist)


def coupled_reference(scenario: Scenario):
    bridge, _ = make_bridge(scenario)
    return solve_coupled(bridge, make_train(scenario), make_track(scenario, bridge), make_passage(scenario),
                         monitored_responses(scenario, bridge), CoupledOptions(dt=H))


# ------------------------------------------------------------------------------ FMPy helpers
def _capturing_callbacks(sink: list):
    from fmpy import calloc, free
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )
    from fmpy.logging import addLoggerProxy

    def logger(component, instance, status, category, message):
        sink.append((status, (category or b"").decode(), (message or b"").decode()))

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(cb))
    return cb


class Instance:
    """One FMU instance through FMPy, addressed by variable names."""

    def __init__(self, fmu: Path, name: str, parameters=None, messages: list | None = None):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(fmu))
        self.md = md
        self.unzipdir = extract(str(fmu))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.messages = [] if messages is None else messages
        self._callbacks = _capturing_callbacks(self.messages)
        self.fmu.instantiate(loggingOn=True, callbacks=self._callbacks)
        self.fmu.setupExperiment(startTime=0.0)
        for key, value in (parameters or {}).items():
            t = self.types[key]
            if t == "Real":
                self.fmu.setReal([self.vr[key]], [float(value)])
            elif t == "Integer":
                self.fmu.setInteger([self.vr[key]], [int(value)])
            else:
                self.fmu.setBoolean([self.vr[key]], [bool(value)])
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def names(self, base: str, idx) -> list[str]:
        return [f"{base}[{i}]" for i in idx]

    def get(self, names) -> np.ndarray:
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    def set(self, names, values) -> None:
        self.fmu.setReal([self.vr[n] for n in names], [float(v) for v in values])

    def step(self, t: float, h: float = H) -> None:
        self.fmu.doStep(t, h, noSetFMUStatePriorToCurrentPoint=False)

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.unzipdir, ignore_errors=True)


@pytest.fixture
def open_fmu():
    """Factory of :class:`Instance` objects freed at the end of the test."""
    with ExitStack() as stack:
        def make(*args, **kwargs) -> Instance:
            inst = Instance(*args, **kwargs)
            stack.callback(inst.close)
            return inst

        yield make


def gauss_seidel(bridge: Instance, vehicles: list[tuple[Instance, list[int]]], n_steps: int, h: float = H,
                 tol: float = 1e-12, max_iter: int = 60):
    """A hand-written iterative master: per step restore, bridge first, then the vehicles, until F agrees.

    ``vehicles`` pairs each vehicle instance with the bridge slots of its axles; the bridge
    instance carries the wheelsets' masses ``m_w[k]`` (interface version 2). The bridge gets the
    vehicles' wheelset forces ``F`` and returns ``z, zd`` to the vehicles and the contact forces
    ``Fc``. Returns the contact forces (n_steps + 1, n_axles; at rest those of the vehicles), the
    bridge responses (n_steps, n_resp) and iterations.
    """
    resp = [v.name for v in bridge.md.modelVariables if v.causality == "output" and "[" not in v.name]
    axes = [(v, list(range(1, len(slots) + 1)), slots) for v, slots in vehicles]
    allslots = [k for _, _, slots in axes for k in slots]

    def vehicle_out(q):
        return np.concatenate([v.get(v.names(q, ax)) for v, ax, _ in axes])

    Fc_hist, R_hist, iters = [vehicle_out("F")], [], []
    for k in range(n_steps):
        t = k * h
        saved_b = bridge.fmu.getFMUstate()
        saved_v = [v.fmu.getFMUstate() for v, _, _ in axes]
        x1 = vehicle_out("x") + vehicle_out("v") * h  # slot positions at t + h, from the outputs at t
        vel = vehicle_out("v")
        F = vehicle_out("F")
        for it in range(max_iter):
            bridge.fmu.setFMUstate(saved_b)
            bridge.set(bridge.names("x", allslots) + bridge.names("v", allslots) + bridge.names("F", allslots),
                       np.concatenate([x1, vel, F]))
            bridge.step(t, h)
            w = {q: bridge.get(bridge.names(q, allslots)) for q in ("z", "zd")}
            start = 0
            for (v, ax, slots), sv in zip(axes, saved_v):
                n = len(slots)
                v.fmu.setFMUstate(sv)
                v.set(v.names("z", ax) + v.names("zd", ax),
                      np.concatenate([w[q][start : start + n] for q in ("z", "zd")]))
                v.step(t, h)
                start += n
            F_new = vehicle_out("F")
            done = np.max(np.abs(F_new - F)) <= tol * np.max(np.abs(F_new))
            F = F_new
            if done:
                break
        else:
            raise AssertionError(f"Gauss-Seidel did not converge at step {k}")
        bridge.fmu.freeFMUstate(saved_b)
        for (v, _, _), sv in zip(axes, saved_v):
            v.fmu.freeFMUstate(sv)
        iters.append(it + 1)
        Fc_hist.append(bridge.get(bridge.names("Fc", allslots)))  # of the bridge step on the last F
        R_hist.append(bridge.get(resp))
    return np.array(Fc_hist), np.array(R_hist), np.array(iters)


# ------------------------------------------------------------------------------- unit tests
def test_vehicle_kinds_match_slave_scripts():
    modules = [k.module for k in I.VEHICLE_KINDS.values()] + [I.BRIDGE_MODULE]
    classes = [k.class_name for k in I.VEHICLE_KINDS.values()] + [I.BRIDGE_CLASS]
    assert len(set(modules)) == len(modules) and len(set(classes)) == len(classes)
    for module, cls in zip(modules, classes):
        text = (B.SLAVES / f"{module}.py").read_text()
        assert f"class {cls}(" in text and ("tb_vehiclebase" in text or "tb_slavebase" in text)
    assert set(I.VEHICLE_KINDS) == set(sc.VEHICLE_MODELS)
    assert set(I.VEHICLE_KINDS) == set(V.VEHICLE_MODELS)


@pytest.mark.parametrize("model", sorted(I.VEHICLE_KINDS))
@pytest.mark.parametrize("n_cars", [1, 3])
def test_vehicle_value_reference_layout(model, n_cars):
    variables = I.vehicle_variables(model, n_cars=n_cars)
    na = I.VEHICLE_KINDS[model].n_axles * n_cars
    for j, q in enumerate(("x", "v", "F", "z", "zd")):  # interface version 2: no zdd input
        assert I.block(variables, q) == list(range(j * na, (j + 1) * na))
    assert [v.causality for v in variables[: 5 * na]] == ["output"] * 3 * na + ["input"] * 2 * na
    assert (I.WHEEL_SIGNALS, I.RAIL_SIGNALS) == (("x", "v", "F"), ("z", "zd"))
    n_p = len(I.VEHICLE_KINDS[model].parameters)
    assert {v.causality for v in variables[5 * na : 5 * na + n_p]} == {"parameter"}
    assert [v.name for v in variables[5 * na : 5 * na + n_p]] == [v.name for v in I.VEHICLE_KINDS[model].parameters]
    # then the optional step Jacobian outputs, all axles of the FMU, row-major, and last the
    # declared interface version (so that no earlier value reference moved)
    assert variables[-1] == I.VERSION_VARIABLE and I.VERSION_VARIABLE.start == I.INTERFACE_VERSION == 2
    assert (I.VERSION_VARIABLE.type, I.VERSION_VARIABLE.causality) == ("Integer", "parameter")
    jac = variables[5 * na + n_p : -1]
    assert [v.name for v in jac] == [f"dF_d{u}[{i},{j}]" for u in ("z", "zd") for i in range(1, na + 1)
                                     for j in range(1, na + 1)]
    assert {v.causality for v in jac} == {"output"} and {v.unit for v in jac} == {"N/m", "N.s/m"}
    assert not any(v.name.startswith(("zdd", "Fc")) for v in variables)
    assert {"x0", "speed", "dt"} <= set(I.value_references(variables))
    assert all(v.unit in I.UNITS for v in variables if v.unit)


def test_vehicle_fmu_stems():
    assert I.vehicle_fmu_stem("car_10dof") == "TrainbridgeCar10dof"
    assert I.vehicle_fmu_stem("car_10dof", 7) == "TrainbridgeCar10dof_x7"
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="n_cars"):
            I.vehicle_variables("car_10dof", n_cars=bad)


def test_bridge_value_reference_layout():
    outs = [response_output("moment", "G"), response_output("tension", "cable22"),
            response_output("deflection", "mid span")]
    variables = I.bridge_variables(3, outs)
    assert [v.name for v in variables[-11:-8]] == ["moment_G", "tension_cable22", "deflection_mid_span"]
    assert [v.unit for v in variables[-11:-8]] == ["N.m", "N", "m"]
    for j, q in enumerate(("x", "v", "F", "z", "zd", "zdd", "Fc")):
        assert I.block(variables, q) == list(range(3 * j, 3 * j + 3))
    assert [v.causality for v in variables[:21]] == ["input"] * 9 + ["output"] * 12
    assert I.CONTACT_SIGNAL == "Fc" and [v.unit for v in variables[18:21]] == ["N"] * 3
    assert (variables[21].name, variables[21].causality, variables[21].unit) == ("dt", "parameter", "s")
    m_w = variables[22:25]  # then the wheelset masses, massless by default
    assert [(v.name, v.causality, v.unit, v.start) for v in m_w] == [
        (f"m_w[{k}]", "parameter", "kg", 0.0) for k in (1, 2, 3)]
    jac = variables[25:-11]  # the optional step Jacobian outputs, before the responses
    assert [v.name for v in jac] == [f"d{o}_dF[{i},{j}]" for o in ("z", "zd") for i in (1, 2, 3) for j in (1, 2, 3)]
    assert {v.causality for v in jac} == {"output"}
    reduction = variables[-8:-4]  # then the representation (no reference of version 2 moved): full FE by default
    assert [(v.name, v.type, v.causality, v.start) for v in reduction] == [
        ("reduction", "Integer", "parameter", 0), ("modes", "Integer", "parameter", 0),
        ("cutoff_hz", "Real", "parameter", 0.0), ("static_correction", "Boolean", "parameter", True)]
    contact = variables[-4:]  # last, the contact law (bilateral by default) and the flight flags
    assert [(v.name, v.type, v.causality, v.start) for v in contact] == [("contact", "Integer", "parameter", 0)] + [
        (f"airborne[{k}]", "Real", "output", 0.0) for k in (1, 2, 3)]
    assert len(variables) == 28 + 18 + 4 + 4
    assert all(v.start == I.OFF_DECK_X for v in variables[:3])
    with pytest.raises(ValueError, match="n_slots"):
        I.bridge_variables(0, outs)
    with pytest.raises(ValueError, match="unknown parameters"):
        I.vehicle_variables("moving_force", {"mass": 1.0})


def test_state_codec_is_bit_exact():
    base = RS
    state = {"buf": np.array([1.5, -0.0, np.nan, np.inf]), "state": {
        "t": 0.1 + 0.2, "u": (np.arange(3.0), np.eye(2)), "hist": None, "mode": "running", "k": 3, "lazy": True,
        "nested": [np.array([1, 2], dtype=np.int64), (np.float64(2.5),)]}}
    back = base.decode(base.encode(state))
    assert back["buf"].tobytes() == state["buf"].tobytes()
    s, b = state["state"], back["state"]
    assert b["t"] == s["t"] and b["hist"] is None and b["mode"] == "running" and b["k"] == 3 and b["lazy"] is True
    assert isinstance(b["u"], tuple) and all(np.array_equal(x, y) for x, y in zip(b["u"], s["u"]))
    assert b["nested"][0].dtype == np.int64 and b["nested"][1] == (2.5,)
    with pytest.raises(TypeError, match="cannot serialise"):
        base.encode({"f": object()})


_CUSTOM_CAR = {"m_v": 40e3, "I_v": 2.0e6, "m_f": 3.0e3, "I_f": 4.0e3, "m_w": 1.8e3, "k_1": 5.3e5, "c_1": 9.0e4,
               "k_2": 1.2e6, "c_2": 4.0e4, "l_1": 17.5, "l_2": 2.5, "l_3": 25.0}


@pytest.mark.parametrize("spec", [
    VehicleSpec("car_10dof", preset="locomotive", damping_case=2, g=9.8),
    VehicleSpec("sprung_2axle", preset="carriage", damping_case=3),
    VehicleSpec("car_10dof", params=_CUSTOM_CAR, g=9.81),
    VehicleSpec("sprung_4axle", params=dict(_CUSTOM_CAR, rayleigh_alpha=0.1, rayleigh_beta=0.002)),
    VehicleSpec("sprung_mass", params={"mass": 4e3, "wheel_mass": 500.0, "stiffness": 2e6, "damping": 3e4}, g=9.8),
    VehicleSpec("moving_mass", params={"mass": 8e3}),
    VehicleSpec("moving_force", params={"force": 9e4}),
], ids=lambda s: f"{s.model}-{s.preset or 'params'}")
def test_fmu_parameters_give_back_the_vehicle(spec):
    """Builder and slave share one mapping: spec -> FMU parameters -> spec -> the same vehicle."""
    p = IN.vehicle_parameters(spec)
    declared = {v.name: v.start for v in I.VEHICLE_KINDS[spec.model].parameters}
    assert set(p) <= set(declared)
    back = VehicleSpec(**I.spec_fields(spec.model, {**declared, **p}))  # what the slave reads
    assert back == spec
    a, b = vehicle_from_spec(spec), vehicle_from_spec(back)
    for field in ("M_uu", "m_w", "C", "K", "axle_offsets", "static_loads"):
        assert getattr(a, field).tobytes() == getattr(b, field).tobytes(), field
    with pytest.raises(ValueError, match="preset"):
        I.spec_fields("car_10dof", {**declared, "preset": 5})


def test_slave_sources_import_their_helpers_by_plain_names():
    for name, path in vendor.HELPERS.items():
        assert path.is_file(), name
    renamed = vendor._rename_helpers("from tb_slavebase import X\nimport tb_store\n# tb_vehicle_sprung_mass",
                                     vendor.vendored_names("m", "abc")["helpers"])
    assert renamed == "from _tb_slavebase_abc import X\nimport _tb_store_abc\n# tb_vehicle_sprung_mass"


def test_ssd_validates_against_the_ssp_schema(tmp_path):
    from fmpy.ssp.ssd import read_ssd

    dummy = tmp_path / "a.fmu"
    dummy.write_bytes(b"not an fmu")
    params = (S.Parameter("p", "Real", 0.1), S.Parameter("n", "Integer", 2), S.Parameter("b", "Boolean", True))
    comps = (S.Component("a", "resources/a.fmu", (S.Connector("y", "output"),), params),
             S.Component("b", "resources/a.fmu", (S.Connector("u", "input"),)))
    system = S.System("demo", comps, (S.Connection("a", "y", "b", "u"),), stop_time=1.0, step_size=0.01,
                      files={"resources/a.fmu": dummy})
    path = S.write_ssp(system, tmp_path / "demo.ssp")
    ssd = read_ssd(str(path), validate=True)
    assert [c.name for c in ssd.system.elements] == ["a", "b"]
    ps = S.fmpy_parameter_set(path)
    assert [(p.name, p.value) for p in ps.parameters] == [("a.p", "0.1"), ("a.n", "2"), ("a.b", 1.0)]
    bad = S.System("demo", comps, (S.Connection("b", "u", "a", "y"),), files=system.files)
    with pytest.raises(ValueError, match="declared output feeding a declared input"):
        S.write_ssp(bad, tmp_path / "bad.ssp")


def test_vehicle_instances_of_the_paper_train():
    scenario = sc.load("paper")
    train = make_train(scenario)
    for consist in (False, True):
        inst = train_instances(scenario, consist=consist)
        assert [k for i in inst for k in i.slots] == list(range(1, train.n_axles + 1))
        assert {i.parameters["damping_case"] for i in inst} == {scenario.train.damping_case}
        first = [i.slots[0] - 1 for i in inst]
        assert np.allclose([i.parameters["x0"] for i in inst], -train.axle_offsets[first])
        assert all(i.model == "car_10dof" for i in inst) and len({i.name for i in inst}) == len(inst)
    single = train_instances(scenario, consist=False)
    assert [i.parameters["preset"] for i in single] == [1] + [2] * 7 and {i.n_cars for i in single} == {1}
    loco, cars = train_instances(scenario)  # default: the seven carriages are one consist
    assert (loco.name, loco.n_cars, loco.parameters["preset"], loco.fmu_key) == ("vehicle01", 1, 1, "car_10dof")
    assert (cars.name, cars.n_cars, cars.parameters["preset"], cars.fmu_key) == ("vehicle02_08", 7, 2, "car_10dof_x7")
    assert cars.slots == tuple(range(5, 33))
    assert {k: v for k, v in cars.parameters.items() if k != "x0"} == {
        k: v for k, v in single[1].parameters.items() if k != "x0"}


def test_consists_group_only_identical_coupled_cars():
    car = {"model": "car_10dof", "preset": "carriage"}
    custom = {"model": "car_10dof", "m_v": 40e3, "I_v": 2.0e6, "m_f": 3.0e3, "I_f": 4.0e3, "m_w": 1.8e3,
              "k_1": 5.3e5, "c_1": 9.0e4, "k_2": 1.2e6, "c_2": 4.0e4, "l_1": 17.5, "l_2": 2.5, "l_3": 25.0}
    sprung = dict(SPRUNG, length=10.0)
    vehicles = [car, car, dict(car, damping_case=3), car, custom, custom, SPRUNG, SPRUNG, sprung, sprung,
                dict(car, model="sprung_4axle"), dict(car, model="sprung_4axle")]
    scenario = beam_scenario("mixed", vehicles)
    inst = train_instances(scenario)
    assert [(i.name, i.model, i.n_cars) for i in inst] == [
        ("vehicle01_02", "car_10dof", 2), ("vehicle03", "car_10dof", 1), ("vehicle04", "car_10dof", 1),
        ("vehicle05_06", "car_10dof", 2), ("vehicle07", "sprung_mass", 1), ("vehicle08", "sprung_mass", 1),
        ("vehicle09", "sprung_mass", 1), ("vehicle10", "sprung_mass", 1), ("vehicle11_12", "sprung_4axle", 2)]
    train = make_train(scenario)
    assert [k for i in inst for k in i.slots] == list(range(1, train.n_axles + 1))
    x0 = {i.name: i.parameters["x0"] for i in train_instances(scenario, consist=False)}
    assert [i.parameters["x0"] for i in inst] == [x0[i.name.split("_")[0]] for i in inst]  # the first car's
    pinned = replace(scenario, fmus=FmuSpec(parameters=Entries.of({"vehicle12": {"g": 9.8}})))  # addressed by name
    assert [i.name for i in train_instances(pinned)][-2:] == ["vehicle11", "vehicle12"]
    user = replace(scenario, fmus=FmuSpec(vehicles=Entries.of({"car_10dof": "their.fmu"})))  # one vehicle an FMU
    assert {i.n_cars for i in train_instances(user) if i.model == "car_10dof"} == {1}


# ------------------------------------------------------------------------------ built FMUs
@pytest.fixture(scope="module")
def built(fmu_cache):
    out = fmu_cache  # the FMU builds shared by the test run (tests/conftest.py)
    scenario = beam_scenario()
    system = scenario_system(scenario)
    ssp = B.build_system(system, out, jacobians=True)  # the FMUs of the master's tests (build_fmus' default)
    vehicles = B.build_vehicle_fmus(out)
    four = B.build_bridge_fmu(system.bridge, system.responses, system.irregularity, n_slots=4, dt=system.dt,
                              name=system.name, out=out)
    paper = scenario_system(sc.load("paper"))
    paper_fmu = B.build_bridge_fmu(paper.bridge, paper.responses, paper.irregularity, n_slots=paper.train.n_axles,
                                   dt=paper.dt, name=paper.name, out=out)
    consist = B.build_vehicle_fmu("car_10dof", out, n_cars=3)
    return SimpleNamespace(out=out, scenario=scenario, system=system, ssp=ssp, bridge=B.build_fmus(system, out).bridge,
                           bridge4=four, paper=paper_fmu, vehicles=vehicles, consist=consist)


@pytest.fixture(scope="module")
def reference(built):
    return coupled_reference(built.scenario)


@pytest.fixture(scope="module")
def wheel(built):
    """The beam under the sprung mass on a heavy wheelset (:data:`WHEEL`): scenario, system, its SSP
    (the bridge FMU of :func:`built`; the SSD binds the bridge's ``m_w[1]``) and the coupled solution."""
    scenario = beam_scenario(vehicles=(WHEEL,))
    system = scenario_system(scenario)
    out = built.out / "wheel"
    out.mkdir()
    shutil.copy2(built.bridge, out / built.bridge.name)  # the same bridge: reused, not rebuilt
    ssp = B.build_system(system, out, jacobians=True)
    return SimpleNamespace(scenario=scenario, system=system, ssp=ssp, reference=coupled_reference(scenario))


@pytest.mark.integration
def test_every_fmu_validates(built, fmu_problems):
    from fmpy import read_model_description

    fmus = [built.bridge, built.bridge4, built.paper, built.consist, *built.vehicles.values()]
    for fmu in fmus:
        assert fmu_problems(fmu) == [], fmu.name
        cs = read_model_description(str(fmu)).coSimulation
        assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    md = read_model_description(str(built.paper))
    units = {v.name: v.unit for v in md.modelVariables}
    assert units["moment_G"] == "N.m" and units["tension_cable22"] == "N" and units["deflection_M"] == "m"
    assert units["zdd[32]"] == "m/s2" and units["Fc[32]"] == "N" and units["m_w[32]"] == "kg" and "x[33]" not in units
    with zipfile.ZipFile(built.ssp) as zf:
        names = sorted(zf.namelist())
    assert names[:2] == ["SystemStructure.ssd", f"resources/{built.bridge.name}"] and len(names) == 3
    assert names[2].startswith("resources/TrainbridgeSprungMass_")  # built for its role (keyed)
    assert built.bridge.name.startswith("TrainbridgeBridge_beam_") and built.bridge != built.bridge4
    assert built.consist.name == "TrainbridgeCar10dof_x3.fmu"
    md = read_model_description(str(built.consist))
    names = [v.name for v in md.modelVariables]
    assert "F[12]" in names and "F[13]" not in names and md.coSimulation.modelIdentifier == "TrainbridgeCar10dof"
    assert "zd[12]" in names and not any(n.startswith(("zdd[", "Fc[", "m_w[")) for n in names)


@pytest.mark.integration
def test_builds_are_cached(built, tmp_path):
    before = {p.name: p.stat().st_mtime_ns for p in built.out.glob("*.fmu")}
    B.build_system(built.system, built.out, jacobians=True)
    assert {p.name: p.stat().st_mtime_ns for p in built.out.glob("*.fmu")} == before
    again = B.build_vehicle_fmu("moving_force", built.out, force=True)
    assert again.stat().st_mtime_ns != before["TrainbridgeMovingForce.fmu"]


@pytest.mark.integration
def test_an_iterative_run_builds_the_bridge_and_the_train_once(built, monkeypatch):
    """One linearisation (and dead-load solve, if any) and one vehicle build per run; the FMUs of a run
    are role-free (the master binds every parameter), so a run at another speed builds nothing."""
    import trainbridge.models.bridge.linear as MB
    import trainbridge.models.presets.vehicle_specs as MV
    from trainbridge.orchestrator.cosim import run_cosimulation

    calls = {"solve_dead_load": 0, "linearise": 0, "vehicle_from_spec": 0}

    def counting(module, name):
        original = getattr(module, name)

        def wrapper(*args, **kwargs):
            calls[name] += 1
            return original(*args, **kwargs)

        monkeypatch.setattr(module, name, wrapper)

    run_cosimulation(built.scenario, "iterative", fmu_dir=built.out)  # builds its role-free FMUs once
    counting(MB, "solve_dead_load")
    counting(MB, "linearise")
    counting(MV, "vehicle_from_spec")
    before = {p.name: p.stat().st_mtime_ns for p in built.out.glob("*.fmu")}
    faster = built.scenario.with_train(speed_kmh=140.0)
    run_cosimulation(faster, "iterative", fmu_dir=built.out)  # another speed: the same FMUs
    assert calls == {"solve_dead_load": 0, "linearise": 1, "vehicle_from_spec": 1}  # no cables: no dead-load solve
    assert {p.name: p.stat().st_mtime_ns for p in built.out.glob("*.fmu")} == before


def _rollback(inst: Instance, inputs: dict[str, float], outputs: list[str], n1=3, n2=4):
    """Outputs of n2 steps after n1 steps: directly, after restore, and after serialise / deserialise."""
    k = 0

    def run(n):
        nonlocal k
        seq = []
        for _ in range(n):
            inst.set(list(inputs), [val * (1 + 0.1 * np.sin(k)) for val in inputs.values()])
            inst.step(k * H)
            k += 1
            seq.append(inst.get(outputs))
        return np.array(seq)

    run(n1)
    saved = inst.fmu.getFMUstate()
    blob = inst.fmu.serializeFMUstate(saved)
    k0 = k
    first = run(n2)
    inst.fmu.setFMUstate(saved)
    k = k0
    second = run(n2)
    inst.fmu.setFMUstate(inst.fmu.deSerializeFMUstate(blob))
    k = k0
    third = run(n2)
    inst.fmu.freeFMUstate(saved)
    return first, second, third, blob


@pytest.mark.integration
def test_vehicle_rolls_back_bit_exactly(built, open_fmu):
    v = open_fmu(built.vehicles["car_10dof"], "car", {"preset": 2, "x0": 3.0})
    inputs = {f"{q}[{i}]": s * i for q, s in (("z", -1e-3), ("zd", 2e-3)) for i in range(1, 5)}
    first, second, third, blob = _rollback(v, inputs, v.names("F", range(1, 5)) + v.names("x", range(1, 5)))
    assert first.tobytes() == second.tobytes() == third.tobytes()
    fresh = open_fmu(built.vehicles["car_10dof"], "car2", {"preset": 2, "x0": 3.0})
    fresh.fmu.setFMUstate(fresh.fmu.deSerializeFMUstate(blob))  # a new instance continues the saved run
    fresh.set(list(inputs), [val * (1 + 0.1 * np.sin(3)) for val in inputs.values()])
    fresh.step(3 * H)
    assert fresh.get(fresh.names("F", range(1, 5))).tobytes() == first[0, :4].tobytes()


@pytest.mark.integration
def test_bridge_rolls_back_bit_exactly(built, open_fmu):
    b = open_fmu(built.bridge4, "bridge", {"m_w[1]": 1500.0, "m_w[2]": 800.0, "m_w[4]": 900.0})
    x = {"x[1]": 8.0, "x[2]": 12.5, "x[3]": 20.0, "v[1]": SPEED, "v[2]": SPEED, "v[3]": SPEED,
         "F[1]": 6e4, "F[2]": 5e4, "F[3]": 7e4}
    outs = (b.names("z", range(1, 5)) + b.names("zdd", range(1, 5)) + ["deflection_mid", "moment_mid"]
            + b.names("Fc", range(1, 5)))
    first, second, third, _ = _rollback(b, x, outs)
    assert first.tobytes() == second.tobytes() == third.tobytes()
    assert np.all(first[:, [3, 7, 13]] == 0.0)  # slot 4 stays off the deck (and unloaded)


@pytest.mark.integration
def test_nine_instances_keep_independent_state(built, open_fmu):
    scenario = sc.load("paper")
    train = make_train(scenario)
    instances = train_instances(scenario, consist=False)
    custom = {"preset": 0, "m_v": 40e3, "I_v": 2.0e6, "m_f": 3.0e3, "I_f": 4.0e3, "m_w": 1.8e3, "k_1": 5.3e5,
              "c_1": 9.0e4, "k_2": 1.2e6, "c_2": 4.0e4, "l_1": 17.5, "l_2": 2.5, "l_3": 25.0, "x0": -300.0,
              "speed": 70.0, "g": 9.81}
    params = [i.parameters for i in instances] + [custom]
    fmus = [open_fmu(built.vehicles["car_10dof"], f"car{j}", p) for j, p in enumerate(params)]
    vehicles = list(train.vehicles) + [V.car_10dof(**{k: custom[k] for k in I.CAR_DATA}, g=9.81)]
    steppers = [VehicleStepper(VehicleBlocks.of(v), H) for v in vehicles]
    states = [s.initial_state() for s in steppers]
    for f, v in zip(fmus, vehicles):
        assert np.allclose(f.get(f.names("F", range(1, 5))), v.static_loads, rtol=1e-14)
    ax = range(1, 5)
    for k in range(12):
        for j, (f, st) in enumerate(zip(fmus, steppers)):  # interleaved, each with its own inputs
            w = [1e-3 * np.sin(0.3 * k + j + np.arange(4)) * s for s in (1.0, 5.0)]
            f.set(f.names("z", ax) + f.names("zd", ax), np.concatenate(w))
            f.step(k * H)
            states[j], F = st.step(states[j], *w, np.zeros(4))  # the wheelsets' inertia is the bridge's
            np.testing.assert_allclose(f.get(f.names("F", ax)), F, rtol=1e-12)
    t = 12 * H
    for f, inst in zip(fmus[:8], instances):
        np.testing.assert_allclose(f.get(f.names("x", ax)), train.axle_offsets[0] + SPEED * t
                                   - train.axle_offsets[inst.slots[0] - 1 : inst.slots[-1]], atol=1e-12)
    assert np.allclose(fmus[8].get(fmus[8].names("v", ax)), 70.0)


@pytest.mark.integration
def test_consist_steps_bitwise_like_single_car_fmus(built, open_fmu):
    p = {"preset": 2, "damping_case": 2, "x0": 40.0, "speed": SPEED}
    consist = open_fmu(built.consist, "consist", p)
    car = carriage(2)
    offsets = train_from_vehicles([V.build_vehicle("car_10dof", car)] * 3).axle_offsets
    singles = [open_fmu(built.vehicles["car_10dof"], f"car{c}", dict(p, x0=40.0 - offsets[4 * c])) for c in range(3)]
    ref = VehicleStepper(VehicleBlocks.of(train_matrices(train_from_vehicles([V.build_vehicle("car_10dof", car)] * 3))), H)
    q = ref.initial_state()
    ax, ax12 = range(1, 5), range(1, 13)
    names = lambda f, r: f.names("z", r) + f.names("zd", r)  # noqa: E731
    F0 = consist.get(consist.names("F", ax12))
    assert F0.tobytes() == np.concatenate([s.get(s.names("F", ax)) for s in singles]).tobytes()
    for k in range(25):
        phase = 0.35 * k + 0.7 * np.arange(12)
        w = [2e-3 * np.sin(phase), 2e-2 * np.cos(phase)]
        consist.set(names(consist, ax12), np.concatenate(w))
        consist.step(k * H)
        for c, f in enumerate(singles):
            f.set(names(f, ax), np.concatenate([a[4 * c : 4 * c + 4] for a in w]))
            f.step(k * H)
        F = consist.get(consist.names("F", ax12))
        assert F.tobytes() == np.concatenate([f.get(f.names("F", ax)) for f in singles]).tobytes()
        q, F_ref = ref.step(q, *w, np.zeros(12))
        np.testing.assert_allclose(F, F_ref, rtol=1e-12, atol=1e-9)
    x = consist.get(consist.names("x", ax12))
    np.testing.assert_allclose(x, 40.0 + SPEED * 25 * H - offsets, atol=1e-12)
    # positions: x0 + v t - offset, the offsets measured from the consist's or each car's leading axle
    np.testing.assert_allclose(x, np.concatenate([f.get(f.names("x", ax)) for f in singles]), rtol=0, atol=1e-12)
    assert np.all(consist.get(consist.names("v", ax12)) == SPEED)
    inputs = {n: 1e-3 * (j + 1) for j, n in enumerate(names(consist, ax12))}
    first, second, third, _ = _rollback(consist, inputs, consist.names("F", ax12))
    assert first.tobytes() == second.tobytes() == third.tobytes()


def _paper_master(scenario: Scenario, system: B.SystemInputs, out: Path, consist: bool, n_steps: int):
    from trainbridge.orchestrator.cosim import coupling_config
    from trainbridge.orchestrator.master import Instance as MInstance
    from trainbridge.orchestrator.master import Master, MasterOptions, System

    fmus = B.build_fmus(system, out, consist=consist)
    master = System(bridge=MInstance("bridge", fmus.bridge,
                                                I.bridge_parameter_values(H, system.train.m_w, fmus.n_slots)),
                    vehicles=[MInstance(v.name, fmus.fmu(v), v.parameters) for v in fmus.instances],
                    axles=[len(v.slots) for v in fmus.instances], responses=["moment_G", "deflection_M"])
    cfg = coupling_config(scenario.solver, "iterative", system.train.static_loads, 1e-3)
    return fmus, Master(master, cfg, MasterOptions(dt=H, t_end=n_steps * H)).run()


@pytest.mark.integration
def test_master_gives_the_same_run_with_consists_and_single_cars(built):
    scenario = sc.load("paper").with_train(start_x=330.0)  # the whole train on the deck from the start
    # equal iteration counts need an acceleration insensitive to the last bit of the positions
    # (IQN-IMVJ's counts in this start transient change with it)
    scenario = scenario.with_solver(acceleration="iqn-ils")
    system = scenario_system(scenario)
    fmus_c, consist = _paper_master(scenario, system, built.out, True, 20)
    fmus_s, single = _paper_master(scenario, system, built.out, False, 20)
    assert [len(v.slots) for v in fmus_c.instances] == [4, 28] and len(fmus_s.instances) == 8
    assert fmus_c.fmu(fmus_c.instances[1]).name.startswith("TrainbridgeCar10dof_x7_")
    assert consist.iterations[1:].min() > 1
    # the forces of a consist are bitwise those of its cars; the axle positions may differ in the
    # last bit (x0 + v t - offset from the consist's or from each car's leading axle)
    np.testing.assert_allclose(consist.axle_x, single.axle_x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(consist.contact, single.contact, rtol=1e-11)
    np.testing.assert_allclose(consist.responses, single.responses, rtol=1e-9, atol=1e-12)
    assert np.array_equal(consist.iterations, single.iterations)


@pytest.mark.integration
def test_ssp_of_the_paper_train_with_a_consist(built):
    import xml.etree.ElementTree as ET

    out = built.out / "paper_ssp"
    out.mkdir()
    for name in (built.paper.name,):  # reuse the bridge built by the fixture
        shutil.copy2(built.out / name, out / name)
    system = scenario_system(sc.load("paper"))
    for consist, expected in ((True, ["bridge", "vehicle01", "vehicle02_08"]), (False, None)):
        ssp = B.build_system(system, out, consist=consist)
        with zipfile.ZipFile(ssp) as zf:
            ssd = ET.fromstring(zf.read("SystemStructure.ssd"))
            files = zf.namelist()
        ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription"}
        comps = [c.get("name") for c in ssd.iter(f"{{{ns['ssd']}}}Component")]
        if expected:
            assert comps == expected and any(f.startswith("resources/TrainbridgeCar10dof_x7_") for f in files)
            conns = {(c.get("startElement"), c.get("startConnector"), c.get("endConnector"))
                     for c in ssd.iter(f"{{{ns['ssd']}}}Connection")}
            assert ("vehicle02_08", "F[28]", "F[32]") in conns and ("bridge", "zd[5]", "zd[1]") in conns
            assert not any(c[1].startswith(("zdd", "Fc")) for c in conns)  # interface version 2
        else:
            assert len(comps) == 9 and not any("_x7" in f for f in files)
        bound = {q.name: float(q.value) for q in S.fmpy_parameter_set(ssp).parameters if q.name.startswith("bridge.")}
        assert bound == {"bridge.dt": H, **{f"bridge.m_w[{k}]": m for k, m in enumerate(system.train.m_w, 1)}}


def _vehicle_of(model: str, p: dict):
    if model == "sprung_mass":
        return V.sprung_mass(p["mass"], p["wheel_mass"], p["stiffness"], p["damping"], g=9.81)
    if model == "moving_mass":
        return V.moving_mass(p["mass"])
    if model == "moving_force":
        return V.moving_force(p["force"])
    return V.build_vehicle(model, carriage(p["damping_case"]))


_PARAMS = {"sprung_mass": {"mass": 4000.0, "wheel_mass": 500.0, "stiffness": 2e6, "damping": 3e4},
           "moving_mass": {"mass": 8000.0}, "moving_force": {"force": 9e4}}


@pytest.mark.integration
@pytest.mark.parametrize("model", sorted(I.VEHICLE_KINDS))
def test_vehicle_fmu_matches_vehicle_stepper(built, open_fmu, model):
    p = dict(_PARAMS.get(model, {"preset": 2, "damping_case": 1}), x0=-5.0, speed=SPEED)
    f = open_fmu(built.vehicles[model], model, p)
    vehicle = _vehicle_of(model, p)
    st = VehicleStepper(VehicleBlocks.of(vehicle), H)
    q = st.initial_state()
    ax = range(1, vehicle.n_axles + 1)
    for k in range(20):
        phase = 0.4 * k + np.arange(vehicle.n_axles)
        w = [2e-3 * np.sin(phase), 2e-2 * np.cos(phase)]
        f.set(f.names("z", ax) + f.names("zd", ax), np.concatenate(w))
        f.step(k * H)
        q, F = st.step(q, *w, np.zeros(vehicle.n_axles))  # eq. (9) less the wheelsets' inertia
        np.testing.assert_allclose(f.get(f.names("F", ax)), F, rtol=1e-12, atol=1e-9)
    offsets = vehicle.axle_offsets - vehicle.axle_offsets[0]
    np.testing.assert_allclose(f.get(f.names("x", ax)), -5.0 + SPEED * 20 * H - offsets, atol=1e-12)


@pytest.mark.integration
@pytest.mark.parametrize("m_w", [(0.0, 0.0, 0.0, 0.0), (1500.0, 800.0, 2000.0, 900.0)], ids=["massless", "wheelsets"])
def test_bridge_fmu_matches_bridge_stepper(built, open_fmu, m_w):
    """Slots with wheelset masses ``m_w[k]``: a moving mass, a fixed one (v = 0) and one off the deck."""
    m_w = np.array(m_w)
    scenario = built.scenario
    bridge, _ = make_bridge(scenario)
    irr = make_track(scenario, bridge)
    op = BridgeOperator(bridge, H)
    stepper = BridgeStepper(op, irr)
    responses = monitored_responses(scenario, bridge)
    R, correction = response_matrix(bridge, responses), PointLoadCorrection.of(bridge, responses)
    slots = range(1, 5)
    f = open_fmu(built.bridge4, "bridge", dict(zip(I.signal_names(("m_w",), 4), m_w)))
    u = u_map = op.initial_state()
    for k in range(40):
        t1 = (k + 1) * H
        x = np.array([SPEED * t1, SPEED * t1 - 7.5, 12.5, -3.0])  # slot 4 off the deck
        v = np.array([SPEED, SPEED, 0.0, SPEED])
        F = np.array([6e4, 4e4, 2e4 * np.sin(20 * t1), 5e4])
        f.set(f.names("x", slots) + f.names("v", slots) + f.names("F", slots), np.concatenate([x, v, F]))
        f.step(k * H)
        # the FMU's path: the step's affine map of F, then the full-length state from F_c (the history
        # as the FMU makes it: compiled where numba is, to rounding the operator's own)
        hist = stepper.history(u_map)
        A, b = stepper.wheel_map(hist, x, v, m_w)
        y = A @ F + b
        ref_kin, ref_Fc = np.split(y, 4)[:3], y[12:]
        # the same step by step_with_wheels from the same state: equal to rounding (relative to
        # each block: zdd cancels terms ca d about 1e3 times larger than itself)
        _, kin, Fc = stepper.step_with_wheels(u_map, hist, x, v, F, m_w)
        for a, r in zip([*ref_kin, ref_Fc], [*kin, Fc]):
            np.testing.assert_allclose(a, r, rtol=1e-12, atol=1e-12 * np.abs(r).max())
        u_map = stepper.finish(u_map, hist, x, ref_Fc)
        u, kin, Fc = stepper.step_with_wheels(u, op.history(u), x, v, F, m_w)
        for q, ref, far in zip(("z", "zd", "zdd"), ref_kin, kin):
            got = f.get(f.names(q, slots))
            # the FMU solves with the factors of the contact system, the map multiplies its inverse:
            # equal to rounding, which zdd's cancellation (above) magnifies a thousandfold
            np.testing.assert_allclose(got, ref, rtol=1e-12 if q != "zdd" else 1e-9, atol=1e-12 * np.abs(ref).max())
            np.testing.assert_allclose(got, far, rtol=1e-9, atol=1e-9 * np.abs(far).max())  # 40 steps on
            assert f.get([f"{q}[4]"])[0] == 0.0
        got = f.get(f.names("Fc", slots))
        np.testing.assert_allclose(got, ref_Fc, rtol=1e-12, atol=1e-12 * np.abs(ref_Fc).max())
        np.testing.assert_allclose(got, Fc, rtol=1e-9)
        np.testing.assert_allclose(got, F + m_w * ref_kin[2], rtol=1e-10)  # eq. (9): the wheelsets' inertia
        assert got[3] == F[3] and (np.any(m_w) or got.tobytes() == F.tobytes())
    assert np.any(m_w) == (np.max(np.abs(got - F)) > 1.0)  # the masses do load the deck here
    resp = R @ u_map[0]
    correction.add_to(resp, x, ref_Fc)  # as the coupled solver's recorder: the contact forces
    np.testing.assert_allclose(f.get(["deflection_mid", "moment_mid"]), resp, rtol=1e-12)


@pytest.mark.integration
@pytest.mark.parametrize("heavy", [False, True], ids=["massless_wheel", "heavy_wheel"])
def test_gauss_seidel_fixed_point_equals_coupled_solution(built, reference, wheel, open_fmu, heavy):
    """The bridge carries the wheelset (``m_w[1]``, the scenario's wheel mass); contact forces are its ``Fc``."""
    system, reference = (wheel.system, wheel.reference) if heavy else (built.system, reference)
    inst = system.instances()[0]
    b = open_fmu(built.bridge, "bridge", {"m_w[1]": WHEEL["wheel_mass"] if heavy else 0.0})
    v = open_fmu(built.vehicles["sprung_mass"], inst.name, inst.parameters)
    n = len(reference.t) - 1
    F, R, iters = gauss_seidel(b, [(v, list(inst.slots))], n)
    scale = np.max(np.abs(reference.contact))
    assert np.max(np.abs(F[:, 0] - reference.contact[:, 0])) / scale < 1e-6
    for j in range(R.shape[1]):
        ref = reference.responses[1:, j]
        assert np.max(np.abs(R[:, j] - ref)) / np.max(np.abs(ref)) < 1e-6
    log.info("Gauss-Seidel: %.1f iterations per step on average", iters.mean())




@pytest.mark.integration
def test_third_party_vehicle_fmu_in_the_gauss_seidel_loop(built, wheel, open_fmu, tmp_path):
    """An FMU written without trainbridge code replaces the shipped one; the bridge carries its wheelset."""
    fmu = build_script_fmu(third_party_sprung_mass(), tmp_path / "third_party_sprung_mass.py", tmp_path)
    inst = wheel.system.instances()[0]
    reference = wheel.reference
    b = open_fmu(built.bridge, "bridge", {"m_w[1]": WHEEL["wheel_mass"]})
    v = open_fmu(fmu, "third_party", {"speed": SPEED, "x0": inst.parameters["x0"], "wheel_mass": WHEEL["wheel_mass"]})
    F, R, _ = gauss_seidel(b, [(v, list(inst.slots))], len(reference.t) - 1)
    assert np.max(np.abs(F[:, 0] - reference.contact[:, 0])) / np.max(reference.contact) < 1e-6
    ref = reference.responses[1:, 0]
    assert np.max(np.abs(R[:, 0] - ref)) / np.max(np.abs(ref)) < 1e-6


def _finite_difference_columns(inst, inputs: list[str], outputs: list[str], base: np.ndarray, t: float = 0.0):
    """``d outputs / d inputs`` of one doStep from ``t`` by central differences (the state restored
    before every step), and the outputs at ``base``."""
    saved = inst.fmu.getFMUstate()

    def outs(values):
        inst.fmu.setFMUstate(saved)
        inst.set(inputs, values)
        inst.step(t)
        return inst.get(outputs)

    y0 = outs(base)
    cols = []
    for j in range(len(inputs)):
        d = np.zeros(len(inputs))
        d[j] = 1e-3 * max(1.0, abs(base[j]))
        cols.append((outs(base + d) - outs(base - d)) / (2 * d[j]))
    outs(base)  # leave the instance at the base point
    return np.column_stack(cols), y0


@pytest.mark.integration
def test_step_jacobian_outputs_equal_finite_differences_of_the_fmus(built, open_fmu):
    """The optional step Jacobian outputs against differences of the FMUs' own steps: the bridge's
    d z / d F and d zd / d F (two wheels on the beam, each with a wheelset mass) and a consist's
    d F / d z, d F / d zd (block-diagonal: cars do not interact)."""
    b = open_fmu(built.bridge4, "bridge4", {"m_w[1]": 1500.0, "m_w[2]": 900.0})
    b.set(b.names("x", (1, 2)) + b.names("v", (1, 2)), [7.0, 13.0, SPEED, SPEED])
    F = np.array([60e3, 40e3, 0.0, 0.0])
    J, _ = _finite_difference_columns(b, b.names("F", (1, 2, 3, 4)), b.names("z", (1, 2, 3, 4)) +
                                      b.names("zd", (1, 2, 3, 4)), F)
    reported = b.get([I.jacobian_name(o, "F", i, j) for o in ("z", "zd") for i in range(1, 5)
                      for j in range(1, 5)]).reshape(8, 4)
    assert np.abs(reported[:4, :2]).max() > 1e-11  # m/N: the wheels on the beam move under the forces
    np.testing.assert_allclose(reported, J, rtol=1e-6, atol=1e-7 * np.abs(J).max())

    v = open_fmu(built.consist, "consist", {})
    na = 12
    inputs = v.names("z", range(1, na + 1)) + v.names("zd", range(1, na + 1))
    J, _ = _finite_difference_columns(v, inputs, v.names("F", range(1, na + 1)), np.zeros(2 * na))
    reported = v.get([I.jacobian_name("F", u, i, j) for u in ("z", "zd") for i in range(1, na + 1)
                      for j in range(1, na + 1)]).reshape(2, na, na)
    np.testing.assert_allclose(np.hstack(reported), J, rtol=1e-6, atol=1e-9 * np.abs(J).max())
    assert np.all(reported[:, :4, 4:] == 0.0) and np.abs(reported[0, :4, :4]).max() > 1e5  # N/m, per car


@pytest.mark.integration
def test_master_falls_back_from_newton_for_a_vehicle_fmu_without_jacobians(wheel, tmp_path):
    """The third-party sprung mass (no step Jacobian outputs) under the FMI master asked for Newton:
    the master says so, couples with IQN-IMVJ and still agrees with the coupled solver."""
    # the master binds every parameter of the shipped FMU's interface, the step size too
    # its own class and module name: PythonFMU's embedded interpreter keeps the first FMU's module of a name
    fmu = build_script_fmu(third_party_sprung_mass("ThirdPartySprungMassDt", step_parameter=True),
                           tmp_path / "third_party_sprung_mass_dt.py", tmp_path)
    s = wheel.scenario.with_solver(method="iterative", acceleration="newton")
    user = replace(s, fmus=FmuSpec(vehicles=Entries.of({"sprung_mass": str(fmu)})))
    out = run_cosimulation(user, "iterative", fmu_dir=tmp_path / "cache")
    assert out.coupling.acceleration == "iqn-imvj"
    ref = wheel.reference
    assert np.abs(out.contact - ref.contact).max() / np.abs(ref.contact).max() < 1e-6
    # the shipped FMUs offer the Jacobians: Newton, two iterations a step
    own = run_cosimulation(s, "iterative", fmu_dir=tmp_path / "cache")
    assert own.coupling.acceleration == "newton" and set(own.coupling.iterations[1:]) == {2}
    assert np.abs(own.contact - ref.contact).max() / np.abs(ref.contact).max() < 1e-6


@pytest.mark.integration
def test_failing_step_is_discarded_not_fatal(built, open_fmu):
    from fmpy.fmi1 import FMICallException

    messages: list = []
    v = open_fmu(built.vehicles["sprung_mass"], "v", messages=messages)
    saved = v.fmu.getFMUstate()
    v.set(["z[1]"], [float("nan")])
    with pytest.raises(FMICallException, match="status 2"):
        v.fmu.doStep(0.0, H)
    assert any(cat == "logStatusDiscard" and "non-finite" in msg for _, cat, msg in messages)
    with pytest.raises(FMICallException, match="status 2"):
        v.fmu.doStep(0.0, -H)
    v.fmu.setFMUstate(saved)
    v.set(["z[1]"], [0.0])
    v.step(0.0)  # the instance is still alive and steps normally
    F = v.get(["F[1]"])[0]
    assert np.isfinite(F)
    for name in ("F[1]", "mass"):  # an output, a fixed parameter after initialisation: fmi2Error
        with pytest.raises(FMICallException, match="status 3"):
            v.set([name], [1.0])
    assert v.get(["F[1]", "mass"]).tolist() == [F, 5750.0]
    assert sum(cat == "logStatusError" and "cannot be set now" in msg for _, cat, msg in messages) == 2
    bad_msgs: list = []
    bad = open_fmu(built.vehicles["sprung_mass"], "bad", {"mass": -1.0}, messages=bad_msgs)
    assert any(cat == "logStatusError" and "mass" in msg for _, cat, msg in bad_msgs)
    with pytest.raises(FMICallException, match="status 2"):
        bad.fmu.doStep(0.0, H)
    b = open_fmu(built.bridge, "bridge")
    b.set(["F[1]"], [float("inf")])
    with pytest.raises(FMICallException, match="status 2"):
        b.fmu.doStep(0.0, H)


@pytest.mark.integration
def test_different_fmus_coexist_in_one_process(built, open_fmu):
    b = open_fmu(built.bridge, "bridge")
    s = open_fmu(built.vehicles["sprung_mass"], "s", _PARAMS["sprung_mass"])
    m = open_fmu(built.vehicles["moving_mass"], "m", _PARAMS["moving_mass"])
    models = {k for k in sys.modules if k.startswith("_tb_models_") and "." not in k}
    slaves = {k for k in sys.modules if k.startswith(("tb_vehicle_", "tb_bridge_slave_"))}
    assert len(models) >= 3 and {k.rsplit("_", 1)[0] for k in slaves} >= {
        "tb_bridge_slave", "tb_vehicle_sprung_mass", "tb_vehicle_moving_mass"}
    refs = {name: VehicleStepper(VehicleBlocks.of(_vehicle_of(name, _PARAMS[name])), H)
            for name in ("sprung_mass", "moving_mass")}
    qs = {name: r.initial_state() for name, r in refs.items()}
    for k in range(5):
        b.set(["x[1]", "v[1]", "F[1]"], [5.0 + k, SPEED, 5e4])
        b.step(k * H)
        w = b.get(["z[1]", "zd[1]"])
        for name, inst in (("sprung_mass", s), ("moving_mass", m)):
            inst.set(["z[1]", "zd[1]"], w)
            inst.step(k * H)
            qs[name], F = refs[name].step(qs[name], w[:1], w[1:], np.zeros(1))
            np.testing.assert_allclose(inst.get(["F[1]"]), F, rtol=1e-12)


NO_TRAINBRIDGE = '''
import importlib.abc, json, shutil, sys
class Hide(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "trainbridge" or name.startswith("trainbridge."):
            raise ImportError("trainbridge is hidden")
        return None
sys.meta_path.insert(0, Hide())
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
out = {}
dirs = []
for path, name in zip(sys.argv[1:], ("bridge", "vehicle")):
    md = read_model_description(path)
    d = extract(path)
    dirs.append(d)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    f.instantiate(); f.setupExperiment(startTime=0.0); f.enterInitializationMode(); f.exitInitializationMode()
    f.setReal([vr["x[1]"] if name == "bridge" else vr["z[1]"]], [5.0 if name == "bridge" else 1e-3])
    f.doStep(0.0, 0.005)
    out[name] = f.getReal([vr["z[1]"] if name == "bridge" else vr["F[1]"]])[0]
    f.terminate(); f.freeInstance()
out["pythonfmu"] = sys.modules["pythonfmu"].__file__
out["trainbridge_loaded"] = any(m.split(".")[0] == "trainbridge" for m in sys.modules)
print(json.dumps(out))
for d in dirs:
    shutil.rmtree(d, ignore_errors=True)
sys.stdout.flush()
import os
os._exit(0)  # skip exit-time teardown of the loaded FMU libraries: it aborted now and then (left, see README)
'''


@pytest.mark.integration
def test_fmus_run_without_the_trainbridge_package(built, tmp_path):
    run = subprocess.run([sys.executable, "-c", NO_TRAINBRIDGE, str(built.bridge), str(built.vehicles["sprung_mass"])],
                         capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert not out["trainbridge_loaded"] and "resources" in out["pythonfmu"]  # PythonFMU's embedded copy
    assert np.isfinite(out["bridge"]) and out["vehicle"] > 5750.0 * 9.81


def _lag_gap(F, R, reference, force_from: int = 0):
    """Gap of a one-pass (non-iterated) co-simulation to the coupled solution.

    ``F`` are the contact forces (the bridge's ``Fc``) and ``R`` the midspan deflections at
    ``t = h, 2 h, ...``; the forces are compared from row ``force_from`` on. Returns the largest
    midspan-deflection difference over the peak deflection, the peak deflection's relative error,
    and the largest contact-force difference over the dynamic force range (max |F - F_static|).
    """
    Fr = reference.contact[1 : len(F) + 1, 0]
    Rr = reference.responses[1 : len(R) + 1, 0]
    dyn = np.max(np.abs(reference.contact[:, 0] - reference.contact[0, 0]))
    peak = np.max(np.abs(Rr))
    force = np.max(np.abs(F - Fr)[force_from:]) / dyn
    # plain floats: recorded as test properties, which pytest-xdist's workers must serialise
    return float(np.max(np.abs(R - Rr)) / peak), float(np.max(np.abs(R)) / peak - 1.0), float(force)


@pytest.fixture(scope="module", params=["massless_wheel", "heavy_wheel"])
def lag_case(request, built, reference, wheel):
    """A system for the masters without iteration and its run by a hand-written fixed-step master:
    every FMU steps on the others' outputs at t; the contact force is the bridge's ``Fc``.

    ``heavy_wheel`` puts the sprung mass on a heavy wheelset, which the bridge carries
    (interface version 2: no acceleration crosses the interface, so the lag stays stable).
    """
    heavy = request.param == "heavy_wheel"
    system, ref, ssp = (wheel.system, wheel.reference, wheel.ssp) if heavy else (built.system, reference, built.ssp)
    inst = system.instances()[0]
    with ExitStack() as stack:
        b = Instance(built.bridge, "bridge", {"m_w[1]": WHEEL["wheel_mass"] if heavy else 0.0})
        stack.callback(b.close)
        v = Instance(built.vehicles["sprung_mass"], inst.name, inst.parameters)
        stack.callback(v.close)
        F, R = [], []
        for k in range(len(ref.t) - 1):
            xvf, w = v.get(["x[1]", "v[1]", "F[1]"]), b.get(["z[1]", "zd[1]"])
            b.set(["x[1]", "v[1]", "F[1]"], xvf)
            v.set(["z[1]", "zd[1]"], w)
            b.step(k * H)
            v.step(k * H)
            F.append(b.get(["Fc[1]"])[0])
            R.append(b.get(["deflection_mid"])[0])
    return SimpleNamespace(name=request.param, ssp=ssp, reference=ref, F=np.array(F), R=np.array(R))


def _property(tool: str, case: SimpleNamespace) -> str:
    """Name of the recorded lag gap: ``<tool>_gap`` (the classic sprung mass), ``<tool>_gap_<case>``."""
    return f"{tool}_gap" if case.name == "massless_wheel" else f"{tool}_gap_{case.name}"


@pytest.mark.integration
def test_libcosim_runs_the_ssp_with_a_one_step_lag(lag_case, record_property):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    reference = lag_case.reference
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(lag_case.ssp), step_size=int(round(H * 1e9)))
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    bi = ex.slave_index_from_instance_name("bridge")
    name = lambda v: v.name.decode() if isinstance(v.name, bytes) else v.name  # noqa: E731
    bvr = {name(v): v.reference for v in ex.slave_variables(bi)}
    F, R = [], []
    for _ in range(len(reference.t) - 1):
        assert ex.step(1)
        F.append(obs.last_real_values(bi, [bvr["Fc[1]"]])[0])
        R.append(obs.last_real_values(bi, [bvr["deflection_mid"]])[0])
    F, R = np.array(F), np.array(R)
    # libcosim = plain Jacobi, no iteration, with the SSD's parameters (the bridge's m_w[1] too).
    # Its clock counts integer ns: an axle on a node may land on the other element within roundoff,
    # where N'' jumps, so z'' and with it the wheelset's inertia differ there by ~1e-7 (1e-14 massless)
    tol = 1e-9 if lag_case.name == "massless_wheel" else 1e-6
    assert float(np.max(np.abs(R - lag_case.R))) <= tol * float(np.max(np.abs(lag_case.R)))
    assert float(np.max(np.abs(F - lag_case.F))) <= tol * float(np.max(np.abs(lag_case.F)))
    gap, peak, force = _lag_gap(F, R, reference)
    record_property(_property("libcosim", lag_case), {"deflection": gap, "peak": peak, "dynamic_force": force})
    log.info("libcosim (no iteration, %s): midspan deflection gap %.3f of the peak (peak %+.4f), contact force gap "
             "%.3f of the dynamic range", lag_case.name, gap, peak, force)
    assert 1e-3 < gap < 0.2 and abs(peak) < 0.05 and force < 0.6


@pytest.mark.integration
def test_fmpy_simulate_ssp_runs_the_system(lag_case, record_property):
    from fmpy.ssp.simulation import simulate_ssp

    reference = lag_case.reference
    n = len(reference.t) - 1
    rows = simulate_ssp(str(lag_case.ssp), stop_time=(n - 0.5) * H, step_size=H,
                        parameter_set=S.fmpy_parameter_set(lag_case.ssp))
    assert len(rows) == n
    F, R = rows["bridge.Fc[1]"], rows["bridge.deflection_mid"]
    # FMPy starts every connection from 0 instead of the initial outputs: the bridge's first step
    # carries no wheel (F = 0 at x = 0), its contact force is 0
    assert F[0] == 0.0 and rows["vehicle01.F[1]"][0] == reference.contact[0, 0]
    gap, peak, force = _lag_gap(F, R, reference, force_from=1)
    record_property(_property("fmpy", lag_case), {"deflection": gap, "peak": peak, "dynamic_force": force})
    log.info("FMPy simulate_ssp (%s): midspan deflection gap %.3f (peak %+.4f), contact force gap %.3f",
             lag_case.name, gap, peak, force)
    # otherwise it is the same scheme
    assert np.max(np.abs(R - lag_case.R)) < 0.05 * np.max(np.abs(R))
    assert np.max(np.abs(F - lag_case.F)[1:]) < 0.05 * np.max(np.abs(lag_case.F - reference.contact[0, 0]))
    assert 1e-3 < gap < 0.2 and abs(peak) < 0.05 and force < 0.6


@pytest.mark.integration
@pytest.mark.parametrize("wheelsets", [False, True], ids=["massless", "train_wheelsets"])
def test_paper_bridge_fmu_steps_like_the_bridge_stepper(built, open_fmu, wheelsets):
    scenario = sc.load("paper")
    bridge, _ = make_bridge(scenario)
    train = make_train(scenario)
    op = BridgeOperator(bridge, H)
    stepper = BridgeStepper(op, make_track(scenario, bridge))
    slots = range(1, train.n_axles + 1)
    m_w = train.m_w if wheelsets else np.zeros(train.n_axles)
    params = I.bridge_parameter_values(H, m_w, train.n_axles) if wheelsets else {}
    f = open_fmu(built.paper, "paper", params)
    u = op.initial_state()
    for k in range(4):
        x = 30.0 + SPEED * (k + 1) * H - train.axle_offsets
        v = np.full(train.n_axles, SPEED)
        F = train.static_loads * (1.0 + 0.05 * np.sin(k + np.arange(train.n_axles)))
        f.set(f.names("x", slots) + f.names("v", slots) + f.names("F", slots), np.concatenate([x, v, F]))
        f.step(k * H)
        u, (z, zd, zdd), Fc = stepper.step_with_wheels(u, op.history(u), x, v, F, m_w)
        np.testing.assert_allclose(f.get(f.names("z", slots)), z, rtol=1e-10, atol=1e-15)
        np.testing.assert_allclose(f.get(f.names("zd", slots)), zd, rtol=1e-10, atol=1e-13)
        np.testing.assert_allclose(f.get(f.names("zdd", slots)), zdd, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(f.get(f.names("Fc", slots)), Fc, rtol=1e-10)
        np.testing.assert_allclose(Fc, F + m_w * zdd, rtol=1e-10)  # eq. (9)
    assert wheelsets == (np.max(np.abs(Fc - F)) > 1.0)
    assert np.isfinite(f.get(["tension_cable22", "moment_G", "deflection_M"])).all()


@pytest.mark.integration
def test_cli_builds_the_system(tmp_path):
    from trainbridge.orchestrator.cli import main

    toml = tmp_path / "beam.toml"
    toml.write_text(textwrap.dedent("""
        name = "cli_beam"
        [bridge]
        preset = "simple_beam"
        span = 25.0
        elements = 10
        E = 2.87e9
        I = 2.9
        mass_per_length = 2303.0
        [train]
        speed_kmh = 80.0
        [[train.vehicles]]
        model = "moving_force"
        force = 5e4
        [[train.vehicles]]
        model = "moving_mass"
        mass = 4e3
        length = 10.0
        """))
    assert main(["fmus", "build", str(toml), "--out", str(tmp_path / "out")]) == 0
    with zipfile.ZipFile(tmp_path / "out" / "system.ssp") as zf:
        ssd = zf.read("SystemStructure.ssd").decode()
    assert 'name="vehicle02"' in ssd and 'startConnector="F[1]"' in ssd and 'endConnector="F[2]"' in ssd


BUILD_AFTER_RUN = r'''
import sys
from pathlib import Path
from trainbridge.orchestrator import scenario as sc
from trainbridge.orchestrator.cosim import run_cosimulation
s = sc.load(sys.argv[1])
run_cosimulation(s, "iterative", fmu_dir=Path(sys.argv[2]))
s = s.with_train(speed_kmh=float(sys.argv[3]))  # another role: new FMUs, built after FMUs have run here
print(run_cosimulation(s, "iterative", fmu_dir=Path(sys.argv[2])).n_steps)
'''


@pytest.mark.integration
def test_fmus_built_after_fmus_ran_in_the_process_have_binaries(tmp_path):
    """An FMU's runtime registers its embedded PythonFMU copy as ``pythonfmu``; a build that took
    the builder from it wrote FMUs without binaries. The first process builds and caches, the
    second runs the cached FMUs first, then builds new ones."""
    scenario = str(Path(__file__).parent / "data" / "master" / "sprung.toml")
    for speed in ("90", "80"):
        run = subprocess.run([sys.executable, "-c", BUILD_AFTER_RUN, scenario, str(tmp_path), speed],
                             capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, run.stderr[-2000:]


def test_fmus_are_built_with_their_library_even_beside_an_fmus_copy_of_pythonfmu(tmp_path, monkeypatch):
    """An FMU's runtime puts its embedded PythonFMU (no binaries) into sys.modules; a builder taken
    from it wrote FMUs without a library, which the cache then kept. The installed one is used."""
    import importlib
    import shutil
    import sys as _sys
    import zipfile

    import pythonfmu

    from trainbridge.fmus import vendor
    from trainbridge.fmus.build import build_vehicle_fmu

    copy = tmp_path / "fmu_resources" / "pythonfmu"
    copy.mkdir(parents=True)
    for f in Path(pythonfmu.__file__).parent.glob("*.py"):  # what an FMU embeds: the sources alone
        shutil.copy2(f, copy)
    for name in [m for m in _sys.modules if m == "pythonfmu" or m.startswith("pythonfmu.")]:
        monkeypatch.delitem(_sys.modules, name)
    monkeypatch.syspath_prepend(str(copy.parent))
    embedded = importlib.import_module("pythonfmu.builder")
    assert str(copy) in embedded.__file__ and not vendor._has_binaries(embedded)
    # as if this module had been imported after an FMU ran: its own import found the copy
    monkeypatch.setattr(vendor, "_pythonfmu_builder", embedded)
    monkeypatch.setattr(vendor, "_INSTALLED", {})
    fmu = build_vehicle_fmu("moving_force", tmp_path / "out", force=True)
    with zipfile.ZipFile(fmu) as zf:
        assert [n for n in zf.namelist() if n.startswith("binaries/linux64/") and n.endswith(".so")]
    assert _sys.modules["pythonfmu.builder"] is embedded  # the running FMUs' copy is left in place
