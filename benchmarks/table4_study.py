"""Benchmark: the full Table 4 study (damping cases 1-3, 0-200 km/h every 5 km/h, coupled solver).

Runs the "5.1 effect of damping" group of the shipped paper study (bilateral contact, and
unilateral unless ``--bilateral``) on all local cores into a fresh folder and prints the wall
time. Run: ``python benchmarks/table4_study.py [--workers N] [--out DIR] [--bilateral]``.
"""
from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from trainbridge.orchestrator.study import execute, expand, resolve_study, rows_of, write_csv


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--out", type=Path, default=None, help="keep the results here (default: a temporary folder)")
    ap.add_argument("--bilateral", action="store_true", help="the paper's contact only (123 runs)")
    args = ap.parse_args()
    sc = resolve_study("paper")
    first, *rest = (g for g in sc.study.groups if g.name.startswith("5.1"))
    if args.bilateral:
        first = replace(first, contacts=("bilateral",))
    sc = replace(sc, study=replace(sc.study, groups=(first, *rest)))
    runs = expand(sc)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        t0 = time.perf_counter()
        results, failures = execute(sc, runs, out, workers=args.workers)
        wall = time.perf_counter() - t0
        write_csv(rows_of(results), out / "impact_factors.csv")
    print(f"Table 4 study: {len(runs)} runs ({len(failures)} failed), dt = {sc.solver.dt} s, wall time {wall:.0f} s")


if __name__ == "__main__":
    main()
