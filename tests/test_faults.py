"""FMU faults and numerical faults: the master stops cleanly, names the FMU instance, the step,
the time and the FMI status; the host process survives; the output folder says "failed"."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from fmu_sources import build_script_fmu  # tests/fmu_sources.py

pytestmark = pytest.mark.integration

FAULTY = '''
"""A moving force (documented vehicle interface) that misbehaves on purpose at a given step."""
import math
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real


class FaultyForce(Fmi2Slave):
    description = "moving force with injected faults"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.force, self.x0, self.speed, self.dt = 1.0e5, 0.0, 27.0, 0.005
        self.fault, self.fail_step = 0, 5
        self.t, self.k, self.F = 0.0, 0, 1.0e5
        self.z = self.zd = 0.0
        self.interface_version = 2
        out, inp, par = Fmi2Causality.output, Fmi2Causality.input, Fmi2Causality.parameter

        def reg(kind, name, attr, causality, writable):
            setter = (lambda value: setattr(self, attr, value)) if writable else None
            initial = None if causality == inp else Fmi2Initial.exact
            variability = Fmi2Variability.fixed if causality == par else Fmi2Variability.continuous
            self.register_variable(kind(name, causality=causality, initial=initial, variability=variability,
                                        getter=lambda: getattr(self, attr), setter=setter))

        reg(Real, "x[1]", "x_out", out, False)
        reg(Real, "v[1]", "speed", out, False)
        reg(Real, "F[1]", "F", out, False)
        for name in ("z", "zd"):
            reg(Real, f"{name}[1]", name, inp, True)
        for name in ("force", "x0", "speed", "dt"):
            reg(Real, name, name, par, True)
        reg(Integer, "fault", "fault", par, True)
        reg(Integer, "fail_step", "fail_step", par, True)
        reg(Integer, "interface_version", "interface_version", par, False)

    @property
    def x_out(self):
        return self.x0 + self.speed * self.t

    def exit_initialization_mode(self):
        self.F = self.force

    def do_step(self, current_time, step_size):
        k = int(round((current_time + step_size) / step_size))
        if k >= self.fail_step and self.fault == 1:
            raise RuntimeError("injected failure")
        self.F = float("nan") if (k >= self.fail_step and self.fault == 2) else self.force
        self.t = current_time + step_size
        return True

    def _get_fmu_state(self):
        return {"t": self.t, "F": self.F}

    def _set_fmu_state(self, state):
        self.t, self.F = state["t"], state["F"]
'''

SCEN = """
name = "faulty"
[bridge]
preset = "simple_beam"
span = 20.0
elements = 8
E = 3.0e10
I = 2.0
mass_per_length = 10000.0
[train]
speed_kmh = 90.0
vehicles = [{{ model = "moving_force", force = 1.0e5 }}]
[solver]
method = "iterative"
dt = 0.005
[fmus]
vehicles = {{ moving_force = "{fmu}" }}
parameters = {{ vehicle01 = {{ fault = {fault}, fail_step = {fail_step} }} }}
[output]
plot = false
"""


def build_faulty(tmp_path, with_state=True):
    script = tmp_path / ("faulty_force.py" if with_state else "faulty_force_nostate.py")
    source = FAULTY.replace("class FaultyForce", "class FaultyForce" if with_state else "class FaultyForceNoState")
    return build_script_fmu(source, script, tmp_path / ("s" if with_state else "n"),
                            canGetAndSetFMUstate=with_state, canSerializeFMUstate=with_state)


@pytest.fixture(scope="module")
def faulty(tmp_path_factory):
    d = tmp_path_factory.mktemp("faulty")
    return build_faulty(d), build_faulty(d, with_state=False)


def run_cli(tmp_path, fmu, fault, fail_step=5):
    """Run in a fresh process: a crash of the host process would show as a signal exit code."""
    scen = tmp_path / "s.toml"
    scen.write_text(SCEN.format(fmu=fmu, fault=fault, fail_step=fail_step))
    return subprocess.run([sys.executable, "-m", "trainbridge.orchestrator.cli", "run", str(scen), "--out",
                           str(tmp_path / "out")], capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("fault, status", [(1, "fmi2Error|fmi2Discard|fmi2Fatal"), (2, "non-finite")])
def test_vehicle_fault_stops_cleanly(tmp_path, faulty, fault, status):
    r = run_cli(tmp_path, faulty[0], fault)
    assert r.returncode == 1, r.stderr
    err = r.stderr.strip().splitlines()[-1]
    assert "Traceback" not in r.stderr
    assert "step 5" in err and "t = " in err, err
    if fault == 1:
        assert "vehicle01" in err
    import re

    assert re.search(status, err), err
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["message"]
    partial = (tmp_path / "out" / "history.partial.csv").read_text().strip().splitlines()
    assert len(partial) >= 5  # header + the steps computed before the failure
    assert not (tmp_path / "out" / "history.csv").exists()


def test_fmu_without_state_support_is_refused(tmp_path, faulty):
    r = run_cli(tmp_path, faulty[1], 0)
    assert r.returncode == 2  # bad input: nothing computed, nothing written
    err = r.stderr.strip().splitlines()[-1]
    assert "vehicle01" in err and "GetFMUstate" in err, err
    assert not (tmp_path / "out").exists()


def test_missing_fmu_file(tmp_path):
    from trainbridge.orchestrator.coupling import CouplingConfig
    from trainbridge.orchestrator.master import FMUError, Instance, Master, MasterOptions, System

    system = System(Instance("bridge", tmp_path / "nope.fmu"), [], [], [])
    with pytest.raises(FMUError, match="FMU instance 'bridge': load failed .*no FMU file"):
        Master(system, CouplingConfig(), MasterOptions(dt=0.01, t_end=0.1)).run()
