"""FMUs built without the step Jacobian outputs (``jacobians=False``, what ``fmus build`` writes).

They differ from the others only by the missing ``dz_dF``, ``dzd_dF``, ``dF_dz``, ``dF_dzd``
outputs: they validate, FMPy's ``simulate_ssp`` runs their SSP, and trainbridge's own master
couples them (with its fallback acceleration instead of Newton's) to the same answer.
"""
from __future__ import annotations

import re
import zipfile
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from trainbridge.fmus import build as B
from trainbridge.fmus import interface as I
from trainbridge.fmus.response_outputs import response_output
from trainbridge.fmus import ssp as S
from trainbridge.orchestrator import scenario as sc
from trainbridge.orchestrator.cosim import run_cosimulation
from trainbridge.orchestrator.fmu_system import scenario_system
from trainbridge.orchestrator.spec import Entries, FmuSpec

H = 0.005  # s
#: The paper's locomotive and two carriages (one consist instance) on a 25 m beam.
CASE = Path(__file__).parents[1] / "benchmarks" / "data" / "loco2_beam25.toml"
JACOBIAN = re.compile(r"^d\w+_d\w+\[\d+,\d+\]$")


def _names(variables) -> list[str]:
    return [v.name for v in variables]


@pytest.mark.parametrize("n_cars", [1, 3])
def test_vehicle_variables_without_jacobians_are_the_others_less_the_jacobians(n_cars):
    full = _names(I.vehicle_variables("car_10dof", n_cars=n_cars))
    lean = _names(I.vehicle_variables("car_10dof", n_cars=n_cars, jacobians=False))
    assert lean == [n for n in full if not JACOBIAN.match(n)] and len(full) - len(lean) == 2 * (4 * n_cars) ** 2


def test_bridge_variables_without_jacobians_are_the_others_less_the_jacobians():
    responses = [response_output("deflection", "mid")]
    full = _names(I.bridge_variables(3, responses))
    lean = _names(I.bridge_variables(3, responses, jacobians=False))
    assert lean == [n for n in full if not JACOBIAN.match(n)] and len(full) - len(lean) == 2 * 3 * 3


@pytest.fixture(scope="module")
def lean(fmu_cache):
    """The case's SSP as ``fmus build`` writes it (no Jacobians) and its FMUs."""
    scenario = sc.load(CASE).with_solver(dt=H, method="iterative", acceleration="newton")
    system = scenario_system(scenario)
    out = fmu_cache / "lean"
    ssp = B.build_system(system, out)
    with zipfile.ZipFile(ssp) as zf:
        fmus = [out / Path(n).name for n in zf.namelist() if n.endswith(".fmu")]
    return SimpleNamespace(scenario=scenario, system=system, ssp=ssp, fmus=fmus, out=out)


@pytest.mark.integration
def test_fmus_without_jacobians_have_none_and_validate(lean, fmu_problems):
    from fmpy import read_model_description

    assert len(lean.fmus) == 3  # bridge, locomotive, the two carriages as one consist
    for fmu in lean.fmus:
        names = [v.name for v in read_model_description(str(fmu)).modelVariables]
        assert B.NO_JACOBIANS in fmu.name and "F[1]" in names
        assert not [n for n in names if JACOBIAN.match(n)], fmu.name
        assert fmu_problems(fmu) == [], fmu.name
    with zipfile.ZipFile(lean.ssp) as zf:
        ssd = zf.read("SystemStructure.ssd").decode()
    assert 'name="z[1]"' in ssd and "dz_dF" not in ssd and "dF_dz" not in ssd


@pytest.mark.integration
def test_fmpy_simulate_ssp_runs_fmus_without_jacobians(lean):
    from fmpy.ssp.simulation import simulate_ssp

    n = 40
    rows = simulate_ssp(str(lean.ssp), stop_time=(n - 0.5) * H, step_size=H,
                        parameter_set=S.fmpy_parameter_set(lean.ssp))
    assert len(rows) == n and not [c for c in rows.dtype.names if JACOBIAN.match(c.rsplit(".", 1)[-1])]
    R, F = rows["bridge.deflection_mid"], rows["bridge.Fc[1]"]
    assert np.isfinite(R).all() and R.min() < 0.0  # the locomotive's leading axles are on the deck, sagging
    assert F[0] == 0.0 and F[-1] > 1e5  # FMPy's first step carries no wheel load (connections start at 0)


@pytest.mark.integration
def test_master_couples_fmus_without_jacobians_to_the_same_answer(lean, tmp_path):
    """Newton needs the Jacobians: without them the master couples with IQN-IMVJ, to the answer of
    the FMUs with them within the coupling tolerance; a stand-in vehicle FMU without them too."""
    cache = lean.out / "master"
    full = run_cosimulation(lean.scenario, "iterative", fmu_dir=cache)
    small = run_cosimulation(lean.scenario, "iterative", fmu_dir=cache, jacobians=False)
    assert full.coupling.acceleration == "newton" and small.coupling.acceleration == "iqn-imvj"
    assert sorted(p.name for p in cache.glob("*.fmu") if B.NO_JACOBIANS in p.name)  # side by side with the others
    scale = np.abs(full.contact).max()
    assert np.abs(small.contact - full.contact).max() < 1e-6 * scale
    assert np.abs(small.responses - full.responses).max() < 1e-6 * np.abs(full.responses).max()
    # the role-free car FMU without Jacobians standing in for the shipped car model (checked at t = 0)
    car = B.build_vehicle_fmu("car_10dof", tmp_path, jacobians=False)
    user = replace(lean.scenario, fmus=FmuSpec(vehicles=Entries.of({"car_10dof": str(car)})))
    stand_in = run_cosimulation(user, "iterative", fmu_dir=cache)
    assert stand_in.coupling.acceleration == "iqn-imvj"
    assert np.abs(stand_in.contact - full.contact).max() < 1e-6 * scale


@pytest.mark.integration
def test_fmus_build_writes_fmus_without_jacobians_unless_asked(tmp_path, capsys):
    from trainbridge.orchestrator.cli import main

    toml = tmp_path / "force.toml"
    toml.write_text('name = "cli_force"\n[bridge]\npreset = "simple_beam"\nspan = 10.0\nelements = 4\nE = 2.87e9\n'
                    'I = 2.9\nmass_per_length = 2303.0\n[train]\nspeed_kmh = 80.0\n'
                    '[[train.vehicles]]\nmodel = "moving_force"\nforce = 5e4\n')
    out = tmp_path / "out"
    listed = {}
    for flags in ([], ["--jacobians"]):
        assert main(["fmus", "build", str(toml), "--out", str(out), *flags]) == 0
        with zipfile.ZipFile(out / "system.ssp") as zf:
            packed = sorted(Path(n).name for n in zf.namelist() if n.endswith(".fmu"))
        listed[bool(flags)] = packed
        assert ", ".join(packed) in capsys.readouterr().out  # names the FMUs of this SSP only
    assert all(B.NO_JACOBIANS in n for n in listed[False]) and not any(B.NO_JACOBIANS in n for n in listed[True])
    assert sorted(p.name for p in out.glob("*.fmu")) == sorted(listed[False] + listed[True])  # side by side
