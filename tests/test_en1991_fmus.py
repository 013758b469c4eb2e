"""HSLM trains on the FMUs: the iterative and explicit masters against the coupled solver.

An HSLM train is point axles (moving forces or moving masses): on the FMUs each axle is a
single-axle vehicle FMU placed by its own ``x0``. At a resonance of the 20 m span the masters'
contact forces and deck accelerations (the modes up to the cutoff under the recorded forces)
must be the coupled solver's, to the coupling tolerance.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from trainbridge.models.eurocode.hslm import TABLE_E1
from trainbridge.orchestrator.cosim import run_cosimulation
from trainbridge.orchestrator.fmu_system import scenario_system
from trainbridge.orchestrator.run import simulate
from trainbridge.orchestrator.scenario import load
from trainbridge.orchestrator.spec import TrainSpec

pytestmark = pytest.mark.integration

N0_HZ = 6.5711  # the shipped span's first bending frequency (tests/test_en1991_check.py reads it)


def _scenario(train: str, model: str, speed_kmh: float, dt: float = 0.001):
    s = load("en1991_hslm")
    return replace(s, study=None, solver=replace(s.solver, dt=dt, tolerance=1e-10),
                   train=TrainSpec(speed_kmh=speed_kmh, damping_case=1, start_x=0.0, preset=train, model=model))


def rel_diff(a, b):
    return float(np.abs(a - b).max() / np.abs(b).max())


@pytest.mark.parametrize("model", ["moving_force", "moving_mass"])
def test_hslm_at_resonance_iterative_is_coupled(model, fmu_cache):
    # HSLM-A5 (D = 22 m) at its second-order resonance v = n0 D / 2 = 260 km/h
    speed = 3.6 * N0_HZ * TABLE_E1[5][1] / 2
    s = _scenario("hslm_a5", model, speed)
    ref = simulate(s, "coupled")
    it = run_cosimulation(s, "iterative", fmu_dir=fmu_cache)
    assert it.contact.shape == ref.contact.shape == (len(ref.t), 42)
    assert rel_diff(it.contact, ref.contact) < 1e-6
    a_it, a_ref = it.deck_acceleration.peak.max(), ref.deck_acceleration.peak.max()
    if model == "moving_force":  # a resonance: the deck rings (the limits are 3.5 and 5 m/s^2); the
        assert a_ref > 5.0       # masses on the span lower its frequency and move the resonance
    assert a_it == pytest.approx(a_ref, rel=1e-6)
    np.testing.assert_allclose(it.deck_acceleration.peak, ref.deck_acceleration.peak, rtol=0, atol=1e-6 * a_ref)
    for j, key in enumerate(ref.response_keys):
        assert rel_diff(it.responses[:, j], ref.responses[:, j]) < 1e-6, key


def test_hslm_on_the_explicit_master_is_coupled(fmu_cache):
    s = _scenario("hslm_a10", "moving_force", 300.0)  # forces need no iteration: explicit is exact
    ref = simulate(s, "coupled")
    ex = run_cosimulation(s, "explicit", fmu_dir=fmu_cache)
    assert rel_diff(ex.contact, ref.contact) < 1e-9
    assert ex.deck_acceleration.peak.max() == pytest.approx(ref.deck_acceleration.peak.max(), rel=1e-6)
    assert ex.damping == ref.damping  # the modes and ratios, as the coupled run writes them


def test_an_hslm_train_builds_one_single_axle_fmu_instance_per_axle():
    system = scenario_system(_scenario("hslm_a1", "moving_force", 250.0))
    assert len(system.vehicles) == 50 and {v.model for v in system.vehicles} == {"moving_force"}
    assert system.train.n_vehicles == 50
    np.testing.assert_allclose(system.train.static_loads, 170e3)
