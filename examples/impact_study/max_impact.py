"""The largest impact factor of each train model in a study's ``impact_factors.csv``.

Usage: ``python max_impact.py results/study/impact_factors.csv [RESPONSE]`` (default response
``moment:mid``). Prints, per model, the largest I (eq. 31, dimensionless) over the speeds run
and the speed (km/h) where it occurs.
"""
from __future__ import annotations

import csv
import sys
from pathlib import Path


def largest_impact(rows: list[dict], response: str) -> dict[str, tuple[float, float]]:
    """Per model, ``(I, speed_kmh)`` of the largest I of ``response`` among ``rows``."""
    best: dict[str, tuple[float, float]] = {}
    for row in rows:
        if row["response"] != response:
            continue
        impact, speed = float(row["I"]), float(row["speed_kmh"])
        if row["model"] not in best or impact > best[row["model"]][0]:
            best[row["model"]] = (impact, speed)
    return best


def main(path: Path, response: str = "moment:mid") -> None:
    """Print the table of :func:`largest_impact` for ``path``."""
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    print(f"largest I of {response}:")
    for model, (impact, speed) in sorted(largest_impact(rows, response).items()):
        print(f"  {model:<20} I = {impact:.3f} at {speed:.0f} km/h")


if __name__ == "__main__":
    main(Path(sys.argv[1]), *sys.argv[2:3])
