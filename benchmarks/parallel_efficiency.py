"""Benchmark: the parallel efficiency of a study on two cores, local worker processes and Dask.

Runs the full paper study (451 runs) and a 500-run seed study (FRA class 4, 125 seeds x 4
speeds on the paper bridge), each with 1 and 2 local workers (``trainbridge study --workers``)
and on a 2-worker Dask ``LocalCluster`` of this machine (``--scheduler``; single-threaded worker
processes), every one a fresh ``trainbridge study`` process into a fresh folder, timed on the
wall clock. Prints a table of the wall times and the efficiency ``T1 / (2 T2)`` of each
executor, T1 being the one-local-worker time of the same study, for the whole command and for
its runs alone (the report's "Wall time": the tables and figures after the runs are serial,
about 4 s of the paper study); checks that
``impact_factors.csv`` (and ``statistics.csv``) are byte-identical across the three.

Timings are figures only on a quiet machine: the script prints the load average at start and
refuses (exit 3) when it is above the number of cores. ``--allow-load`` runs anyway, for
development: every line then says the timings are NOT figures.

Run: ``python benchmarks/parallel_efficiency.py [--studies paper,seeds] [--quick] [--seeds N] [--rounds N] [--no-warmup] [--out DIR] [--allow-load]``
or ``python benchmarks/parallel_efficiency.py --analyse DIR`` (the table of an earlier run's folders)
(``--quick``: the paper study's quick grid, 154 runs, and a 100-run seed study). About 15 min
on a quiet two-core machine (the paper study about 8, the seed study about 7); ``--quick`` about 5.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import logging
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

log = logging.getLogger("parallel_efficiency")

SCENARIOS = Path(__file__).resolve().parents[1] / "orchestrator" / "scenarios"
#: Exit status when the machine is too busy for figures.
BUSY = 3


def seed_study(folder: Path, seeds: int, speeds: list[int]) -> Path:
    """The shipped seed study with ``seeds`` seeds at ``speeds`` (km/h): ``seeds * len(speeds)`` runs."""
    text = (SCENARIOS / "paper_seeds.toml").read_text()
    assert "seeds = 200" in text and "speeds_kmh = [80, 115, 160]" in text, "paper_seeds.toml changed: update me"
    text = text.replace("seeds = 200", f"seeds = {seeds}").replace("speeds_kmh = [80, 115, 160]", f"speeds_kmh = {speeds}")
    text = text.replace('name = "paper_seeds"', f'name = "seeds_{seeds * len(speeds)}"')
    path = folder / f"seeds_{seeds * len(speeds)}.toml"
    path.write_text(text)
    return path


def studies(folder: Path, which: list[str], quick: bool, seeds: int | None) -> list[tuple[str, str, list[str]]]:
    """(label, scenario, extra CLI arguments) of each study to time (``seeds``: per speed, when not the default)."""
    out = []
    if "paper" in which:
        out.append(("paper (quick, 154 runs)" if quick else "paper (451 runs)", "paper", ["--quick"] if quick else []))
    if "seeds" in which:
        n = seeds or (25 if quick else 125)
        out.append((f"seeds ({4 * n} runs)", str(seed_study(folder, n, [80, 115, 140, 160])), []))
    return out


def load_average() -> float:
    return os.getloadavg()[0]


def timed(scenario: str, extra: list[str], out: Path, executor: list[str]) -> float:
    """Wall time of one ``trainbridge study`` process, s (its output is kept in ``out``.log)."""
    cmd = [sys.executable, "-m", "trainbridge.orchestrator.cli", "study", scenario, "--out", str(out), *extra, *executor]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    t0 = time.perf_counter()
    with open(f"{out}.log", "w") as logfile:
        r = subprocess.run(cmd, stdout=logfile, stderr=subprocess.STDOUT, env=env)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} exited with {r.returncode}: see {out}.log")
    return wall


def runs_phase(folder: Path) -> float:
    """The study's own time for its runs, s: the report's "Wall time" (the runs, without the start-up
    of the command and without writing the tables, figures and report)."""
    m = re.search(r"Wall time:</b> ([0-9.]+) s", (folder / "report.html").read_text(encoding="utf-8"))
    return float(m.group(1)) if m else float("nan")


def digest(folder: Path) -> str:
    """SHA-256 of the study's tables (impact_factors.csv, and statistics.csv where written)."""
    h = hashlib.sha256()
    for name in ("impact_factors.csv", "statistics.csv"):
        if (folder / name).exists():
            h.update((folder / name).read_bytes())
    return h.hexdigest()


def dask_cluster():
    """A LocalCluster of two single-threaded worker processes (one BLAS thread each)."""
    from dask.distributed import LocalCluster

    return LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0")


def stored_runs(folder: Path) -> list[dict]:
    """The study's finished runs (``runs/*.json``, failures apart) in the order they finished."""
    files = sorted((f for f in (folder / "runs").glob("*.json") if not f.name.endswith(".failed.json")),
                   key=lambda f: f.stat().st_mtime)
    return [json.loads(f.read_text()) for f in files]


def run_seconds(runs: list[dict]) -> float:
    """The runs' own computing time, s: the sum of each run's CPU time (measured in its worker around
    the run's computation), or of its wall time in a study that did not record CPU time (the same
    on a quiet machine, where nothing else takes the run's core)."""
    if all("cpu_time_s" in r for r in runs):
        return sum(float(r["cpu_time_s"]) for r in runs)
    return sum(float(r["wall_time_s"]) for r in runs)


def line(label: str, name: str, workers: int, wall: float, runs: float, comp: float,
         ref: tuple[float, float, float] | None) -> str:
    """A table line; ``ref`` the one-local-worker study's (wall, runs, computing) times."""
    eff = eff_runs = speed = equal = ""
    if workers > 1 and ref is not None:
        t1, r1, c1 = ref
        eff, eff_runs = f"{100 * t1 / (2 * wall):5.1f} %", f"{100 * r1 / (2 * runs):5.1f} %"
        speed = f"{c1 / comp:5.3f}"
        equal = f"{100 * r1 / (2 * runs) / (c1 / comp):5.1f} %"
    return (f"{label:24s} {name:18s} {workers:7d} {wall:9.1f} {eff:>10s} {runs:9.1f} {eff_runs:>10s} "
            f"{comp:9.1f} {speed:>6s} {equal:>8s}")


def drift(runs: list[dict]) -> float:
    """How much the machine's speed moved during a study: runs of the same computation (one speed,
    train, model, damping and step: a seed study's seeds) in the order they finished, cut into
    fifths; the largest ratio of a fifth's mean run time to another's (1 for a steady machine;
    NaN where no computation was run at least ten times)."""
    alike: dict[tuple, list[float]] = {}
    for r in runs:
        key = tuple(str(r.get(k)) for k in ("speed_kmh", "train", "model", "damping_case", "method", "dt_s"))
        alike.setdefault(key, []).append(float(r.get("cpu_time_s", r["wall_time_s"])))
    ratios = []
    for times in alike.values():
        n = len(times)
        if n >= 10 and min(times) > 0.05:  # the runs at rest take no time
            means = [sum(times[k * n // 5:(k + 1) * n // 5]) / len(times[k * n // 5:(k + 1) * n // 5]) for k in range(5)]
            ratios.append(max(means) / min(means))
    return max(ratios, default=float("nan"))


def analyse(work: Path) -> int:
    """The table of the studies a previous run left in ``work`` (folders ``<study>_<executor>_<workers>``
    with an optional ``_r<round>``), from their reports and run files; the commands' own wall times
    are not kept, so the wall column is the runs' phase there too."""
    found = 0
    print(HEADER, flush=True)
    for one in sorted(work.glob("*_local_1*")):
        if not one.is_dir():
            continue
        study, tail = one.name.split("_local_1")
        ref = None
        for name, workers in EXECUTORS:  # the one-local-worker study first: the reference
            folder = work / f"{study}_{name.split()[0]}_{workers}{tail}"
            if folder.is_dir():
                phase, runs = runs_phase(folder), stored_runs(folder)
                times = (phase, phase, run_seconds(runs))
                ref = ref or times
                print(line(study + tail, name, workers, *times, ref) + f"   drift {drift(runs):4.2f}", flush=True)
                found += 1
    if not found:
        print(f"--analyse: no study folders (<study>_local_1...) in {work}", file=sys.stderr)
        return 2
    return 0


#: The table's header.
HEADER = (f"{'study':24s} {'executor':18s} {'workers':>7s} {'wall_s':>9s} {'efficiency':>10s} {'runs_s':>9s} "
          f"{'(runs)':>10s} {'run_cpu_s':>9s} {'r':>6s} {'E / r':>8s}")

EXECUTORS = (("local", 1), ("local", 2), ("dask LocalCluster", 2))


def timed_executor(name: str, workers: int, scenario: str, extra: list[str], out: Path) -> tuple[float, float]:
    """(wall time, load average before) of one study on one executor (a fresh Dask cluster for
    it: its workers start cold, as the local ones do)."""
    before = load_average()
    if name == "local":
        return timed(scenario, extra, out, ["--workers", str(workers)]), before
    cluster = dask_cluster()
    try:
        before = load_average()
        return timed(scenario, extra, out, ["--scheduler", cluster.scheduler_address]), before
    finally:
        cluster.close()


def measure(label: str, scenario: str, extra: list[str], work: Path, note: str, rounds: int = 1,
            warmup: bool = True) -> list[str]:
    """The timings of one study on the three executors, ``rounds`` times in turn (1, 2, Dask, 1,
    2, Dask, ...: a drift of the machine's speed during the benchmark falls on all three), and
    their table lines.

    Besides the efficiency ``T1 / (2 T2)`` each line gives the runs' own speed: ``r``, the CPU time
    of the same runs under one local worker over their CPU time here (1 when every run computed
    as fast as under one worker), and ``E / r``, the efficiency at equal run speed, which no
    change of the machine's speed between the studies moves. ``warmup``: the study runs once,
    untimed, before the timed ones, so that no timed study compiles the kernels (after an edit of
    the package the first run of each kernel compiles for seconds, which fell on the one-worker
    study, the first timed).
    """
    rows, digests = [], {}
    if warmup:  # untimed: the compiled code the study uses is compiled (after an edit) or loaded
        timed(scenario, extra, work / f"{label.split()[0]}_warmup", ["--workers", "2"])
    for k in range(rounds):
        t = {}
        for name, workers in EXECUTORS:
            tag = f"{label.split()[0]}_{name.split()[0]}_{workers}" + (f"_r{k + 1}" if rounds > 1 else "")
            out = work / tag
            wall, before = timed_executor(name, workers, scenario, extra, out)
            runs = stored_runs(out)
            t[(name, workers)] = wall, runs_phase(out), run_seconds(runs)
            digests[(name, workers, k)] = digest(out)
            rows.append(line(label, name, workers, *t[(name, workers)], t[("local", 1)])
                        + f"   drift {drift(runs):4.2f}   load {before:4.2f}" + (f" round {k + 1}" if rounds > 1 else "") + note)
            print(rows[-1], flush=True)
    same = len(set(digests.values())) == 1
    rows.append(f"{label:24s} tables identical across the executors{' and rounds' if rounds > 1 else ''}: "
                f"{'yes' if same else 'NO'}")
    print(rows[-1], flush=True)
    if not same:
        raise SystemExit(f"{label}: the tables differ between executors: {digests}")
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--studies", default="paper,seeds", help="comma-separated: paper, seeds")
    p.add_argument("--quick", action="store_true", help="smaller grids (154 and 100 runs)")
    p.add_argument("--seeds", type=int, help="seeds per speed of the seed study (default 125; 25 with --quick)")
    p.add_argument("--rounds", type=int, default=1,
                   help="times each study runs on the three executors, in turn (default 1)")
    p.add_argument("--out", type=Path, help="folder for the studies (default: a temporary one)")
    p.add_argument("--no-warmup", action="store_true",
                   help="time the first study too when the compiled code is not yet cached")
    p.add_argument("--analyse", type=Path, metavar="DIR",
                   help="print the table of the studies an earlier run left in DIR (its --out), without running any")
    p.add_argument("--allow-load", action="store_true",
                   help="run on a busy machine (development only: the timings are then not figures)")
    a = p.parse_args(argv)
    if a.analyse is not None:
        return analyse(a.analyse)
    cores = os.cpu_count() or 1
    load = load_average()
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())} ({cores} cores)", flush=True)
    note = ""
    if load > cores:
        if not a.allow_load:
            print(f"refused: a load of {load:.2f} above {cores} cores makes the timings meaningless; "
                  "run on a quiet machine (or --allow-load for development, not for figures)", file=sys.stderr)
            return BUSY
        note = "   [NOT A FIGURE: busy machine]"
        print(f"DEVELOPMENT RUN at load {load:.2f} > {cores} cores: the timings below are NOT figures", flush=True)
    which = [s.strip() for s in a.studies.split(",") if s.strip()]
    if not which or set(which) - {"paper", "seeds"}:
        print(f"--studies: expected a comma-separated list of paper, seeds; got {a.studies!r}", file=sys.stderr)
        return 2
    if a.rounds < 1:
        print(f"--rounds: expected a positive integer; got {a.rounds}", file=sys.stderr)
        return 2
    if a.seeds is not None and a.seeds < 1:
        print(f"--seeds: expected a positive integer; got {a.seeds}", file=sys.stderr)
        return 2
    work = a.out or Path(tempfile.mkdtemp(prefix="parallel_efficiency_"))
    work.mkdir(parents=True, exist_ok=True)
    os.environ.update(OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")  # the Dask workers'
    t_start = time.perf_counter()
    print(HEADER, flush=True)
    for label, scenario, extra in studies(work, which, a.quick, a.seeds):
        measure(label, scenario, extra, work, note, a.rounds, warmup=not a.no_warmup)
    print("wall_s: the whole `trainbridge study` command; runs_s: its runs alone (the report's wall time, "
          "without start-up, tables and figures, which are serial); run_cpu_s: the runs' computing time, "
          "summed (each run's CPU time, measured in its worker); r: the one-worker study's run_cpu_s over this one's (the "
          "runs' own speed against one worker's); E / r: the runs' efficiency at equal run speed; drift: the largest ratio between "
          "the mean run times of two fifths of a study's runs of one speed, in the order they ran (1: a steady machine)", flush=True)
    print(f"efficiency = T1 / (2 T2), T1 the one-local-worker time of the same study; "
          f"benchmark wall time {time.perf_counter() - t_start:.0f} s; folders in {work}", flush=True)
    print(f"load average at end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}{note}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
