"""Check: the same SSP run by FMPy in N fresh processes, and how each process exits.

A crash at exit ("corrupted double-linked list", once in three FMPy runs of one SSP) was seen in
an earlier round. This builds the FMUs and the SSP of a small scenario (``--scenario``, default a
simple beam with a locomotive), then runs FMPy's ``simulate_ssp`` over ``--stop`` seconds in
``--runs`` fresh Python processes and prints each exit status, and the stderr of any that did not
exit 0.

Run: ``python benchmarks/fmpy_exit_repeat.py [--runs 20] [--scenario FILE] [--stop 0.3]``.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

BEAM = """
[bridge]
preset = "simple_beam"
span = 20.0
elements = 10
E = 3.0e10
I = 2.0
mass_per_length = 10000.0
[train]
speed_kmh = 100.0
preset = "locomotive"
[solver]
dt = 0.01
"""

CHILD = "import sys\nfrom fmpy.ssp.simulation import simulate_ssp\nsimulate_ssp(sys.argv[1], stop_time=float(sys.argv[2]), step_size=0.01)\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--scenario", type=Path, default=None)
    ap.add_argument("--stop", type=float, default=0.3, help="stop time of each run, s")
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as d:
        scenario = args.scenario
        if scenario is None:
            scenario = Path(d) / "beam.toml"
            scenario.write_text(BEAM)
        out = Path(d) / "system"
        subprocess.run([sys.executable, "-m", "trainbridge.orchestrator.cli", "fmus", "build", str(scenario), "--out",
                        str(out)], check=True, capture_output=True)
        bad = 0
        for i in range(1, args.runs + 1):
            run = subprocess.run([sys.executable, "-c", CHILD, str(out / "system.ssp"), str(args.stop)],
                                 capture_output=True, text=True)
            print(f"run {i}: exit status {run.returncode}")
            if run.returncode != 0:
                bad += 1
                print(run.stderr[-2000:])
    print(f"{args.runs - bad} of {args.runs} runs exited 0")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
