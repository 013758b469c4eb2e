"""The long-format rows of a study's results (one per run and response) and ``impact_factors.csv``.

The ``seed`` column (the seed of the run's random rail profile) is written only when some run
has one; a study without a seed axis writes the columns it always wrote.
"""
from __future__ import annotations

import csv
import io
from collections.abc import Iterable
from pathlib import Path

from .io import atomic_write_text

CSV_COLUMNS = ("run_id", "groups", "speed_kmh", "damping_case", "train", "model", "method", "contact", "dt_s",
               "seed", "response", "quantity", "location", "unit", "R_d", "R_s", "I", "separation", "landing_kNs",
               "deck_acc_m_s2", "phi2", "phi3", "annex_c", "wall_time_s")


def rows_of(results: Iterable[dict]) -> list[dict]:
    """Long-format rows (one per run and response) of :data:`CSV_COLUMNS` (NaN where a result
    lacks the deck acceleration or the code factors); ``seed`` only in the rows of a run that has one."""
    nan = float("nan")
    rows = []
    for res in results:
        for key, v in res["results"].items():
            q, loc = key.split(":", 1)
            rows.append({
                "run_id": res["run_id"], "groups": ";".join(res["groups"]), "speed_kmh": res["speed_kmh"],
                "damping_case": res["damping_case"], "train": res["train"], "model": res["model"],
                "method": res["method"], "contact": res.get("contact", "bilateral"), "dt_s": res["dt_s"],
                "response": key, "quantity": q, "location": loc,
                "unit": res["units"][key], "R_d": v["R_d"], "R_s": v["R_s"], "I": v["I"],
                "separation": res["separation"], "landing_kNs": res.get("landing_kNs", nan),
                "deck_acc_m_s2": res.get("deck_acc_m_s2", nan),
                **{k: res.get("code", {}).get(k, nan) for k in ("phi2", "phi3", "annex_c")},
                "wall_time_s": res["wall_time_s"],
            })
            if "seed" in res:
                rows[-1]["seed"] = res["seed"]
    return rows


def write_csv(rows: list[dict], path: Path) -> None:
    """``impact_factors.csv`` (wall times are left out: they differ between runs of the same study)."""
    cols = csv_columns(rows)
    buf = io.StringIO()
    out = csv.writer(buf, lineterminator="\n")  # quoted where a group name holds a comma or a quote
    out.writerow(cols)
    for r in rows:
        out.writerow([repr(r[c]) if isinstance(r.get(c), float) else str(r.get(c, "")) for c in cols])
    atomic_write_text(path, buf.getvalue())


def csv_columns(rows: list[dict]) -> list[str]:
    """The columns of ``impact_factors.csv``: :data:`CSV_COLUMNS` without the wall time, and
    without ``seed`` unless some row has one (the cell is empty in a row without)."""
    seeded = any("seed" in r for r in rows)
    return [c for c in CSV_COLUMNS if c != "wall_time_s" and (c != "seed" or seeded)]
