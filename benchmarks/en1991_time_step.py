"""Time-step convergence of the deck acceleration of the shipped EN 1991-2 check (``en1991_hslm``).

For each HSLM-A train at a speed, the largest deck acceleration at each step against a run at the
finest step, and the check's own step (``1 / (60 fc)``) against a quarter of it. Run:
``python benchmarks/en1991_time_step.py [--trains hslm_a1 hslm_a8] [--speeds 210 300]
[--steps 0.002 0.001 0.0005 0.00025 0.000125] [--quarter]``.
"""
from __future__ import annotations

import argparse
from dataclasses import replace

from trainbridge.orchestrator.en1991 import check_time_step
from trainbridge.orchestrator.run import simulate
from trainbridge.orchestrator.scenario import load
from trainbridge.orchestrator.spec import TrainSpec


def peak(scenario, train: str, speed: float, dt: float) -> float:
    """The largest deck acceleration (m/s^2) of one run of ``train`` at ``speed`` (km/h), step ``dt`` (s)."""
    run = replace(scenario, study=None, solver=replace(scenario.solver, dt=dt),
                  train=TrainSpec(speed_kmh=speed, damping_case=1, start_x=0.0, preset=train, model="moving_force"))
    return float(simulate(run).deck_acceleration.peak.max())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--trains", nargs="+", default=["hslm_a1", "hslm_a8"])
    ap.add_argument("--speeds", type=float, nargs="+", default=[210.0, 300.0], help="km/h, one per train")
    ap.add_argument("--steps", type=float, nargs="+", default=[0.002, 0.001, 0.0005, 0.00025, 0.000125])
    ap.add_argument("--quarter", action="store_true", help="only the check's step against a quarter of it")
    args = ap.parse_args()
    s = load("en1991_hslm")
    dt = check_time_step(s)
    for train, v in zip(args.trains, args.speeds):
        if args.quarter:
            a, a4 = peak(s, train, v, dt), peak(s, train, v, dt / 4)
            print(f"{train} @ {v:g} km/h: {a:.4f} m/s^2 at {dt:g} s, {a4:.4f} at {dt / 4:g} s: {100 * (a / a4 - 1):+.3f} %")
            continue
        values = [(step, peak(s, train, v, step)) for step in args.steps]
        ref = values[-1][1]
        print(f"{train} @ {v:g} km/h: " + ", ".join(f"{step:g} s {100 * (a / ref - 1):+.2f} %" for step, a in values[:-1])
              + f" (against {values[-1][0]:g} s: {ref:.4f} m/s^2)")


if __name__ == "__main__":
    main()
