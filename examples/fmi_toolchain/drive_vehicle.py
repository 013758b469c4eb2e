"""Drive one vehicle FMU step by step from FMPy, as any FMI 2.0 master would.

Usage: ``python drive_vehicle.py fmus``, after ``trainbridge fmus build beam.toml --out fmus``.
The car runs on a rigid, level rail (the rail motion ``z = zd = 0`` at every step), so its
forces on the wheelsets stay at the static wheel loads of eq. (2) of the paper.
"""
from __future__ import annotations

import logging
import sys
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave



def main(folder: Path, steps: int = 20, h: float = 0.005) -> None:
    """Step the car FMU of ``folder`` ``steps`` times by ``h`` (s) and print its wheel forces."""
    # builds carry a key in their name (TrainbridgeCar10dof_nojac_<key>.fmu): find it
    (path,) = sorted(folder.glob("TrainbridgeCar10dof*.fmu"))
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}  # resolved once
    car = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="loco")
    car.instantiate()
    car.setupExperiment(startTime=0.0)
    car.setInteger([vr["preset"]], [1])  # 1: the paper's locomotive (Table 2)
    car.setReal([vr["speed"], vr["x0"], vr["dt"]], [27.78, 0.0, h])  # m/s, m, s
    car.enterInitializationMode()
    car.exitInitializationMode()
    rail = [vr[f"{q}[{i}]"] for q in ("z", "zd") for i in range(1, 5)]
    forces = [vr[f"F[{i}]"] for i in range(1, 5)]
    positions = [vr[f"x[{i}]"] for i in range(1, 5)]
    w = [0.0] * len(rail)  # rail elevation (m) and its rate (m/s) under the 4 wheels at t + h
    t = 0.0
    for _ in range(steps):
        car.setReal(rail, w)
        car.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        t += h
    x = car.getReal(positions)  # m, axle positions at t
    F = car.getReal(forces)  # N, forces of the car on its wheelsets at t
    car.terminate()
    car.freeInstance()
    print(f"t = {t:.3f} s, leading axle at x = {x[0]:.3f} m")
    print("wheel forces (kN): " + ", ".join(f"{f / 1e3:.1f}" for f in F))


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    main(Path(sys.argv[1]))
