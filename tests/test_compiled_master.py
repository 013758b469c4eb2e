"""The master's compiled steps (``orchestrator/master_compiled.py``): FMI calls from compiled code.

The FMI calls by address are checked against C callbacks that record what they receive; the
compiled steps against the Python master (``MasterOptions(compiled=False)``, the reference) on
the paper's train and bridge, full and modal, iterative and explicit, bilateral and unilateral
contact: the same runs to the bit. Faults inside the compiled steps end the run with the Python
master's exception and message; what the compiled steps do not support falls back to Python.
"""
from __future__ import annotations

import ctypes
import logging
from pathlib import Path

import numpy as np
import pytest

from trainbridge.orchestrator import cosim, fmpy_slave, isolation, master_compiled
from trainbridge.orchestrator import fmi_calls as fc
from trainbridge.orchestrator import scenario as sc
from trainbridge.orchestrator.cosim import run_cosimulation
from trainbridge.orchestrator.errors import RunFailed
from trainbridge.orchestrator.master import MasterOptions
from trainbridge.orchestrator.master_rows import BLOCK_ROWS

numba = pytest.importorskip("numba")

H = 0.005  # s
N_STEPS = 300


# ---------------------------------------------------------------------------- FMI calls by address
REAL = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint), ctypes.c_size_t,
                        ctypes.POINTER(ctypes.c_double))
STEP = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int)
STATE = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p)
STATE_REF = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.POINTER(ctypes.c_void_p))


@numba.njit
def _calls(fns, comp, refs, values, cells):
    a = fc.real_call(fns[0], comp, refs[1:3], values[2:4])
    b = fc.step_call(fns[1], comp, 0.25, 0.005)
    c = fc.state_ref_call(fns[2], comp, cells, 1)
    d = fc.state_call(fns[3], comp, cells[1])
    return a, b, c, d


def test_fmi_calls_by_address_pass_the_arguments_of_the_fmi_signatures():
    seen = []

    def real(c, vr, n, v):
        seen.append(("real", c, [vr[i] for i in range(n)], [v[i] for i in range(n)]))
        v[1] = -7.5  # a getReal writes into the values
        return 1

    def step(c, t, h, no_prior):
        seen.append(("step", c, t, h, no_prior))
        return 2

    def get_state(c, cell):
        seen.append(("get", c, cell[0]))
        cell[0] = 0xBEEF
        return 0

    def set_state(c, s):
        seen.append(("set", c, s))
        return 4

    keep = REAL(real), STEP(step), STATE_REF(get_state), STATE(set_state)
    fns = np.array([fc.address(f) for f in keep], dtype=np.int64)
    refs, values, cells = np.array([5, 6, 7], dtype=np.uint32), np.arange(5.0), np.zeros(3, dtype=np.int64)
    statuses = _calls(fns, 0x1234, refs, values, cells)
    assert statuses == (1, 2, 0, 4)  # each call's fmi2Status, as the C function returned it
    assert seen == [("real", 0x1234, [6, 7], [2.0, 3.0]), ("step", 0x1234, 0.25, 0.005, 0),
                    ("get", 0x1234, None), ("set", 0x1234, 0xBEEF)]
    assert values.tolist() == [0.0, 1.0, 2.0, -7.5, 4.0] and cells.tolist() == [0, 0xBEEF, 0]


def test_addresses_are_zero_where_a_function_is_missing():
    f = STATE(lambda c, s: 0)
    got = fc.addresses({"fmi2DoStep": f})
    assert got[fc.DO_STEP] == ctypes.cast(f, ctypes.c_void_p).value != 0
    assert [a for i, a in enumerate(got) if i != fc.DO_STEP] == [0] * (len(fc.SLOTS) - 1)


# ---------------------------------------------------------------------------- the same runs as Python
def _options(compiled: bool, n_steps: int | None):
    """``cosim``'s master options with the compiled steps on or off (and the run cut to ``n_steps``,
    without the deck check, which needs the whole passage)."""
    def make(dt, t_end, deck=None, **kw):
        if n_steps is not None:
            t_end, deck = min(t_end, n_steps * dt), None
        return MasterOptions(dt=dt, t_end=t_end, deck=deck, compiled=compiled, **kw)
    return make


def run_both(monkeypatch, caplog, scenario, method: str, fmu_dir, n_steps: int | None = N_STEPS, **kw):
    """``(python, compiled)`` runs of ``scenario``; the second must have used the compiled steps."""
    out = []
    for compiled in (False, True):
        monkeypatch.setattr(cosim, "MasterOptions", _options(compiled, n_steps))
        caplog.clear()
        with caplog.at_level(logging.INFO, logger="trainbridge.orchestrator.master"):
            out.append(run_cosimulation(scenario, method, fmu_dir=fmu_dir, **kw))
        used = any("(compiled steps)" in r.getMessage() for r in caplog.records)
        assert used == compiled, f"compiled={compiled}: the log says otherwise"
    return out


def assert_same_run(a, b):
    for name in ("t", "contact", "responses", "axle_x"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape and x.tobytes() == y.tobytes(), name  # to the bit
    assert np.array_equal(a.coupling.iterations, b.coupling.iterations)
    assert np.array_equal(a.coupling.converged, b.coupling.converged)


PAPER = sc.load("paper").with_train(speed_kmh=100.0, start_x=330.0)  # the whole train on the deck


@pytest.mark.integration
@pytest.mark.parametrize("model", ["full", "modal"])
@pytest.mark.parametrize("method", ["iterative", "explicit"])
def test_compiled_steps_give_the_python_masters_run_to_the_bit(monkeypatch, caplog, fmu_cache, model, method):
    scenario = sc.set_reduction(PAPER, "none" if model == "full" else "modal").with_solver(dt=H)
    python, compiled = run_both(monkeypatch, caplog, scenario, method, fmu_cache)
    assert len(compiled.t) == N_STEPS + 1
    assert_same_run(python, compiled)
    if method == "iterative":  # Newton's update ran (the Jacobians were read in the compiled steps)
        assert compiled.coupling.iterations[1:].min() >= 2
    assert np.abs(compiled.contact).max() > 1e5  # the train is on the deck: forces of the vehicles


@pytest.mark.integration
def test_compiled_steps_report_progress_as_the_python_master(monkeypatch, caplog, fmu_cache):
    scenario = sc.load(cosim_case()).with_solver(dt=0.002)
    calls = {False: [], True: []}
    for compiled in (False, True):
        monkeypatch.setattr(cosim, "MasterOptions", _options(compiled, 1203))
        run_cosimulation(scenario, "iterative", fmu_dir=fmu_cache, progress=lambda k, n: calls[compiled].append((k, n)))
    assert calls[True] == calls[False] == [(0, 1203), (500, 1203), (1000, 1203)]


def cosim_case():
    return Path(__file__).parents[1] / "benchmarks" / "data" / "loco2_beam25.toml"


@pytest.mark.integration
def test_a_whole_passage_with_the_deck_check_is_the_same(monkeypatch, caplog, fmu_cache):
    scenario = sc.load(cosim_case()).with_solver(dt=H)
    python, compiled = run_both(monkeypatch, caplog, scenario, "iterative", fmu_cache, n_steps=None)
    assert_same_run(python, compiled)
    assert len(compiled.t) > 2 * BLOCK_ROWS  # blocks of rows handed on while the compiled steps run


@pytest.mark.integration
def test_compiled_steps_make_no_python_fmi_call_per_step(monkeypatch, caplog, fmu_cache):
    """The slaves' Python methods run at set-up only: as many calls for 100 steps as for 600; the
    compiled steps are entered once per block of rows."""
    from trainbridge.orchestrator import master_kernels
    from trainbridge.orchestrator.fmpy_slave import FmpySlave

    scenario = sc.load(cosim_case()).with_solver(dt=H)
    counts = []
    for n in (100, 600):
        calls = {"python": 0, "compiled": 0}
        for name in ("set_real", "get_real", "do_step", "save", "restore"):
            monkeypatch.setattr(FmpySlave, name, _counted(getattr(FmpySlave, name), calls, "python"))
        monkeypatch.setattr(master_kernels, "steps", _counted(master_kernels.steps, calls, "compiled"))
        monkeypatch.setattr(cosim, "MasterOptions", _options(True, n))
        run_cosimulation(scenario, "iterative", fmu_dir=fmu_cache)
        monkeypatch.undo()
        counts.append(calls)
    assert counts[0]["python"] == counts[1]["python"] > 0  # the rows at t = 0, the forces at rest
    assert counts[0]["compiled"] == 1 and counts[1]["compiled"] == -(-600 // BLOCK_ROWS)


def _counted(fn, calls: dict, key: str):
    def wrapper(*args, **kwargs):
        calls[key] += 1
        return fn(*args, **kwargs)
    return wrapper


# ---------------------------------------------------------------------------- unilateral contact
@pytest.mark.integration
def test_unilateral_contact_steps_compiled_with_the_same_flights(monkeypatch, caplog, tmp_path, fmu_cache):
    import test_unilateral_fmu as U  # tests/test_unilateral_fmu.py: the dip that throws a wheel off the rail

    U.dip_profile(tmp_path / "dip.csv")
    scenario = U.dip_scenario(tmp_path / "dip.csv")
    python, compiled = run_both(monkeypatch, caplog, scenario, "iterative", fmu_cache, n_steps=None)
    assert_same_run(python, compiled)
    assert compiled.contact_events is not None and len(compiled.contact_events.flights) >= 1
    assert compiled.contact_events == python.contact_events


# ---------------------------------------------------------------------------- non-convergence
@pytest.mark.integration
@pytest.mark.parametrize("fail", [False, True])
def test_the_iteration_limit_warns_or_fails_as_in_python(monkeypatch, caplog, fmu_cache, fail):
    scenario = sc.load(cosim_case()).with_solver(dt=H, max_iterations=1,
                                                 on_nonconvergence="fail" if fail else "accept")
    seen = {}
    for compiled in (False, True):
        monkeypatch.setattr(cosim, "MasterOptions", _options(compiled, 40))
        caplog.clear()
        with caplog.at_level(logging.WARNING):
            try:
                run = run_cosimulation(scenario, "iterative", fmu_dir=fmu_cache)
                seen[compiled] = ("done", run.contact.tobytes())
            except RunFailed as exc:
                seen[compiled] = ("failed", str(exc), exc.partial.contact.tobytes())
        seen[compiled] += (tuple(r.getMessage() for r in caplog.records if "did not converge" in r.getMessage()),)
    assert seen[True] == seen[False]
    assert seen[True][0] == ("failed" if fail else "done")
    assert fail or len(seen[True][-1]) >= 30  # most steps warned, each once


# ---------------------------------------------------------------------------- FMU faults
@pytest.fixture(scope="module")
def faulty_fmu(tmp_path_factory):
    """tests/test_faults.py's misbehaving moving force, under a module name of its own."""
    import test_faults as TF
    from fmu_sources import build_script_fmu

    d = tmp_path_factory.mktemp("faulty_compiled")
    source = TF.FAULTY.replace("class FaultyForce", "class FaultyForceCompiled")
    return build_script_fmu(source, d / "faulty_force_compiled.py", d / "fmu"), TF.SCEN


def _phase_faults(source: str) -> str:
    """The faulty force with two more faults: fault 3, its state save fails from the save that
    starts step ``fail_step``; fault 4, reading its position fails once it reaches step ``fail_step``."""
    source = source.replace("class FaultyForce", "class FaultyForcePhases")
    source = source.replace(
        "    def _get_fmu_state(self):\n",
        "    def _get_fmu_state(self):\n"
        "        if self.fault == 3 and round(self.t / self.dt) + 1 >= self.fail_step:\n"
        "            raise RuntimeError('injected failure of the state save')\n")
    return source.replace(
        "    def x_out(self):\n",
        "    def x_out(self):\n"
        "        if self.fault == 4 and round(self.t / self.dt) >= self.fail_step:\n"
        "            raise RuntimeError('injected failure of the position')\n")


@pytest.fixture(scope="module")
def phase_faults_fmu(tmp_path_factory):
    import test_faults as TF
    from fmu_sources import build_script_fmu

    d = tmp_path_factory.mktemp("faulty_phases")
    source = _phase_faults(TF.FAULTY)
    assert source.count("injected failure") == 3
    return build_script_fmu(source, d / "faulty_force_phases.py", d / "fmu"), TF.SCEN


@pytest.mark.integration
@pytest.mark.parametrize("fault, call", [(3, "fmi2GetFMUstate"), (4, "fmi2GetReal")])
def test_a_failed_save_or_read_names_the_python_masters_step_and_time(monkeypatch, tmp_path, phase_faults_fmu,
                                                                      fault, call):
    """The save before step 7 names step 6 (the Python master's count there), the position read
    after it step 7 at the step's end time; both masters alike."""
    fmu, text = phase_faults_fmu
    path = tmp_path / "faulty.toml"
    path.write_text(text.format(fmu=fmu, fault=fault, fail_step=7))
    scenario = sc.load(path).with_solver(acceleration="none")
    seen = []
    for compiled in (False, True):
        monkeypatch.setattr(cosim, "MasterOptions", _options(compiled, None))
        with pytest.raises(RunFailed) as info:
            run_cosimulation(scenario, "iterative", fmu_dir=tmp_path / "fmus")
        seen.append((str(info.value), len(info.value.partial.t)))
    assert seen[1] == seen[0]
    where = "step 6 (t = 0.0300 s)" if fault == 3 else "step 7 (t = 0.0350 s)"
    assert f"FMU instance 'vehicle01': {call} failed at {where}" in seen[1][0], seen[1][0]


@pytest.mark.integration
@pytest.mark.parametrize("method", ["iterative", "explicit"])
@pytest.mark.parametrize("fault", [1, 2], ids=["doStep fails", "non-finite force"])
def test_an_fmu_fault_in_the_compiled_steps_fails_as_in_python(monkeypatch, caplog, tmp_path, faulty_fmu, fault,
                                                               method):
    fmu, text = faulty_fmu
    path = tmp_path / "faulty.toml"
    path.write_text(text.format(fmu=fmu, fault=fault, fail_step=7))
    scenario = sc.load(path).with_solver(acceleration="none")  # the FMU has no Jacobians: no Newton
    seen = []
    for compiled in (False, True):
        monkeypatch.setattr(cosim, "MasterOptions", _options(compiled, None))
        caplog.clear()
        abandoned = len(fmpy_slave._ABANDONED)
        with caplog.at_level(logging.DEBUG, logger="trainbridge.orchestrator.master_compiled"):
            with pytest.raises(RunFailed) as info:
                run_cosimulation(scenario, method, fmu_dir=tmp_path / "fmus")
        assert compiled == any("the master steps compiled" in r.getMessage() for r in caplog.records)
        exc = info.value
        # after fmi2Fatal (PythonFMU's answer to an exception in do_step) no call follows, not even freeing
        fatal = "fmi2Fatal" in str(exc)
        assert len(fmpy_slave._ABANDONED) - abandoned == int(fatal)
        seen.append((type(exc), str(exc), len(exc.partial.t), exc.partial.contact.tobytes()))
    assert seen[1] == seen[0]
    assert "step 7" in seen[1][1] and "vehicle01" in seen[1][1] and seen[1][2] == 7  # rows 0 .. 6
    assert ("fmi2DoStep" if fault == 1 else "non-finite") in seen[1][1]


# ---------------------------------------------------------------------------- the compiled code's cache
def test_the_kernels_cache_is_keyed_by_every_kernel_source(monkeypatch, tmp_path):
    """An edit of lean_kernels.py alone must not leave the compiled steps (which compile its
    algebra into themselves) loading the old code: their cache folder changes with it."""
    from trainbridge.orchestrator import kernel_cache, master_kernels
    from trainbridge.orchestrator.coupling import lean_kernels

    locators = [f._cache._impl._locator for f in (master_kernels.steps, lean_kernels.iteration)]
    assert all(type(loc).__name__ == "KernelSourcesLocator" for loc in locators)
    assert all(f"orchestrator-{kernel_cache.digest()}" in loc.get_cache_path() for loc in locators)
    for name in kernel_cache.SOURCES:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_bytes((kernel_cache.ROOT / name).read_bytes())
    monkeypatch.setattr(kernel_cache, "ROOT", tmp_path)
    kernel_cache.digest.cache_clear()
    try:
        same = kernel_cache.digest()
        with open(tmp_path / "coupling" / "lean_kernels.py", "a") as f:
            f.write("\n# an edit\n")
        kernel_cache.digest.cache_clear()
        edited = kernel_cache.digest()
    finally:
        monkeypatch.undo()
        kernel_cache.digest.cache_clear()
    assert same == kernel_cache.digest() != edited


# ---------------------------------------------------------------------------- what falls back
def test_without_a_lean_coupling_or_under_a_watchdog_the_master_steps_in_python(monkeypatch):
    assert master_compiled.unsupported(None, [], None) in ("the coupling runs in the general engine",
                                                           "numba is missing")
    lean = type("Lean", (), {"iterates": True})()
    monkeypatch.setattr(isolation, "BEACON", object())
    assert master_compiled.unsupported(None, [], lean) == "a watched run reports every FMU call from Python"
    monkeypatch.setattr(isolation, "BEACON", None)
    assert "is not a loaded FMI 2.0 FMU" in master_compiled.unsupported(None, [type("S", (), {"name": "v"})()], lean)


def test_the_in_process_test_subsystems_step_in_python(caplog):
    """The in-process slaves of ``tests/test_master_inprocess.py`` are not FMUs: no compiled steps."""
    import test_master_inprocess as MI

    with caplog.at_level(logging.DEBUG, logger="trainbridge.orchestrator.master_compiled"):
        MI.test_explicit_master_lags_but_stays_close()  # the lean coupling's explicit pass
    assert any("is not a loaded FMI 2.0 FMU" in r.getMessage() for r in caplog.records)

