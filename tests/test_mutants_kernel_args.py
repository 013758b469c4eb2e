"""The arrays handed to the compiled kernels (solvers/kernel_args) have the dtypes their named
tuples document: int64 indices and float64 values, whatever the dtype of what they are made from.
The kernels are compiled (and cached on disk) for those types; an index array of floats would
still compute, through another compiled copy, but is not what the docstrings promise."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp

from trainbridge.models.bridge.linear import DECK_END_TOLERANCE, linearise
from trainbridge.models.bridge.modal_bridge import Reduction, make_operator
from trainbridge.models.bridge.responses import PointLoadCorrection, section_responses
from trainbridge.models.presets.beams import simple_beam
from trainbridge.models.solvers.kernel_args import Correction, MapWork, csr_arrays, deck_arrays


def test_csr_arrays_drop_zeros_and_hold_int64_indices_and_float64_values():
    A = np.array([[0, 2, 0], [3, 0, 0], [0, 0, 0], [1, 0, 4]])  # integers, one empty row
    for given in (A, sp.csr_matrix(A), sp.coo_matrix(A)):
        c = csr_arrays(given)
        assert c.indptr.dtype == np.int64 and c.indices.dtype == np.int64 and c.data.dtype == np.float64
        np.testing.assert_array_equal(c.indptr, [0, 1, 2, 2, 4])
        np.testing.assert_array_equal(c.indices, [1, 0, 0, 2])
        np.testing.assert_array_equal(c.data, [2.0, 3.0, 1.0, 4.0])
    explicit = sp.csr_matrix((np.array([0.0, 5.0]), np.array([0, 2]), np.array([0, 2, 2])), shape=(2, 3))
    c = csr_arrays(explicit)  # a stored zero is dropped
    np.testing.assert_array_equal(c.indptr, [0, 1, 1])
    np.testing.assert_array_equal(c.indices, [2])
    np.testing.assert_array_equal(c.data, [5.0])


def test_the_deck_and_the_correction_reach_the_kernels_as_int64_indices_and_float64_values():
    s = simple_beam(25.0, 10, 2.87e9, 2.9, 1.0e3, 2303.0)
    b = linearise(s, None)
    op = make_operator(b, 1e-3, "newmark", Reduction("modal", modes=2))
    deck = deck_arrays(b, op.dmap.astype(np.int32))
    assert deck.index.dtype == np.int64 and deck.dmap.dtype == np.int64 and deck.ends.dtype == np.float64
    np.testing.assert_array_equal(deck.dmap, op.dmap)
    np.testing.assert_array_equal(deck.index, b.deck_index)
    np.testing.assert_array_equal(deck.ends, b.deck_ends)
    assert deck.n == b.n and type(deck.n) is int and deck.tol == DECK_END_TOLERANCE
    corr = PointLoadCorrection.of(b, section_responses(s.section("mid"), ("deflection", "moment", "shear")))
    c = Correction.of(corr)
    assert len(c.rows) and c.rows.dtype == np.int64 and c.column.dtype == np.int64
    assert c.span.dtype == np.float64 and c.sign.dtype == np.float64 and c.span.shape == (len(c.rows), 2)
    np.testing.assert_array_equal(c.rows, corr.rows)
    np.testing.assert_array_equal(c.column, corr.column)
    np.testing.assert_array_equal(c.span.ravel(), np.ravel(corr.span))
    np.testing.assert_array_equal(c.sign, corr.sign)


def test_correction_and_deck_of_integer_data_become_float64():
    """Spans, signs and deck ends given as integers (a beam on a 2 m grid, unit signs) reach the
    kernels as float64, contiguous, at the same values."""
    s = simple_beam(20.0, 10, 2.87e9, 2.9, 1.0e3, 2303.0)
    b = linearise(s, None)
    ends = b.deck_ends.astype(np.int64)
    np.testing.assert_array_equal(ends, b.deck_ends)  # exactly on the grid
    deck = deck_arrays(dataclasses.replace(b, deck_ends=ends), np.arange(b.n + 1))
    assert deck.ends.dtype == np.float64 and deck.ends.flags.c_contiguous
    np.testing.assert_array_equal(deck.ends, ends)
    given = PointLoadCorrection(rows=np.array([0, 2], dtype=np.int32), span=np.array([[8, 10], [10, 12]]),
                                column=np.array([1, 3], dtype=np.int32), sign=np.array([1, -1]))
    c = Correction.of(given)
    assert c.span.dtype == np.float64 and c.sign.dtype == np.float64 and c.rows.dtype == np.int64
    np.testing.assert_array_equal(c.span, [[8.0, 10.0], [10.0, 12.0]])
    np.testing.assert_array_equal(c.sign, [1.0, -1.0])
    flat = Correction.of(dataclasses.replace(given, span=np.array([8.0, 10.0, 10.0, 12.0])))  # (n_c, 2) from flat
    np.testing.assert_array_equal(flat.span, c.span)


@pytest.mark.parametrize("na, n_dd", [(1, 7), (4, 30)])
def test_the_partitioned_steps_work_space_has_the_shapes_the_kernels_index(na, n_dd):
    """numba does not check bounds: a work array shorter than the kernels index is written past
    its end without an error, so its shapes are held to those the kernels document
    (``coupled_kernels``: ``Y`` (na, n_dd + 1), the transposed ``Yt`` down to row ``n_dd``, ``u``
    (n_dd + 1), ``Q`` (3, na, na), deck values ``dv`` (n_dd + 1, 3) for ``d*, hv, ha``, ``P3`` (3, na,
    3); one row of :class:`StepRows`; ``H`` (3, na, na), the contact matrix (na, na), rhs (na))."""
    w = MapWork.of(na, n_dd)
    shapes = {"dd": (1, na, 4), "S": (1, 3, na, 4), "window": (1, 2), "Y": (na, n_dd + 1), "Yt": (n_dd + 1, na),
              "Q": (3, na, na), "dv": (n_dd + 1, 3), "P3": (3, na, 3), "H": (3, na, na), "M": (na, na),
              "rhs": (na,), "u": (n_dd + 1,)}
    assert {k: getattr(w, k).shape for k in MapWork._fields} == shapes
    assert {k for k in MapWork._fields if getattr(w, k).dtype == np.int64} == {"dd", "window"}
    assert all(getattr(w, k).dtype == np.float64 for k in MapWork._fields if k not in ("dd", "window"))
