"""Check: the same SSP run by FMPy in N fresh processes, and how each process exits.

A crash at exit ("corrupted double-linked list", in about half of the FMPy runs of
``examples/fmi_toolchain``) came from PythonFMU 0.7's export library: a process exiting with it
loaded destroyed its interpreter-state ``shared_ptr`` (a static destructor) and then assigned to
it (an ELF destructor), writing into freed heap memory. The FMUs' front library now releases that
state through PythonFMU's own ``finalizePythonInterpreter`` first (``trainbridge.fmus.status_shim``).

This builds the FMUs and the SSP of a scenario (``--scenario``, default the FMI-toolchain
example's beam), then runs FMPy's ``simulate_ssp`` with the SSD's parameter bindings over
``--stop`` seconds in ``--runs`` fresh Python processes, and prints each exit status and the
stderr of any that did not exit 0.

Run: ``python benchmarks/fmpy_exit_repeat.py [--runs 20] [--scenario FILE] [--stop 1.6] [--step 0.005]``.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "fmi_toolchain" / "beam.toml"

CHILD = ("import sys\nfrom fmpy.ssp.simulation import simulate_ssp\nfrom trainbridge.fmus.ssp import fmpy_parameter_set\n"
         "simulate_ssp(sys.argv[1], stop_time=float(sys.argv[2]), step_size=float(sys.argv[3]),\n"
         "             parameter_set=fmpy_parameter_set(sys.argv[1]))\n")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--scenario", type=Path, default=None)
    ap.add_argument("--stop", type=float, default=1.6, help="stop time of each run, s (the whole passage)")
    ap.add_argument("--step", type=float, default=0.005, help="communication step, s (the scenario's dt)")
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as d:
        scenario = args.scenario or EXAMPLE
        out = Path(d) / "system"
        subprocess.run([sys.executable, "-m", "trainbridge.orchestrator.cli", "fmus", "build", str(scenario), "--out",
                        str(out)], check=True, capture_output=True)
        bad = 0
        for i in range(1, args.runs + 1):
            run = subprocess.run([sys.executable, "-c", CHILD, str(out / "system.ssp"), str(args.stop), str(args.step)],
                                 capture_output=True, text=True)
            print(f"run {i}: exit status {run.returncode}")
            if run.returncode != 0:
                bad += 1
                print(run.stderr[-2000:])
    print(f"{args.runs - bad} of {args.runs} runs exited 0")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
