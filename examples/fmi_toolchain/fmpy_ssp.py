"""Run the SSP that ``trainbridge fmus build`` wrote with FMPy's own SSP master.

Usage: ``python fmpy_ssp.py fmus/system.ssp``. Prints the peak mid-span deflection (mm) and the
largest contact force of the leading axle (kN) as FMPy computed them: fixed-step Jacobi, no
iteration, so one step of lag between the bridge and the car.
"""
from __future__ import annotations

import logging
import sys
from pathlib import Path

import numpy as np
from fmpy.ssp.simulation import simulate_ssp

from trainbridge.fmus.ssp import fmpy_parameter_set

STEP = 0.005  # s, the step the scenario's FMUs were built for ([solver] dt)
STOP = 1.6  # s: the locomotive's last axle leaves the 25 m beam at about 1.46 s at 100 km/h


def main(ssp: Path) -> None:
    """Simulate ``ssp`` to ``STOP`` and print its peak deflection and contact force."""
    # FMPy ignores the SSD's parameter bindings: pass them as its parameter set
    rows = simulate_ssp(str(ssp), stop_time=STOP, step_size=STEP, parameter_set=fmpy_parameter_set(ssp))
    deflection = rows["bridge.deflection_mid"]  # m, upward positive
    force = rows["bridge.Fc[1]"]  # N, compression positive
    print(f"steps: {len(rows)}")
    print(f"peak mid-span deflection: {-deflection.min() * 1e3:.2f} mm (downward)")
    print(f"largest contact force, axle 1: {np.max(force) / 1e3:.1f} kN")


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    main(Path(sys.argv[1]))
