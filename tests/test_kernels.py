"""The compiled step of the coupled solver against numpy: its pieces and whole passages."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from trainbridge.models.bridge.banded import factor_spd
from trainbridge.models.bridge.linear import linearise
from trainbridge.models.bridge.responses import section_responses
from trainbridge.models.contact.compiled import CSR
from trainbridge.models.contact.rail import rail_acceleration, rail_velocity, wheel_kinematics
from trainbridge.models.presets.beams import simple_beam
from trainbridge.models.solvers import coupled_kernels as kernels
from trainbridge.models.solvers.coupled import (
    CoupledOptions,
    CoupledSolver,
    Passage,
    solve_coupled,
)
from trainbridge.models.track.registry import make_irregularity
from trainbridge.models.vehicles.registry import car_10dof, moving_force, moving_mass, sprung_mass
from trainbridge.models.vehicles.trains import train_from_vehicles
from trainbridge.orchestrator import factory, scenario

pytestmark = pytest.mark.skipif(not kernels.available(), reason="numba is not installed")


def test_band_solve_equals_a_dense_solve_of_the_shuffled_matrix():
    rng = np.random.default_rng(3)
    n, kd = 200, 5
    A = sp.diags([rng.standard_normal(n - k) for k in range(1, kd + 1)], list(range(1, kd + 1)), shape=(n, n))
    A = sp.csr_matrix(A + A.T + sp.identity(n) * (2.0 * kd + 1.0))
    p = rng.permutation(n)
    A = A[p][:, p]
    f = factor_spd(A)
    b = rng.standard_normal(n)
    x, work = np.empty(n), np.empty(n)
    kernels._band_solve(np.ascontiguousarray(f.factor.T), f.perm.astype(np.int64), b, x, work)
    np.testing.assert_allclose(x, np.linalg.solve(A.toarray(), b), rtol=1e-12, atol=1e-14)


def test_small_solve_pivots_and_reports_a_singular_matrix():
    rng = np.random.default_rng(4)
    S = rng.standard_normal((7, 7))
    S[0, 0] = 0.0  # needs a row exchange
    b = rng.standard_normal(7)
    F = np.empty(7)
    assert kernels._gauss_solve(S.copy(), b.copy(), F)
    np.testing.assert_allclose(F, np.linalg.solve(S, b), rtol=1e-12)
    S[:, 3] = 0.0
    assert not kernels._gauss_solve(S, b, F)


def test_csr_product_accumulates_and_scales():
    rng = np.random.default_rng(5)
    A = sp.random(9, 6, density=0.4, random_state=6, format="csr")
    x, out = rng.standard_normal(6), rng.standard_normal(9)
    arrays = CSR(A.indptr.astype(np.int64), A.indices.astype(np.int64), A.data)
    expected = out - 2.0 * (A @ x)
    kernels._csr_matvec(arrays, x, out, -2.0, True)
    np.testing.assert_allclose(out, expected, rtol=1e-14)
    kernels._csr_matvec(arrays, x, out, 1.0, False)
    np.testing.assert_allclose(out, A @ x, rtol=1e-14)


def _moving_wheel(beam, d0, v0, a0, x0, V, irr, t):
    """The rail under a wheel at ``x0 + V t`` over a beam whose state is ``d0 + v0 t + a0 t^2 / 2``:
    eq. (17) itself, ``N(x) d + r(x)``, evaluated at each time ``t``."""
    out = []
    for ti in t:
        x = np.array([x0 + V * ti])
        pts = beam.deck_interpolation(x)
        d = np.append(d0 + v0 * ti + a0 * ti * ti / 2, 0.0)[pts.index]
        out.append(float(np.einsum("ak,ak->a", pts.N, d)[0] + irr.evaluate(x)[0][0]))
    return np.array(out)


@pytest.fixture(scope="module")
def rough_beam():
    s = simple_beam(25.0, 20, 2.87e9, 2.9, 1.0e3, 2303.0)
    return linearise(s, None), make_irregularity({"kind": "sine", "amplitude": 0.002, "wavelength": 7.0}, 0, 25.0)


def test_the_rail_terms_are_the_time_derivatives_of_the_rail_under_a_moving_wheel(rough_beam):
    """Eqs. (18)-(19) against central differences of eq. (17) along the wheel's path, in both forms:
    for a given state (``cv = ca = 0``) and within a step (``v = cv d + hv``, ``a = ca d + ha``),
    the latter also compiled."""
    beam, irr = rough_beam
    rng = np.random.default_rng(8)
    d0, hv, ha = (rng.standard_normal(beam.n) * s for s in (1e-3, 1e-2, 1e-1))
    ca, cv = 4 / 1e-6, 2 / 1e-3
    v0, a0 = cv * d0 + hv, ca * d0 + ha
    x0, V, dt = 11.3, 40.0, 1e-7
    z = _moving_wheel(beam, d0, v0, a0, x0, V, irr, [-dt, 0.0, dt])
    zd_fd, zdd_fd = (z[2] - z[0]) / (2 * dt), (z[2] - 2 * z[1] + z[0]) / dt**2
    pts = beam.deck_interpolation(np.array([x0]))
    rs = irr.evaluate(np.array([x0]))
    _, zd, zdd = wheel_kinematics(pts, d0, v0, a0, V, rs)
    assert zd[0] == pytest.approx(zd_fd, rel=1e-7) and zdd[0] == pytest.approx(zdd_fd, rel=1e-5)
    rows = [float(np.einsum("ak,ak->a", S, np.append(x, 0.0)[pts.index])[0]) for S, x in
            ((pts.N, d0), (pts.dN, d0), (pts.d2N, d0), (pts.N, hv), (pts.dN, hv), (pts.N, ha))]
    w, w1, w2, n_hv, n1_hv, n_ha = rows
    r1, r2 = float(rs[1][0]), float(rs[2][0])
    in_step = (rail_velocity(cv, w, w1, n_hv, V, r1), rail_acceleration(ca, cv, w, w1, w2, n1_hv, n_ha, V, r2))
    assert in_step[0] == pytest.approx(zd_fd, rel=1e-7) and in_step[1] == pytest.approx(zdd_fd, rel=1e-5)

    from numba import njit

    @njit
    def compiled(a):
        return (rail_velocity(a[0], a[2], a[3], a[5], a[8], a[9]),
                rail_acceleration(a[1], a[0], a[2], a[3], a[4], a[6], a[7], a[8], a[10]))

    assert compiled(np.array([cv, ca, w, w1, w2, n_hv, n1_hv, n_ha, V, r1, r2])) == in_step


def _agree(a, b, rel):
    scale = np.maximum(np.abs(b.responses).max(axis=0), 1e-30)
    assert np.all(np.abs(a.responses - b.responses).max(axis=0) <= rel * scale)
    assert np.abs(a.contact - b.contact).max() <= rel * np.abs(b.contact).max()
    # the deck acceleration: the compiled step follows the modes' own Newmark steps, the numpy
    # step projects the whole state's acceleration on them; classical damping makes them equal
    pa, pb = a.deck_acceleration.peak, b.deck_acceleration.peak
    assert a.deck_acceleration.modes == b.deck_acceleration.modes > 0
    assert np.abs(pa - pb).max() <= max(rel, 1e-8) * pb.max()  # (the two round differently: 2e-10 measured)


def test_compiled_and_numpy_steps_agree_on_a_mixed_train_over_a_rough_beam():
    """Every vehicle model (upper DOFs, wheel masses, none), wheels entering and leaving the deck,
    an irregularity and a free-vibration tail."""
    s = simple_beam(25.0, 20, 2.87e9, 2.9, 1.0e3, 2303.0)
    bridge = linearise(s, None)
    loco = car_10dof(m_v=40e3, I_v=2e6, m_f=3e3, I_f=3e3, m_w=1.8e3, k_1=1.2e6, c_1=4e4, k_2=1.0e6, c_2=6e4,
                     l_1=6.0, l_2=1.25, l_3=8.0)
    train = train_from_vehicles([loco, sprung_mass(5750.0, 500.0, 1.595e6, 2e3, length=4.0),
                                 moving_mass(2e4, length=3.0), moving_force(1e5, length=3.0)])
    irr = make_irregularity({"kind": "sine", "amplitude": 0.002, "wavelength": 7.0}, 0, 25.0)
    responses = section_responses(s.section("mid"), ("deflection", "moment", "shear"))
    args = (bridge, train, irr, Passage(30.0, start_x=-5.0, tail=0.2), responses)
    assert CoupledSolver(*args, CoupledOptions(dt=2e-3))._compiled is not None  # the compiled step runs
    fast = solve_coupled(*args, CoupledOptions(dt=2e-3))
    ref = solve_coupled(*args, CoupledOptions(dt=2e-3, kernel="numpy"))
    assert len(fast.t) == len(ref.t)
    _agree(fast, ref, 1e-10)


@pytest.mark.parametrize("kernel", ["compiled", "numpy"])
def test_unilateral_steps_without_lift_off_are_the_bilateral_steps_on_a_flexible_beam(kernel):
    """No wheel leaves the rail here, so the active set's steps must be the bilateral ones: the
    rail under each wheel, its compliance included (the deck deflects 6 mm), is the same
    eqs. 17-19 whichever system solves for it."""
    s = simple_beam(25.0, 20, 2.87e9, 2.9, 1.0e3, 2303.0)
    loco = car_10dof(m_v=40e3, I_v=2e6, m_f=3e3, I_f=3e3, m_w=1.8e3, k_1=1.2e6, c_1=4e4, k_2=1.0e6, c_2=6e4,
                     l_1=6.0, l_2=1.25, l_3=8.0)
    train = train_from_vehicles([loco, sprung_mass(5750.0, 500.0, 1.595e6, 2e3, length=4.0),
                                 moving_mass(2e4, length=3.0)])
    irr = make_irregularity({"kind": "sine", "amplitude": 0.002, "wavelength": 7.0}, 0, 25.0)
    args = (linearise(s, None), train, irr, Passage(30.0, start_x=-5.0, tail=0.2),
            section_responses(s.section("mid"), ("deflection", "moment", "shear")))
    uni = solve_coupled(*args, CoupledOptions(dt=2e-3, kernel=kernel, contact="unilateral"))
    bi = solve_coupled(*args, CoupledOptions(dt=2e-3, kernel=kernel))
    assert not uni.contact_events.occurred and uni.contact_events.unsettled_steps == ()
    assert np.abs(bi.responses[:, 0]).max() > 5e-3  # a flexible deck: the compliance matters
    assert np.abs(uni.contact - bi.contact).max() <= 1e-10 * np.abs(bi.contact).max()
    assert np.all(np.abs(uni.responses - bi.responses).max(axis=0) <= 1e-10 * np.abs(bi.responses).max(axis=0))


def test_compiled_and_numpy_steps_agree_on_the_paper_bridge():
    sc = scenario.load("paper")
    bridge, _ = factory.make_bridge(sc)
    args = (bridge, factory.make_train(sc), factory.make_track(sc, bridge), factory.make_passage(sc),
            factory.monitored_responses(sc, bridge))
    assert CoupledSolver(*args, CoupledOptions(dt=0.01))._compiled is not None
    fast = solve_coupled(*args, CoupledOptions(dt=0.01))
    ref = solve_coupled(*args, CoupledOptions(dt=0.01, kernel="numpy"))
    _agree(fast, ref, 1e-8)


def test_wilson_and_unknown_kernels():
    s = simple_beam(25.0, 10, 2.87e9, 2.9, 1.0e3, 2303.0)
    args = (linearise(s, None), train_from_vehicles([moving_force(1e5)]), make_irregularity({"kind": "none"}, 0, 25.0),
            Passage(30.0), section_responses(s.section("mid"), ("deflection",)))
    assert CoupledSolver(*args, CoupledOptions(integrator="wilson"))._compiled is None  # numpy steps Wilson
    assert CoupledSolver(*args, CoupledOptions())._compiled is not None
    with pytest.raises(ValueError, match="kernel = 'fortran': expected one of compiled, numpy"):
        CoupledOptions(kernel="fortran")
