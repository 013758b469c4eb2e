"""Benchmark: FMPy's ``simulate_ssp`` runs the paper system's SSP for the whole passage.

The paper's scenario (``scenario.load("paper")``: the paper train on the paper bridge at 100 km/h,
dt = 5 ms) exported as ``trainbridge fmus build`` exports it (FMUs without the step Jacobian
outputs, :func:`trainbridge.fmus.build.build_system`), then run to the end by
``fmpy.ssp.simulation.simulate_ssp``: a fixed-step Jacobi master without iteration that reads
every connector of the SSD after every step. Prints the CPU time (``time.process_time``) and the
wall time of each repeat and their medians, the number of recorded outputs, and the peak
mid-span deflection (section M) against the coupled solver's at the same step.

The load average is printed at the start and at the end; with a 1-minute load above the number
of cores at the start the script reports nothing (exit status 1), after waiting up to ``--wait``
seconds for the load to fall. (CPU time hardly depends on the load; wall time does.)

    python benchmarks/fmpy_ssp.py [--repeats 3] [--wait 0] [--dt 0.005]
"""
from __future__ import annotations

import argparse
import logging
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from trainbridge.fmus.build import build_system
from trainbridge.fmus.response_outputs import response_output_name
from trainbridge.fmus.ssp import fmpy_parameter_set
from trainbridge.orchestrator import scenario
from trainbridge.orchestrator.fmu_system import scenario_system
from trainbridge.orchestrator.run import simulate

#: The monitored section at mid-span of the paper bridge (x = 375 m).
MIDSPAN = "M"
#: Largest accepted difference of FMPy's peak mid-span deflection from the coupled solver's.
TOLERANCE = 0.03
#: Largest accepted CPU time of one FMPy run of the passage, s.
BUDGET_S = 180.0


def load_average() -> str:
    """The content of ``/proc/loadavg`` (1, 5 and 15-minute load, tasks, last pid)."""
    return Path("/proc/loadavg").read_text().strip()


def quiet(wait_s: float, cores: int) -> bool:
    """Whether the 1-minute load is at most ``cores``, polling every 10 s for up to ``wait_s`` s."""
    deadline = time.monotonic() + wait_s
    while float(load_average().split()[0]) > cores:
        if time.monotonic() >= deadline:
            return False
        time.sleep(10.0)
    return True


def run_fmpy(ssp: Path, dt: float, n: int) -> tuple[np.ndarray, float, float]:
    """One ``simulate_ssp`` run of ``n`` steps of ``dt`` s: (its rows, CPU time s, wall time s)."""
    from fmpy.ssp.simulation import simulate_ssp

    params = fmpy_parameter_set(ssp)
    c0, w0 = time.process_time(), time.perf_counter()
    rows = simulate_ssp(str(ssp), stop_time=(n - 0.5) * dt, step_size=dt, parameter_set=params)
    return rows, time.process_time() - c0, time.perf_counter() - w0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3, help="FMPy runs; the medians are reported")
    ap.add_argument("--wait", type=float, default=0.0, help="seconds to wait for a quiet machine at the start")
    ap.add_argument("--dt", type=float, default=None, help="time step, s (default: the scenario's, 0.005)")
    args = ap.parse_args()
    cores = os.cpu_count() or 1
    print(f"load average at the start: {load_average()} ({cores} cores)", flush=True)
    if not quiet(args.wait, cores):
        print(f"refused: the 1-minute load exceeds the {cores} cores; no time is reported")
        return 1
    print(f"load average when the work starts: {load_average()}", flush=True)
    logging.basicConfig(level=logging.WARNING)
    sc = scenario.load("paper")
    sc = sc.with_solver(dt=args.dt or sc.solver.dt)
    dt = sc.solver.dt
    coupled = simulate(sc, "coupled")
    n = len(coupled.t) - 1
    key = next(k for k in coupled.response_keys if k == f"deflection:{MIDSPAN}")
    ref = coupled.responses[1 : n + 1, coupled.response_keys.index(key)]
    output = f"bridge.{response_output_name('deflection', MIDSPAN)}"
    cpu, wall = [], []
    with tempfile.TemporaryDirectory() as d:
        ssp = build_system(scenario_system(sc), Path(d))  # the FMUs without Jacobians (not timed)
        for k in range(args.repeats):
            rows, c, w = run_fmpy(ssp, dt, n)
            cpu.append(c)
            wall.append(w)
            print(f"run {k + 1} of {args.repeats} done", flush=True)
    R = rows[output]
    peak_fmpy, peak_ref = float(np.max(np.abs(R))), float(np.max(np.abs(ref)))
    gap = peak_fmpy / peak_ref - 1.0
    end = load_average()
    print(f"load average at the end: {end}")
    print(f"paper system, {n} steps of {dt:g} s, {len(rows.dtype.names) - 1} recorded outputs")
    print(f"peak mid-span deflection: FMPy {1e3 * peak_fmpy:.3f} mm, coupled {1e3 * peak_ref:.3f} mm, "
          f"difference {100 * gap:+.2f} % (tolerance {100 * TOLERANCE:.0f} %)")
    print("FMPy simulate_ssp per run: " + ", ".join(f"CPU {c:.1f} s / wall {w:.1f} s" for c, w in zip(cpu, wall)))
    print(f"FMPy simulate_ssp: CPU {statistics.median(cpu):.1f} s, wall {statistics.median(wall):.1f} s "
          f"(median of {len(cpu)}; budget {BUDGET_S:.0f} s)")
    return 0 if statistics.median(cpu) <= BUDGET_S and abs(gap) <= TOLERANCE else 1


if __name__ == "__main__":
    sys.exit(main())
