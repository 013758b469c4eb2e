"""Benchmark: the FMI masters (iterative and explicit) against the coupled solver, per step, one process.

The paper's train on the paper bridge at 100 km/h, damping case 2, sine irregularity; for each
bridge model (the full FE model and the modal bridge at the Eurocode cutoff) and time step
(5 ms and 2 ms): the processor time of the time loop (``PassageResult.cpu_time_s``, set-up
apart) of the coupled solver, the iterative master (Gauss-Seidel with Newton on the FMUs' step
Jacobians) and the explicit master, median of ``--repeats`` runs taken in turn; their ratios to
the coupled step; the mean iterations per step and the largest difference of the contact forces
from the coupled solver's (relative to the largest force).

The load average is printed at the start and the end; above the number of cores the ratios are
not reported (exit code 3), since a shared machine's figures are then not the program's.
The co-simulation runs use the master's compiled steps (:mod:`trainbridge.orchestrator.master_compiled`);
``--python-master`` also times the Python master (the compiled steps off, the reference) and
checks that both give the same runs to the bit. ``--phases`` reruns the paper case (full model,
5 ms) with timers and prints where the time goes: the Python master's iterative run with timers
around its phases, and the compiled master's iterative and explicit runs with their FMI calls
timed inside the compiled steps.

Run: ``python benchmarks/iterative_paper.py [--only full|modal] [--dt 0.005 ...] [--repeats 3] [--phases]
[--python-master]``.
"""
from __future__ import annotations

import argparse
import collections
import functools
import os
import statistics
import sys
import tempfile
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # small matrices: BLAS threads only contend for the cores

import numpy as np  # noqa: E402

from trainbridge.orchestrator import (  # noqa: E402
    cosim,
    fmi_calls as fc,
    fmpy_slave,
    master,
    master_compiled,
    master_kernels,
    scenario,
)
from trainbridge.orchestrator.cosim import run_cosimulation  # noqa: E402
from trainbridge.orchestrator.coupling import lean  # noqa: E402
from trainbridge.orchestrator.run import simulate  # noqa: E402

#: (class, method, phase): what ``--phases`` times. The bridge and vehicle halves include their
#: FMI calls; the coupling's own work (the lean loop's Python, its compiled calls and the bridge's
#: Jacobian read) is its step less the halves.
PHASES = [(master.Exchange, "bridge_half", "bridge: restore, set F, doStep, get z"),
          (master.Exchange, "vehicle_half", "vehicles: restore, set z, doStep, get F"),
          (master.Exchange, "read_record", "bridge: end state and responses (get)"),
          (master.Exchange, "read_positions", "vehicles: get x, v"),
          (master.Exchange, "begin_step", "bridge: set x, v"),
          (fmpy_slave.FmpySlave, "save", "save states (the bridge's history solve included)"),
          (cosim.MeteredRows, "add", "rows kept: history, deck-acceleration meter (Python)"),
          (lean.LeanCoupling, "step", "coupling, whole step")]

#: The Python master's runs (``--python-master``) of each co-simulation method.
PYTHON_MASTER = {"iterative": "iterative (Python master)", "explicit": "explicit (Python master)"}

#: Targets of the issue this benchmark answers: iterative and explicit per step over coupled.
TARGETS = {"iterative": 2.0, "explicit": 1.5}


def load_ok(label: str) -> bool:
    """Print the load average; whether it is at most the number of cores."""
    load, cores = os.getloadavg()[0], os.cpu_count() or 1
    print(f"load average ({label}): {load:.2f} on {cores} cores")
    return load <= cores


def python_master(enabled: bool):
    """The master's options with its compiled steps off (``enabled``: the FMI calls and the lean
    loop in Python, the reference) or as they are; restored by the returned undo."""
    original = cosim.MasterOptions
    if enabled:
        cosim.MasterOptions = functools.partial(original, compiled=False)

    def undo():
        cosim.MasterOptions = original
    return undo


def timed(fn, spent: dict, key: str):
    def wrapper(*a, **k):
        t0 = time.process_time()
        try:
            return fn(*a, **k)
        finally:
            spent[key] += time.process_time() - t0
    return wrapper


def python_phases(sc, d: str) -> None:
    """The iterative case with the Python master, timers around :data:`PHASES`; us per step."""
    spent: dict[str, float] = collections.defaultdict(float)
    originals = [(cls, name, getattr(cls, name)) for cls, name, _ in PHASES]
    for (cls, name, key), (_, _, fn) in zip(PHASES, originals):
        setattr(cls, name, timed(fn, spent, key))
    undo = python_master(True)
    try:
        it = run_cosimulation(sc, "iterative", fmu_dir=d)
    finally:
        undo()
        for cls, name, fn in originals:
            setattr(cls, name, fn)
    n = len(it.t) - 1
    whole = spent.pop(PHASES[-1][2])
    halves = spent[PHASES[0][2]] + spent[PHASES[1][2]]
    print(f"Python master, where the time goes (us of processor time per step, timers on: "
          f"{1e6 * it.cpu_time_s / n:.0f} in all):")
    for key, value in spent.items():
        print(f"  {key:52s} {1e6 * value / n:7.1f}")
    print(f"  {'coupling algebra (compiled) and its Python':52s} {1e6 * (whole - halves) / n:7.1f}")
    rest = it.cpu_time_s - whole - sum(v for k, v in spent.items() if k not in (PHASES[0][2], PHASES[1][2]))
    print(f"  {'master loop, rest':52s} {1e6 * rest / n:7.1f}")


def compiled_phases(sc, d: str, method: str) -> None:
    """``method`` with the compiled master, its FMI calls timed inside the compiled steps; us per step.

    Each timed call costs two clock readings (measured, and taken off: half of each inside the
    call's interval, half outside it), so the figures are those of an untimed run to about
    that precision.
    """
    profile = master_compiled.PROFILE = master_compiled.CallProfile()
    spent: dict[str, float] = collections.defaultdict(float)
    kernel, add = master_kernels.steps, cosim.MeteredRows.add
    master_kernels.steps = timed(kernel, spent, "steps")
    cosim.MeteredRows.add = timed(add, spent, "rows")
    try:
        run = run_cosimulation(sc, method, fmu_dir=d)
    finally:
        master_kernels.steps, master_compiled.PROFILE, cosim.MeteredRows.add = kernel, None, add
    n, clock = len(run.t) - 1, profile.clock_ns()
    calls = profile.spent - clock * profile.counts  # ns, each call's interval holds about one reading
    n_calls = int(profile.counts.sum())
    print(f"compiled master, {method}: where the time goes (us of processor time per step, timers on: "
          f"{1e6 * run.cpu_time_s / n:.0f} in all; {n_calls / n:.1f} FMI calls per step, a clock "
          f"reading {clock:.0f} ns, taken off):")
    for row, who in enumerate(("bridge", "vehicles")):
        for c, name in enumerate(fc.SLOTS):
            if profile.counts[row, c]:
                print(f"  {f'{who}: {name} ({profile.counts[row, c] / n:.1f} per step)':52s} "
                      f"{1e-3 * calls[row, c] / n:7.1f}")
    print(f"  {'FMI calls in all':52s} {1e-3 * calls.sum() / n:7.1f}")
    master = 1e9 * spent["steps"] - calls.sum() - 2 * clock * n_calls
    print(f"  {'compiled master (algebra, glue, recording)':52s} {1e-3 * master / n:7.1f}")
    print(f"  {'rows kept: history, deck-acceleration meter (Python)':52s} {1e6 * spent['rows'] / n:7.1f}")
    rest = run.cpu_time_s - spent["steps"] - spent["rows"]
    print(f"  {'master loop, rest (Python, per block of steps)':52s} {1e6 * rest / n:7.1f}")


def timed_run(sc, d: str, method: str) -> tuple[float, object]:
    """Processor time of the time loop of one run, s, and the run: ``method`` is ``coupled``,
    a co-simulation method, or one with `` (Python master)`` (the master's compiled steps off)."""
    if method == "coupled":
        out = simulate(sc, "coupled")
        return out.cpu_time_s, out
    name, _, how = method.partition(" ")
    undo = python_master(bool(how))
    try:
        out = run_cosimulation(sc, name, fmu_dir=d)
    finally:
        undo()
    return out.cpu_time_s, out


def case(sc, d: str, repeats: int, python: bool = False) -> dict:
    """Median processor time per step of each method, iterations and the force difference
    (``python``: the Python master's runs too)."""
    simulate(sc, "coupled")  # loads the compiled step once per process (not timed, as the FMU build)
    run_cosimulation(sc, "explicit", fmu_dir=d)  # builds the FMUs, loads their compiled code (not timed)
    methods = ["coupled", "iterative", "explicit"] + (list(PYTHON_MASTER.values()) if python else [])
    cpu: dict[str, list[float]] = {m: [] for m in methods}
    runs: dict[str, object] = {}
    for _ in range(repeats):  # in turn, so that a change of load meets every method
        for m in methods:
            seconds, runs[m] = timed_run(sc, d, m)
            cpu[m].append(seconds)
    ref, it, ex = runs["coupled"], runs["iterative"], runs["explicit"]
    n = len(ref.t) - 1
    scale = np.abs(ref.contact).max()
    if python:  # the compiled master is the Python master's to the bit
        for m, p in PYTHON_MASTER.items():
            same = np.array_equal(runs[m].contact, runs[p].contact) and np.array_equal(runs[m].responses,
                                                                                   runs[p].responses)
            print(f"  {m}: compiled and Python master {'bitwise equal' if same else 'DIFFER'}")
    return {"steps": n, "us": {m: 1e6 * statistics.median(v) / n for m, v in cpu.items()},
            "iterations": it.coupling.as_dict()["iterations_mean"],
            "dF": {"iterative": np.abs(it.contact - ref.contact).max() / scale,
                   "explicit": np.abs(ex.contact - ref.contact).max() / scale}}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--only", choices=("full", "modal"), default=None, help="one bridge model (default both)")
    ap.add_argument("--dt", type=float, nargs="+", default=[0.005, 0.002], help="time steps, s")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--phases", action="store_true", help="also time the master's phases")
    ap.add_argument("--python-master", action="store_true",
                    help="also time the Python master (the compiled steps off) and check it gives the same runs")
    args = ap.parse_args()
    quiet = load_ok("start")
    base = scenario.load("paper").with_train(speed_kmh=100.0)
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for model in [m for m in ("full", "modal") if args.only in (None, m)]:
            sc = scenario.set_reduction(base, "none" if model == "full" else "modal")
            for dt in args.dt:
                r = case(sc.with_solver(dt=dt), d, args.repeats, args.python_master)
                rows.append((model, dt, r))
                print(f"{model:5s} dt {1e3 * dt:g} ms, {r['steps']} steps: coupled {r['us']['coupled']:.1f} us, "
                      f"iterative {r['us']['iterative']:.1f} us ({r['iterations']:.2f} it/step), "
                      f"explicit {r['us']['explicit']:.1f} us per step", flush=True)
                for m, p in PYTHON_MASTER.items() if args.python_master else ():
                    print(f"      {p}: {r['us'][p]:.1f} us per step (compiled / Python: {r['us'][m] / r['us'][p]:.2f})")
        if args.phases:
            python_phases(base, d)
            for method in ("iterative", "explicit"):
                compiled_phases(base, d, method)
    quiet = load_ok("end") and quiet
    print()
    print("| bridge | dt | coupled, us/step | iterative, us/step | ratio | explicit, us/step | ratio | "
          "it/step | dF iterative | dF explicit |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for model, dt, r in rows:
        us = r["us"]
        ratio = {m: us[m] / us["coupled"] for m in TARGETS}
        text = {m: f"{ratio[m]:.2f}" if quiet else "-" for m in TARGETS}
        print(f"| {model} | {1e3 * dt:g} ms | {us['coupled']:.1f} | {us['iterative']:.1f} | {text['iterative']} | "
              f"{us['explicit']:.1f} | {text['explicit']} | {r['iterations']:.2f} | {r['dF']['iterative']:.1e} | "
              f"{r['dF']['explicit']:.1e} |")
    if not quiet:
        print("the load exceeded the core count: ratios not reported", file=sys.stderr)
        return 3
    return 0


if __name__ == "__main__":
    sys.exit(main())
