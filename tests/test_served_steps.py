"""Vehicle steps served by the FMUs' front library without entering Python: the C-callable step
(models/vehicles/stepper.py ``served_step``) against the compiled step, and the FMUs in the master
with and without it."""
from __future__ import annotations

import ctypes
import sys
from pathlib import Path

import numpy as np
import pytest

from trainbridge.models import jit
from trainbridge.models.vehicles import stepper as S

needs_numba = pytest.mark.skipif(not jit.available(), reason="numba missing: no served steps")
STEP = ctypes.CFUNCTYPE(ctypes.c_int32, ctypes.c_void_p, ctypes.c_double, ctypes.c_double)


def arrays(T, nu, n, rows, seed):
    rng = np.random.default_rng(seed)
    na = T.shape[1] - 3 * nu
    work = np.zeros((rows, T.shape[0]))
    work[:, -1] = 1.0
    work[:, : 3 * nu] = rng.normal(size=(rows, 3 * nu))
    N = n * na
    return [work, np.zeros((rows, T.shape[1])), rng.normal(size=2 * N) * 1e-3, np.zeros(N), np.zeros(N)]


@needs_numba
def test_served_step_is_the_compiled_step_and_declines_what_it_cannot_take():
    nu, na, n, rows, h = 6, 4, 3, 4, 0.005
    T = np.random.default_rng(1).normal(size=(3 * nu + 2 * na + 1, na + 3 * nu))
    offsets = np.arange(n * na) * 2.5
    params = np.array([-20.0, 27.5, h])
    a, b = arrays(T, nu, n, rows, 2), arrays(T, nu, n, rows, 2)
    work, Y, w_in, F, x = a
    ctx = S.step_context(work, T, Y, w_in, F, x, nu, offsets, params)
    step = STEP(S.served_step())
    for k in range(3):
        assert step(ctx.ctypes.data, k * h, h) == 0
        assert S.affine_step(b[0], T, b[1], b[2], b[3], b[4], nu, -20.0 + 27.5 * (k * h + h), offsets)
        assert all(np.array_equal(p, q) for p, q in zip(a, b))
    before = [p.copy() for p in a]
    assert step(ctx.ctypes.data, 0.0, 2 * h) == 1  # another step size: the slave's Python step takes it
    w_in[1] = np.nan
    assert step(ctx.ctypes.data, 0.0, h) == 1  # non-finite input: Python discards the step, logged
    w_in[1] = before[2][1]
    assert all(np.array_equal(p, q) for p, q in zip(a, before))  # nothing changed when declined


def test_step_context_needs_contiguous_float_arrays():
    T = np.zeros((10, 6))
    good = [np.zeros((2, 10)), T, np.zeros((2, 6)), np.zeros(4), np.zeros(2), np.zeros(2)]
    with pytest.raises(ValueError, match="C-contiguous float64"):
        S.step_context(*good[:4], np.zeros(4)[::2], good[5], 2, np.zeros(2), np.zeros(3))


def _vehicle_classes():
    return [m.TrainbridgeVehicle for n, m in list(sys.modules.items()) if n.startswith("_tb_vehiclebase")]


@needs_numba
@pytest.mark.integration
def test_master_with_served_vehicle_steps_is_unchanged(fmu_cache, monkeypatch):
    """The paper locomotive on a beam through the master (Newton): no vehicle step enters Python
    when the front library serves them, and the run is bit for bit the one without."""
    from trainbridge.fmus import status_shim
    from trainbridge.orchestrator import scenario as sc
    from trainbridge.orchestrator.cosim import run_cosimulation
    from trainbridge.orchestrator.run import simulate

    if status_shim._compiler() is None:
        pytest.skip("no C compiler: the FMUs have no front library to serve steps")
    s = sc.load(Path(__file__).parent / "data" / "master" / "locomotive_beam.toml").with_solver(acceleration="newton")
    run_cosimulation(s, "explicit", fmu_dir=fmu_cache)  # loads the vehicle FMU's classes in this process
    python_steps = []
    for cls in _vehicle_classes():
        step = cls.step
        monkeypatch.setattr(cls, "step", lambda self, t, h, step=step: python_steps.append(h) or step(self, t, h))
    served = run_cosimulation(s, "iterative", fmu_dir=fmu_cache)
    assert python_steps == []
    for cls in _vehicle_classes():
        monkeypatch.setattr(cls, "serve", lambda self, h: None)  # every step in Python
    plain = run_cosimulation(s, "iterative", fmu_dir=fmu_cache)
    assert len(python_steps) >= 2 * (len(plain.t) - 1)
    assert np.array_equal(served.contact, plain.contact) and np.array_equal(served.responses, plain.responses)
    ref = simulate(s, "coupled")
    assert np.abs(served.contact - ref.contact).max() <= 1e-6 * np.abs(ref.contact).max()
