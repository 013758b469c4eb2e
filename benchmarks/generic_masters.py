"""Generic FMI masters on the exported system, without iteration, against the coupled solver.

For each case of ``benchmarks/data`` and each step size, the system is exported
(``trainbridge fmus build``) and run to the end by libcosimpy (``CosimExecution.from_ssp_file``)
and FMPy (``fmpy.ssp.simulation.simulate_ssp``), both fixed-step Jacobi masters with one step of
lag, and by our master with ``method = "explicit"`` (Gauss-Seidel, one pass). The table gives
the error of the peak midspan deflection and the largest contact-force error (all axles, the
bridge's ``Fc`` outputs) relative to the contact force's dynamic range, against the coupled
solver at the same step.

    python benchmarks/generic_masters.py [--dt 0.001 0.005] [--cases NAME ...]
"""
from __future__ import annotations

import argparse
import logging
import tempfile
from pathlib import Path

import numpy as np

from trainbridge.fmus.build import build_system
from trainbridge.fmus.response_outputs import response_output_name
from trainbridge.fmus.ssp import fmpy_parameter_set
from trainbridge.orchestrator import scenario
from trainbridge.orchestrator.cosim import run_cosimulation
from trainbridge.orchestrator.fmu_system import scenario_system
from trainbridge.orchestrator.run import simulate

DATA = Path(__file__).parent / "data"
CASES = {
    "paper locomotive, 25 m beam, sine": "loco_beam25",
    "locomotive + 2 carriages": "loco2_beam25",
    "20 t moving mass": "moving_mass20t",
    "sprung mass, 1 t wheel": "sprung_wheel1t",
}


def errors(R: np.ndarray, F: np.ndarray, ref) -> tuple[float, float]:
    """(peak-deflection error, max contact-force error / dynamic range) of rows 1..n against ``ref``.

    Contact forces are compared while the axle is on the deck at both ends of the step (a master
    that lags a step still has the axle on the deck in the step in which it leaves), from the
    second step on: FMPy starts every connection at 0, so its first bridge step carries no load
    whatever the FMUs' start values (reported apart, :func:`first_step_gap`).
    """
    n = len(R)
    Rr, Fr = ref.responses[1 : n + 1, 0], ref.contact[1 : n + 1]
    x0, x1 = ref.x_range
    x = ref.axle_x
    on = (x[:n] >= x0) & (x[:n] <= x1) & (x[1 : n + 1] >= x0) & (x[1 : n + 1] <= x1)
    on[0] = False
    peak = np.max(np.abs(Rr))
    span = np.ptp(np.where(on, Fr, np.nan)[on])
    return float(np.max(np.abs(R)) / peak - 1.0), float(np.max(np.abs(F - Fr)[on]) / span)


def run_libcosim(ssp: Path, dt: float, n: int, deflection: str, na: int) -> tuple[np.ndarray, np.ndarray]:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=int(round(dt * 1e9)))
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    bi = ex.slave_index_from_instance_name("bridge")
    name = lambda v: v.name.decode() if isinstance(v.name, bytes) else v.name  # noqa: E731
    vr = {name(v): v.reference for v in ex.slave_variables(bi)}
    refs = [vr[deflection]] + [vr[f"Fc[{k}]"] for k in range(1, na + 1)]
    out = np.empty((n, 1 + na))
    for k in range(n):
        if not ex.step(1):
            raise RuntimeError(f"libcosim stopped at step {k + 1}")
        out[k] = obs.last_real_values(bi, refs)
    return out[:, 0], out[:, 1:]


def run_fmpy(ssp: Path, dt: float, n: int, deflection: str, na: int) -> tuple[np.ndarray, np.ndarray]:
    from fmpy.ssp.simulation import simulate_ssp

    rows = simulate_ssp(str(ssp), stop_time=(n - 0.5) * dt, step_size=dt, parameter_set=fmpy_parameter_set(ssp))
    R = rows[f"bridge.{deflection}"]
    F = np.column_stack([rows[f"bridge.Fc[{k}]"] for k in range(1, na + 1)])
    return R[:n], F[:n]


def first_step_gap(F: np.ndarray, ref) -> float:
    """Largest contact-force error of the first step, relative to the static wheel load."""
    return float(np.max(np.abs(F[0] - ref.contact[1])) / np.max(np.abs(ref.contact[0])))


def one_case(path: Path, dt: float, work: Path) -> dict[str, tuple[float, float] | str]:
    s = scenario.load(path).with_solver(dt=dt)
    ref = simulate(s, "coupled")
    n, na = ref.n_steps, ref.contact.shape[1]
    deflection = response_output_name("deflection", ref.response_keys[0].split(":", 1)[1])
    ssp = build_system(scenario_system(s), work / f"{path.stem}_{dt:g}")
    out: dict[str, tuple[float, float] | str] = {}
    for tool, runner in (("libcosimpy", run_libcosim), ("FMPy", run_fmpy)):
        try:
            R, F = runner(ssp, dt, n, deflection, na)
            out[tool] = errors(R, F, ref)
            out[f"{tool} first step"] = first_step_gap(F, ref)
        except Exception as exc:  # a diverging or failing tool is a result of this benchmark
            out[tool] = f"fails: {type(exc).__name__}: {exc}"[:80]
    exp = run_cosimulation(s, "explicit", fmu_dir=work / "cache")
    out["explicit"] = errors(exp.responses[1:, 0], exp.contact[1:], ref)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dt", type=float, nargs="+", default=[0.001, 0.005])
    ap.add_argument("--cases", nargs="+", default=list(CASES.values()))
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    print("| case | dt (s) | libcosimpy: peak deflection / contact force | FMPy: peak deflection / contact force "
          "| explicit (ours): peak deflection / contact force |")
    print("|---|---|---|---|---|")
    fmt = lambda e: e if isinstance(e, str) else f"{100 * e[0]:+.2f} % / {100 * e[1]:.2f} %"  # noqa: E731
    with tempfile.TemporaryDirectory() as d:
        for label, stem in CASES.items():
            if stem not in args.cases:
                continue
            for dt in args.dt:
                r = one_case(DATA / f"{stem}.toml", dt, Path(d))
                print(f"| {label} | {dt:g} | {fmt(r['libcosimpy'])} | {fmt(r['FMPy'])} | {fmt(r['explicit'])} |",
                      flush=True)
                logging.getLogger("generic_masters").warning(
                    "%s, dt %g: first-step contact-force error / static load: libcosimpy %.3g, FMPy %.3g", label, dt,
                    r.get("libcosimpy first step", float("nan")), r.get("FMPy first step", float("nan")))


if __name__ == "__main__":
    main()
