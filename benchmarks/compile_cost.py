"""Benchmark: what the bridge FMU's compiled step costs the first time, and once cached.

Runs the paper's passage at 300 km/h on the FMUs (iterative master) in fresh processes: first
with an empty cache of compiled code (``NUMBA_CACHE_DIR`` a new folder: everything is compiled),
then twice with that cache (a fresh process, a freshly unpacked FMU: the code is loaded). The FMUs
are built once before. Prints the processor time of the time loop and of the whole run of each,
and the load average.

Run: ``python benchmarks/compile_cost.py``.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile

CHILD = """
import json, os, sys, time
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
from trainbridge.orchestrator import scenario
from trainbridge.orchestrator.cosim import run_cosimulation
sc = scenario.load("paper").with_train(speed_kmh=300.0)
t0 = time.process_time()
r = run_cosimulation(sc, "iterative", fmu_dir=sys.argv[1])
print(json.dumps({"run_cpu_s": time.process_time() - t0, "loop_cpu_s": r.cpu_time_s, "steps": len(r.t) - 1}))
"""


def run(fmus: str, cache: str) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    out = subprocess.run([sys.executable, "-c", CHILD, fmus], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as fmus, tempfile.TemporaryDirectory() as warm:
        run(fmus, warm)  # builds the FMUs (and fills this cache, not the measured one)
        with tempfile.TemporaryDirectory() as cache:
            for label in ("first run, nothing cached", "cached, fresh process", "cached, fresh process"):
                r = run(fmus, cache)
                print(f"{label:28s} time loop {r['loop_cpu_s']:6.2f} s, whole run {r['run_cpu_s']:6.2f} s "
                      f"of processor time ({r['steps']} steps)")
    print(f"load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
