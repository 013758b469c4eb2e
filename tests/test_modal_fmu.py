"""The modal bridge in the co-simulation: the bridge FMU's representation parameters
(``reduction, modes, cutoff_hz, static_correction``) against the coupled solver's modal runs."""
from __future__ import annotations

import math
import tomllib
from dataclasses import asdict

import numpy as np
import pytest
import test_fmus as FM  # tests/test_fmus.py: the FMPy instance helpers
import test_master_fmu as MF  # tests/test_master_fmu.py: the iterative master against the coupled solver
from cli_runs import run_summary  # tests/cli_runs.py

from trainbridge.fmus import build as B
from trainbridge.fmus import interface as I
from trainbridge.models.bridge.modal_bridge import Reduction, make_operator
from trainbridge.models.solvers.coupled import ResponseRecorder
from trainbridge.orchestrator import factory
from trainbridge.orchestrator import scenario as sc
from trainbridge.orchestrator.fmu_system import scenario_system
from trainbridge.orchestrator.run import simulate

open_fmu, fmu_dir = FM.open_fmu, MF.fmu_dir  # their fixtures, used here too

#: The representation parameters' defaults: the full FE model.
DEFAULTS = {p.name: p.start for p in I.REDUCTION_PARAMETERS}


def sprung(**reduction) -> dict:
    """The Yang & Yau sprung mass (on a 500 kg wheelset) of ``tests/data/master/sprung.toml`` on the
    modal beam: ``[bridge] reduction = "modal"`` with the given options."""
    raw = tomllib.loads((MF.DATA / "sprung.toml").read_text())
    raw["bridge"].update(reduction="modal", **reduction)
    raw["solver"]["acceleration"] = "iqn-ils"
    return sc.validate(raw)


# ------------------------------------------------------------------------------- unit tests
@pytest.mark.parametrize("reduction", [Reduction("modal"), Reduction("modal", modes=7),
                                       Reduction("modal", cutoff_hz=45.0, static_correction=False)],
                         ids=["eurocode", "modes", "cutoff"])
def test_reduction_parameters_give_back_the_reduction(reduction):
    values = I.bridge_parameter_values(0.005, [500.0], 2, asdict(reduction))
    assert {k: values[k] for k in DEFAULTS} == {"reduction": 1, "modes": reduction.modes or 0,
                                                 "cutoff_hz": reduction.cutoff_hz or 0.0,
                                                 "static_correction": reduction.static_correction}
    assert Reduction(**I.reduction_fields({**DEFAULTS, **values})) == reduction
    # the full model sets nothing: its parameters keep their defaults
    full = I.bridge_parameter_values(0.005, [500.0], 2, asdict(Reduction()))
    assert full == I.bridge_parameter_values(0.005, [500.0], 2) and not set(full) & set(DEFAULTS)
    assert Reduction(**I.reduction_fields(DEFAULTS)) == Reduction()


@pytest.mark.parametrize("modal", [False, True], ids=["fe", "modal"])
def test_response_recorder_of_one_step_equals_its_row_of_a_block(modal):
    """The bridge FMU records one step at a time, the coupled solver blocks of steps."""
    s = sprung(modes=3)
    bridge, _ = factory.make_bridge(s)
    op = make_operator(bridge, 0.001, "newmark", Reduction("modal", modes=3) if modal else Reduction())
    recorder = ResponseRecorder(bridge, factory.monitored_responses(s, bridge), op)
    rng = np.random.default_rng(1)
    d = rng.normal(size=(5, op.n)) * 1e-3
    x = np.array([[-1.0], [3.0], [12.5], [12.5 + 1e-9], [24.9]])  # off the deck, on it, at the monitored node
    F = rng.uniform(5e4, 7e4, size=(5, 1))
    block = recorder(d, x, F)
    for k in range(5):
        np.testing.assert_allclose(recorder(d[k], x[k], F[k]), block[k], rtol=1e-12, atol=1e-15)


# ------------------------------------------------------------------------- the built bridge FMU
@pytest.fixture(scope="module")
def beam_fmu(fmu_dir):
    """The role-free bridge FMU of the sprung-mass beam (the one a co-simulation run binds)."""
    return B.build_fmus(scenario_system(sprung()), fmu_dir, roles=False).bridge


@pytest.mark.integration
@pytest.mark.parametrize("values, message", [
    ({"reduction": 2}, "reduction = 2: expected 0 (the full FE model) or 1"),
    ({"reduction": 1, "modes": -1}, "modes = -1: expected"),
    ({"reduction": 1, "cutoff_hz": -5.0}, "cutoff_hz = -5.0: expected a frequency > 0 Hz"),
    ({"reduction": 1, "cutoff_hz": math.nan}, "cutoff_hz = nan: expected"),
    ({"reduction": 1, "modes": 3, "cutoff_hz": 30.0}, "at most one of them"),
    ({"modes": 3}, "modes = 3: only with reduction = 1"),
    ({"static_correction": False}, "static_correction = False: only with reduction = 1"),
], ids=["reduction", "modes", "cutoff", "nan_cutoff", "both", "modes_of_fe", "correction_of_fe"])
def test_a_bad_representation_fails_the_initialisation_not_the_process(beam_fmu, open_fmu, values, message):
    """Set through FMPy: the initialisation logs what is wrong (``logStatusError``) and every step is
    discarded; the instance stays alive."""
    from fmpy.fmi1 import FMICallException

    messages: list = []
    b = open_fmu(beam_fmu, "bridge", values, messages=messages)
    errors = [msg for _, cat, msg in messages if cat == "logStatusError"]
    assert any("initialisation failed" in msg and message in msg for msg in errors), errors
    with pytest.raises(FMICallException, match="status 2"):
        b.fmu.doStep(0.0, FM.H)
    assert b.fmu.getInteger([b.vr["reduction"]]) == [values.get("reduction", 0)]


@pytest.mark.integration
def test_modal_bridge_fmu_rolls_back_bit_exactly(beam_fmu, open_fmu):
    """Saved, restored and serialised states of modal coordinates (the state codec stores arrays)."""
    b = open_fmu(beam_fmu, "bridge", {"m_w[1]": 500.0, "reduction": 1, "modes": 5})
    inputs = {"x[1]": 8.0, "v[1]": 27.0, "F[1]": 6e4}
    outs = ["z[1]", "zd[1]", "zdd[1]", "Fc[1]", "dz_dF[1,1]", "deflection_mid", "moment_mid"]
    first, second, third, blob = FM._rollback(b, inputs, outs)
    assert first.tobytes() == second.tobytes() == third.tobytes()
    assert np.all(first[:, 5] < 0.0)  # the loaded deck deflects
    fresh = open_fmu(beam_fmu, "bridge2", {"m_w[1]": 500.0, "reduction": 1, "modes": 5})
    fresh.fmu.setFMUstate(fresh.fmu.deSerializeFMUstate(blob))  # a new instance continues the saved run
    fresh.set(list(inputs), [val * (1 + 0.1 * np.sin(3)) for val in inputs.values()])
    fresh.step(3 * FM.H)
    assert fresh.get(outs).tobytes() == first[0].tobytes()


@pytest.mark.integration
def test_ssp_of_a_modal_system_binds_the_representation(tmp_path):
    """For other tools: the SSD binds the modal parameters with their FMI types, and the bridge FMU
    built for the system defaults to them (a master that binds nothing runs the modal bridge)."""
    from fmpy import read_model_description

    from trainbridge.fmus import ssp as S

    ssp = B.build_system(scenario_system(sprung(modes=4)), tmp_path)
    bound = {p.name: (p.type, p.value) for p in S.fmpy_parameter_set(ssp).parameters}
    assert {k: bound[f"bridge.{k}"] for k in DEFAULTS} == {"reduction": ("Integer", "1"), "modes": ("Integer", "4"),
                                                          "cutoff_hz": ("Real", "0.0"),
                                                          "static_correction": ("Boolean", 1.0)}
    (fmu,) = tmp_path.glob(f"{I.BRIDGE_CLASS}_*.fmu")
    start = {v.name: v.start for v in read_model_description(str(fmu)).modelVariables}
    assert [start[k] for k in DEFAULTS] == ["1", "4", "0.0", "true"]


# ------------------------------------------------------------------ the master against coupled
@pytest.mark.integration
@pytest.mark.parametrize("reduction", [{}, {"modes": 4}, {"cutoff_hz": 100.0, "static_correction": False}],
                         ids=["eurocode", "modes", "cutoff_uncorrected"])
def test_iterative_master_reproduces_the_coupled_modal_run(reduction, fmu_dir):
    """To 1e-6 of each history's range (measured: 1e-13); the modal run is not the full model's."""
    s = sprung(**reduction)
    MF.check_same(s, fmu_dir)
    fe = simulate(sc.validate(tomllib.loads((MF.DATA / "sprung.toml").read_text())), "coupled")
    modal = simulate(s, "coupled")
    assert modal.bridge_model["reduction"] == "modal"
    assert MF.rel_diff(modal.contact, fe.contact) > 1e-4  # far above the tolerance


@pytest.mark.integration
def test_paper_train_on_the_modal_paper_bridge(fmu_dir):
    """The Eurocode cutoff (53 modes) with the static correction, at 200 km/h (measured: contact
    forces to 1.4e-7, responses to 2e-9)."""
    s = sc.load("paper").with_train(speed_kmh=200.0)  # the shortest passage of the study
    s = s.with_solver(tolerance=1e-10, max_iterations=100)
    s = sc.set_reduction(s, "modal")  # the Eurocode cutoff, corrected
    c = MF.check_same(s, fmu_dir)
    assert c["iterations_mean"] < 10


@pytest.mark.integration
def test_run_command_with_a_modal_bridge(tmp_path, monkeypatch, fmu_dir):
    """``trainbridge run --method iterative | explicit`` of a modal scenario file: the iterative run
    is the coupled one; the explicit one lags it by a step (as for the full model: 0.5 % of the
    contact force, 0.05 % of the responses here)."""
    monkeypatch.setenv("TRAINBRIDGE_FMU_CACHE", str(fmu_dir))
    path = tmp_path / "modal.toml"
    modal = (MF.DATA / "sprung.toml").read_text().replace("[bridge]", '[bridge]\nreduction = "modal"\nmodes = 4')
    path.write_text(modal)
    ref = simulate(sc.load(path), "coupled")
    lo, hi = ref.response_range
    F_lo, F_hi = ref.contact_range
    for method, tol in (("iterative", 1e-6), ("explicit", 1e-2)):
        summary = run_summary(path, tmp_path / method, "--method", method)
        assert summary["status"] == "complete" and summary["method"] == method
        assert summary["scenario"]["bridge"]["reduction"]["modes"] == 4
        assert summary["bridge_model"] == ref.bridge_model and ref.bridge_model["modes"] == 4  # the basis used
        got = summary["contact_force"]
        assert abs(got["min"] - F_lo) < tol * F_hi and abs(got["max"] - F_hi) < tol * F_hi
        for j, key in enumerate(ref.response_keys):
            span = max(abs(lo[j]), abs(hi[j]))
            r = summary["responses"][key]
            assert abs(r["min"] - lo[j]) < tol * span and abs(r["max"] - hi[j]) < tol * span, (method, key)
