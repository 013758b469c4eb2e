"""Benchmark: iterative FMI master vs coupled solver on the paper's case, one run each, one process.

The paper's train on the paper bridge at 100 km/h, damping case 2, sine irregularity, dt = 0.005 s
(``--dt``). Prints wall times, their ratio, mean iterations per step, the wall time per step and
per iteration, and the largest relative difference of the contact forces and the responses.
Run: ``python benchmarks/iterative_paper.py [--dt 0.002] [--acceleration iqn-ils]``.
"""
from __future__ import annotations

import argparse
import tempfile

import numpy as np

from trainbridge.orchestrator import scenario
from trainbridge.orchestrator.cosim import run_cosimulation
from trainbridge.orchestrator.run import simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--acceleration", default=None, choices=("none", "constant", "aitken", "iqn-ils", "iqn-imvj"),
                    help="default: the scenario's")
    ap.add_argument("--scheme", default="gauss-seidel", choices=("gauss-seidel", "jacobi"))
    ap.add_argument("--tolerance", type=float, default=1e-8)
    ap.add_argument("--speed", type=float, default=100.0)
    ap.add_argument("--dt", type=float, default=None, help="time step, s (default: the scenario's, 0.005)")
    args = ap.parse_args()
    sc = scenario.load("paper")
    sc["train"]["speed_kmh"] = args.speed
    if args.dt is not None:
        sc["solver"]["dt"] = args.dt
    sc["solver"].update(scheme=args.scheme, tolerance=args.tolerance)
    if args.acceleration is not None:
        sc["solver"]["acceleration"] = args.acceleration
    coupled = simulate(sc, "coupled")
    with tempfile.TemporaryDirectory() as d:
        run_cosimulation(sc, "explicit", fmu_dir=d)  # builds the FMUs (not timed)
        it = run_cosimulation(sc, "iterative", fmu_dir=d)
    c = it.coupling.as_dict()
    dF = np.abs(it.contact - coupled.contact).max() / np.abs(coupled.contact).max()
    dR = max(np.abs(it.responses[:, j] - coupled.responses[:, j]).max() / np.abs(coupled.responses[:, j]).max()
             for j in range(coupled.responses.shape[1]))
    n = len(coupled.t) - 1
    per_step, per_iteration = it.wall_time_s / n, it.wall_time_s / (n * c["iterations_mean"])
    print(f"steps {n} of {sc['solver']['dt']:g} s, {args.scheme} + {sc['solver']['acceleration']}, tolerance {args.tolerance:g}")
    print(f"coupled:   {coupled.wall_time_s:7.2f} s   {1e6 * coupled.wall_time_s / n:6.0f} us per step")
    print(f"iterative: {it.wall_time_s:7.2f} s   ratio {it.wall_time_s / coupled.wall_time_s:.2f}   "
          f"{1e6 * per_step:6.0f} us per step, {1e6 * per_iteration:6.0f} us per iteration (step costs included)")
    print(f"iterations per step: mean {c['iterations_mean']:.2f}, max {c['iterations_max']}, not converged {c['nonconverged_steps']}")
    print(f"max relative difference: contact forces {dF:.2e}, monitored responses {dR:.2e}")


if __name__ == "__main__":
    main()
