"""Run a trainbridge ``system.ssp`` with CoFmuPy 1.0 and compare it with the coupled solver.

Runs in CoFmuPy's own environment (it pins fmpy 0.3.20 and pythonfmu 0.6.3), never in the
project's: ``benchmarks/cofmupy_system.sh`` makes that environment and calls this script.

Steps: convert the SSP into CoFmuPy's JSON configuration (:mod:`ssp_to_cofmupy`), run it with
CoFmuPy's ``Coordinator`` exactly as ``run_simulation`` does (a loop of ``do_step`` while the time
is below the SSD's stop time, with the SSD's step) and its iteration settings untouched, then
compare with the ``history.csv`` of ``trainbridge run SCENARIO --method coupled``. Within the loop
the FMUs are stepped bridge first (``--order``; CoFmuPy's own order depends on the hash seed, see
:func:`loop_order`); ``--method jacobi`` and ``--single-pass`` (CoFmuPy's ``iterative = false``)
are there for comparison. The figures:

* the peak midspan deflection (the first ``deflection`` response), error relative to the coupled
  peak, and the largest difference of the whole history relative to that peak;
* the contact forces ``Fc[k]`` against the coupled ``F<k>``, the largest difference relative to
  that wheel's dynamic range (max - min of the coupled history);
* the coupling iterations CoFmuPy made per step. CoFmuPy does not report them, so the FMU
  handlers' ``step`` and the master's ``get_residual`` are wrapped to count and record them
  (observation only, nothing in the algorithm changes).

CoFmuPy records, under the time ``t`` of the start of a step, the outputs at its end ``t + h``;
the comparison shifts its results by one step accordingly.

Run: ``python benchmarks/cofmupy_run.py system.ssp --reference history.csv --out DIR``. Writes
``DIR/config.json``, ``DIR/results.csv`` (times at the end of each step), ``DIR/iterations.csv``
and ``DIR/summary.json``; prints the figures.
"""
from __future__ import annotations

import argparse
import csv
import json
import logging
import re
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ssp_to_cofmupy import convert  # noqa: E402  (a sibling script, not an installed module)

log = logging.getLogger("cofmupy_run")
#: CoFmuPy 1.0's fixed loop settings (cofmupy/master/default_master.py, DefaultMaster.solve_loop).
COFMUPY_MAX_ITERATIONS = 10
COFMUPY_TOLERANCE = 1e-3


def _signal(key: str) -> str:
    """Signal of a CoFmuPy residual key ``<target fmu>_<variable>``: ``"bridge_F[2]" -> "F"``."""
    return re.sub(r"\[\d+\]$", "", key.split("_", 1)[1])


class IterationProbe:
    """Counts the passes of CoFmuPy's loop per step and keeps each pass's residuals.

    Residuals are CoFmuPy's own: per connection, |input before the pass - output of the pass|, in
    the connection's unit (m, m/s or N); the largest per signal is kept for each pass.
    """

    def __init__(self, master, loop_fmu: str) -> None:
        self.passes = 0
        self.by_pass: list[dict[str, float]] = []
        step = master.fmu_handlers[loop_fmu].step

        def counted_step(*args, **kwargs):
            self.passes += 1
            return step(*args, **kwargs)

        residual = master.get_residual

        def recorded_residual(*args, **kwargs):
            out = residual(*args, **kwargs)
            worst: dict[str, float] = {}
            for key, value in out.items():
                worst[_signal(key)] = max(worst.get(_signal(key), 0.0), float(value))
            self.by_pass.append(worst)
            return out

        master.fmu_handlers[loop_fmu].step = counted_step
        master.get_residual = recorded_residual

    def take(self) -> tuple[int, list[dict[str, float]]]:
        """Passes and per-pass residuals of the step just made; resets the probe."""
        out = (self.passes, self.by_pass)
        self.passes, self.by_pass = 0, []
        return out


def loop_order(order: list[list[str]], choice: str) -> list[list[str]]:
    """CoFmuPy's sequence order with the bridge first or last in each loop, or as it is.

    CoFmuPy 1.0 lists the FMUs of a loop in the iteration order of a Python ``set`` of their
    ids (``GraphEngine._get_order``), which changes with the string hash seed; the Gauss-Seidel
    order is therefore fixed here so that the figures are reproducible.
    """
    if choice == "cofmupy":
        return order
    first = choice == "bridge-first"
    return [sorted(group, key=lambda fmu: (fmu != "bridge") if first else (fmu == "bridge")) for group in order]


def run_cofmupy(config_path: Path, experiment: dict, order_choice: str) -> tuple[dict, list, list, float, list]:
    """Run the configuration with CoFmuPy; return results, passes and per-pass residuals per
    step, wall time (s) and the sequence order used."""
    from cofmupy import Coordinator  # only in CoFmuPy's environment

    coordinator = Coordinator()
    coordinator.start(str(config_path))
    order = loop_order(coordinator.graph_engine.sequence_order, order_choice)
    coordinator.master.sequence_order = order
    log.info("CoFmuPy sequence order: %s (method %s, iterative %s)", order, coordinator.master.cosim_method,
             coordinator.master.iterative)
    probe = IterationProbe(coordinator.master, "bridge")
    h, end = experiment["step_size"], experiment["stop_time"]
    passes, residuals = [], []
    t0 = time.perf_counter()
    while coordinator.master.current_time < end:  # as Coordinator.run_simulation
        coordinator.do_step(h)
        n, res = probe.take()
        passes.append(n)
        residuals.append(res)
    return coordinator.get_results(), passes, residuals, time.perf_counter() - t0, order


def read_history(path: Path) -> dict[str, np.ndarray]:
    """Columns of a ``history.csv`` by header."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    data = np.array(rows[1:], dtype=float)
    return {name: data[:, j] for j, name in enumerate(rows[0])}


def _ref_column(ref: dict, pattern: str) -> str:
    names = [n for n in ref if re.fullmatch(pattern, n)]
    if not names:
        raise KeyError(f"no column matching {pattern!r} in the reference history: {sorted(ref)}")
    return names[0]


def compare(results: dict, ref: dict, h: float) -> dict:
    """Peak-deflection and contact-force errors of the CoFmuPy results against the reference."""
    t_co = np.asarray(results["time"]) + h  # outputs recorded under the step's start time
    i_co = np.rint(t_co / h).astype(int)
    i_ref = {int(i): j for j, i in enumerate(np.rint(ref["t_s"] / h).astype(int))}
    keep = [j for j, i in enumerate(i_co) if i in i_ref]
    rows = [i_ref[i_co[j]] for j in keep]
    defl_col = _ref_column(ref, r"deflection:.*")
    defl_name = re.sub(r"[^A-Za-z0-9_]", "_", defl_col.split("[")[0])  # "deflection:mid" -> "deflection_mid"
    w_co = np.asarray(results[("bridge", defl_name)])[keep]
    w_ref = ref[defl_col][rows]
    peak_ref, peak_co = np.max(np.abs(ref[defl_col])), np.max(np.abs(results[("bridge", defl_name)]))
    out = {"steps_compared": len(keep), "deflection": defl_name, "peak_deflection_coupled_m": float(peak_ref),
           "peak_deflection_cofmupy_m": float(peak_co),
           "peak_deflection_error": float((peak_co - peak_ref) / peak_ref),
           "deflection_history_error": float(np.max(np.abs(w_co - w_ref)) / peak_ref)}
    errors = {}
    k = 1
    while ("bridge", f"Fc[{k}]") in results:
        f_ref_all = ref[_ref_column(ref, rf"F{k}(\[N\])?")]
        f_co = np.asarray(results[("bridge", f"Fc[{k}]")])[keep]
        span = float(np.max(f_ref_all) - np.min(f_ref_all))
        diff = np.abs(f_co - f_ref_all[rows])
        errors[k] = {"max_abs_N": float(np.max(diff)), "range_N": span, "at_s": float(t_co[keep][np.argmax(diff)]),
                     "max_abs_after_first_step_N": float(np.max(diff[1:]))}
        errors[k]["relative"] = errors[k]["max_abs_N"] / span
        k += 1
    worst = max(errors, key=lambda j: errors[j]["relative"])
    # CoFmuPy starts connected inputs at 0 (F = 0 in the first step): a single pass shows it
    after = max(e["max_abs_after_first_step_N"] / e["range_N"] for e in errors.values())
    out.update(contact_force={str(j): e for j, e in errors.items()}, contact_force_worst_wheel=worst,
               contact_force_error=errors[worst]["relative"], contact_force_error_after_first_step=after)
    return out


def iteration_stats(passes: list[int], residuals: list[list[dict]]) -> dict:
    """Mean, extremes and histogram of the passes per step; steps the cap stopped unconverged
    (and their governing signal); the median over steps of each signal's residual after each pass.
    """
    p = np.asarray(passes)
    finals = [r[-1] if r else {} for r in residuals]
    capped = [r for n, r in zip(passes, finals) if n >= COFMUPY_MAX_ITERATIONS
              and max(r.values(), default=0.0) >= COFMUPY_TOLERANCE]
    governing = Counter(max(r, key=r.get) for r in capped)
    signals = sorted({k for r in finals for k in r})
    by_pass = {}
    for j in range(max((len(r) for r in residuals), default=0)):
        at = [r[j] for r in residuals if len(r) > j]
        by_pass[str(j + 1)] = {k: float(np.median([r[k] for r in at])) for k in signals}
    return {"steps": int(p.size), "mean": float(p.mean()), "min": int(p.min()), "max": int(p.max()),
            "histogram": {str(k): int(v) for k, v in sorted(Counter(passes).items())},
            "steps_stopped_by_cap": len(capped), "cap_governing_signal": dict(governing),
            "final_residual_max": {k: max(r.get(k, 0.0) for r in finals) for k in signals},
            "median_residual_by_pass": by_pass}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("ssp", type=Path)
    parser.add_argument("--reference", type=Path, required=True, help="history.csv of the coupled solver")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--method", default="gauss_seidel", choices=("gauss_seidel", "jacobi"))
    parser.add_argument("--order", default="bridge-first", choices=("bridge-first", "vehicles-first", "cofmupy"),
                        help="FMU order within the loop (cofmupy: as its graph engine lists them)")
    parser.add_argument("--single-pass", action="store_true", help="CoFmuPy's iterative = false")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    args.out.mkdir(parents=True, exist_ok=True)
    config, experiment = convert(args.ssp, args.out, args.method)
    config["iterative"] = not args.single_pass
    config_path = args.out / "config.json"
    config_path.write_text(json.dumps(config, indent=2))
    results, passes, residuals, seconds, order = run_cofmupy(config_path, experiment, args.order)
    h = experiment["step_size"]
    keys = [k for k in results if k != "time"]
    with open(args.out / "results.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_s"] + [f"{a}.{b}" for a, b in keys])
        for j, t in enumerate(results["time"]):
            w.writerow([repr(t + h)] + [repr(float(results[k][j])) for k in keys])
    with open(args.out / "iterations.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_s", "passes", "final_residual_F_N", "final_residual_z_m"])
        for j, (n, r) in enumerate(zip(passes, residuals)):
            last = r[-1] if r else {}
            w.writerow([repr(results["time"][j] + h), n, repr(last.get("F", 0.0)), repr(last.get("z", 0.0))])
    summary = {"ssp": str(args.ssp), "method": args.method, "iterative": config["iterative"],
               "sequence_order": order, "seconds": seconds,
               "step_size_s": h, "stop_time_s": experiment["stop_time"],
               **compare(results, read_history(args.reference), h),
               "iterations": iteration_stats(passes, residuals)}
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2))
    report(summary)


def report(s: dict) -> None:
    """Print the figures of one run."""
    it = s["iterations"]
    mode = "iterative" if s["iterative"] else "single pass"
    print(f"  CoFmuPy {s['method']} ({mode}), order {s['sequence_order']}: {it['steps']} steps in {s['seconds']:.1f} s")
    print(f"  peak |{s['deflection']}|: CoFmuPy {s['peak_deflection_cofmupy_m'] * 1e3:.5f} mm, coupled "
          f"{s['peak_deflection_coupled_m'] * 1e3:.5f} mm, error {s['peak_deflection_error']:+.3e} "
          f"(history: max diff {s['deflection_history_error']:.3e} of the peak)")
    w = s["contact_force_worst_wheel"]
    e = s["contact_force"][str(w)]
    print(f"  contact force: max error {s['contact_force_error']:.3e} of the dynamic range (wheel {w}: "
          f"{e['max_abs_N']:.3g} N of {e['range_N']:.4g} N at t = {e['at_s']:.3f} s); after the first step "
          f"{s['contact_force_error_after_first_step']:.3e}")
    print(f"  iterations per step: mean {it['mean']:.2f}, min {it['min']}, max {it['max']}, histogram "
          f"{it['histogram']}; stopped unconverged by the cap of {COFMUPY_MAX_ITERATIONS}: "
          f"{it['steps_stopped_by_cap']} steps {it['cap_governing_signal'] or ''}")
    fmt = ", ".join(f"{k} {v:.1e}" for k, v in it["final_residual_max"].items())
    print(f"  largest final residual (abs., SI units; tolerance {COFMUPY_TOLERANCE:g}): {fmt}")
    for j, r in it["median_residual_by_pass"].items():
        print(f"    pass {j}: median residual " + ", ".join(f"{k} {v:.1e}" for k, v in r.items()))


if __name__ == "__main__":
    main()
