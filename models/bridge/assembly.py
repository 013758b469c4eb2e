"""Assembly of the bridge matrices into ``scipy.sparse`` and the constraint map.

Supports remove DOFs, ties make a slave DOF follow its master: both are applied by one sparse
map ``T`` with ``u_full = T @ u_reduced``, so ``K_r = T^T K T``, ``f_r = T^T f``.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .elements import (
    bar_tangent,
    beam_consistent_mass,
    beam_geometric_stiffness,
    beam_stiffness,
    rotation,
)
from .structure import Structure


def constraint_map(structure: Structure) -> sp.csr_matrix:
    """Sparse map from reduced to full DOFs, ``u_full = T @ u_red`` (n_dofs x n_free).

    A tie may follow another (chains of any length resolve to the DOF at their end); a restraint
    on any DOF of a chain restrains the whole chain.

    Raises
    ------
    ValueError
        For a support or tie at a node that does not exist, a tie of a DOF other than 0, 1, 2, a
        DOF tied twice, or ties that form a cycle.
    """
    n = structure.n_dofs
    fixed = np.zeros(n, dtype=bool)
    for s in structure.supports:
        if not 0 <= s.node < structure.n_nodes:
            raise ValueError(f"support at node {s.node} which does not exist")
        for d, f in enumerate(s.fixed):
            fixed[3 * s.node + d] |= bool(f)
    master = np.arange(n)
    for t in structure.ties:
        for node in (t.master, t.slave):
            if not 0 <= node < structure.n_nodes:
                raise ValueError(f"tie at node {node} which does not exist")
        for d in t.dofs:
            if d not in (0, 1, 2):
                raise ValueError(f"tie of DOF {d!r} between nodes {t.master} and {t.slave}: expected 0, 1 or 2")
            sd, md = 3 * t.slave + d, 3 * t.master + d
            if master[sd] != sd:
                raise ValueError(f"DOF {d} of node {t.slave} is tied twice")
            master[sd] = md
    # resolve chains of ties by pointer doubling: every DOF points at the end of its chain after
    # log2(n) rounds at most (a cycle never settles; it is found below)
    tied_to = master
    for _ in range(max(1, n.bit_length())):
        if np.array_equal(master[master], master):
            break
        master = master[master]
    looped = np.flatnonzero(tied_to[master] != master)  # a chain's end is tied itself: a cycle
    if len(looped):
        dof = int(looped[0])
        raise ValueError(f"ties form a cycle through DOF {dof % 3} of node {dof // 3}")
    # a restrained slave restrains its master; a restrained master has no column, so its slaves
    # (which take their master's) stay at zero
    np.logical_or.at(fixed, master, fixed.copy())
    independent = np.flatnonzero((master == np.arange(n)) & ~fixed)
    col = -np.ones(n, dtype=int)
    col[independent] = np.arange(len(independent))
    cols = col[master]
    rows = np.flatnonzero(cols >= 0)
    return sp.csr_matrix((np.ones(len(rows)), (rows, cols[rows])), shape=(n, len(independent)))


def _element_frame(coords: np.ndarray, i: int, j: int) -> tuple[float, float, float]:
    d = coords[j] - coords[i]
    L = float(np.hypot(d[0], d[1]))
    return L, d[0] / L, d[1] / L


def assemble_stiffness(
    structure: Structure,
    coords: np.ndarray | None = None,
    axial: np.ndarray | None = None,
    cable_modulus: np.ndarray | None = None,
) -> sp.csr_matrix:
    """Tangent stiffness in full DOFs: linear plus geometric stiffness from the axial forces.

    Parameters
    ----------
    structure : Structure
    coords : ndarray, optional
        Node coordinates to assemble in (the deformed dead-load geometry), m. Default: initial.
    axial : ndarray, optional
        Axial force per element (tension positive), N, for the geometric stiffness. Default: 0.
    cable_modulus : ndarray, optional
        Modulus per element used for cables (the Ernst modulus), Pa. Default: ``structure.E``.

    Returns
    -------
    scipy.sparse.csr_matrix
        n_dofs x n_dofs, N/m.
    """
    X = structure.coords if coords is None else coords
    N = np.zeros(structure.n_elements) if axial is None else axial
    Ec = structure.E if cable_modulus is None else cable_modulus
    rows, cols, vals = [], [], []
    for e in range(structure.n_elements):
        i, j = structure.conn[e]
        L, c, s = _element_frame(X, i, j)
        dofs = structure.element_dofs(e)
        if structure.kind[e] == "cable":
            k = bar_tangent(Ec[e] * structure.A[e] / L, N[e], L, c, s)
            dofs = dofs[[0, 1, 3, 4]]
        else:
            T = rotation(c, s)
            kl = beam_stiffness(structure.E[e], structure.A[e], structure.I[e], L)
            kl = kl + beam_geometric_stiffness(N[e], L)
            k = T.T @ kl @ T
        rows.append(np.repeat(dofs, len(dofs)))
        cols.append(np.tile(dofs, len(dofs)))
        vals.append(k.ravel())
    n = structure.n_dofs
    K = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    return K.tocsr()


def assemble_mass(structure: Structure, coords: np.ndarray | None = None) -> sp.csr_matrix:
    """Mass matrix in full DOFs: consistent for beams, lumped translational for cables (kg).

    Cables carry half their mass at each end in both directions: a bar has no rotational DOFs
    and its transverse (sag) dynamics are outside a single-bar model.
    """
    X = structure.coords if coords is None else coords
    rows, cols, vals = [], [], []
    for e in range(structure.n_elements):
        i, j = structure.conn[e]
        L, c, s = _element_frame(X, i, j)
        m = structure.mass_per_length[e]
        dofs = structure.element_dofs(e)
        if structure.kind[e] == "cable":
            half = 0.5 * m * L
            d = dofs[[0, 1, 3, 4]]
            rows.append(d)
            cols.append(d)
            vals.append(np.full(4, half))
        else:
            T = rotation(c, s)
            Me = T.T @ beam_consistent_mass(m, L) @ T
            rows.append(np.repeat(dofs, 6))
            cols.append(np.tile(dofs, 6))
            vals.append(Me.ravel())
    n = structure.n_dofs
    M = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    return M.tocsr()


def gravity_load(structure: Structure, g: float = 9.81) -> np.ndarray:
    """Consistent nodal loads of self weight in full DOFs (N, N m); gravity acts in -y.

    Beams receive the work-equivalent loads of a uniform load on their (possibly inclined) axis,
    cables half their weight at each end.
    """
    f = np.zeros(structure.n_dofs)
    for e in range(structure.n_elements):
        i, j = structure.conn[e]
        L, c, s = _element_frame(structure.coords, i, j)
        w = structure.mass_per_length[e] * g  # N per metre of member
        dofs = structure.element_dofs(e)
        if structure.kind[e] == "cable":
            f[dofs[1]] -= 0.5 * w * L
            f[dofs[4]] -= 0.5 * w * L
            continue
        # local components of the load (0, -w): axial -w s, transverse -w c
        wa, wt = -w * s, -w * c
        fl = np.array([wa * L / 2, wt * L / 2, wt * L**2 / 12, wa * L / 2, wt * L / 2, -wt * L**2 / 12])
        f[dofs] += rotation(c, s).T @ fl
    return f


def reduce(T: sp.csr_matrix, A: sp.spmatrix) -> sp.csc_matrix:
    """``T^T A T`` as CSC (ready for factorisation)."""
    return (T.T @ A @ T).tocsc()
