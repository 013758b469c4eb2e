"""The bridge FE model against closed forms (statics, vibration, stability, cables) and its
constraint map (supports, ties and their errors)."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse.linalg as spla

from trainbridge.models.bridge.assembly import (
    assemble_mass,
    assemble_stiffness,
    constraint_map,
    gravity_load,
    reduce,
)
from trainbridge.models.bridge.elements import (
    beam_geometric_stiffness,
    corotational_beam,
    ernst_modulus,
    sagging_cable_force,
)
from trainbridge.models.bridge.linear import build_bridge, linearise
from trainbridge.models.bridge.modal import natural_modes, rayleigh_from_modes, rayleigh_ratio
from trainbridge.models.bridge.responses import (
    Response,
    influence_lines,
    response_matrix,
    section_responses,
)
from trainbridge.models.bridge.statics import StaticsError, StaticsOptions, solve_dead_load
from trainbridge.models.bridge.structure import Structure, Support, Tie
from trainbridge.models.presets.beams import continuous_beam, simple_beam
from trainbridge.models.presets.paper import paper_bridge, paper_damping

E, I, A, m = 2.0e11, 4.0e-4, 5.0e-2, 400.0


def cantilever(L=6.0, n=16) -> Structure:
    xs = np.linspace(0, L, n + 1)
    return Structure(
        name="cantilever", coords=np.column_stack([xs, 0 * xs]),
        conn=np.column_stack([np.arange(n), np.arange(1, n + 1)]), kind=("beam",) * n,
        E=np.full(n, E), A=np.full(n, A), I=np.full(n, I), mass_per_length=np.full(n, m),
        group=("deck",) * n, cable_no=np.zeros(n, dtype=int), supports=(Support(0, (True, True, True)),),
        deck_elements=np.arange(n),
    )


def static_solve(s: Structure, f_full: np.ndarray, axial=None) -> np.ndarray:
    T = constraint_map(s)
    K = reduce(T, assemble_stiffness(s, axial=axial))
    return T @ spla.spsolve(K, T.T @ f_full)


def test_simply_supported_point_and_uniform_load():
    L = 12.0
    s = simple_beam(L, 20, E, I, A, m)
    f = np.zeros(s.n_dofs)
    f[3 * 10 + 1] = -1.0e4  # midspan node
    u = static_solve(s, f)
    assert u[3 * 10 + 1] == pytest.approx(-1.0e4 * L**3 / (48 * E * I), rel=1e-10)
    u = static_solve(s, gravity_load(s, 9.81))
    w = m * 9.81
    assert u[3 * 10 + 1] == pytest.approx(-5 * w * L**4 / (384 * E * I), rel=1e-10)
    assert u[2] == pytest.approx(-w * L**3 / (24 * E * I), rel=1e-10)  # end rotation


def test_cantilever_tip_load():
    L, P = 6.0, 2.0e3
    s = cantilever(L)
    f = np.zeros(s.n_dofs)
    f[3 * 16 + 1] = -P
    u = static_solve(s, f)
    assert u[3 * 16 + 1] == pytest.approx(-P * L**3 / (3 * E * I), rel=1e-10)
    assert u[3 * 16 + 2] == pytest.approx(-P * L**2 / (2 * E * I), rel=1e-10)


def test_simply_supported_frequencies_within_half_percent():
    L = 25.0
    s = simple_beam(L, 20, 2.87e9, 2.9, 1.0e3, 2303.0)  # large A: axial modes far above bending
    b = linearise(s, None)
    f_exact = [n**2 * np.pi / (2 * L**2) * np.sqrt(2.87e9 * 2.9 / 2303.0) for n in (1, 2, 3)]
    np.testing.assert_allclose(b.frequencies_hz[:3], f_exact, rtol=5e-3)
    assert b.frequencies_hz[0] == pytest.approx(4.78, abs=0.01)  # Yang & Yau's bridge


def test_euler_buckling_from_geometric_stiffness():
    L = 8.0
    s = simple_beam(L, 10, E, I, A, m)
    T = constraint_map(s)
    K = reduce(T, assemble_stiffness(s)).toarray()
    Kg = reduce(T, assemble_stiffness(s, axial=np.full(s.n_elements, -1.0))).toarray() - K
    lam = sla.eigvals(K, -Kg)
    lam = np.sort(np.real(lam[np.isfinite(lam) & (np.real(lam) > 0)]))
    assert lam[0] == pytest.approx(np.pi**2 * E * I / L**2, rel=1e-2)


def test_geometric_stiffness_is_symmetric_and_linear_in_N():
    g1 = beam_geometric_stiffness(1.0, 3.0)
    np.testing.assert_allclose(g1, g1.T)
    np.testing.assert_allclose(beam_geometric_stiffness(-7.5, 3.0), -7.5 * g1)


@pytest.mark.parametrize("ratio", [0.3, 0.6])
def test_p_delta_amplification_of_a_beam_column(ratio):
    """Cantilever under axial compression P and tip load H: delta = H (tan kL - kL) / (P k)."""
    L, H = 6.0, 1.0e3
    s = cantilever(L, 16)
    Pcr = np.pi**2 * E * I / (4 * L**2)
    P = ratio * Pcr
    f = np.zeros(s.n_dofs)
    f[3 * 16 + 1] = H
    u = static_solve(s, f, axial=np.full(s.n_elements, -P))
    k = np.sqrt(P / (E * I))
    exact = H * (np.tan(k * L) - k * L) / (P * k)
    assert u[3 * 16 + 1] == pytest.approx(exact, rel=2e-3)
    assert u[3 * 16 + 1] / (H * L**3 / (3 * E * I)) > 1.0 / (1.0 - ratio) * 0.95  # amplified


def test_ernst_modulus_hand_value():
    # E = 200 GPa, w = 0.236 t/m * 9.81 = 2315.16 N/m, H = 200 m, A = 0.0301 m^2, T = 10 MN:
    # (wH)^2 A E / (12 T^3) = (463 032)^2 * 0.0301 * 2e11 / 1.2e22 = 0.107557 -> E_eq = 180.58 GPa
    assert ernst_modulus(200e9, 0.236e3 * 9.81, 200.0, 0.0301, 10e6) == pytest.approx(180.58e9, rel=1e-4)
    with pytest.raises(ValueError, match="tension must be positive"):
        ernst_modulus(200e9, 1.0, 1.0, 1.0, 0.0)


def test_sagging_cable_law_is_the_ernst_secant_law():
    Ec, w, Hc, Ac = 200e9, 2000.0, 150.0, 0.02
    for strain in (2e-3, 3e-3):
        N, dN = sagging_cable_force(strain, Ec, w, Hc, Ac)
        assert N > 0
        assert N == pytest.approx(ernst_modulus(Ec, w, Hc, Ac, N) * Ac * strain, rel=1e-12)
        h = 1e-9
        fd = (sagging_cable_force(strain + h, Ec, w, Hc, Ac)[0] - sagging_cable_force(strain - h, Ec, w, Hc, Ac)[0]) / (2 * h)
        assert dN == pytest.approx(fd, rel=1e-5)
    assert sagging_cable_force(1e-9, Ec, w, Hc, Ac)[0] == 0.0  # slack


def test_corotational_beam_rigid_rotation_and_tangent():
    xi, xj = np.array([0.0, 0.0]), np.array([3.0, 0.0])
    a = 0.7
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    dj = np.r_[R @ xj - xj, a]
    f, _, N = corotational_beam(E, A, I, 3.0, 0.0, xi, xj, np.r_[0.0, 0.0, a], dj)
    assert np.abs(f).max() < 1e-3 and abs(N) < 1e-3
    di, dj = np.array([1e-3, 2e-3, 0.01]), np.array([-2e-3, 5e-3, -0.02])
    f0, K, _ = corotational_beam(E, A, I, 3.0, 0.0, xi, xj, di, dj)
    d = np.r_[di, dj]
    h = 1e-8
    Kfd = np.column_stack([
        (corotational_beam(E, A, I, 3.0, 0.0, xi, xj, *np.split(d + h * np.eye(6)[c], 2))[0]
         - corotational_beam(E, A, I, 3.0, 0.0, xi, xj, *np.split(d - h * np.eye(6)[c], 2))[0]) / (2 * h)
        for c in range(6)
    ])
    np.testing.assert_allclose(K, Kfd, rtol=1e-5, atol=1e-6 * np.abs(K).max())


#: Regression pin: the three lowest frequencies (Hz) of the reconstructed paper bridge under its dead
#: load, as computed on 2026-12-24 (the README's ``modes paper`` table); not a verified value.
PAPER_BRIDGE_HZ = (0.523753, 0.589245, 1.129902)


def test_rayleigh_constants_of_two_ratios_against_hand_values():
    """zeta = alpha / (2 w) + beta w / 2 at w = 2 and 4 rad/s, both 5 %: alpha = 2 zeta w1 w2 / (w1 + w2)
    = 0.1 x 8 / 6 = 0.133333 1/s and beta = 2 zeta / (w1 + w2) = 0.1 / 6 = 0.0166667 s (the
    frequencies are given in Hz, w / 2 pi)."""
    a, b = rayleigh_from_modes(2.0 / (2 * np.pi), 4.0 / (2 * np.pi), 0.05, 0.05)
    assert a == pytest.approx(0.1333333, rel=1e-6) and b == pytest.approx(0.01666667, rel=1e-6)
    # at w = 3 rad/s: 0.133333 / 6 + 0.0166667 x 3 / 2 = 0.0222222 + 0.025; at w = 1: 0.0666667 + 0.0083333
    np.testing.assert_allclose(rayleigh_ratio(0.1333333, 0.01666667, np.array([3.0, 1.0]) / (2 * np.pi)),
                               [0.0472222, 0.075], rtol=1e-5)
    a, b = rayleigh_from_modes(0.35, 0.60, 0.02, 0.04)  # and two different ratios read back
    np.testing.assert_allclose(rayleigh_ratio(a, b, [0.35, 0.60]), [0.02, 0.04])


def test_influence_lines_simple_and_continuous_beam():
    L = 10.0
    s = simple_beam(L, 20, E, I, A, m)
    b = linearise(s, None)
    x = np.linspace(0, L, 41)
    il = influence_lines(b, section_responses(s.section("mid"), ("moment", "deflection", "shear")), x)
    np.testing.assert_allclose(il[0], np.where(x <= L / 2, x / 2, (L - x) / 2), atol=1e-9)
    a = np.minimum(x, L - x)
    np.testing.assert_allclose(il[1], -a * (3 * L**2 - 4 * a**2) / (48 * E * I), rtol=1e-9, atol=1e-15)
    left = x < L / 2  # shear just left of midspan: -x/L for loads left of it, (L - x)/L right of it
    np.testing.assert_allclose(il[2][left], -x[left] / L, atol=1e-9)
    np.testing.assert_allclose(il[2][x > L / 2], (L - x[x > L / 2]) / L, atol=1e-9)
    # two equal spans: moment over the middle support for a unit load at a in span 1
    c = continuous_beam([L, L], 20, E, I, A, m)
    bc = linearise(c, None)
    a = np.linspace(0, L, 37)
    rc = [Response("moment", "support1", c.section("support1").element, 1.0)]
    np.testing.assert_allclose(influence_lines(bc, rc, a)[0], -a * (L**2 - a**2) / (4 * L**2), atol=1e-9)


def test_dead_load_equilibrium_of_the_paper_bridge():
    s = paper_bridge()
    state = solve_dead_load(s)
    W = -gravity_load(s)[1::3].sum()
    assert state.reactions[1::3].sum() == pytest.approx(W, rel=1e-6)
    assert abs(state.reactions[0::3].sum()) < 1e-6 * W
    # moment about the origin: reactions balance the weight's moment
    f = gravity_load(s)
    xy = state.coords  # equilibrium holds in the deformed geometry
    mom_load = np.sum(xy[:, 0] * f[1::3] - xy[:, 1] * f[0::3] + f[2::3])
    r = state.reactions
    mom_reac = np.sum(xy[:, 0] * r[1::3] - xy[:, 1] * r[0::3] + r[2::3])
    assert mom_reac + mom_load == pytest.approx(0.0, abs=1e-6 * W * 750)
    assert state.residual <= StaticsOptions().tolerance


def test_paper_bridge_counts_tensions_and_frequencies():
    s = paper_bridge()
    assert int((s.cable_no > 0).sum()) == 88 and sorted(s.cable_no[s.cable_no > 0]) == list(range(1, 89))
    groups = {g: sum(1 for x in s.group if x == g) for g in set(s.group)}
    assert groups["deck_side"] == 48 and groups["deck_main"] == 46
    assert groups["tower_anchorage_C"] == 21 and groups["tower_below_anchors_C"] == 2 and groups["tower_below_deck_C"] == 3
    # cable j mirrors 89 - j (Table 1 symmetry)
    for j in (1, 22, 23, 44):
        a, b = s.cable_element(j), s.cable_element(89 - j)
        xa = s.coords[s.conn[a], 0]
        xb = s.coords[s.conn[b], 0]
        np.testing.assert_allclose(np.sort(xa), np.sort(750.0 - xb), atol=1e-9)
        assert s.A[a] == s.A[b]
    b, state = build_bridge(s, paper_damping(1))
    T = np.array(list(state.cable_tension(s).values()))
    assert len(T) == 88 and T.min() > 0
    # regression pin (not verification): the reconstruction's lowest modes
    np.testing.assert_allclose(b.frequencies_hz[:3], PAPER_BRIDGE_HZ, rtol=1e-5)
    # against the paper (Table 3, the two lowest frequencies): the second within 2 %; the first is
    # 1.50 times the paper's 0.35 Hz, a known difference of the reconstruction (README)
    assert b.frequencies_hz[1] == pytest.approx(0.60, rel=0.02)
    assert b.frequencies_hz[0] / 0.35 == pytest.approx(1.496, abs=1e-3)


def test_modes_paper_prints_the_dead_load_the_damping_and_the_modes(capsys):
    """``trainbridge modes paper``: the damping of case 2, half of Table 3's bridge constants
    (alpha = 0.0040 / 2 1/s, beta = 0.0200 / 2 s); the modes and cable tensions of the
    reconstruction (regression pins, as the README's table prints them); periods 1 / f."""
    from trainbridge.orchestrator.cli import main

    assert main(["modes", "paper", "--count", "3"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "Rayleigh damping: alpha = 0.002 1/s, beta = 0.01 s" in lines
    assert "  cable tensions       5.80 .. 21.20 MN" in lines  # regression pin
    table = lines[lines.index("mode  frequency (Hz)  period (s)") + 1:]
    rows = [[float(x) for x in line.split()] for line in table]
    assert [r[0] for r in rows] == [1, 2, 3]
    np.testing.assert_allclose([r[1] for r in rows], PAPER_BRIDGE_HZ, atol=5e-5)  # printed to 4 decimals
    np.testing.assert_allclose([r[2] for r in rows], 1 / np.array(PAPER_BRIDGE_HZ), atol=5e-4)


def test_slack_cable_is_a_clear_error():
    s = paper_bridge()
    tiny = np.where(s.is_cable, 1.0, 0.0)  # 1 N pretension: the stays cannot hold the deck
    with pytest.raises(StaticsError, match="slack|did not converge"):
        solve_dead_load(s, StaticsOptions(max_iterations=15), pretension=tiny)


def test_mass_matrix_total_mass():
    s = paper_bridge()
    M = assemble_mass(s)
    ux = np.zeros(s.n_dofs)
    ux[0::3] = 1.0
    assert ux @ M @ ux == pytest.approx(float(np.sum(s.mass_per_length * s.lengths)), rel=1e-12)


def test_natural_modes_reject_mechanisms():
    s = simple_beam(10.0, 4, E, I, A, m)
    s2 = Structure(**{**s.__dict__, "supports": (Support(0, (False, True, False)), Support(4, (False, True, False)))})
    T = constraint_map(s2)
    with pytest.raises(ValueError, match="mechanism"):
        natural_modes(reduce(T, assemble_stiffness(s2)), reduce(T, assemble_mass(s2)), 3)


def test_deck_end_rounding_is_on_the_deck_for_bridge_and_track():
    """A wheel a rounding error past the deck end counts as on it, for the deck and the rail alike."""
    from trainbridge.models.track.registry import make_irregularity

    s = simple_beam(10.0, 4, E, I, A, m)
    b = linearise(s, None)
    irr = make_irregularity({"kind": "sine", "amplitude": 0.005, "wavelength": 3.0}, 0.0, 10.0)
    x = np.array([10.0, np.nextafter(10.0, 11.0), 10.0 + 1e-3, -1e-12])
    on = b.deck_interpolation(x).on
    r, r1, _ = irr.evaluate(x)
    assert on.tolist() == [True, True, False, True]
    assert r1[0] == pytest.approx(r1[1], rel=1e-9) and r1[0] != 0.0 and r1[2] == 0.0


def test_deck_table_gives_the_shape_functions_of_deck_interpolation():
    """The per-step interpolation of a partitioned bridge (``deck_table``) against the reference
    ``deck_interpolation``: inside elements, at nodes, at the deck ends, off the deck."""
    from trainbridge.models.bridge.deck_table import DeckTable
    from trainbridge.models.bridge.operator import BridgeOperator

    b = linearise(continuous_beam((12.0, 18.0, 12.0), 5, 3.0e10, 2.0, 1.0, 1.0e4), None)
    op = BridgeOperator(b, 0.005)
    table = DeckTable.of(b, op.dmap)
    x0, x1 = b.x_range
    rng = np.random.default_rng(3)
    cases = [rng.uniform(x0, x1, 32), np.r_[x0, x1, 12.0, 30.0, np.nextafter(12.0, 0.0)],
             np.r_[x0 - 5.0, 7.0, x1 + 1.0, -1.0e6]]
    for x in cases:
        ref, got = b.deck_interpolation(x), table.at(x)
        valid = ref.index < b.n
        for q, S in enumerate((ref.N, ref.dN, ref.d2N)):
            np.testing.assert_allclose(got.S[q], np.where(valid, S, 0.0), rtol=1e-12, atol=1e-12)
        assert np.array_equal(got.index[valid], ref.index[valid])
        dd = op.dmap[ref.index]
        assert np.array_equal((got.local + got.lo)[valid], dd[valid])  # the window holds every touched DOF
        if valid.any():
            assert got.lo == dd[valid].min() and got.hi == dd[valid].max() + 1
        assert np.all((got.local >= 0) & (got.local < got.width))


# --- the constraint map: supports, ties and the errors they raise ---


def four_element_beam(**changes) -> Structure:
    """A 10 m simple beam of 4 elements (nodes 0..4, 15 DOFs; pinned at 0, roller at 4) with
    ``changes`` to its fields."""
    s = simple_beam(10.0, 4, E, I, A, m)
    return Structure(**{**s.__dict__, **changes})


def restrained_dofs(T) -> list[int]:
    """Full DOFs that no reduced DOF moves (rows of ``T`` without an entry)."""
    return np.flatnonzero(np.diff(T.tocsr().indptr) == 0).tolist()


def test_a_support_at_the_last_node_is_kept_and_one_past_it_is_an_error():
    s = four_element_beam()
    assert s.supports[-1].node == s.n_nodes - 1 == 4
    T = constraint_map(s)
    assert T.shape == (15, 12) and restrained_dofs(T) == [0, 1, 13]
    for node in (5, -1):
        bad = four_element_beam(supports=(*s.supports, Support(node, (False, True, False))))
        with pytest.raises(ValueError, match=rf"^support at node {node} which does not exist$"):
            constraint_map(bad)


def test_two_supports_at_one_node_restrain_the_union_of_their_dofs():
    """A pin and a rotational restraint at node 0 make a clamp: the 10 m cantilever's tip
    deflection under P is P L^3 / (3 E I) (m)."""
    L, P = 10.0, 2.0e3
    s = four_element_beam(supports=(Support(0, (True, True, False)), Support(0, (False, False, True))))
    T = constraint_map(s)
    assert T.shape == (15, 12) and restrained_dofs(T) == [0, 1, 2]
    f = np.zeros(s.n_dofs)
    f[3 * 4 + 1] = -P
    u = T @ spla.spsolve(reduce(T, assemble_stiffness(s)), T.T @ f)
    assert u[3 * 4 + 1] == pytest.approx(-P * L**3 / (3 * E * I), rel=1e-10)


def test_a_dof_tied_twice_is_an_error_naming_the_dof_and_the_node():
    s = four_element_beam(ties=(Tie(1, 3, (0, 1)), Tie(2, 3, (1,))))
    with pytest.raises(ValueError, match=r"^DOF 1 of node 3 is tied twice$"):
        constraint_map(s)


def test_a_restraint_on_either_end_of_a_tie_holds_both():
    """Node 3 follows node 2 vertically. A vertical support under the slave (node 3) or under
    the master (node 2) holds both uy (DOFs 10 and 7); the other DOFs stay free."""
    s = four_element_beam()
    T = constraint_map(four_element_beam(ties=(Tie(2, 3, (1,)),)))
    assert T.shape == (15, 11) and restrained_dofs(T) == [0, 1, 13]
    np.testing.assert_array_equal(T[10].toarray(), T[7].toarray())  # the slave follows the master
    for node in (3, 2):
        bearing = Support(node, (False, True, False))
        tied = four_element_beam(ties=(Tie(2, 3, (1,)),), supports=(*s.supports, bearing))
        T = constraint_map(tied)
        assert T.shape == (15, 10) and restrained_dofs(T) == [0, 1, 7, 10, 13], node



def _tied_beam(links: int, close: bool = False) -> Structure:
    """A simple beam of ``links + 2`` elements whose interior nodes 2 .. links + 1 follow node 1
    vertically through a chain of ``links`` ties (each node tied to the one before it)."""
    s = simple_beam(10.0, links + 2, E, I, A, m)
    ties = [Tie(master=k, slave=k + 1, dofs=(1,)) for k in range(1, links + 1)]
    if close:  # node 1 tied back to the end of the chain
        ties.append(Tie(master=links + 1, slave=1, dofs=(1,)))
    return Structure(**{**s.__dict__, "ties": tuple(ties)})


@pytest.mark.parametrize("links", [3, 16, 17, 40])
def test_tie_chains_of_any_length_follow_their_end(links):
    """However long the chain, every tied node moves vertically with node 1, the free end of the
    chain: one reduced DOF for all of them, none of them restrained."""
    T = constraint_map(_tied_beam(links)).toarray()
    vertical = T[[3 * k + 1 for k in range(1, links + 2)]]
    assert np.count_nonzero(vertical[0]) == 1
    np.testing.assert_array_equal(vertical, np.broadcast_to(vertical[0], vertical.shape))


def test_tie_cycles_and_bad_ties_are_named():
    with pytest.raises(ValueError, match="ties form a cycle through DOF 1 of node"):
        constraint_map(_tied_beam(3, close=True))
    s = four_element_beam()
    with pytest.raises(ValueError, match="tie at node 7 which does not exist"):
        constraint_map(Structure(**{**s.__dict__, "ties": (Tie(master=0, slave=7, dofs=(1,)),)}))
    with pytest.raises(ValueError, match="tie of DOF 3 between nodes 0 and 1: expected 0, 1 or 2"):
        constraint_map(Structure(**{**s.__dict__, "ties": (Tie(master=0, slave=1, dofs=(3,)),)}))
