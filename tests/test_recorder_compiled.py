"""The recorder's one-state path: compiled where numba is available, and the same responses as
the block path whatever the dtype, layout or write flag of the state handed to it."""
from __future__ import annotations

import numpy as np
import pytest

from trainbridge.models import jit
from trainbridge.models.bridge.linear import linearise
from trainbridge.models.bridge.modal_bridge import Reduction, make_operator
from trainbridge.models.bridge.responses import section_responses
from trainbridge.models.presets.beams import simple_beam
from trainbridge.models.solvers import partitioned_kernels
from trainbridge.models.solvers.recorder import ResponseRecorder

L = 25.0


@pytest.fixture(scope="module")
def beam():
    s = simple_beam(L, 10, 2.87e9, 2.9, 1.0e3, 2303.0)
    return linearise(s, None), section_responses(s.section("mid"), ("deflection", "moment", "shear"))


def _state(n: int) -> np.ndarray:
    """A smooth made-up state (m, or modal coordinates) with no zero entry."""
    return 1e-3 * np.cos(np.arange(n) + 0.3)


@pytest.mark.skipif(not jit.available(), reason="numba is not installed")
@pytest.mark.parametrize("reduction", [Reduction(), Reduction("modal", modes=2)])
def test_one_state_is_computed_by_the_compiled_kernel(beam, reduction, monkeypatch):
    """With an operator and numba, :meth:`ResponseRecorder.one` calls the compiled
    ``responses`` kernel (once per call) and agrees with the block path."""
    b, responses = beam
    calls = []
    kernel = partitioned_kernels.responses

    def spy(*args):
        calls.append(len(args))
        return kernel(*args)

    monkeypatch.setattr(partitioned_kernels, "responses", spy)
    op = make_operator(b, 1e-3, "newmark", reduction)
    rec = ResponseRecorder(b, responses, op)
    d, x, F = _state(op.n), np.array([4.2, 11.3]), np.array([1.5e5, 0.7e5])
    got = [rec.one(d, x, F) for _ in range(2)]
    assert calls == [9, 9]
    want = rec(d[None], x[None], F[None])[0]
    for g in got:
        np.testing.assert_allclose(g, want, rtol=1e-12, atol=1e-15 * np.abs(want).max())


@pytest.mark.parametrize("reduction", [None, Reduction(), Reduction("modal", modes=2)])
def test_one_state_of_any_dtype_or_write_flag_gives_the_same_responses(beam, reduction):
    """Integer positions and forces, single-precision or read-only arrays, after a call with
    float64 ones (whose compiled entry point the recorder keeps): each gives the float64 answer,
    computed at the same values (the block path of the float64 arrays)."""
    b, responses = beam
    op = None if reduction is None else make_operator(b, 1e-3, "newmark", reduction)
    rec = ResponseRecorder(b, responses, op)
    n = b.n if op is None else op.n
    d, x, F = _state(n), np.array([4.0, 11.0]), np.array([150000.0, 70000.0])
    want = rec(d[None], x[None], F[None])[0]
    tol = dict(rtol=1e-12, atol=1e-15 * np.abs(want).max())
    np.testing.assert_allclose(rec.one(d, x, F), want, **tol)
    np.testing.assert_allclose(rec.one(d, [4, 11], [150000, 70000]), want, **tol)
    np.testing.assert_allclose(rec.one(d, x.astype(np.int64), F.astype(np.int64)), want, **tol)
    d32 = d.astype(np.float32)
    want32 = rec(d32.astype(float)[None], x[None], F[None])[0]
    np.testing.assert_allclose(rec.one(d32, x.astype(np.float32), F.astype(np.float32)), want32, **tol)
    frozen = [a.copy() for a in (d, x, F)]
    for a in frozen:
        a.setflags(write=False)
    np.testing.assert_allclose(rec.one(*frozen), want, **tol)
    np.testing.assert_allclose(rec.one(d[::-1][::-1], x, F), want, **tol)  # a view is as good as a copy
    one_by_one = rec.one(d, x[:1], F[:1]) + rec.one(0 * d, x[1:], F[1:])  # another wheel count
    np.testing.assert_allclose(one_by_one, want, **tol)


@pytest.mark.parametrize("reduction", [Reduction(), Reduction("modal", modes=3)])
def test_wheels_on_the_first_and_last_deck_elements_give_the_block_paths_responses(beam, reduction):
    """Wheels within a few cm of both ends, where the deck window reaches the first and the last
    deck DOF (and the padded one past it): the one-state path, called repeatedly with one, two
    and four wheels, agrees with the block path every time."""
    b, responses = beam
    op = make_operator(b, 1e-3, "newmark", reduction)
    rec = ResponseRecorder(b, responses, op)
    d = _state(op.n)
    for x in ([0.02, L - 0.03], [L - 1e-3], [0.0, 0.5, L - 0.5, L], [L - 2.4, L - 1e-9]):
        x = np.array(x)
        F = 1e5 * (1.0 + np.arange(len(x)))
        want = rec(d[None], x[None], F[None])[0]
        for _ in range(3):
            np.testing.assert_allclose(rec.one(d, x, F), want, rtol=1e-12, atol=1e-15 * np.abs(want).max())
