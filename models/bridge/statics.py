"""Dead-load state: cable pretensions, nonlinear static analysis, linearisation for dynamics.

Method (the paper does not publish its pretensions):

1. Pretensions by bounded linear least squares: with cables at the Ernst modulus of a trial
   tension, find the cable forces ``T >= T_min`` that minimise the deck's vertical and the tower
   tops' horizontal displacements under self weight (unit pretension = a pair of equal and
   opposite forces along the chord). Done twice, the second time with the Ernst modulus at the
   first solution.
2. Nonlinear static analysis (Newton-Raphson, corotational beams, cables as bars whose unstressed
   length is set from the pretension and whose Ernst modulus follows the prevailing tension: the
   secant law ``N = E_eq(N) A strain`` is solved exactly at each evaluation, with its consistent
   tangent, so the iteration converges quadratically).
3. Linearisation about that state: linear + geometric stiffness with the dead-load axial forces in
   the deformed geometry, cables at ``E_eq`` of their dead-load tension.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.optimize import lsq_linear

from .assembly import assemble_stiffness, constraint_map, gravity_load, reduce
from .elements import corotational_beam, ernst_modulus, sagging_cable_force
from .structure import Structure

log = logging.getLogger(__name__)


class StaticsError(RuntimeError):
    """The dead-load solve failed (no convergence, slack cable, singular structure)."""


@dataclass(frozen=True)
class StaticsOptions:
    """Options of the dead-load analysis.

    Attributes
    ----------
    g : float
        Gravity, m/s^2.
    tolerance : float
        Newton-Raphson convergence: ``||R|| <= tolerance * ||f_ext||`` (reduced DOFs, 2-norm).
    max_iterations : int
        Newton-Raphson iteration limit.
    min_stress, max_stress : float
        Bounds of the cable stress under dead load in the pretension fit, Pa.
    """

    g: float = 9.81
    tolerance: float = 1e-7
    max_iterations: int = 60
    min_stress: float = 100e6
    max_stress: float = 1200e6
    regularisation: float = 30.0


@dataclass(frozen=True)
class DeadLoadState:
    """Equilibrium under permanent load (results, kept apart from the model).

    Attributes
    ----------
    displacement : ndarray, shape (n_dofs,)
        Full-DOF displacements from the unstressed geometry, m, rad.
    coords : ndarray, shape (n_nodes, 2)
        Deformed node coordinates, m.
    axial_force : ndarray, shape (n_elements,)
        Axial force per element, N, tension positive (cable tensions for cables).
    cable_modulus : ndarray, shape (n_elements,)
        Ernst modulus at the dead-load tension for cables, ``E`` for beams, Pa.
    pretension : ndarray, shape (n_elements,)
        Cable forces of the fit (force at zero displacement), N.
    reactions : ndarray, shape (n_dofs,)
        Support reactions (nonzero at restrained DOFs), N, N m.
    iterations : int
        Newton-Raphson iterations used.
    residual : float
        Final relative residual.
    """

    displacement: np.ndarray
    coords: np.ndarray
    axial_force: np.ndarray
    cable_modulus: np.ndarray
    pretension: np.ndarray
    reactions: np.ndarray
    iterations: int
    residual: float

    def cable_tension(self, structure: Structure) -> dict[int, float]:
        """Tension per cable number, N."""
        return {int(structure.cable_no[e]): float(self.axial_force[e]) for e in structure.cable_elements}


def _ernst_all(structure: Structure, tension: np.ndarray, g: float, coords: np.ndarray) -> np.ndarray:
    """Equivalent modulus per element: Ernst for cables at ``tension``, E for beams."""
    E = structure.E.astype(float).copy()
    for e in structure.cable_elements:
        i, j = structure.conn[e]
        H = abs(coords[j, 0] - coords[i, 0])
        T = tension[e]
        if not T > 0:
            raise StaticsError(
                f"cable {int(structure.cable_no[e])} goes slack under dead load (T = {T:.4g} N); "
                "the structure cannot carry its weight with these pretensions"
            )
        E[e] = ernst_modulus(structure.E[e], structure.mass_per_length[e] * g, H, structure.A[e], T)
    return E


def fit_pretensions(structure: Structure, options: StaticsOptions = StaticsOptions()) -> np.ndarray:
    """Cable forces that keep the deck level and the towers plumb under self weight (N per element).

    Bounded least squares on the linear model (see module docstring). Targets: vertical
    displacement of every deck node and horizontal displacement of every tower-top node.
    """
    cables = structure.cable_elements
    if len(cables) == 0:
        return np.zeros(structure.n_elements)
    T = constraint_map(structure)
    f_g = gravity_load(structure, options.g)
    deck_nodes = np.unique(structure.conn[structure.deck_elements].ravel())
    targets = list(3 * deck_nodes + 1)
    tops = _tower_tops(structure)
    targets += list(3 * tops)
    targets = np.array(targets)
    A = structure.A[cables]
    lo, hi = options.min_stress * A, options.max_stress * A
    T0 = np.clip(_balance_estimate(structure, cables, options.g), lo, hi)
    tension = np.zeros(structure.n_elements)
    tension[cables] = T0
    for _ in range(2):
        Eq = _ernst_all(structure, tension, options.g, structure.coords)
        K = reduce(T, assemble_stiffness(structure, cable_modulus=Eq))
        lu = spla.splu(K)
        P = np.zeros((structure.n_dofs, len(cables)))
        for k, e in enumerate(cables):
            i, j = structure.conn[e]
            d = structure.coords[j] - structure.coords[i]
            ev = d / np.hypot(*d)
            P[3 * i : 3 * i + 2, k] = ev  # a tensioned cable pulls its ends together
            P[3 * j : 3 * j + 2, k] = -ev
        U = T @ lu.solve(np.asfortranarray((T.T @ np.column_stack([f_g, P]))))
        u_g, U_p = U[targets, 0], U[targets, 1:]
        # Displacements in units of u_ref; a light Tikhonov pull towards the equilibrium estimate
        # keeps the fit unique and smooth where displacements alone leave it undetermined.
        u_ref, lam = 1e-3, options.regularisation
        lhs = np.vstack([U_p * T0 / u_ref, lam * np.eye(len(cables))])
        rhs = np.concatenate([-u_g / u_ref - U_p @ T0 / u_ref, np.zeros(len(cables))])
        res = lsq_linear(lhs, rhs, bounds=(lo / T0 - 1.0, hi / T0 - 1.0), max_iter=5000)
        t = T0 * (1.0 + res.x)
        tension[cables] = t
    resid = np.abs(u_g + U_p @ t).max()
    log.info("pretension fit: %d cables, %.3g..%.3g MN, max target displacement %.3g m (linear)",
             len(cables), t.min() / 1e6, t.max() / 1e6, resid)
    return tension


def _balance_estimate(structure: Structure, cables: np.ndarray, g: float) -> np.ndarray:
    """First estimate of cable forces: each cable lifts the deck weight of its tributary length.

    The vertical component of a cable carries the deck weight between the midpoints to its
    neighbouring anchor nodes (N per cable, in ``cables`` order).
    """
    deck = structure.deck_elements
    ends = structure.coords[structure.conn[deck], 0]
    w = structure.mass_per_length[deck] * g
    out = np.zeros(len(cables))
    deck_node_x = {int(n): structure.coords[n, 0] for n in structure.conn[deck].ravel()}
    # a stay's deck end may be either of its nodes (a bridge file lists them in any order)
    xa = np.array(sorted({deck_node_x[int(n)] for e in cables for n in structure.conn[e] if int(n) in deck_node_x}))
    for k, e in enumerate(cables):
        i, j = structure.conn[e]
        dnode, tnode = (i, j) if int(i) in deck_node_x else (j, i)
        x = structure.coords[dnode, 0]
        pos = np.searchsorted(xa, x)
        left = 0.5 * (x + xa[pos - 1]) if pos > 0 else x
        right = 0.5 * (x + xa[pos + 1]) if pos + 1 < len(xa) else x
        # deck weight over [left, right]
        lo = np.clip(ends[:, 0], left, right)
        hi = np.clip(ends[:, 1], left, right)
        W = float(np.sum(w * (hi - lo)))
        d = structure.coords[tnode] - structure.coords[dnode]
        sin = abs(d[1]) / np.hypot(*d)
        out[k] = W / sin
    return out


def _tower_tops(structure: Structure) -> np.ndarray:
    """Highest node of each tower (elements whose group starts with 'tower')."""
    tops = []
    towers = sorted({g for g in structure.group if g.startswith("tower")})
    by_x: dict[float, int] = {}
    for e, g in enumerate(structure.group):
        if g.startswith("tower"):
            for n in structure.conn[e]:
                x = round(float(structure.coords[n, 0]), 6)
                if x not in by_x or structure.coords[n, 1] > structure.coords[by_x[x], 1]:
                    by_x[x] = int(n)
    tops = list(by_x.values()) if towers else []
    return np.array(sorted(tops), dtype=int)


def _internal(structure: Structure, u: np.ndarray, L0: np.ndarray, g: float, beta0: np.ndarray):
    """Internal force vector, tangent (full DOFs) and axial forces at displacement ``u``."""
    X0 = structure.coords
    n = structure.n_dofs
    f = np.zeros(n)
    rows, cols, vals = [], [], []
    Nax = np.zeros(structure.n_elements)
    for e in range(structure.n_elements):
        i, j = structure.conn[e]
        dofs = structure.element_dofs(e)
        if structure.kind[e] == "cable":
            xi = X0[i] + u[3 * i : 3 * i + 2]
            xj = X0[j] + u[3 * j : 3 * j + 2]
            d = xj - xi
            l = float(np.hypot(d[0], d[1]))
            c, s = d[0] / l, d[1] / l
            N, dN = sagging_cable_force(
                (l - L0[e]) / L0[e], structure.E[e], structure.mass_per_length[e] * g, abs(d[0]), structure.A[e]
            )
            fe = N * np.array([-c, -s, c, s])
            ev = np.array([c, s])
            ee = np.outer(ev, ev)
            k2 = dN / L0[e] * ee + N / l * (np.eye(2) - ee)
            ke = np.block([[k2, -k2], [-k2, k2]])
            dofs = dofs[[0, 1, 3, 4]]
        else:
            fe, ke, N = corotational_beam(
                structure.E[e], structure.A[e], structure.I[e], L0[e], beta0[e],
                X0[i], X0[j], u[3 * i : 3 * i + 3], u[3 * j : 3 * j + 3],
            )
        Nax[e] = N
        f[dofs] += fe
        rows.append(np.repeat(dofs, len(dofs)))
        cols.append(np.tile(dofs, len(dofs)))
        vals.append(ke.ravel())
    K = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()
    return f, K, Nax


def solve_dead_load(
    structure: Structure,
    options: StaticsOptions = StaticsOptions(),
    pretension: np.ndarray | None = None,
) -> DeadLoadState:
    """Nonlinear static equilibrium under self weight and cable pretensions.

    Parameters
    ----------
    structure : Structure
    options : StaticsOptions
    pretension : ndarray, optional
        Cable force per element at zero displacement, N. Default: :func:`fit_pretensions`.

    Raises
    ------
    StaticsError
        If Newton-Raphson does not converge within ``options.max_iterations``, a cable goes slack or
        the stiffness is singular.
    """
    if pretension is None:
        pretension = fit_pretensions(structure, options)
    T = constraint_map(structure)
    f_ext = gravity_load(structure, options.g)
    L = structure.lengths
    d = structure.coords[structure.conn[:, 1]] - structure.coords[structure.conn[:, 0]]
    beta0 = np.arctan2(d[:, 1], d[:, 0])
    cab = structure.is_cable
    tension = np.where(cab, pretension, 0.0)
    Eq = _ernst_all(structure, tension, options.g, structure.coords)
    # unstressed cable length: the pretension is the force at the undeformed chord length
    L0 = L.copy()
    L0[cab] = L[cab] / (1.0 + tension[cab] / (Eq[cab] * structure.A[cab]))
    u = np.zeros(structure.n_dofs)
    fnorm = np.linalg.norm(T.T @ f_ext)
    if fnorm == 0:
        fnorm = 1.0
    rel = np.inf
    du_norm = np.inf
    for it in range(1, options.max_iterations + 1):
        f_int, K, Nax = _internal(structure, u, L0, options.g, beta0)
        R = T.T @ (f_ext - f_int)
        rel = np.linalg.norm(R) / fnorm
        log.debug("dead load NR iteration %d: residual %.3e", it, rel)
        if rel <= options.tolerance:
            break
        if np.any(Nax[cab] <= 0) and it > 3:
            e = int(np.flatnonzero(cab)[np.argmin(Nax[cab])])
            raise StaticsError(
                f"cable {int(structure.cable_no[e])} goes slack in the dead-load solve (iteration {it}); "
                "the pretensions cannot hold the structure"
            )
        try:
            du = spla.spsolve(reduce(T, K), R)
        except RuntimeError as exc:  # singular factor
            raise StaticsError(f"singular stiffness in dead-load iteration {it}: {exc}") from exc
        if not np.all(np.isfinite(du)):
            raise StaticsError(f"dead-load iteration {it} produced non-finite displacements (unstable structure?)")
        u = u + T @ du
    else:
        raise StaticsError(
            f"dead-load Newton-Raphson did not converge in {options.max_iterations} iterations "
            f"(relative residual {rel:.3e}, tolerance {options.tolerance:.1e})"
        )
    f_int, _, Nax = _internal(structure, u, L0, options.g, beta0)
    if np.any(Nax[cab] <= 0):
        e = int(np.flatnonzero(cab)[np.argmin(Nax[cab])])
        raise StaticsError(f"cable {int(structure.cable_no[e])} goes slack under dead load (T = {Nax[e]:.4g} N)")
    coords = structure.coords + u.reshape(-1, 3)[:, :2]
    # reactions live on restrained DOFs (rows of T that are empty); tied DOFs carry tie forces
    restrained = np.asarray(abs(T).sum(axis=1)).ravel() == 0
    reactions = np.where(restrained, f_int - f_ext, 0.0)
    log.info("dead load converged in %d iterations (residual %.2e)", it, rel)
    return DeadLoadState(
        displacement=u, coords=coords, axial_force=Nax, cable_modulus=_ernst_all(structure, np.where(cab, Nax, 1.0), options.g, coords),
        pretension=tension, reactions=reactions, iterations=it, residual=float(rel),
    )


def tangent_stiffness(structure: Structure, state: DeadLoadState | None) -> sp.csr_matrix:
    """Linearised stiffness about the dead-load state (full DOFs, N/m).

    Linear + geometric stiffness with the dead-load axial forces, in the deformed geometry,
    cables at their Ernst modulus. With ``state=None``: the linear stiffness of the unloaded model.
    """
    if state is None:
        return assemble_stiffness(structure)
    return assemble_stiffness(
        structure, coords=state.coords, axial=state.axial_force, cable_modulus=state.cable_modulus
    )
