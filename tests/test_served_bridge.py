"""The bridge FMU's step over flat buffers (models/solvers/served_bridge.py): the compiled functions
a C caller runs against the partitioned step's kernels and its numpy reference, what they decline,
and the bridge FMU stepped from C and from Python in the master."""
from __future__ import annotations

import collections
import ctypes
import sys
from pathlib import Path

import numpy as np
import pytest

from trainbridge.models import jit
from trainbridge.models.bridge.linear import linearise
from trainbridge.models.bridge.modal_bridge import Reduction, make_operator
from trainbridge.models.bridge.responses import section_responses
from trainbridge.models.presets.beams import simple_beam
from trainbridge.models.solvers import served_bridge as sb
from trainbridge.models.solvers.partitioned import BridgeStepper
from trainbridge.models.solvers.recorder import ResponseRecorder
from trainbridge.models.solvers import served_irregularity as si
from trainbridge.models.track.irregularity import SineIrregularity
from trainbridge.models.track.registry import make_irregularity

needs_numba = pytest.mark.skipif(not jit.available(), reason="numba missing: no served bridge functions")
H, K = 0.005, 4


class OwnSine(SineIrregularity):
    """A user's irregularity class (the served step does not evaluate it: its maps come from Python)."""


def beam_case(modal: bool, own_irregularity: bool = False):
    """A 25 m beam (full FE model or its modes with static correction), its steppers and responses."""
    s = simple_beam(25.0, 20, 2.87e9, 2.9, 1.0e3, 2303.0)
    bridge = linearise(s, None)
    irr = (OwnSine(0.002, 7.0, 0.0, 25.0) if own_irregularity else
           make_irregularity({"kind": "sine", "amplitude": 0.002, "wavelength": 7.0}, 0, 25.0))
    red = Reduction("modal", modes=6, static_correction=True) if modal else Reduction("none")
    op = make_operator(bridge, H, "newmark", red)
    rec = ResponseRecorder(bridge, section_responses(s.section("mid"), ("deflection", "moment", "shear")), op)
    return op, BridgeStepper(op, irr), BridgeStepper(op, irr, kernel="numpy"), rec


class Served:
    """A state array, map array and value buffer (x, v, F, z, zd, zdd, F_c, responses) with their context."""

    def __init__(self, modal: bool, jacobian: bool = True, own_irregularity: bool = False):
        self.op, self.fast, self.ref, self.rec = beam_case(modal, own_irregularity)
        n = self.op.n
        self.layout, self.maps = sb.BridgeLayout(n, K), sb.MapLayout(n, K)
        self.work, self.cache = np.zeros(self.layout.size), np.zeros(self.maps.size)
        self.buf = np.zeros(7 * K + 3)
        self.jac = np.zeros((2 * K, K)) if jacobian else None
        self.ctl = np.zeros(4, dtype=np.int32)
        self.m_w = np.array([1500.0, 800.0, 2000.0, 900.0])
        self.served = sb.ServedBridge(self.fast, self.rec, self.work, self.cache, self.buf, self.jac, self.ctl, K, 7 * K,
                                      self.m_w)
        self.at, self.m = self.layout.views(self.work), self.maps.views(self.cache)
        self.work[sb.HIST_H] = H

    def python_map(self):
        """``(A, b)`` of the current history and slot inputs as the bridge FMU's Python step makes them."""
        return self.fast.wheel_map((self.at.hv, self.at.ha, self.at.d_star), self.buf[:K], self.buf[K : 2 * K],
                                   self.m_w)

    def put_map(self):
        """:meth:`python_map` into the map array."""
        A, b = self.python_map()
        self.m.x[:], self.m.v[:], self.m.A[:], self.m.b[:] = self.buf[:K], self.buf[K : 2 * K], A, b
        self.m.hist[:] = self.work[sb.HEADER + 3 * self.op.n : sb.HEADER + 6 * self.op.n]
        self.cache[sb.MAP_VALID], self.cache[sb.MAP_H], self.cache[sb.MAP_KIND] = 1.0, H, sb.AFFINE

    def ctx_rr_given(self):
        return int(self.served.ctx[sb.I_RR_GIVEN])


def inputs(rng, k):
    t1 = (k + 1) * H
    x = np.array([27.5 * t1 + 2.0, 27.5 * t1 - 3.0, 12.5, -3.0])  # a fixed slot, one off the deck
    v = np.array([27.5, 27.5, 0.0, 27.5])
    return np.concatenate([x, v, rng.uniform(2e4, 8e4, K)])


def kernel_factors(s):
    """The factors, outputs and Jacobian rows of the current history and slot inputs (the
    irregularity compiled) by the partitioned kernels themselves (``wheel_factors``, ``wheel_outputs``, ``wheel_jacobian``)."""
    from trainbridge.models.solvers import partitioned_kernels as pk
    from trainbridge.models.solvers.kernel_args import Axles, ContactFactors, History, MapWork

    _, coef, bridge, deck = s.fast._compiled
    x, V, F = (s.buf[i * K : (i + 1) * K].copy() for i in range(3))
    irr = si.irregularity_arrays(s.fast.irr)  # as the served step evaluates it
    rr = np.array([si.evaluate_inlined(irr.kind, irr.params, irr.breaks, irr.table, xi) for xi in x]).T.copy()
    axles = Axles(x, V, s.m_w.copy(), *rr)
    hist = History(s.at.hv.copy(), s.at.ha.copy(), s.at.d_star.copy())
    f, out, J = ContactFactors.of(K), np.empty(4 * K), np.empty((2 * K, K))
    assert pk.wheel_factors(coef, bridge, deck, hist, axles, MapWork.of(K, s.op.n_dd), f) == 0
    pk.wheel_outputs(f, F, out)
    pk.wheel_jacobian(f, np.empty((K, 2 * K)), J)
    return f, out, J


@needs_numba
@pytest.mark.parametrize("modal", [False, True], ids=["full", "modal"])
def test_served_functions_are_the_kernels_and_step_as_the_numpy_reference(modal):
    """Several steps with random forces: the end state, history, factors, outputs, Jacobian and
    responses the served functions make are bit for bit the compiled kernels' (BridgeStepper,
    partitioned_kernels, ResponseRecorder), and the outputs, Jacobian and states agree with the
    numpy reference (its affine map, step_with_wheels) to rounding."""
    s, rng = Served(modal), np.random.default_rng(3)
    m_w = s.m_w
    u_ref = s.op.initial_state()
    s.at.d[:], s.at.v[:], s.at.a[:] = u_ref
    for k in range(6):
        state = tuple(a.copy() for a in (s.at.d, s.at.v, s.at.a))
        assert s.served.call("complete") == 0
        assert all(np.array_equal(g, r) for g, r in zip((s.at.hv, s.at.ha, s.at.d_star), s.fast.history(state)))
        s.buf[: 3 * K] = inputs(rng, k)
        assert s.served.call("step", k * H, H) == 0  # it makes the factors of these positions
        assert s.cache[sb.MAP_KIND] == sb.FACTORED and s.cache[sb.MAP_VALID] == 1.0
        x, v, F = np.split(s.buf[: 3 * K], 3)
        f, out, J = kernel_factors(s)
        for got, want in zip((s.m.H, s.m.lu, s.m.piv, s.m.fb, s.m.J), (*f, J)):
            np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(s.buf[3 * K : 7 * K], out)
        np.testing.assert_array_equal(s.jac, J)
        A, b = s.python_map()  # the affine map: the same to rounding
        np.testing.assert_allclose(out, A @ F + b, rtol=1e-12, atol=1e-13 * np.abs(A @ F + b).max())
        np.testing.assert_allclose(J, A[: 2 * K], rtol=1e-11, atol=1e-13 * np.abs(A[: 2 * K]).max())
        assert s.work[sb.PENDING] == 1.0 and s.work[sb.LAZY] == 1.0 and s.ctl[1] == 1 and s.work[sb.T] == k * H + H
        np.testing.assert_array_equal(s.at.x, x)
        np.testing.assert_array_equal(s.at.F, s.buf[6 * K : 7 * K])
        hist = tuple(a.copy() for a in (s.at.hv, s.at.ha, s.at.d_star))
        want = s.fast.finish(state, hist, x, s.at.F.copy())
        u_ref, kin, Fc = s.ref.step_with_wheels(u_ref, s.ref.history(u_ref), x, v, F, m_w)
        scale = np.abs(Fc).max()
        np.testing.assert_allclose(s.buf[6 * K : 7 * K], Fc, rtol=1e-9, atol=1e-9 * scale)
        for got, r in zip(np.split(s.buf[3 * K : 6 * K], 3), kin):
            np.testing.assert_allclose(got, r, rtol=1e-8, atol=1e-8 * np.abs(r).max())
        assert s.served.call("responses") == 0
        assert all(np.array_equal(g, w) for g, w in zip((s.at.d, s.at.v, s.at.a), want))
        assert s.work[sb.PENDING] == 0.0 and s.work[sb.HIST_VALID] == 0.0 and s.work[sb.LAZY] == 0.0 and s.ctl[1] == 0
        np.testing.assert_array_equal(s.buf[7 * K :], s.rec.one(s.at.d, s.at.x, s.at.F))
        np.testing.assert_allclose(s.buf[7 * K :], s.rec(u_ref[0][None], x[None], Fc[None])[0], rtol=1e-8,
                                   atol=1e-8 * np.abs(s.buf[7 * K :]).max())
        for q in range(3):  # the states by both paths: equal to rounding
            np.testing.assert_allclose((s.at.d, s.at.v, s.at.a)[q], u_ref[q], rtol=1e-8,
                                       atol=1e-8 * np.abs(u_ref[q]).max())


@needs_numba
@pytest.mark.parametrize("modal", [False, True], ids=["full", "modal"])
def test_a_step_completes_a_pending_state_and_its_history_itself(modal):
    """An explicit master saves no state: the step finishes the last step and makes the history
    itself, bit for bit as ``complete`` before it; without Jacobian outputs none is made."""
    a, b, rng = Served(modal, jacobian=False), Served(modal, jacobian=False), np.random.default_rng(11)
    for s in (a, b):
        s.at.d[:], s.at.v[:], s.at.a[:] = s.op.initial_state()
    for k in range(4):
        rows = inputs(rng, k)
        for s in (a, b):
            s.buf[: 3 * K] = rows
        assert b.served.call("complete") == 0
        assert a.served.call("step", k * H, H) == 0 and b.served.call("step", k * H, H) == 0
        assert np.array_equal(a.work, b.work) and np.array_equal(a.buf, b.buf)
        assert not a.m.J.any()  # never made: no Jacobian outputs
    assert a.work[sb.PENDING] == 1.0
    a.work[sb.HIST_H] = 2 * H  # pending from a step of another size: the Python step finishes it
    before = a.work.copy()
    assert a.served.call("step", 4 * H, H) == 1 and np.array_equal(before, a.work)


@needs_numba
def test_served_step_declines_what_it_does_not_take_and_changes_nothing():
    s, rng = Served(False, jacobian=False, own_irregularity=True), np.random.default_rng(5)
    assert not s.served.makes_maps
    s.at.d[:] = rng.normal(size=s.op.n) * 1e-3
    assert s.served.call("complete") == 0
    s.buf[: 3 * K] = inputs(rng, 0)

    def declined(*args):
        before = (s.work.copy(), s.cache.copy(), s.buf.copy(), s.ctl.copy())
        code = s.served.call("step", *args)
        return code == 1 and all(np.array_equal(a, b) for a, b in zip(before, (s.work, s.cache, s.buf, s.ctl)))

    assert declined(0.0, H)  # a new map, which it cannot make (the irregularity's class is not known)
    s.put_map()
    assert declined(0.0, H)  # an affine map (the numpy step's) is not its own
    rr = s.fast.irregularity_under(s.buf[:K])
    assert s.served.step_with_irregularity(rr, 0.0, H) == 0 and s.ctx_rr_given() == 0
    A, b = s.python_map()
    np.testing.assert_allclose(s.buf[3 * K : 7 * K], A @ s.buf[2 * K : 3 * K] + b, rtol=1e-12,
                               atol=1e-13 * np.abs(b).max())
    s.served.call("complete")
    saved = s.work.copy()
    assert s.served.step_with_irregularity(rr, 0.0, H) == 0
    s.work[:] = saved  # rolled back, as a master restores the state: the map is of this history
    assert declined(0.0, 2 * H)  # another step size
    s.buf[2 * K + 1] = np.inf
    assert declined(0.0, H)  # non-finite input: the slave's Python step discards it
    s.buf[2 * K + 1] = 5e4
    s.buf[0] += 1e-12
    assert declined(0.0, H)  # moved: another map, not given
    s.buf[0] -= 1e-12
    s.buf[0] = s.m.x[0]
    s.at.d_star[3] = np.nextafter(s.at.d_star[3], 1.0)
    assert declined(0.0, H)  # another history (a state restored from elsewhere)
    s.at.d_star[3] = s.m.hist[2 * s.op.n + 3]
    assert s.served.call("step", 0.0, H) == 0  # the cached map: nothing to evaluate
    s.work[sb.HIST_H] = 2 * H  # a pending step of another size: its operator is not this context's
    for name in ("finish", "complete", "responses"):
        before = s.work.copy()
        assert s.served.call(name) == 1 and np.array_equal(before, s.work)


@pytest.mark.parametrize("spec", [{"kind": "none"}, {"kind": "sine", "amplitude": 0.005, "wavelength": 11.5, "phase": 0.3},
                                  {"kind": "psd", "spectrum": "fra6", "seed": 4}, "file-cubic", "file-linear"])
def test_compiled_irregularity_is_the_profile(spec, tmp_path):
    """``served_irregularity.evaluate`` against the profile's own ``evaluate``: on the bridge, at its
    ends (within the tolerance) and off it."""
    if isinstance(spec, str):
        xs = np.linspace(-1.0, 26.0, 40)
        path = tmp_path / "profile.csv"
        path.write_text("x,r\n" + "".join(f"{x},{1e-3 * np.sin(0.7 * x) + 2e-4 * x}\n" for x in xs.tolist()))
        spec = {"kind": "file", "path": str(path), "interpolation": spec.split("-")[1]}
    irr = make_irregularity(spec, 0.0, 25.0)
    arrays = si.irregularity_arrays(irr)
    assert arrays.kind != si.UNSUPPORTED
    x = np.concatenate([np.linspace(-2.0, 27.0, 301), [0.0, 25.0, -5e-8, 25.0 + 5e-8, -2e-7, 25.0 + 2e-7]])
    want = irr.evaluate(x)
    got = np.array([si.evaluate_inlined(arrays.kind, arrays.params, arrays.breaks, arrays.table, xi) for xi in x]).T
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(w).max()))
        assert np.array_equal(g == 0.0, w == 0.0)  # the same active range
    assert si.irregularity_arrays(OwnSine(0.002, 7.0, 0.0, 25.0)).kind == si.UNSUPPORTED


def test_layouts_and_the_context_checks():
    lay = sb.BridgeLayout(5, 2)
    work = np.arange(lay.size, dtype=float)
    at = lay.views(work)
    assert lay.size == sb.HEADER + 30 + 12 and at.d[0] == sb.HEADER and at.d_star[-1] == sb.HEADER + 29
    assert np.shares_memory(at.hah, at.ha) and at.hah[5] == at.hv[0] and at.wzdd[-1] == lay.size - 1
    ml = sb.MapLayout(5, 2)
    m = ml.views(np.arange(ml.size, dtype=float))
    assert m.A.shape == (8, 2) and m.b[-1] == ml.factored - 1 and m.hist.shape == (15,)
    assert m.H.shape == (3, 2, 2) and m.H[0, 0, 0] == ml.factored and m.lu.shape == (2, 2) and m.piv.dtype == np.int64
    assert m.fb.shape == (8,) and m.J.shape == (4, 2) and m.J[-1, -1] + 1 == m.wkey[0] and m.jset[-1] == ml.size - 1
    if jit.available():
        s = Served(False)
        with pytest.raises(ValueError, match="another layout"):
            sb.ServedBridge(s.fast, s.rec, np.zeros(3), s.cache, s.buf, None, None, K, 7 * K, s.m_w)
        with pytest.raises(ValueError, match="numba and a compiled bridge step"):
            sb.ServedBridge(s.ref, s.rec, s.work, s.cache, s.buf, None, None, K, 7 * K, s.m_w)


def _slave_classes():
    """The bridge and vehicle slave classes loaded in this process (one per FMU copy)."""
    return [getattr(m, name) for n, m in list(sys.modules.items())
            for name in ("TrainbridgeBridge", "TrainbridgeVehicle") if isinstance(getattr(m, name, None), type)]


@needs_numba
@pytest.mark.integration
@pytest.mark.parametrize("reduction", ["none", "modal"])
def test_master_with_served_bridge_steps_is_unchanged(fmu_cache, monkeypatch, reduction):
    """The paper locomotive on a beam through the master (Newton): with the front library serving
    the bridge's steps (their maps made in C), every FMU state and the responses, no call enters
    Python; the run is bit for bit the one with everything in Python."""
    from trainbridge.fmus import status_shim
    from trainbridge.orchestrator import scenario as sc
    from trainbridge.orchestrator.cosim import run_cosimulation
    from trainbridge.orchestrator.run import simulate

    if status_shim._compiler() is None:
        pytest.skip("no C compiler: the FMUs have no front library to serve steps")
    s = sc.load(Path(__file__).parent / "data" / "master" / "locomotive_beam.toml").with_solver(acceleration="newton")
    s = sc.set_reduction(s, reduction)
    run_cosimulation(s, "explicit", fmu_dir=fmu_cache)  # loads the FMUs' classes in this process
    calls = collections.Counter()
    for cls in _slave_classes():
        for name in ("step", "_get_fmu_state", "_set_fmu_state", "refresh"):
            fn = getattr(cls, name)
            monkeypatch.setattr(cls, name, lambda self, *a, fn=fn, key=(cls.__name__, name): calls.update([key])
                                or fn(self, *a))
    served = run_cosimulation(s, "iterative", fmu_dir=fmu_cache)
    n = len(served.t) - 1
    assert served.coupling.as_dict()["iterations_mean"] > 1.5
    assert sum(calls.values()) == 0, calls  # steps (maps made), states, responses: no Python
    for cls in _slave_classes():  # now every call in Python
        monkeypatch.setattr(cls, "serve_steps", lambda self, *a: False)
        monkeypatch.setattr(cls, "serve_states", lambda self, *a: False)
    plain = run_cosimulation(s, "iterative", fmu_dir=fmu_cache)
    assert calls[("TrainbridgeBridge", "step")] >= 1.5 * n and calls[("TrainbridgeBridge", "refresh")] >= n
    assert calls[("TrainbridgeBridge", "_get_fmu_state")] >= n and calls[("TrainbridgeVehicle", "_set_fmu_state")] >= n
    assert np.array_equal(served.contact, plain.contact) and np.array_equal(served.responses, plain.responses)
    for cls in _slave_classes():  # no served functions: the stepper's kernels, numpy's product and irregularity
        if cls.__name__ == "TrainbridgeBridge":
            serve = cls._serve
            monkeypatch.setattr(cls, "_serve", lambda self, h, serve=serve: serve(self, None))
    reference = run_cosimulation(s, "iterative", fmu_dir=fmu_cache)
    for got, want in ((plain.contact, reference.contact), (plain.responses, reference.responses)):
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
    ref = simulate(s, "coupled")
    assert np.abs(served.contact - ref.contact).max() <= 1e-6 * np.abs(ref.contact).max()


@pytest.mark.integration
def test_states_copied_by_the_front_library_roll_back_and_stay_in_their_instance(fmu_cache):
    """fmi2Get/Set/Free/(De)SerializeFMUstate of the front library's copies: a bridge rolls back bit
    for bit (also after serialising), and a vehicle FMU refuses the bridge's state (fmi2Error)."""
    import test_fmus as FM  # tests/test_fmus.py: the FMPy instance helper and the beam scenario
    from fmpy.fmi1 import FMICallException

    from trainbridge.fmus import build as B
    from trainbridge.fmus import status_shim
    from trainbridge.orchestrator.fmu_system import scenario_system

    if status_shim._compiler() is None or not jit.available():
        pytest.skip("no front library or no numba: every state is PythonFMU's")
    system = scenario_system(FM.beam_scenario())
    bridge_fmu = B.build_fmus(system, fmu_cache).bridge
    vehicle_fmu = B.build_vehicle_fmus(fmu_cache)["sprung_mass"]
    b, v = FM.Instance(bridge_fmu, "bridge", {"m_w[1]": 1200.0}), FM.Instance(vehicle_fmu, "vehicle")
    try:
        outs = b.names("z", [1]) + b.names("Fc", [1]) + ["deflection_mid", "moment_mid"]

        def run(k0, n):
            rows = []
            for k in range(k0, k0 + n):
                b.set(["x[1]", "v[1]", "F[1]"], [2.0 + 27.5 * (k + 1) * FM.H, 27.5, 5e4 * (1 + 0.1 * np.sin(k))])
                b.step(k * FM.H)
                rows.append(b.get(outs))
            return np.array(rows)

        run(0, 3)
        saved = b.fmu.getFMUstate()
        blob = bytes(b.fmu.serializeFMUstate(saved))
        assert blob[:8] == b"TBCOPY01"  # the copy, not the Python codec's state (TBSTATE)
        first = run(3, 4)
        address = saved.value
        b.fmu.fmi2GetFMUstate(b.fmu.component, ctypes.byref(saved))  # updated in place
        assert saved.value == address
        b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(blob))
        assert run(3, 4).tobytes() == first.tobytes()
        later = run(7, 2)
        b.fmu.setFMUstate(saved)
        assert run(7, 2).tobytes() == later.tobytes()
        b.fmu.freeFMUstate(saved)
        foreign = v.fmu.deSerializeFMUstate(blob)
        with pytest.raises(FMICallException):  # another instance's layout: fmi2Error, nothing changed
            v.fmu.setFMUstate(foreign)
        v.fmu.freeFMUstate(foreign)
        v.set(["z[1]", "zd[1]"], [-1e-3, 0.0])
        v.step(0.0)
        assert np.isfinite(v.get(["F[1]"])).all()
    finally:
        b.close()
        v.close()


@needs_numba
def test_the_wheelsets_inverse_with_a_row_apart():
    """``partitioned_kernels._inverse_into`` (the pivot row copied apart) against numpy's inverse,
    and ``_inverse`` (its own row) bit for bit; a singular system is reported."""
    from trainbridge.models.solvers import partitioned_kernels as kernels

    rng = np.random.default_rng(7)
    for na in (1, 2, 5, 32):
        H = rng.normal(size=(na, na)) * 1e-6
        m_w = rng.uniform(0.0, 3000.0, na)
        a, b = np.empty((na, na)), np.empty((na, na))
        assert kernels._inverse_into(H, m_w, np.empty((na, na)), a, np.empty(na))
        assert kernels._inverse(H, m_w, np.empty((na, na)), b) and np.array_equal(a, b)
        np.testing.assert_allclose(a, np.linalg.inv(np.eye(na) + m_w[:, None] * H), rtol=1e-10, atol=1e-13)
    assert not kernels._inverse_into(-np.eye(2), np.ones(2), np.empty((2, 2)), np.empty((2, 2)), np.empty(2))


@needs_numba
def test_the_wheelsets_lu_solve_and_jacobian_against_scipy():
    """``_lu_into`` is LAPACK's getrf (the same factors and exchanges, on systems that pivot),
    ``wheel_outputs`` solves with them and ``wheel_jacobian`` is ``-[H0; H1] S^-1``; a singular
    system is reported."""
    import scipy.linalg as sl

    from trainbridge.models.solvers import partitioned_kernels as kernels
    from trainbridge.models.solvers.kernel_args import ContactFactors

    rng = np.random.default_rng(8)
    for na in (1, 2, 5, 32):
        f = ContactFactors.of(na)
        f.H[:] = rng.normal(size=(3, na, na))
        m_w = rng.uniform(0.5, 3.0, na)
        S = np.eye(na) + m_w[:, None] * f.H[2]
        assert kernels._lu_into(f.H[2], m_w, f.lu, f.piv)
        lu, piv = sl.lu_factor(S)
        np.testing.assert_allclose(f.lu, lu, rtol=1e-10, atol=1e-12)
        np.testing.assert_array_equal(f.piv, piv)
        assert na < 5 or np.any(piv != np.arange(na))  # the larger systems do exchange rows
        f.b[:] = rng.normal(size=4 * na)
        F, out = rng.normal(size=na), np.empty(4 * na)
        kernels.wheel_outputs(f, F, out)
        Fc = np.linalg.solve(S, F + f.b[3 * na :])
        np.testing.assert_allclose(out[3 * na :], Fc, rtol=1e-9, atol=1e-12 * np.abs(Fc).max())
        want = f.b[: 3 * na] - f.H.reshape(3 * na, na) @ Fc
        np.testing.assert_allclose(out[: 3 * na], want, rtol=1e-9, atol=1e-11 * np.abs(want).max())
        J = np.empty((2 * na, na))
        kernels.wheel_jacobian(f, np.empty((na, 2 * na)), J)
        want = -f.H[:2].reshape(2 * na, na) @ np.linalg.inv(S)
        np.testing.assert_allclose(J, want, rtol=1e-9, atol=1e-11 * np.abs(want).max())
    assert not kernels._lu_into(-np.eye(2), np.ones(2), np.empty((2, 2)), np.empty(2, dtype=np.int64))


@needs_numba
@pytest.mark.integration
def test_unilateral_steps_are_served_and_agree_with_the_python_step(fmu_cache, monkeypatch):
    """The paper locomotive on a beam with unilateral contact (Newton): the front library serves
    the bridge's unilateral steps (``served_unilateral``) and its states, so that the bridge's
    Python step runs only where the C step declines; the run agrees with the one stepped in
    Python to rounding and with the coupled solver to 1e-6."""
    from trainbridge.fmus import status_shim
    from trainbridge.orchestrator import scenario as sc
    from trainbridge.orchestrator.cosim import run_cosimulation
    from trainbridge.orchestrator.run import simulate

    if status_shim._compiler() is None:
        pytest.skip("no C compiler: the FMUs have no front library to serve steps")
    s = sc.load(Path(__file__).parent / "data" / "master" / "locomotive_beam.toml").with_solver(acceleration="newton")
    s = sc.set_contact(s, "unilateral")
    run_cosimulation(s, "iterative", fmu_dir=fmu_cache)  # loads the FMUs' classes in this process
    calls = collections.Counter()
    for cls in _slave_classes():
        for name in ("step", "_get_fmu_state", "_set_fmu_state"):
            fn = getattr(cls, name)
            monkeypatch.setattr(cls, name, lambda self, *a, fn=fn, key=(cls.__name__, name): calls.update([key])
                                or fn(self, *a))
    served = run_cosimulation(s, "iterative", fmu_dir=fmu_cache)
    n = len(served.t) - 1
    assert calls[("TrainbridgeBridge", "step")] == 0 and calls[("TrainbridgeBridge", "_get_fmu_state")] == 0, calls
    for cls in _slave_classes():  # now every call in Python
        monkeypatch.setattr(cls, "serve_steps", lambda self, *a: False)
        monkeypatch.setattr(cls, "serve_states", lambda self, *a: False)
    plain = run_cosimulation(s, "iterative", fmu_dir=fmu_cache)
    assert calls[("TrainbridgeBridge", "step")] >= 1.5 * n
    for got, want in ((served.contact, plain.contact), (served.responses, plain.responses)):
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
    ref = simulate(s, "coupled")
    assert np.abs(served.contact - ref.contact).max() <= 1e-6 * np.abs(ref.contact).max()
