"""Benchmark: the coupled solver on the paper's case (train at 100 km/h, damping case 2, sine).

Prints the wall time per step and its ratio to the floor: one solve with the prefactored
effective bridge matrix (a single right-hand side). Run: ``python benchmarks/coupled_paper.py``.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from trainbridge.models.bridge.operator import BridgeOperator
from trainbridge.models.solvers.coupled import KERNELS, CoupledOptions, solve_coupled
from trainbridge.orchestrator import factory, scenario


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3, help="runs (the best is reported)")
    ap.add_argument("--kernel", choices=KERNELS, default="compiled", help="implementation of the step")
    args = ap.parse_args()
    sc = scenario.load("paper")
    bridge, _ = factory.make_bridge(sc)
    train = factory.make_train(sc)
    irr = factory.make_track(sc, bridge)
    responses = factory.monitored_responses(sc, bridge)
    passage = factory.make_passage(sc)
    opts = CoupledOptions(dt=sc.solver.dt, kernel=args.kernel)
    op = BridgeOperator(bridge, opts.dt)
    rhs = np.random.default_rng(0).standard_normal(bridge.n)
    n = 3000
    t0 = time.perf_counter()
    for _ in range(n):
        op.lu.solve(rhs)
    floor = (time.perf_counter() - t0) / n
    best = np.inf
    for _ in range(args.repeat):
        h = solve_coupled(bridge, train, irr, passage, responses, opts)
        best = min(best, h.wall_time_s / (len(h.t) - 1))
    print(f"bridge DOFs {bridge.n}, axles {train.n_axles}, steps {len(h.t) - 1}, dt {opts.dt} s")
    print(f"one prefactored solve: {floor * 1e6:.1f} us")
    print(f"coupled step ({args.kernel}): {best * 1e6:.1f} us  (ratio {best / floor:.2f} x the solve)")
    print(f"whole passage:         {best * (len(h.t) - 1):.2f} s")


if __name__ == "__main__":
    main()
