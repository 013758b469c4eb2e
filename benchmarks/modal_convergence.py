"""Convergence of the modal bridge: I of every monitored response against the full FE model.

For the paper's train (10-DOF cars) at a set of speeds and damping cases of the paper study,
computes the impact factor I of every monitored response with the full FE model and with the
modal bridge at several numbers of modes (and the Eurocode cutoff, with and without the static
correction), and prints a Markdown table of the largest |I_modal - I_full| over the speeds.

Run: ``python benchmarks/modal_convergence.py [--speeds 40 80 ...] [--cases 2 3] [--modes 10 20 ...]``.
"""
from __future__ import annotations

import argparse
import logging
from dataclasses import replace

from trainbridge.orchestrator.spec import ReductionSpec, Scenario
from trainbridge.orchestrator.study import resolve_study, run_one


def configurations(modes: list[int]) -> list[tuple[str, ReductionSpec | None]]:
    out: list[tuple[str, ReductionSpec | None]] = [("full FE", None)]
    for n in modes:
        out.append((f"{n} modes", ReductionSpec("modal", modes=n)))
    out.append(("30 Hz rule", ReductionSpec("modal")))
    out.append(("30 Hz rule, no static correction", ReductionSpec("modal", static_correction=False)))
    return out


def impact(scenario: Scenario, reduction: ReductionSpec | None, speed: float, case: int) -> dict[str, float]:
    sc = replace(scenario, bridge=replace(scenario.bridge, reduction=reduction))
    spec = {"speed_kmh": speed, "damping_case": case, "train": "paper", "model": "car_10dof", "method": "coupled",
            "dt_s": scenario.solver.dt}
    return {k: v["I"] for k, v in run_one(sc, spec)["results"].items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--speeds", type=float, nargs="+", default=[40.0, 80.0, 100.0, 115.0, 150.0, 200.0])
    ap.add_argument("--cases", type=int, nargs="+", default=[2, 3])
    ap.add_argument("--modes", type=int, nargs="+", default=[5, 10, 20, 40, 80])
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    scenario = resolve_study("paper")
    confs = configurations(args.modes)
    worst: dict[str, dict[str, float]] = {}
    for case in args.cases:
        for v in args.speeds:
            ref = impact(scenario, None, v, case)
            for name, red in confs[1:]:
                got = impact(scenario, red, v, case)
                for k, I in ref.items():
                    row = worst.setdefault(k, {})
                    row[name] = max(row.get(name, 0.0), abs(got[k] - I))
    names = [n for n, _ in confs[1:]]
    print(f"largest |I_modal - I_full| over {args.speeds} km/h, damping cases {args.cases}, paper train:\n")
    print("| response | " + " | ".join(names) + " |")
    print("|---|" + "---|" * len(names))
    for k, row in worst.items():
        print(f"| {k} | " + " | ".join(f"{row[n]:.4f}" for n in names) + " |")
    print("| **all** | " + " | ".join(f"**{max(r[n] for r in worst.values()):.4f}**" for n in names) + " |")


if __name__ == "__main__":
    main()
