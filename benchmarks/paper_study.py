"""Benchmark: the whole paper study (every 5 km/h, sections 5.1-5.3), full FE model and modal bridge.

Runs ``trainbridge study paper`` (all runs, all local cores) with the full FE model and with the
modal bridge at the Eurocode cutoff, each into a fresh folder, prints both wall times, and
compares the two ``impact_factors.csv``: every row's I within 0.01 (absolute) or 2 %, the rows
beyond that listed. ``--method iterative`` runs the same study on the FMUs instead and compares
it with the coupled study to 1e-6 in I.

Run: ``python benchmarks/paper_study.py [--workers N] [--out DIR] [--only fe|modal] [--method iterative] [--quick]``.
"""
from __future__ import annotations

import argparse
import collections
import csv
import os
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from trainbridge.orchestrator.scenario import set_reduction
from trainbridge.orchestrator.study import resolve_study, run_study


def timed_study(out: Path, reduction: str, method: str, workers: int | None, quick: bool = False) -> float:
    sc = set_reduction(resolve_study("paper"), reduction).with_solver(method=method)
    sc = replace(sc, study=replace(sc.study, groups=tuple(replace(g, methods=(method,)) for g in sc.study.groups)))
    t0 = time.perf_counter()
    run_study(sc, out, workers=workers, quick=quick)
    return time.perf_counter() - t0


def read_rows(path: Path) -> dict[tuple, dict]:
    with open(path, newline="") as f:
        return {(r["speed_kmh"], r["damping_case"], r["train"], r["model"], r.get("contact", "bilateral"), r["response"]): r
                for r in csv.DictReader(f)}


def compare(a: Path, b: Path, abs_tol: float, rel_tol: float) -> list[tuple]:
    """Rows of ``b`` whose I differs from ``a``'s by more than ``abs_tol`` and ``rel_tol`` (both)."""
    ra, rb = read_rows(a / "impact_factors.csv"), read_rows(b / "impact_factors.csv")
    if ra.keys() != rb.keys():
        raise SystemExit(f"the two studies have different rows ({len(ra)} and {len(rb)})")
    out, worst = [], 0.0
    for k, x in ra.items():
        Ia, Ib = float(x["I"]), float(rb[k]["I"])
        d = abs(Ib - Ia)
        worst = max(worst, d)
        if d > abs_tol and d > rel_tol * abs(Ia):
            out.append((k, Ia, Ib))
    print(f"  {len(ra)} rows; largest |dI| = {worst:.2e}; rows beyond {abs_tol:g} and {100 * rel_tol:g} %: {len(out)}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--out", type=Path, default=None, help="keep the studies here (default: a temporary folder)")
    ap.add_argument("--only", choices=("fe", "modal"), default=None, help="run one of the two")
    ap.add_argument("--method", choices=("coupled", "iterative"), default="coupled")
    ap.add_argument("--quick", action="store_true", help="the coarse speed grid of trainbridge study --quick")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = args.out or Path(tmp)
        walls = {}
        kinds = [k for k in ("fe", "modal") if args.only in (None, k)] if args.method == "coupled" else ["fe"]
        for kind in kinds:
            out = root / f"{kind}-{args.method}"
            walls[kind] = timed_study(out, "none" if kind == "fe" else "modal", args.method, args.workers, args.quick)
            print(f"paper study, {'full FE model' if kind == 'fe' else 'modal bridge (Eurocode cutoff)'}, "
                  f"{args.method}: {walls[kind]:.0f} s ({walls[kind] / 60:.1f} min)")
        if args.method == "iterative":
            ref = root / "fe-coupled"
            if not (ref / "impact_factors.csv").exists():
                coupled = timed_study(ref, "none", "coupled", args.workers, args.quick)
                print(f"paper study, full FE model, coupled: {coupled:.0f} s; iterative / coupled = "
                      f"{walls['fe'] / coupled:.2f} (load average now {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores)")
            print("iterative (FMUs) against coupled:")
            compare(ref, root / "fe-iterative", 1e-6, 0.0)
        elif len(walls) == 2:
            print("modal against the full model:")
            beyond = compare(root / "fe-coupled", root / "modal-coupled", 0.01, 0.02)
            by = collections.Counter((k[4], k[1]) for k, _, _ in beyond)  # (contact, damping case)
            print("  rows beyond, by contact and damping case: "
                  + (", ".join(f"{c} case {d}: {n}" for (c, d), n in sorted(by.items())) or "none"))
            for k, Ia, Ib in beyond:
                print(f"    {k}: full {Ia:.4f}, modal {Ib:.4f}")


if __name__ == "__main__":
    main()
