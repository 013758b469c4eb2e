"""Benchmark: iterative FMI master vs coupled solver on the paper's case, one run each, one process.

The paper's train on the paper bridge at 100 km/h, damping case 2, sine irregularity, dt = 0.005 s.
Prints wall times, their ratio, mean iterations per step and the largest relative difference of
the contact forces. Run: ``python benchmarks/iterative_paper.py [--acceleration iqn-ils]``.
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
    ap.add_argument("--acceleration", default="iqn-ils", choices=("none", "constant", "aitken", "iqn-ils"))
    ap.add_argument("--scheme", default="gauss-seidel", choices=("gauss-seidel", "jacobi"))
    ap.add_argument("--tolerance", type=float, default=1e-8)
    ap.add_argument("--speed", type=float, default=100.0)
    args = ap.parse_args()
    sc = scenario.load("paper")
    sc["train"]["speed_kmh"] = args.speed
    sc["solver"].update(acceleration=args.acceleration, scheme=args.scheme, tolerance=args.tolerance)
    coupled = simulate(sc, "coupled")
    with tempfile.TemporaryDirectory() as d:
        run_cosimulation(sc, "explicit", fmu_dir=d)  # builds the FMUs (not timed)
        it = run_cosimulation(sc, "iterative", fmu_dir=d)
    c = it.coupling.as_dict()
    dF = np.abs(it.contact - coupled.contact).max() / np.abs(coupled.contact).max()
    dR = max(np.abs(it.responses[:, j] - coupled.responses[:, j]).max() / np.abs(coupled.responses[:, j]).max()
             for j in range(coupled.responses.shape[1]))
    print(f"steps {len(coupled.t) - 1}, {args.scheme} + {args.acceleration}, tolerance {args.tolerance:g}")
    print(f"coupled:   {coupled.wall_time_s:7.2f} s")
    print(f"iterative: {it.wall_time_s:7.2f} s   ratio {it.wall_time_s / coupled.wall_time_s:.2f}")
    print(f"iterations per step: mean {c['iterations_mean']:.2f}, max {c['iterations_max']}, not converged {c['nonconverged_steps']}")
    print(f"max relative difference: contact forces {dF:.2e}, monitored responses {dR:.2e}")


if __name__ == "__main__":
    main()
