"""The Python side of the served bridge step (models/solvers/served_bridge.py, served_irregularity.py):
the C-callable functions as a C caller sees them, the layouts of the flat arrays, the context's
checks, and the flat description of each irregularity. The compiled bodies themselves are held
to the partitioned kernels and their numpy reference in tests/test_served_bridge.py."""
from __future__ import annotations

import ctypes

import numpy as np
import pytest
import test_served_bridge as TS  # tests/test_served_bridge.py: the beam case and its buffers

from trainbridge.models import jit
from trainbridge.models.solvers import served_bridge as sb
from trainbridge.models.solvers import served_irregularity as si
from trainbridge.models.track.registry import make_irregularity

needs_numba = pytest.mark.skipif(not jit.available(), reason="numba missing: no served bridge functions")
K = TS.K


@needs_numba
def test_each_function_is_compiled_once_with_its_c_signature(monkeypatch):
    monkeypatch.setattr(sb, "_CFUNCS", {})  # compiled (or loaded from the cache) here, not inherited
    bodies = {"step": "_step_body", "finish": "_finish_body", "complete": "_complete_body", "responses": "_responses_body"}
    for name in sb.FUNCTIONS:
        fn = sb._cfunc_of(name)
        assert fn._pyfunc.__name__ == bodies[name]
        args = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double] if name == "step" else [ctypes.c_void_p]
        assert list(fn.ctypes.argtypes) == args and fn.ctypes.restype is ctypes.c_int32
        assert fn._compiler.targetoptions == {"nogil": True, "fastmath": jit.FASTMATH}
        assert type(fn._cache).__name__ == "FunctionCache"  # cached on disk: a fresh FMU loads it
        assert sb._cfunc_of(name) is fn and sb._CFUNCS[name] is fn  # once per process
        assert sb.ServedBridge.address(name) == fn.address
    assert set(sb._CFUNCS) == set(sb.FUNCTIONS)


@needs_numba
def test_the_unilateral_step_is_compiled_once_with_the_step_signature(monkeypatch):
    from trainbridge.models.solvers import served_unilateral as su

    monkeypatch.setattr(su, "_CFUNC", [])
    first = su.address()
    fn = su._CFUNC[0]
    assert fn._pyfunc.__name__ == "unilateral_step_body" and su.address() == first == fn.address
    assert list(fn.ctypes.argtypes) == [ctypes.c_void_p, ctypes.c_double, ctypes.c_double]
    assert fn.ctypes.restype is ctypes.c_int32 and type(fn._cache).__name__ == "FunctionCache"
    assert fn._compiler.targetoptions == {"nogil": True, "fastmath": jit.FASTMATH}


def test_the_views_of_the_state_and_map_arrays_are_their_documented_parts():
    n, k = 7, 3
    lay = sb.BridgeLayout(n, k)
    work = np.arange(lay.size, dtype=float)
    at = lay.views(work)
    start = sb.HEADER
    for name, length in (("d", n), ("v", n), ("a", n), ("ha", n), ("hv", n), ("d_star", n)):
        view = getattr(at, name)
        assert view.shape == (length,) and view[0] == start, name
        start += length
    assert at.hah.shape == (2 * n,) and at.hah[0] == at.ha[0] and at.hah[-1] == at.hv[-1]
    for name in ("x", "F", "air", "wz", "wzd", "wzdd"):
        view = getattr(at, name)
        assert view.shape == (k,) and view[0] == start, name
        start += k
    assert start == lay.size
    maps = sb.MapLayout(n, k)
    cache = np.arange(maps.size, dtype=float)
    m = maps.views(cache)
    assert m.x.shape == (k,) and m.x[0] == sb.MAP_HEADER and m.v[0] == sb.MAP_HEADER + k
    assert m.hist.shape == (3 * n,) and m.A.shape == (4 * k, k) and m.b.shape == (4 * k,)
    assert m.A[0, 0] == m.hist[-1] + 1 and m.b[0] == m.A[-1, -1] + 1 and m.b[-1] == maps.factored - 1
    start = maps.factored
    for name, shape in (("H", (3, k, k)), ("lu", (k, k)), ("piv", (k,)), ("fb", (4 * k,)), ("J", (2 * k, k))):
        view = getattr(m, name)
        assert view.shape == shape and np.shares_memory(view, cache), name
        first = view.view(np.float64).flat[0] if view.dtype == np.int64 else view.flat[0]
        assert first == start, name
        start += view.size
    for name, length in (("wkey", 4 * k), ("whv", k), ("wha", k), ("jset", k)):
        view = getattr(m, name)
        assert view.shape == (length,) and view[0] == start, name
        start += length
    assert start == maps.size and m.piv.dtype == np.int64
    assert np.shares_memory(m.A, cache) and np.shares_memory(at.F, work)


def test_a_context_slot_holds_address_and_shape_and_refuses_other_arrays():
    ctx = np.zeros(sb.CTX_SIZE, dtype=np.int64)
    a = np.zeros((3, 4))
    sb._slot(ctx, 2, a)
    assert ctx[2 * sb.SLOT] == a.ctypes.data and list(ctx[2 * sb.SLOT + 1 : 2 * sb.SLOT + 3]) == [3, 4]
    for i in (np.zeros(3, dtype=np.int64), np.zeros(3, dtype=np.int32), np.zeros(3, dtype=np.bool_)):
        sb._slot(ctx, 0, i)
    sb._slot(ctx, 1, None)
    assert ctx[sb.SLOT] == 0
    message = "array 5 of the bridge context: expected C-contiguous float64 / int64 / int32 / bool"
    for bad in (np.zeros((4, 4))[:, ::2], np.zeros(3, dtype=np.float32), np.zeros((4, 4), dtype=np.int64).T):
        with pytest.raises(ValueError) as e:
            sb._slot(ctx, 5, bad)
        assert str(e.value) == message


@needs_numba
def test_the_served_bridge_checks_its_arrays_in_full():
    s = TS.Served(False)
    n_resp = s.rec.R.shape[0]
    assert s.served.h == TS.H and s.served.makes_maps
    with pytest.raises(ValueError) as e:
        sb.ServedBridge(s.ref, s.rec, s.work, s.cache, s.buf, None, None, K, 7 * K, s.m_w)
    assert str(e.value) == "served bridge functions need numba and a compiled bridge step"
    for work, cache in ((np.zeros(s.work.size + 1), s.cache), (s.work, np.zeros(s.cache.size - 1))):
        with pytest.raises(ValueError) as e:
            sb.ServedBridge(s.fast, s.rec, work, cache, s.buf, None, None, K, 7 * K, s.m_w)
        assert str(e.value) == "state or map array of another layout"
    # the buffer: the outputs' 7 K values and the responses from lazy_from, exactly enough is enough
    exact = np.zeros(7 * K + n_resp)
    sb.ServedBridge(s.fast, s.rec, s.work, s.cache, exact, None, None, K, 7 * K, s.m_w)
    for buf, lazy_from in ((np.zeros(7 * K + n_resp - 1), 7 * K), (np.zeros(7 * K - 1), 0)):
        with pytest.raises(ValueError) as e:
            sb.ServedBridge(s.fast, s.rec, s.work, s.cache, buf, None, None, K, lazy_from, s.m_w)
        assert str(e.value) == "value buffer too short for the outputs and responses"
    with pytest.raises(ValueError) as e:
        sb.ServedBridge(s.fast, s.rec, s.work, s.cache, s.buf, None, None, K, 7 * K, s.m_w[:-1])
    assert str(e.value) == f"m_w of shape ({K - 1},): expected ({K},)"


@needs_numba
def test_integer_wheelset_masses_and_an_own_irregularity_are_taken_as_they_should():
    """Masses given as integers step as the same masses in float; a user's irregularity class
    makes no maps in C (the step declines a new map, Python makes it)."""
    a, b = TS.Served(False), TS.Served(False)
    b.served = sb.ServedBridge(b.fast, b.rec, b.work, b.cache, b.buf, b.jac, b.ctl, K, 7 * K,
                               np.array([1500, 800, 2000, 900]))
    for s in (a, b):
        s.at.d[:], s.at.v[:], s.at.a[:] = s.op.initial_state()
        assert s.served.call("complete") == 0
        s.buf[: 3 * K] = TS.inputs(np.random.default_rng(3), 0)
        assert s.served.call("step", 0.0, TS.H) == 0
    np.testing.assert_array_equal(a.buf, b.buf)
    assert np.abs(a.buf[6 * K : 7 * K] - a.buf[2 * K : 3 * K]).max() > 0  # the masses' inertia is in F_c
    own = TS.Served(False, own_irregularity=True)
    assert not own.served.makes_maps
    assert own.served.ctx[sb.I_IRR] == si.UNSUPPORTED and a.served.ctx[sb.I_IRR] == si.SINE
    assert (a.served.ctx[sb.I_N], a.served.ctx[sb.I_K], a.served.ctx[sb.I_LAZY_FROM]) == (a.op.n, K, 7 * K)
    assert a.served.ctx[sb.I_NRESP] == a.rec.R.shape[0] == 3


@pytest.mark.parametrize("spec", [{"kind": "none"}, {"kind": "sine", "amplitude": 0.005, "wavelength": 11.5, "phase": 0.3},
                                  {"kind": "psd", "spectrum": "fra6", "seed": 4}, "uniform", "scattered"])
def test_the_flat_irregularity_is_described_in_full(spec, tmp_path):
    if isinstance(spec, str):  # a measured profile on a uniform grid, or at scattered points
        xs = np.linspace(-1.0, 26.0, 28) if spec == "uniform" else np.sort(np.r_[-1.0, 26.0, np.linspace(0, 25, 26) ** 1.2 / 25 ** 0.2])
        path = tmp_path / "profile.csv"
        path.write_text("x,r\n" + "".join(f"{x},{1e-3 * np.sin(0.7 * x)}\n" for x in xs.tolist()))
        spec = {"kind": "file", "path": str(path), "interpolation": "cubic"}
    irr = make_irregularity(spec, 0.0, 25.0)
    arr = si.irregularity_arrays(irr)
    assert arr.params.shape == (5,) and arr.params.dtype == np.float64
    if spec["kind"] == "none":
        assert arr.kind == si.NONE and not arr.params.any()
    else:
        assert (arr.params[si.P_LO], arr.params[si.P_HI]) == (irr._lo, irr._hi)
    if spec["kind"] in ("none", "sine"):
        assert arr.breaks.shape == (1,) and arr.table.shape == (1, 1, 3)  # nothing to read
    if spec["kind"] == "sine":
        assert arr.kind == si.SINE
        assert list(arr.params[2:]) == [0.005, 2 * np.pi / 11.5, 0.3]
    if spec["kind"] in ("psd", "file"):
        poly = irr._poly
        assert arr.kind == si.PIECEWISE and arr.params[si.P_UNIFORM] == (1.0 if poly.uniform else 0.0)
        assert arr.breaks.dtype == np.float64 and arr.breaks.flags.c_contiguous
        np.testing.assert_array_equal(arr.breaks, poly.breaks)
        np.testing.assert_array_equal(arr.table, poly._table)
        assert arr.table.dtype == np.float64 and arr.table.flags.c_contiguous and arr.table.shape[2] == 3
    unsupported = si.irregularity_arrays(TS.OwnSine(0.002, 7.0, 0.0, 25.0))
    assert unsupported.kind == si.UNSUPPORTED and unsupported.params.shape == (5,) and not unsupported.params.any()


def test_a_scattered_profile_is_not_read_as_a_uniform_one(tmp_path):
    xs = np.r_[-1.0, 0.0, 0.5, 3.0, 3.2, 9.0, 15.0, 15.5, 24.0, 26.0]
    path = tmp_path / "profile.csv"
    path.write_text("x,r\n" + "".join(f"{x},{1e-3 * np.cos(0.5 * x)}\n" for x in xs.tolist()))
    irr = make_irregularity({"kind": "file", "path": str(path), "interpolation": "linear"}, 0.0, 25.0)
    arr = si.irregularity_arrays(irr)
    assert not irr._poly.uniform and arr.params[si.P_UNIFORM] == 0.0
    x = np.linspace(0.0, 25.0, 101)
    got = np.array([si.evaluate(arr.kind, arr.params, arr.breaks, arr.table, xi)[0] for xi in x])
    np.testing.assert_allclose(got, irr.evaluate(x)[0], rtol=1e-12, atol=1e-15)
