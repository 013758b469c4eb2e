"""The response recorder against the simple beam's static closed forms.

A state that is the static response to wheel loads must give the textbook deflection and moment
of a simply supported beam, whether the bridge is the full FE model or a modal one: with one
retained mode the recorder has to add the truncated modes' static response (the modal bridge's
static correction), and without it the moment at midspan is far off. The loads sit between nodes
(one on the element that carries the monitored section) and two wheels load each step.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from trainbridge.models.bridge.linear import linearise
from trainbridge.models.bridge.modal_bridge import Reduction, make_operator
from trainbridge.models.bridge.responses import section_responses
from trainbridge.models.presets.beams import simple_beam
from trainbridge.models.solvers.recorder import ResponseRecorder

L, E, I, MU = 25.0, 2.87e9, 2.9, 2303.0
# two steps of two wheels each: positions (m) between nodes of 2.5 m elements, forces (N, downward)
X = np.array([[3.1, 11.3], [17.3, 21.9]])
F = np.array([[1.0e5, 2.5e5], [3.0e5, 0.5e5]])


def _simple_beam_midspan(a: float, P: float) -> tuple[float, float]:
    """Midspan deflection (m, up positive) and sagging moment (N m) of a simply supported beam of
    span L under a downward point load P at ``a`` (Roark; by symmetry for a load right of mid)."""
    a = min(a, L - a)  # the midspan response of a load at a equals that of one at L - a
    deflection = -P * a * (3 * L**2 - 4 * a**2) / (48 * E * I)
    return deflection, P * a / 2


def _expected() -> np.ndarray:
    out = np.zeros((len(X), 2))
    for k in range(len(X)):
        for a, P in zip(X[k], F[k]):
            out[k] += _simple_beam_midspan(a, P)
    return out


@pytest.fixture(scope="module")
def beam():
    s = simple_beam(L, 10, E, I, 1.0e3, MU)
    return linearise(s, None), section_responses(s.section("mid"), ("deflection", "moment"))


def _load(bridge, x: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Consistent nodal loads (reduced DOFs) of downward wheel forces ``f`` at ``x``."""
    pts = bridge.deck_interpolation(x)
    load = np.zeros(bridge.n + 1)  # the last entry collects restrained DOFs
    np.add.at(load, pts.index, -f[:, None] * pts.N)
    return load[:-1]


def test_the_full_models_static_state_gives_the_beams_closed_form(beam):
    b, responses = beam
    rec = ResponseRecorder(b, responses)
    K = b.K.tocsc()
    d = np.array([spla.spsolve(K, _load(b, x, f)) for x, f in zip(X, F)])
    want = _expected()
    np.testing.assert_allclose(rec(d, X, F), want, rtol=1e-8)
    # the point-load correction matters: the load at 11.3 m lies on the element that carries the section (10 to 12.5 m)
    assert np.abs(np.asarray(rec.R @ d.T).T[0, 1] - want[0, 1]) > 1e-3 * want[0, 1]


@pytest.mark.parametrize("modes", [1, 2])
def test_a_modal_static_state_plus_the_static_correction_gives_the_closed_form(beam, modes):
    """The modal state ``Omega^-2 Phi^T f`` of the retained modes: the recorder's block call and
    its one-state call each give the closed form to 1e-8, with one mode or two."""
    b, responses = beam
    op = make_operator(b, 1e-3, "newmark", Reduction("modal", modes=modes))
    phi, w2 = op.basis.shapes, op.basis.omega**2
    q = np.array([(phi.T @ _load(b, x, f)) / w2 for x, f in zip(X, F)])
    rec = ResponseRecorder(b, responses, op)
    want = _expected()
    np.testing.assert_allclose(rec(q, X, F), want, rtol=1e-8)
    for k in range(len(X)):
        np.testing.assert_allclose(rec.one(q[k], X[k], F[k]), want[k], rtol=1e-8)
    # a single wheel (one-dimensional positions of one step) as well
    one_by_one = rec(q[:1], X[:1, :1], F[:1, :1]) + rec(q[:1] * 0, X[:1, 1:], F[:1, 1:])
    np.testing.assert_allclose(one_by_one, want[:1], rtol=1e-8)


def test_without_the_static_correction_the_recorder_keeps_the_retained_modes_only(beam):
    """``static_correction=False``: the responses are those of the full model's recorder at the
    physical displacements ``Phi q`` of the retained modes, and one mode alone misses the midspan
    moment by more than 5 %: the correction is what closes the gap in the test above."""
    b, responses = beam
    op = make_operator(b, 1e-3, "newmark", Reduction("modal", modes=1, static_correction=False))
    phi, w2 = op.basis.shapes, op.basis.omega**2
    q = np.array([(phi.T @ _load(b, x, f)) / w2 for x, f in zip(X, F)])
    bare = ResponseRecorder(b, responses, op)
    assert bare.residual is None
    got, want = bare(q, X, F), _expected()
    np.testing.assert_allclose(got, ResponseRecorder(b, responses)(q @ phi.T, X, F), rtol=1e-10)
    assert np.all(np.abs(got[:, 1] - want[:, 1]) > 5e-2 * want[:, 1])
    np.testing.assert_allclose(bare.one(q[1], X[1], F[1]), got[1], rtol=1e-12)
