"""Bridge FMU: the linearised bridge loaded by contact forces in K slots (BridgeStepper).

Inputs ``x[k], v[k], F[k]`` at the end of the step; outputs ``z[k], zd[k], zdd[k]`` (eqs. 17-19),
the contact forces ``Fc[k]`` (the wheelsets, masses ``m_w[k]``, ride with the bridge)
and the monitored responses at the end of the step. The bridge (M, C, K, deck interpolation,
structure for the response rows), the responses and the irregularity are resources of the FMU.
The parameters ``reduction, modes, cutoff_hz, static_correction`` choose the full FE model or its
lowest modes (``models.bridge.modal_bridge.make_operator``); the state is then modal. ``contact = 1``
(unilateral) lets wheels leave the rail (``models.contact.partitioned``): the wheels' state (in the air or
not, their own ``z, zd, zdd``) is then part of the state array, and ``airborne[k]`` says which fly.

The state (time, flags, the bridge state, its history, the last step's positions and contact
forces) is one float array, :attr:`work` (``models.solvers.served_bridge.BridgeLayout``), and the
step's affine map a second one kept beside it. Where numba is, the compiled functions of
``served_bridge`` work on them, called from Python and, with the FMU's front library, from C:
a step (bilateral: ``served_bridge``; unilateral: ``served_unilateral``), the FMU state
saves (copies of the value buffer and :attr:`work`, the end state and history completed first)
and restores, and the responses on their first read, without entering Python.
"""
from __future__ import annotations

import hashlib
import math

import numpy as np
from pythonfmu.enums import Fmi2Status
from tb_resources import read_bridge
from tb_slavebase import TrainbridgeSlave, all_finite, frozen
from tb_store import remember

#: Prefactored bridge operators of this process, by bridge file content, step and representation:
#: every instance of this FMU (a study's runs, a master's restarts) factorises each once. Kept
#: across PythonFMU's re-execution of this script at each instantiation (``setdefault``).
_OPERATORS: dict = globals().setdefault("_OPERATORS", {})
#: Operators kept (an operator of the paper bridge holds about 2 MB).
MAX_OPERATORS = 8


class TrainbridgeBridge(TrainbridgeSlave):
    """The bridge of one scenario as an FMI 2.0 co-simulation slave."""

    summary = ("trainbridge bridge FMU: linearised bridge under K wheelsets (masses m_w[k]) loaded by the cars' "
               "forces F; inputs x, v, F at the end of the step, outputs z, zd, zdd, the contact forces Fc and the "
               "monitored responses (Newmark; interface version 2)")

    def define_variables(self):
        cfg = self.manifest["bridge"]
        outs = [self.interface.ResponseOutput(r["output"], r["unit"], r["description"]) for r in cfg["responses"]]
        return self.interface.bridge_variables(int(cfg["n_slots"]), outs, float(cfg["dt"]), cfg.get("start"),
                                               jacobians=self.manifest.get("jacobians", True))

    # --- set-up ----------------------------------------------------------------------------
    def initialize(self) -> None:
        models = self.models()
        cfg = self.manifest["bridge"]
        self.bridge = read_bridge(self.res / cfg["file"], models)
        self._bridge_key = hashlib.sha256((self.res / cfg["file"]).read_bytes()).hexdigest()
        spec = dict(cfg["irregularity"])
        if spec.get("kind") == "file":
            spec["path"] = str(self.res / spec["path"])
        self.irregularity = models.track.registry.make_irregularity(spec, *self.bridge.x_range)
        responses = [models.bridge.responses.Response(r["quantity"], r["name"], int(r["element"]), float(r["xi"]))
                     for r in cfg["responses"]]
        self._responses = responses
        self.lazy_from = self.vr[cfg["responses"][0]["output"]] if responses else len(self.variables)
        self._operators = {}
        p = self.parameters()
        dt = p["dt"]
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt = {dt!r}: expected a positive step in s")
        self._reduction = models.bridge.modal_bridge.Reduction(**self.interface.reduction_fields(p))
        op, _ = self.operator(dt)
        # responses = R d + C(x) F (C: point-load correction of the section forces at element ends,
        # non-zero only for wheels on their deck elements); modal: R Phi eta plus the truncated
        # modes' static response (the mode shapes are the same for every step size)
        self._recorder = models.solvers.coupled.ResponseRecorder(self.bridge, responses, op)
        u = op.initial_state()
        K = int(cfg["n_slots"])
        if [self.vr[f"{b}[1]"] for b in ("x", "v", "F", "z", "zd", "zdd", "Fc")] != [k * K for k in range(7)]:
            raise RuntimeError("variable layout differs from x, v, F, z, zd, zdd, Fc blocks")
        self._K = K
        self._in = self.buf[: 3 * K]  # x, v, F blocks
        self._out = self.buf[3 * K : 7 * K]  # z, zd, zdd, Fc blocks
        first = self.vr.get(self.interface.jacobian_names(self.interface.BRIDGE_JACOBIAN[:1], K)[0])
        # dz_dF, dzd_dF: rows of the map (None: built without the step Jacobian outputs)
        self._jac = None if first is None else self.buf[first : first + 2 * K * K].reshape(2 * K, K)
        m_w = np.array([p[f"m_w[{k}]"] for k in range(1, K + 1)])
        if not (np.all(np.isfinite(m_w)) and np.all(m_w >= 0.0)):
            raise ValueError(f"m_w = {m_w.tolist()}: expected wheelset masses >= 0 kg")
        frozen(m_w)
        self._m_w = m_w
        contact = p["contact"]
        if contact not in self.interface.CONTACT_CODES.values():
            raise ValueError(f"contact = {contact!r}: expected 0 (bilateral) or 1 (unilateral)")
        self._unilateral = contact == self.interface.CONTACT_CODES["unilateral"]
        self._air_out = self.buf[self.block_slice(self.interface.AIRBORNE_SIGNAL)]
        x, v, F = self.inputs("x", "v", "F")
        self.finite("slot inputs x, v, F", x, v, F)
        pts = self.bridge.deck_interpolation(x)
        kin = models.contact.rail.wheel_kinematics(pts, *(op.physical(a) for a in u), v, self.irregularity.evaluate(x))
        # the whole state in one float array (models.solvers.served_bridge.BridgeLayout): time, flags,
        # the state, its history and the last step's positions and contact forces
        served = self._sb = models.solvers.served_bridge
        self._layout = served.BridgeLayout(op.n, K)
        self._map_layout = served.MapLayout(op.n, K)
        self._cache = np.zeros(self._map_layout.size)  # the step's affine map: derived data, not rolled back
        self._maps = self._map_layout.views(self._cache)
        self._served = None
        self._served_dt = dt
        self.work = np.zeros(self._layout.size)
        self.bind_work()
        wk, at = self.work, self._at
        at.d[:], at.v[:], at.a[:] = u
        at.x[:], at.F[:] = x, F  # at rest: the contact force is the wheelset force (no inertia yet)
        wk[served.T], wk[served.HIST_H], wk[served.LAZY] = self.state["t"], dt, 1.0
        self._map = None  # unilateral contact: (history, h, positions and speeds, wheels, maps)
        if self._unilateral:  # every wheel at rest on the rail (its own state in the state array)
            at.air[:] = 0.0
            at.wz[:], at.wzd[:], at.wzdd[:] = kin
        self._outputs(kin, F)

    def bind_work(self) -> None:
        """Views of the state array :attr:`work` and the served functions' context over it."""
        layout = getattr(self, "_layout", None)
        self._bound = layout is not None and self.work.shape == (layout.size,)
        if not self._bound:
            self._at = None
            self._serve(None)
            return
        self._at = layout.views(self.work)
        self._serve(self._served_dt)

    def _serve(self, h) -> None:
        """The compiled functions over the state (``models.solvers.served_bridge``) for step ``h``
        (s), called from Python and, for bilateral contact, registered with the front library;
        none without numba (or for None)."""
        self._served = None
        if h is not None and self.models().solvers.served_bridge.available():
            _, stepper = self.operator(h)
            if stepper.compiled:
                self._served = self.models().solvers.served_bridge.ServedBridge(
                    stepper, self._recorder, self.work, self._cache, self.buf, self._jac, self._fast_ctl, self._K,
                    self.lazy_from, self._m_w, self.block_slice(self.interface.AIRBORNE_SIGNAL).start)
        served = self._served
        if served is None:
            self.serve_steps(None, None)
            self.serve_states()
            return
        # the steps, the states (the whole state is buf and work, the wheels' own state of
        # unilateral contact included) and the responses
        step = served.address("step")
        if self._unilateral:
            step = self.models().solvers.served_unilateral.address()
            served.bind("ustep", step)
        self.serve_steps(step, served.context)
        self.serve_states([self.buf, self.work], served.address("complete"), served.address("responses"),
                          served.context)

    def lazy_stale(self) -> bool:
        return bool(self.work[self._sb.LAZY]) if self._is_bound() else super().lazy_stale()

    def _is_bound(self) -> bool:
        return getattr(self, "_bound", False)

    def operator(self, h: float):
        """``(operator, BridgeStepper)`` for step ``h`` (factorised once per step size); the operator
        of the full model or of its modes (``models.bridge.modal_bridge.make_operator``)."""
        pair = self._operators.get(h)
        if pair is None:
            models = self.models()
            key = (self.manifest["models"], self._bridge_key, h, self._reduction)
            op = _OPERATORS.get(key)
            if op is None:
                op = models.bridge.modal_bridge.make_operator(self.bridge, h, "newmark", self._reduction)
                while len(_OPERATORS) >= MAX_OPERATORS:
                    _OPERATORS.pop(next(iter(_OPERATORS)))
                _OPERATORS[key] = op
            pair = (op, models.solvers.partitioned.BridgeStepper(op, self.irregularity))
            remember(self._operators, h, pair)
        return pair

    # --- stepping ----------------------------------------------------------------------------
    def current(self):
        """The bridge state ``(d, v, a)`` at the current time (views of :attr:`work`), completing
        the last step's full-length part.

        A step computes only the wheels' kinematics and contact forces (:meth:`step`); the state
        array then holds the state at the step's start, its history and the pending flag, and the
        end state (``BridgeStepper.finish`` of the step's positions and contact forces) is made here
        when first needed: by the next step's history, the responses or a saved state.
        """
        sb, wk, at = self._sb, self.work, self._at
        if wk[sb.PENDING]:
            h = float(wk[sb.HIST_H])
            if self._served is None or h != self._served.h or self._served.call("finish") != 0:
                _, stepper = self.operator(h)
                new = stepper.finish((at.d, at.v, at.a), (at.hv, at.ha, at.d_star), at.x, at.F)
                at.d[:], at.v[:], at.a[:] = new
                wk[sb.PENDING], wk[sb.HIST_VALID] = 0.0, 0.0
        return at.d, at.v, at.a

    def history(self, h: float):
        """History terms ``(hv, ha, d_star)`` of the current state for step ``h`` (kept in the state array)."""
        u = self.current()
        sb, wk, at = self._sb, self.work, self._at
        if not wk[sb.HIST_VALID] or wk[sb.HIST_H] != h:
            if self._served is None or h != self._served.h or self._served.call("complete") != 0:
                _, stepper = self.operator(h)
                at.hv[:], at.ha[:], at.d_star[:] = stepper.history(u)
                wk[sb.HIST_VALID], wk[sb.HIST_H] = 1.0, h
        return at.hv, at.ha, at.d_star

    def before_save(self) -> None:
        if self.state["mode"] == "running" and self.state["error"] is None and self._is_bound():
            self.history(float(self.work[self._sb.HIST_H]))

    def step(self, t: float, h: float) -> None:
        """The wheels' kinematics and contact forces at ``t + h``; the end state is left pending.

        The wheelsets ride with the bridge: ``F_c = F + m_w z''`` (interface version 2). Within a
        step the outputs are an affine map of ``F`` (``BridgeStepper.wheel_map``), made once per
        history, step size and slot positions and speeds and kept beside the state (rolling back
        keeps it): an iterating master's later iterations (restore, set F, step) cost one product
        of ``4 K x K``, taken by the compiled step (``served_bridge``, from C where the front
        library serves it) or here in numpy.
        """
        K = self._K
        w = self._in
        if not self._is_bound():
            raise ValueError("the FMU state does not fit this instance (set a state saved after initialisation)")
        if not all_finite(w):
            raise ValueError(f"non-finite slot inputs x, v, F: {w[:K].tolist()}, {w[K:2 * K].tolist()}, "
                             f"{w[2 * K:].tolist()}")
        if self._unilateral:
            served = self._served
            if served is not None and h == served.h and served.call("ustep", t, h) == 0:
                return
            hist = self.history(h)  # declined: another step size, or a set the Python step reports
            self._finish_step(self._unilateral_step(hist, h, w[: 2 * K].tobytes(), t), t, h)
            return
        hist = self.history(h)
        served = self._served
        if served is not None and h == served.h:
            if served.call("step", t, h) == 0:
                return
            if not served.makes_maps:  # an irregularity it does not evaluate: given from here
                _, stepper = self.operator(h)
                if served.step_with_irregularity(stepper.irregularity_under(w[:K]), t, h) == 0:
                    return
            # declined otherwise (a singular contact system): the numpy step says why
        maps = self._maps
        if not self._map_cached(h):
            self._python_map(hist, h)
        out = self._out
        np.matmul(maps.A, w[2 * K :], out=out)
        out += maps.b
        self._finish_step(maps.A[: 2 * K], t, h)

    def _python_map(self, hist, h: float) -> None:
        """The step's affine map (``BridgeStepper.wheel_map``) into the map array, keyed as the
        compiled step checks it."""
        K, w, c, sb, maps = self._K, self._in, self._cache, self._sb, self._maps
        _, stepper = self.operator(h)
        A, b = stepper.wheel_map(hist, w[:K], w[K : 2 * K], self._m_w)
        c[sb.MAP_VALID] = 0.0
        maps.x[:], maps.v[:], maps.A[:], maps.b[:] = w[:K], w[K : 2 * K], A, b
        maps.hist[:] = self.work[sb.HEADER + 3 * self._layout.n : sb.HEADER + 6 * self._layout.n]
        c[sb.MAP_VALID], c[sb.MAP_H], c[sb.MAP_KIND] = 1.0, h, sb.AFFINE

    def _map_cached(self, h: float) -> bool:
        """Whether the cached map is that of the current history, step ``h`` and slot positions and
        speeds (bit for bit, as the compiled step checks it)."""
        c, sb, maps, K, n = self._cache, self._sb, self._maps, self._K, self._layout.n
        if not (c[sb.MAP_VALID] and c[sb.MAP_H] == h and c[sb.MAP_KIND] == sb.AFFINE):
            return False
        hist = self.work[sb.HEADER + 3 * n : sb.HEADER + 6 * n]
        return (np.array_equal(self._in[: 2 * K].view(np.int64), self._cache[sb.MAP_HEADER : sb.MAP_HEADER + 2 * K]
                               .view(np.int64)) and np.array_equal(hist.view(np.int64), maps.hist.view(np.int64)))

    def _finish_step(self, J: np.ndarray | None, t: float, h: float) -> None:
        """The Python path's end of a step (as the compiled step's): the Jacobian outputs ``J``
        (2K, K; None without them), the positions and contact forces kept for the end state, the flags."""
        K, sb, wk, at = self._K, self._sb, self.work, self._at
        if self._jac is not None:
            self._jac[:] = J
        at.x[:], at.F[:] = self._in[:K], self._out[3 * K :]
        wk[sb.T], wk[sb.PENDING], wk[sb.LAZY] = t + h, 1.0, 1.0

    def _unilateral_step(self, hist, h: float, key: bytes, t: float) -> np.ndarray | None:
        """The outputs of the step from ``t`` (s) with unilateral contact (``BridgeStepper.settle``,
        compiled where numba is); returns the step Jacobian of the set chosen (2K, K), or None when
        the FMU has no Jacobian outputs. A set that did not settle is logged as a warning (the last
        solve is kept, as the coupled solver does).

        The maps by active set are made once per history, step size, slot positions and speeds and
        start-of-step wheel state; the wheels' end-of-step state replaces theirs in the state array.
        """
        K, w, at = self._K, self._in, self._at
        hist_key = b"".join(a.tobytes() for a in hist)
        start = b"".join(a.tobytes() for a in (at.air, at.wz, at.wzd, at.wzdd))
        cached = self._map
        _, stepper = self.operator(h)
        if (cached is None or cached[0] != hist_key or cached[1] != h or cached[2] != key
                or cached[3] != start):
            wheels = (at.air != 0.0, at.wz.copy(), at.wzd.copy(), at.wzdd.copy())
            frozen(*wheels)
            maps = stepper.contact_maps(hist, w[:K], w[K : 2 * K], self._m_w, wheels)
            cached = self._map = (hist_key, h, key, start, maps)
        contact = self.models().contact
        airborne, y, J, unsettled = stepper.settle(cached[4], w[2 * K :], w[:K], jacobian=self._jac is not None)
        if unsettled:
            self.log(f"{self.instance_name}: step ending at t = {t + h:.6g} s: the wheels in the air did not settle "
                     f"within {contact.laws.MAX_ACTIVE_SET_PASSES} solves; the last one is kept", Fmi2Status.warning,
                     "logStatusWarning")
        self._out[:] = y
        self._air_out[:] = airborne
        at.air[:] = airborne
        at.wz[:], at.wzd[:], at.wzdd[:] = y[:K], y[K : 2 * K], y[2 * K : 3 * K]
        return J

    def _outputs(self, kin, F_c) -> None:
        K = self._K
        out = self._out
        out[:K], out[K : 2 * K], out[2 * K : 3 * K] = kin
        out[3 * K :] = F_c

    def refresh(self) -> None:
        """Responses at the current time: ``R d`` plus the point-load correction of the contact forces
        (``models.solvers.coupled.ResponseRecorder``, as the coupled solver records them).

        Evaluated on the first ``getReal`` of a response after a step (a master iterating within
        a step reads them once, not per iteration). Only wheels on the deck elements of corrected
        section forces enter the correction (``models.bridge.responses.PointLoadCorrection``).
        """
        if not self._is_bound():
            super().refresh()
            return
        served = self._served
        if served is not None and served.call("responses") == 0:
            return
        n = len(self._responses)
        try:
            values = self._recorder.one(self.current()[0], self._at.x, self._at.F)
        except Exception as exc:  # getReal must not raise (fatal in the wrapper)
            self.log(f"{self.instance_name}: response recovery failed: {exc}", Fmi2Status.error, "logStatusError")
            values = np.full(n, np.nan)
        self.buf[self.lazy_from : self.lazy_from + n] = values
        self.work[self._sb.LAZY] = 0.0
