"""Benchmark: iterative FMI master vs coupled solver on the paper's case, one run each, one process.

The paper's train on the paper bridge at 100 km/h, damping case 2, sine irregularity, dt = 0.005 s
(``--dt``). Prints wall times, their ratio, mean iterations per step, the wall time per step and
per iteration, and the largest relative difference of the contact forces and the responses;
also the explicit (non-iterating) master's time per step. ``--phases`` reruns the iterative
case with timers around the master's phases (the timers add about 1 us per call) and prints
where the time goes.
Run: ``python benchmarks/iterative_paper.py [--dt 0.002] [--acceleration iqn-imvj] [--phases]``.
"""
from __future__ import annotations

import argparse
import collections
import tempfile
import time

import numpy as np

from trainbridge.orchestrator import fmpy_slave, master, scenario
from trainbridge.orchestrator.cosim import run_cosimulation
from trainbridge.orchestrator.coupling import engine
from trainbridge.orchestrator.run import simulate

#: (class, method, phase): what ``--phases`` times. The bridge and vehicle halves include their
#: FMI calls; the engine's own work is its step less the halves and the acceleration.
PHASES = [(master._Exchange, "bridge_half", "bridge: restore, set F, doStep, get z"),
          (master._Exchange, "vehicle_half", "vehicles: restore, set z, doStep, get F"),
          (master._Exchange, "read_record", "bridge: end state and responses (get)"),
          (master._Exchange, "read_positions", "vehicles: get x, v"),
          (master._Exchange, "begin_step", "bridge: set x, v"),
          (fmpy_slave.FmpySlave, "save", "save states (the bridge's history solve included)"),
          (engine.CouplingEngine, "step", "coupling engine, whole step")]


def phases(sc, d: str) -> None:
    """Rerun the iterative case with timers around :data:`PHASES`; print us per step."""
    spent: dict[str, float] = collections.defaultdict(float)

    def timed(fn, key):
        def wrapper(*a, **k):
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                spent[key] += time.perf_counter() - t0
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
    print(f"where the time goes (us per step, timers on: {1e6 * it.wall_time_s / n:.0f} us per step in all):")
    for key, value in spent.items():
        print(f"  {key:52s} {1e6 * value / n:7.1f}")
    print(f"  {'coupling engine and acceleration, own work':52s} {1e6 * (whole - halves) / n:7.1f}")
    rest = it.wall_time_s - whole - sum(v for k, v in spent.items() if k not in (PHASES[0][2], PHASES[1][2]))
    print(f"  {'master loop, rest':52s} {1e6 * rest / n:7.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--acceleration", default=None, choices=("none", "constant", "aitken", "iqn-ils", "iqn-imvj", "newton"),
                    help="default: the scenario's")
    ap.add_argument("--scheme", default="gauss-seidel", choices=("gauss-seidel", "jacobi"))
    ap.add_argument("--tolerance", type=float, default=1e-8)
    ap.add_argument("--speed", type=float, default=100.0)
    ap.add_argument("--dt", type=float, default=None, help="time step, s (default: the scenario's, 0.005)")
    ap.add_argument("--phases", action="store_true", help="also time the master's phases")
    args = ap.parse_args()
    sc = scenario.load("paper").with_train(speed_kmh=args.speed)
    sc = sc.with_solver(scheme=args.scheme, tolerance=args.tolerance, dt=args.dt or sc.solver.dt,
                        acceleration=args.acceleration or sc.solver.acceleration)
    simulate(sc, "coupled")  # loads the compiled step, once per process (not timed, as the FMU build)
    coupled = simulate(sc, "coupled")
    with tempfile.TemporaryDirectory() as d:
        run_cosimulation(sc, "explicit", fmu_dir=d)  # builds the FMUs (not timed)
        it = run_cosimulation(sc, "iterative", fmu_dir=d)
        ex = run_cosimulation(sc, "explicit", fmu_dir=d)
        if args.phases:
            phases(sc, d)
    c = it.coupling.as_dict()
    dF = np.abs(it.contact - coupled.contact).max() / np.abs(coupled.contact).max()
    dR = max(np.abs(it.responses[:, j] - coupled.responses[:, j]).max() / np.abs(coupled.responses[:, j]).max()
             for j in range(coupled.responses.shape[1]))
    n = len(coupled.t) - 1
    per_step, per_iteration = it.wall_time_s / n, it.wall_time_s / (n * c["iterations_mean"])
    print(f"steps {n} of {sc.solver.dt:g} s, {args.scheme} + {sc.solver.acceleration}, tolerance {args.tolerance:g}")
    print(f"coupled:   {coupled.wall_time_s:7.2f} s   {1e6 * coupled.wall_time_s / n:6.0f} us per step")
    print(f"iterative: {it.wall_time_s:7.2f} s   ratio {it.wall_time_s / coupled.wall_time_s:.2f}   "
          f"{1e6 * per_step:6.0f} us per step, {1e6 * per_iteration:6.0f} us per iteration (step costs included)")
    print(f"explicit:  {ex.wall_time_s:7.2f} s   ratio {ex.wall_time_s / coupled.wall_time_s:.2f}   "
          f"{1e6 * ex.wall_time_s / n:6.0f} us per step (one pass, no iteration)")
    print(f"iterations per step: mean {c['iterations_mean']:.2f}, max {c['iterations_max']}, not converged {c['nonconverged_steps']}")
    print(f"max relative difference: contact forces {dF:.2e}, monitored responses {dR:.2e}")


if __name__ == "__main__":
    main()
