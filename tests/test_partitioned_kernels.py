"""The bridge FMU's compiled step (models/solvers/partitioned_kernels.py) against the numpy
reference of BridgeStepper and ResponseRecorder, and the cache of compiled code by content."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from trainbridge.models import jit
from trainbridge.models.bridge.linear import LinearBridge, linearise
from trainbridge.models.bridge.modal_bridge import Reduction, make_operator
from trainbridge.models.bridge.responses import section_responses
from trainbridge.models.presets.beams import continuous_beam
from trainbridge.models.solvers.partitioned import BridgeStepper
from trainbridge.models.solvers.recorder import ResponseRecorder

pytestmark = pytest.mark.skipif(not jit.available(), reason="numba is not installed")

REDUCTIONS = [Reduction(), Reduction("modal", cutoff_hz=40.0), Reduction("modal", cutoff_hz=40.0, static_correction=False)]


class _Sine:
    """r = a sin(x / l) and its derivatives (m, -, 1/m): a track under the wheels."""

    def evaluate(self, x):
        a, ell = 2e-3, 3.0
        return a * np.sin(x / ell), a / ell * np.cos(x / ell), -a / ell**2 * np.sin(x / ell)


@pytest.fixture(scope="module")
def beam() -> tuple[LinearBridge, object]:
    """A two-span continuous beam with Rayleigh damping (so that C is not zero)."""
    s = continuous_beam([12.0, 16.0], 14, 2.87e10, 0.9, 2.0, 9000.0, name="two_spans")
    b = linearise(s, None)
    from dataclasses import replace

    b = replace(b, C=(0.4 * b.M + 2e-4 * b.K).tocsc())
    return b, s


def _states(op, rng):
    state = tuple(rng.standard_normal(op.n) * 1e-3 for _ in range(3))
    for a in state:  # as the bridge FMU holds them
        a.setflags(write=False)
    return state


def _rel(a, b):
    return float(np.abs(np.asarray(a) - np.asarray(b)).max() / np.abs(np.asarray(b)).max())


@pytest.mark.parametrize("reduction", REDUCTIONS, ids=["full", "modal", "modal-no-correction"])
def test_compiled_step_is_the_numpy_step(beam, reduction):
    b, _ = beam
    op = make_operator(b, 0.002, "newmark", reduction)
    fast, ref = BridgeStepper(op, _Sine(), "compiled"), BridgeStepper(op, _Sine(), "numpy")
    assert fast.compiled and not ref.compiled
    rng = np.random.default_rng(7)
    state = _states(op, rng)
    hist_fast, hist_ref = fast.history(state), ref.history(state)
    for a, r in zip(hist_fast, hist_ref):
        assert _rel(a, r) < 1e-12
    # wheels on both spans, one past the far end and one exactly on the middle support
    x = np.array([30.5, 20.1, 12.0, 7.3, 1.2, -0.8])
    m_w = np.array([1800.0, 1800.0, 0.0, 2100.0, 2100.0, 2100.0])
    V = np.array([25.0, 25.0, 25.0, 25.0, 26.0, 26.0])
    A, bb = fast.wheel_map(hist_fast, x, V, m_w)
    A_ref, b_ref = ref.wheel_map(hist_ref, x, V, m_w)
    assert _rel(A, A_ref) < 1e-12 and _rel(bb, b_ref) < 1e-12
    F = rng.uniform(5e4, 1e5, len(x))
    F_c = (A @ F + bb)[3 * len(x):]
    for a, r in zip(fast.finish(state, hist_fast, x, F_c), ref.finish(state, hist_ref, x, F_c)):
        assert _rel(a, r) < 1e-12
    # the same calls with writeable arrays take another compiled signature and agree as well
    A2, b2 = fast.wheel_map(tuple(h.copy() for h in hist_fast), x.copy(), V, m_w.copy())
    np.testing.assert_array_equal(A2, A)
    np.testing.assert_array_equal(b2, bb)
    # the rail's side alone (the unilateral step's maps start from it): per block to rounding
    for a, r in zip(fast.rail_parts(hist_fast, x, V, m_w), ref.rail_parts(hist_ref, x, V, m_w)):
        assert a.shape == r.shape and _rel(a, r) < 1e-12
    Qk = fast.rail_parts(hist_fast, x, 25.0, m_w)[0]  # one speed for every wheel
    assert _rel(Qk, ref.rail_parts(hist_ref, x, 25.0, m_w)[0]) < 1e-12
    assert not Qk[[0, len(x), 2 * len(x)]].any()  # the wheel past the far end loads no deck


def test_a_singular_wheel_system_is_found():
    """``I + diag(m_w) H`` exactly singular (``m_w H = -I``): the inverse says so instead of dividing by zero."""
    from trainbridge.models.solvers import partitioned_kernels as kernels

    out, work = np.empty((2, 2)), np.empty((2, 2))
    assert not kernels._inverse(-np.eye(2), np.ones(2), work, out)
    H = np.array([[0.5, 0.2], [0.1, 0.3]])
    assert kernels._inverse(H, np.array([2.0, 3.0]), work, out)
    np.testing.assert_allclose(out, np.linalg.inv(np.eye(2) + np.diag([2.0, 3.0]) @ H), rtol=1e-14)


@pytest.mark.parametrize("reduction", REDUCTIONS, ids=["full", "modal", "modal-no-correction"])
def test_compiled_responses_are_the_recorders(beam, reduction):
    b, s = beam
    op = make_operator(b, 0.002, "newmark", reduction)
    responses = [*section_responses(s.section("mid1"), ("deflection", "moment", "shear")),
                 *section_responses(s.section("support1"), ("moment", "shear"))]
    rec = ResponseRecorder(b, responses, op)
    assert len(rec.correction) > 0  # section forces at element ends: the point-load correction applies
    rng = np.random.default_rng(3)
    d = rng.standard_normal(op.n) * 1e-3
    x = np.concatenate([rec.correction.span.mean(axis=1), [3.3, 25.0, 40.0]])  # inside corrected elements, elsewhere, off the deck
    F = rng.uniform(5e4, 1e5, len(x))
    one = rec.one(d, x, F)
    ref = rec(d[None], x[None], F[None])[0]
    assert _rel(one, ref) < 1e-12
    no_op = ResponseRecorder(b, responses) if reduction.kind == "none" else None
    if no_op is not None:  # without its operator the recorder takes the numpy path, to the same values
        assert _rel(no_op.one(d, x, F), ref) < 1e-12


_PROBE = textwrap.dedent("""
    import importlib, sys
    import numpy as np
    sys.path.insert(0, sys.argv[1])
    pkg = importlib.import_module("tbcopy")
    kernels = importlib.import_module("tbcopy.solvers.coupled_kernels")
    a = np.ones(4)
    h, v = np.empty(4), np.empty(4)
    from tbcopy.contact.compiled import StepCoefficients
    kernels._history(StepCoefficients(*([1.0] * 10)), a, a, a, h, v)
    print(sum(kernels._history.stats.cache_hits.values()), sum(kernels._history.stats.cache_misses.values()))
""")


def test_compiled_code_is_found_by_a_copy_in_another_folder(tmp_path):
    """A copy of the package unpacked elsewhere (an FMU's) loads the code compiled by an earlier copy."""
    src = Path(jit.__file__).parent
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    results = []
    for where in ("first", "second"):
        shutil.copytree(src, tmp_path / where / "tbcopy", ignore=shutil.ignore_patterns("__pycache__"))
        out = subprocess.run([sys.executable, "-c", _PROBE, str(tmp_path / where)], env=env, capture_output=True,
                             text=True, timeout=300)
        assert out.returncode == 0, out.stderr
        results.append(tuple(int(v) for v in out.stdout.split()))
    assert results[0] == (0, 1)  # compiled, and written to the cache
    assert results[1] == (1, 0)  # loaded: the second folder found the first one's code
    assert list((tmp_path / "cache" / "trainbridge").glob(f"tbcopy-{jit.package_digest()}/solvers/*.nbi"))


@pytest.mark.parametrize("reduction", REDUCTIONS[:2], ids=["full", "modal"])
def test_compiled_unilateral_settle_is_the_numpy_one(beam, reduction):
    """Six wheels on the two spans, some in the air at the start (one of them landing), forces that
    release others: the compiled active set (``unilateral_kernels.settle``) keeps the numpy one's
    set, its outputs and Jacobian (``A[:2 na]`` of the set kept) to rounding; a massless wheel
    turning tensile is refused by both with one message."""
    from trainbridge.models.contact.partitioned import resting_wheels

    b, _ = beam
    op = make_operator(b, 0.002, "newmark", reduction)
    fast, ref = BridgeStepper(op, _Sine(), "compiled"), BridgeStepper(op, _Sine(), "numpy")
    rng = np.random.default_rng(9)
    state = _states(op, rng)
    hist = ref.history(state)
    x = np.array([26.5, 20.1, 14.0, 7.3, 4.2, 1.2])
    V = np.full(6, 25.0)
    m_w = np.array([1800.0, 1800.0, 2100.0, 2100.0, 1500.0, 1500.0])
    z = ref.rail_parts(hist, x, V, m_w)[1]
    air, zw, zdw, zddw = resting_wheels(z, np.zeros(6), np.zeros(6))
    air = air.copy()
    air[[1, 4]] = True  # wheel 2 falls onto the rail, wheel 5 flies on well above it
    zw = zw.copy()
    zw[1], zw[4] = z[1] + 1e-5, z[4] + 5e-2
    zdw = zdw.copy()
    zdw[1] = -0.3
    wheels = (air, zw, zdw, zddw)
    seen = set()
    for F in (np.full(6, 6e4), np.array([6e4, 6e4, -4e4, 6e4, 6e4, 6e4]), rng.uniform(-2e4, 8e4, 6)):
        maps = ref.contact_maps(hist, x, V, m_w, wheels)
        got, want = fast.settle(maps, F, x), ref.settle(maps, F, x)
        np.testing.assert_array_equal(got[0], want[0])
        for g, r in zip(got[1].reshape(4, 6), want[1].reshape(4, 6)):  # z, zd, zdd, F_c
            np.testing.assert_allclose(g, r, rtol=1e-9, atol=1e-12 * np.abs(r).max())
        np.testing.assert_allclose(got[2], want[2], rtol=1e-9, atol=1e-12 * np.abs(want[2]).max())
        assert got[3] == want[3]
        seen.add(tuple(got[0].tolist()))
        assert fast.settle(maps, F, x, jacobian=False)[2] is None
    start = tuple(air.tolist())
    assert all(s != start and not s[1] for s in seen)  # every case switched wheels: wheel 2 landed
    massless = np.array([1800.0, 1800.0, 0.0, 2100.0, 1500.0, 1500.0])
    F = np.array([6e4, 6e4, -4e4, 6e4, 6e4, 6e4])
    messages = []
    for stepper in (fast, ref):
        with pytest.raises(ValueError, match=r"slot 3 at x = 14 m: its contact force .* N turns tensile") as info:
            stepper.settle(ref.contact_maps(hist, x, V, massless, resting_wheels(z, np.zeros(6), np.zeros(6))), F, x)
        messages.append(str(info.value).split(" N turns")[1])
    assert messages[0] == messages[1]
