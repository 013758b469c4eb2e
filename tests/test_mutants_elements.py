"""The element physics (bridge/elements) against closed forms and definitions worked out here:
a cantilever's flexibilities, the energies of the Hermite cubic (stiffness, geometric stiffness,
mass), the Ernst modulus and the sagging cable's secant law, the bars' and the corotational
beam's tangents by central differences, and rigid motions that strain nothing.
"""
from __future__ import annotations

import numpy as np
import pytest

from trainbridge.models.bridge.elements import (
    bar_internal,
    bar_tangent,
    beam_consistent_mass,
    beam_geometric_stiffness,
    beam_stiffness,
    corotational_beam,
    ernst_modulus,
    hermite,
    rotation,
    sagging_cable_force,
)

E, A, I, L = 2.1e11, 0.03, 2.0e-4, 3.5  # Pa, m^2, m^4, m


def cubic(q: np.ndarray, length: float) -> np.poly1d:
    """The cubic v(x) on [0, length] (m) with end values and slopes ``q = [v_i, phi_i, v_j, phi_j]``."""
    rows = [[0, 0, 0, 1], [0, 0, 1, 0], [length**3, length**2, length, 1], [3 * length**2, 2 * length, 1, 0]]
    return np.poly1d(np.linalg.solve(np.array(rows, dtype=float), q))


def integral(p: np.poly1d, length: float) -> float:
    """``int_0^length p(x) dx`` of a polynomial."""
    P = p.integ()
    return float(P(length) - P(0.0))


def test_the_cantilever_flexibilities_follow_from_the_beam_stiffness():
    k = beam_stiffness(E, A, I, L)
    free = [3, 4, 5]  # node i clamped
    flex = np.linalg.inv(k[np.ix_(free, free)])
    EI = E * I
    expected = np.array([[L / (E * A), 0.0, 0.0],
                         [0.0, L**3 / (3 * EI), L**2 / (2 * EI)],
                         [0.0, L**2 / (2 * EI), L / EI]])
    np.testing.assert_allclose(flex, expected, rtol=1e-12, atol=1e-22)
    # rigid motions: two translations and a rotation about node i (v = phi x)
    for mode in ([1, 0, 0, 1, 0, 0], [0, 1, 0, 0, 1, 0], [0, 0, 1, 0, L, 1]):
        np.testing.assert_allclose(k @ np.array(mode, dtype=float), 0.0, atol=1e-6 * np.abs(k).max())


@pytest.mark.parametrize("seed", [0, 1])
def test_the_geometric_stiffness_and_mass_are_the_energies_of_the_hermite_cubic(seed):
    rng = np.random.default_rng(seed)
    d = rng.standard_normal(6)  # [u_i, v_i, phi_i, u_j, v_j, phi_j]
    v = cubic(d[[1, 2, 4, 5]], L)
    u = np.poly1d([(d[3] - d[0]) / L, d[0]])  # the axial displacement is linear
    N, m = 3.0e6, 420.0
    assert d @ beam_geometric_stiffness(N, L) @ d == pytest.approx(N * integral(v.deriv() ** 2, L), rel=1e-12)
    assert d @ beam_consistent_mass(m, L) @ d == pytest.approx(m * integral(v**2 + u**2, L), rel=1e-12)
    bend = E * I * integral(v.deriv(2) ** 2, L) + E * A * integral(u.deriv() ** 2, L)
    assert d @ beam_stiffness(E, A, I, L) @ d == pytest.approx(bend, rel=1e-12)
    # no axial terms in the geometric stiffness
    assert not beam_geometric_stiffness(N, L)[[0, 3]].any()


def test_the_hermite_functions_interpolate_the_cubic_and_its_derivatives():
    q = np.array([0.3, -0.2, -0.1, 0.5])
    v = cubic(q, L)
    xi = np.linspace(0.0, 1.0, 9)
    N, dN, d2N = hermite(xi, L)
    np.testing.assert_allclose(N @ q, v(xi * L), atol=1e-14)
    np.testing.assert_allclose(dN @ q, v.deriv()(xi * L), atol=1e-14)
    np.testing.assert_allclose(d2N @ q, v.deriv(2)(xi * L), atol=1e-14)
    n0, _, _ = hermite(0.25, L)  # a scalar position: one row
    assert n0.shape == (4,)


def test_the_rotation_takes_global_components_to_the_element_axes():
    ang = 0.7
    c, s = np.cos(ang), np.sin(ang)
    T = rotation(c, s)
    np.testing.assert_allclose(T @ T.T, np.eye(6), atol=1e-15)
    along = np.array([c, s, 0.3, 2 * c, 2 * s, -0.1])  # translations along the axis, rotations
    np.testing.assert_allclose(T @ along, [1.0, 0.0, 0.3, 2.0, 0.0, -0.1], atol=1e-15)
    across = np.array([-s, c, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(T @ across, [0.0, 1.0, 0.0, 0.0, 0.0, 0.0], atol=1e-15)


def test_the_ernst_modulus_and_its_refusal():
    Ec, w, H, Ac, T = 1.95e11, 600.0, 240.0, 8.0e-3, 4.0e6
    assert ernst_modulus(Ec, w, H, Ac, T) == pytest.approx(Ec / (1 + (w * H) ** 2 * Ac * Ec / (12 * T**3)), rel=1e-15)
    with pytest.raises(ValueError) as err:
        ernst_modulus(Ec, w, H, Ac, 0.0)
    assert str(err.value) == "cable tension must be positive for the Ernst modulus, got T = 0.0 N"


@pytest.mark.parametrize("strain", [2.2e-3, 4e-3, 1.2e-2])
def test_the_sagging_cable_force_solves_the_secant_law_with_its_tangent(strain):
    Ec, w, H, Ac = 1.95e11, 600.0, 240.0, 8.0e-3
    N, dN = sagging_cable_force(strain, Ec, w, H, Ac)
    assert N == pytest.approx(ernst_modulus(Ec, w, H, Ac, N) * Ac * strain, rel=1e-12)
    h = 1e-7 * strain
    fd = (sagging_cable_force(strain + h, Ec, w, H, Ac)[0] - sagging_cable_force(strain - h, Ec, w, H, Ac)[0]) / (2 * h)
    assert dN == pytest.approx(fd, rel=1e-5)


def test_a_straight_cable_is_a_bar_and_a_slack_one_carries_nothing():
    Ec, Ac = 1.95e11, 8.0e-3
    assert sagging_cable_force(1e-3, Ec, 600.0, 0.0, Ac) == (Ec * Ac * 1e-3, Ec * Ac)  # vertical: no sag
    c = (600.0 * 240.0) ** 2 * Ac * Ec / 12.0
    s_min = 1.5 * (2 * c) ** (1 / 3)  # E A strain at the slack limit
    assert sagging_cable_force(0.999 * s_min / (Ec * Ac), Ec, 600.0, 240.0, Ac) == (0.0, 0.0)
    assert sagging_cable_force(-1e-3, Ec, 600.0, 240.0, Ac) == (0.0, 0.0)
    N, _ = sagging_cable_force(1.001 * s_min / (Ec * Ac), Ec, 600.0, 240.0, Ac)
    assert N > 0 and N + c / N**2 == pytest.approx(1.001 * s_min, rel=1e-12)


def bar_forces(pos: np.ndarray, L0: float, EA: float) -> np.ndarray:
    """Internal forces of :func:`bar_internal` at node positions ``pos = [x_i, y_i, x_j, y_j]`` (m)."""
    return bar_internal(L0, EA, pos[:2], pos[2:])[1]


def test_the_bar_force_and_its_tangent():
    EA, L0 = 1.5e9, 5.0
    pos = np.array([0.3, -0.2, 3.4, 4.1])
    N, f, l, c, s = bar_internal(L0, EA, pos[:2], pos[2:])
    d = pos[2:] - pos[:2]
    assert l == pytest.approx(np.hypot(*d), rel=1e-15) and (c, s) == pytest.approx(tuple(d / l), rel=1e-15)
    assert N == pytest.approx(EA * (l - L0) / L0, rel=1e-13)
    np.testing.assert_allclose(f, N * np.array([-c, -s, c, s]), rtol=1e-13)
    K = bar_tangent(EA / L0, N, l, c, s)
    h = 1e-6
    fd = np.column_stack([(bar_forces(pos + h * e, L0, EA) - bar_forces(pos - h * e, L0, EA)) / (2 * h)
                          for e in np.eye(4)])
    np.testing.assert_allclose(K, fd, rtol=1e-6, atol=1e-6 * np.abs(K).max())


def corot_forces(x0: np.ndarray, d: np.ndarray, props: tuple = (E, A, I)) -> np.ndarray:
    """Internal forces of :func:`corotational_beam` for initial nodes ``x0`` (2 x 2, m),
    displacements ``d`` (6,) and section ``props = (E, A, I)`` (Pa, m^2, m^4)."""
    ch = x0[1] - x0[0]
    L0, beta0 = float(np.hypot(*ch)), float(np.arctan2(ch[1], ch[0]))
    return corotational_beam(*props, L0, beta0, x0[0], x0[1], d[:3], d[3:])[0]


@pytest.mark.parametrize("props", [(E, A, I), (1.0, 1.0, 1.0)])  # unit properties: every term of one size
def test_the_corotational_beam_tangent_is_the_derivative_of_its_forces(props):
    x0 = np.array([[1.0, 2.0], [3.0, 4.5]])
    ch = x0[1] - x0[0]
    L0, beta0 = float(np.hypot(*ch)), float(np.arctan2(ch[1], ch[0]))
    d = np.array([0.01, -0.02, 0.03, -0.015, 0.04, -0.02])
    _, K, N = corotational_beam(*props, L0, beta0, x0[0], x0[1], d[:3], d[3:])
    h = 1e-7
    fd = np.column_stack([(corot_forces(x0, d + h * e, props) - corot_forces(x0, d - h * e, props)) / (2 * h)
                          for e in np.eye(6)])
    np.testing.assert_allclose(K, fd, rtol=1e-5, atol=1e-5 * np.abs(K).max())
    l = np.hypot(*(x0[1] + d[3:5] - x0[0] - d[:2]))
    assert N == pytest.approx(props[0] * props[1] * (l - L0) / L0, rel=1e-9)


def test_the_corotational_beam_is_the_linear_beam_for_small_motions():
    x0 = np.array([[0.0, 0.0], [2.0, 1.0]])
    ch = x0[1] - x0[0]
    L0 = float(np.hypot(*ch))
    T = rotation(ch[0] / L0, ch[1] / L0)
    k = T.T @ beam_stiffness(E, A, I, L0) @ T
    d = 1e-7 * np.array([0.3, -0.5, 0.2, 0.4, 0.1, -0.6])
    np.testing.assert_allclose(corot_forces(x0, d), k @ d, rtol=1e-5, atol=1e-6 * np.abs(k @ d).max())


@pytest.mark.parametrize("angle", [0.4, 2.0, 3.0, -3.0])
def test_a_rigid_rotation_of_the_corotational_beam_strains_nothing(angle):
    """Nodes turned by ``angle`` (rad) about node i, with the same rotation of the sections: no
    force, however large the angle (the local rotations are wrapped to (-pi, pi])."""
    x0 = np.array([[0.0, 0.0], [2.0, 1.0]])
    c, s = np.cos(angle), np.sin(angle)
    xj = np.array([[c, -s], [s, c]]) @ x0[1]
    d = np.array([0.0, 0.0, angle, *(xj - x0[1]), angle])
    np.testing.assert_allclose(corot_forces(x0, d), 0.0, atol=1e-12 * E * A)
    turned = d.copy()
    turned[[2, 5]] += 2 * np.pi  # a full turn more of both sections is the same state
    np.testing.assert_allclose(corot_forces(x0, turned), 0.0, atol=1e-12 * E * A)
