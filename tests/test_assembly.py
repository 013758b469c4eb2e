"""The constraint map ``u_full = T @ u_red``: supports, ties and the errors they raise."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from trainbridge.models.bridge.assembly import assemble_stiffness, constraint_map, reduce
from trainbridge.models.bridge.structure import Structure, Support, Tie
from trainbridge.models.presets.beams import simple_beam

E, I, A, m = 2.0e11, 4.0e-4, 5.0e-2, 400.0


def beam(**changes) -> Structure:
    """A 10 m simple beam of 4 elements (nodes 0..4, 15 DOFs; pinned at 0, roller at 4) with
    ``changes`` to its fields."""
    s = simple_beam(10.0, 4, E, I, A, m)
    return Structure(**{**s.__dict__, **changes})


def restrained(T) -> list[int]:
    """Full DOFs that no reduced DOF moves (rows of ``T`` without an entry)."""
    return np.flatnonzero(np.diff(T.tocsr().indptr) == 0).tolist()


def test_a_support_at_the_last_node_is_kept_and_one_past_it_is_an_error():
    s = beam()
    assert s.supports[-1].node == s.n_nodes - 1 == 4
    T = constraint_map(s)
    assert T.shape == (15, 12) and restrained(T) == [0, 1, 13]
    for node in (5, -1):
        bad = beam(supports=(*s.supports, Support(node, (False, True, False))))
        with pytest.raises(ValueError, match=rf"^support at node {node} which does not exist$"):
            constraint_map(bad)


def test_two_supports_at_one_node_restrain_the_union_of_their_dofs():
    """A pin and a rotational restraint at node 0 make a clamp: the 10 m cantilever's tip
    deflection under P is P L^3 / (3 E I) (m)."""
    L, P = 10.0, 2.0e3
    s = beam(supports=(Support(0, (True, True, False)), Support(0, (False, False, True))))
    T = constraint_map(s)
    assert T.shape == (15, 12) and restrained(T) == [0, 1, 2]
    f = np.zeros(s.n_dofs)
    f[3 * 4 + 1] = -P
    u = T @ spla.spsolve(reduce(T, assemble_stiffness(s)), T.T @ f)
    assert u[3 * 4 + 1] == pytest.approx(-P * L**3 / (3 * E * I), rel=1e-10)


def test_a_dof_tied_twice_is_an_error_naming_the_dof_and_the_node():
    s = beam(ties=(Tie(1, 3, (0, 1)), Tie(2, 3, (1,))))
    with pytest.raises(ValueError, match=r"^DOF 1 of node 3 is tied twice$"):
        constraint_map(s)


def test_a_restraint_on_either_end_of_a_tie_holds_both():
    """Node 3 follows node 2 vertically. A vertical support under the slave (node 3) or under
    the master (node 2) holds both uy (DOFs 10 and 7); the other DOFs stay free."""
    s = beam()
    T = constraint_map(beam(ties=(Tie(2, 3, (1,)),)))
    assert T.shape == (15, 11) and restrained(T) == [0, 1, 13]
    np.testing.assert_array_equal(T[10].toarray(), T[7].toarray())  # the slave follows the master
    for node in (3, 2):
        tied = beam(ties=(Tie(2, 3, (1,)),), supports=(*s.supports, Support(node, (False, True, False))))
        T = constraint_map(tied)
        assert T.shape == (15, 10) and restrained(T) == [0, 1, 7, 10, 13], node
