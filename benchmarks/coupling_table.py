"""Mean coupling iterations per step for each acceleration on each case (real FMUs).

Cases: the sprung mass, a heavy moving mass on a light finely meshed beam (strong coupling), the
paper's locomotive with the sine irregularity on a simple beam, and the paper's train on the
paper bridge (at 200 km/h to keep the run short). Gauss-Seidel, relative tolerance 1e-8 (and the
scenarios' absolute tolerance, 1e-6 N by default).
Run: ``python benchmarks/coupling_table.py`` (prints a Markdown table).
"""
from __future__ import annotations

import tempfile
from pathlib import Path

from trainbridge.orchestrator import scenario
from trainbridge.orchestrator.cosim import run_cosimulation
from trainbridge.orchestrator.coupling import CouplingError

DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "master"
CASES = {"sprung mass": DATA / "sprung.toml", "heavy moving mass": DATA / "heavy_mass.toml",
         "locomotive, simple beam": DATA / "locomotive_beam.toml", "paper train, paper bridge": "paper"}
ACCELERATIONS = [("none", {}), ("constant", {"relaxation": 0.5}), ("aitken", {"relaxation": 0.5}),
                 ("iqn-ils", {"relaxation": 0.1, "iqn_reuse": 0}), ("iqn-ils", {"relaxation": 0.1, "iqn_reuse": 8}),
                 ("iqn-imvj", {"relaxation": 0.5, "iqn_reuse": 0}), ("iqn-imvj", {"relaxation": 0.5, "iqn_reuse": 8}),
                 ("newton", {})]


def main() -> None:
    header = ["case"] + [a if not a.startswith("iqn") else f"{a} (reuse {o['iqn_reuse']})" for a, o in ACCELERATIONS]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    with tempfile.TemporaryDirectory() as d:
        for name, src in CASES.items():
            row = [name]
            for acc, opts in ACCELERATIONS:
                s = scenario.load(src)
                if src == "paper":
                    s = s.with_train(speed_kmh=200.0)
                s = s.with_solver(acceleration=acc, tolerance=1e-8, max_iterations=60, **opts)
                try:
                    c = run_cosimulation(s, "iterative", fmu_dir=d).coupling.as_dict()
                    row.append(f"{c['iterations_mean']:.2f}")
                except CouplingError:
                    row.append("diverges")
            print("| " + " | ".join(row) + " |", flush=True)


if __name__ == "__main__":
    main()
