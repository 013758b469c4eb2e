"""Benchmark: the set-up of a study with many groups, before any run is computed.

Writes a study of ``--groups`` groups (default 3000) that all ask for the same run of the small
beam of ``tests/data/tiny_study.toml``, then times loading it and expanding it into its distinct
runs and their ids (:func:`~trainbridge.orchestrator.study_plan.expand`): one run, named by every
group. Prints the processor time of each part and the load average.

Run: ``python benchmarks/study_expand.py [--groups 3000]``.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from trainbridge.orchestrator.study_plan import expand, resolve_study

TINY = Path(__file__).resolve().parents[1] / "tests" / "data" / "tiny_study.toml"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--groups", type=int, default=3000)
    args = ap.parse_args()
    base = TINY.read_text()
    head = base[: base.index("[[study.groups]]")]
    group = ('[[study.groups]]\nname = "g{i}"\nspeeds_kmh = [80]\ndamping_cases = [2]\ntrains = ["locomotive"]\n'
             'models = ["moving_force_4axle"]\n')
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "groups.toml"
        path.write_text(head + "".join(group.format(i=i) for i in range(args.groups)))
        t0 = time.process_time()
        scenario = resolve_study(str(path))
        t1 = time.process_time()
        runs = expand(scenario)
        t2 = time.process_time()
    print(f"{args.groups} groups: loaded in {t1 - t0:.2f} s, expanded in {t2 - t1:.2f} s of processor time "
          f"into {len(runs)} run(s) named by {len(runs[0]['groups'])} groups")


if __name__ == "__main__":
    main()
