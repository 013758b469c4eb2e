"""The vehicle FMUs' step (models/vehicles/stepper.py ``affine_map``, ``affine_step``): the compiled
step against its numpy reference, and both against :class:`VehicleStepper` stepped directly."""
from __future__ import annotations

import numpy as np
import pytest

from trainbridge.models import jit
from trainbridge.models.presets.paper import locomotive
from trainbridge.models.vehicles.car10dof import car_10dof_from
from trainbridge.models.vehicles.stepper import (
    VehicleBlocks,
    VehicleStepper,
    affine_map,
    affine_step,
    affine_step_reference,
)

STEPS = [pytest.param(affine_step, id="compiled"), pytest.param(affine_step_reference, id="numpy")]


def consist_arrays(T, nu, n_cars, rows):
    na = T.shape[1] - 3 * nu
    work = np.zeros((rows, 3 * nu + 2 * na + 1))
    work[:, -1] = 1.0
    N = n_cars * na
    return work, np.zeros((rows, T.shape[1])), np.zeros(N), np.zeros(N)


def test_compiled_step_is_the_numpy_step():
    rng = np.random.default_rng(5)
    nu, na, n, rows = 6, 4, 3, 4
    T = rng.normal(size=(3 * nu + 2 * na + 1, na + 3 * nu))
    offsets = np.arange(n * na) * 2.5
    a = consist_arrays(T, nu, n, rows)
    b = consist_arrays(T, nu, n, rows)
    for arrays in (a, b):
        arrays[0][:, : 3 * nu] = rng.normal(size=(rows, 3 * nu)) if arrays is a else a[0][:, : 3 * nu]
    for k in range(20):
        w = rng.normal(size=2 * n * na) * 1e-3
        assert affine_step(a[0], T, a[1], w, a[2], a[3], nu, 10.0 + k, offsets)
        assert affine_step_reference(b[0], T, b[1], w, b[2], b[3], nu, 10.0 + k, offsets)
        assert np.abs(a[2] - b[2]).max() <= 1e-12 * np.abs(b[2]).max()
        assert np.abs(a[0] - b[0]).max() <= 1e-12 * np.abs(b[0]).max()
        assert np.array_equal(a[3], b[3]) and np.array_equal(a[3], 10.0 + k - offsets)


@pytest.mark.parametrize("step", STEPS)
def test_affine_step_is_the_vehicle_stepper(step):
    """The paper's locomotive on a moving rail, 200 steps of 5 ms: the probed map reproduces the
    stepper's forces and states (the coupled solver's vehicle step)."""
    car = car_10dof_from(locomotive(damping_case=2))
    blocks = VehicleBlocks.of(car)
    h = 0.005
    st = VehicleStepper(blocks, h, "newmark")
    T = affine_map(blocks, h)
    nu, na = st.n_upper, st.n_axles
    work, Y, F, x = consist_arrays(T, nu, 1, 2)
    state = st.initial_state()
    t = np.arange(1, 201) * h
    for tk in t:
        z = 1e-3 * np.sin(2 * np.pi * 3.0 * tk + np.arange(na))
        zd = 1e-3 * 2 * np.pi * 3.0 * np.cos(2 * np.pi * 3.0 * tk + np.arange(na))
        state, F_ref = st.step(state, z, zd, np.zeros(na))
        assert step(work, T, Y, np.concatenate([z, zd]), F, x, nu, 0.0, np.zeros(na))
        assert np.abs(F - F_ref).max() <= 1e-9 * np.abs(F_ref).max()
        assert np.allclose(work[0, : 3 * nu], np.concatenate(state), rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("step", STEPS)
def test_a_consist_steps_as_single_cars_bitwise(step):
    rng = np.random.default_rng(7)
    nu, na, n = 5, 2, 3
    T = rng.normal(size=(3 * nu + 2 * na + 1, na + 3 * nu))
    work, Y, F, x = consist_arrays(T, nu, n, 4)
    singles = [consist_arrays(T, nu, 1, 2) for _ in range(n)]
    for _ in range(5):
        w = rng.normal(size=(2, n, na))
        assert step(work, T, Y, w.ravel(), F, x, nu, 0.0, np.zeros(n * na))
        for c, (wk, Yk, Fk, xk) in enumerate(singles):
            assert step(wk, T, Yk, w[:, c].ravel(), Fk, xk, nu, 0.0, np.zeros(na))
            assert np.array_equal(Fk, F[c * na : (c + 1) * na])


@pytest.mark.parametrize("step", STEPS)
def test_non_finite_input_changes_nothing(step):
    rng = np.random.default_rng(9)
    nu, na = 3, 2
    T = rng.normal(size=(3 * nu + 2 * na + 1, na + 3 * nu))
    work, Y, F, x = consist_arrays(T, nu, 1, 2)
    work[:, : 3 * nu] = 1.0
    before = work.copy(), F.copy(), x.copy()
    w = np.array([0.0, np.nan, 0.0, 0.0])
    assert not step(work, T, Y, w, F, x, nu, 3.0, np.zeros(na))
    assert all(np.array_equal(p, q) for p, q in zip(before, (work, F, x)))


def test_compiled_where_numba_is():
    assert (affine_step is not affine_step_reference) is jit.available()
