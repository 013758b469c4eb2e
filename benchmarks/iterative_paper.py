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
``--phases`` reruns the iterative case of the full model at 5 ms with timers around the master's
phases and prints where the time goes.

Run: ``python benchmarks/iterative_paper.py [--only full|modal] [--dt 0.005 ...] [--repeats 3] [--phases]``.
"""
from __future__ import annotations

import argparse
import collections
import os
import statistics
import sys
import tempfile
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # small matrices: BLAS threads only contend for the cores

import numpy as np  # noqa: E402

from trainbridge.orchestrator import fmpy_slave, master, scenario  # noqa: E402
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
          (lean.LeanCoupling, "step", "coupling, whole step")]

#: Targets of the issue this benchmark answers: iterative and explicit per step over coupled.
TARGETS = {"iterative": 2.0, "explicit": 1.5}


def load_ok(label: str) -> bool:
    """Print the load average; whether it is at most the number of cores."""
    load, cores = os.getloadavg()[0], os.cpu_count() or 1
    print(f"load average ({label}): {load:.2f} on {cores} cores")
    return load <= cores


def phases(sc, d: str) -> None:
    """Rerun the iterative case with timers around :data:`PHASES`; print us per step."""
    spent: dict[str, float] = collections.defaultdict(float)

    def timed(fn, key):
        def wrapper(*a, **k):
            t0 = time.process_time()
            try:
                return fn(*a, **k)
            finally:
                spent[key] += time.process_time() - t0
        return wrapper

    originals = [(cls, name, getattr(cls, name)) for cls, name, _ in PHASES]
    for (cls, name, key), (_, _, fn) in zip(PHASES, originals):
        setattr(cls, name, timed(fn, key))
    try:
        it = run_cosimulation(sc, "iterative", fmu_dir=d)
    finally:
        for cls, name, fn in originals:
            setattr(cls, name, fn)
    n = len(it.t) - 1
    whole = spent.pop(PHASES[-1][2])
    halves = spent[PHASES[0][2]] + spent[PHASES[1][2]]
    print(f"where the time goes (us of processor time per step, timers on: {1e6 * it.cpu_time_s / n:.0f} in all):")
    for key, value in spent.items():
        print(f"  {key:52s} {1e6 * value / n:7.1f}")
    print(f"  {'coupling algebra (compiled) and its Python':52s} {1e6 * (whole - halves) / n:7.1f}")
    rest = it.cpu_time_s - whole - sum(v for k, v in spent.items() if k not in (PHASES[0][2], PHASES[1][2]))
    print(f"  {'master loop, rest':52s} {1e6 * rest / n:7.1f}")


def case(sc, d: str, repeats: int) -> dict:
    """Median processor time per step of each method, iterations and the force difference."""
    simulate(sc, "coupled")  # loads the compiled step once per process (not timed, as the FMU build)
    run_cosimulation(sc, "explicit", fmu_dir=d)  # builds the FMUs, loads their compiled code (not timed)
    cpu: dict[str, list[float]] = {m: [] for m in ("coupled", "iterative", "explicit")}
    for _ in range(repeats):  # in turn, so that a change of load meets every method
        ref = simulate(sc, "coupled")
        cpu["coupled"].append(ref.cpu_time_s)
        it = run_cosimulation(sc, "iterative", fmu_dir=d)
        cpu["iterative"].append(it.cpu_time_s)
        ex = run_cosimulation(sc, "explicit", fmu_dir=d)
        cpu["explicit"].append(ex.cpu_time_s)
    n = len(ref.t) - 1
    scale = np.abs(ref.contact).max()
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
    args = ap.parse_args()
    quiet = load_ok("start")
    base = scenario.load("paper").with_train(speed_kmh=100.0)
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for model in [m for m in ("full", "modal") if args.only in (None, m)]:
            sc = scenario.set_reduction(base, "none" if model == "full" else "modal")
            for dt in args.dt:
                r = case(sc.with_solver(dt=dt), d, args.repeats)
                rows.append((model, dt, r))
                print(f"{model:5s} dt {1e3 * dt:g} ms, {r['steps']} steps: coupled {r['us']['coupled']:.1f} us, "
                      f"iterative {r['us']['iterative']:.1f} us ({r['iterations']:.2f} it/step), "
                      f"explicit {r['us']['explicit']:.1f} us per step", flush=True)
        if args.phases:
            phases(base, d)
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
