"""Faults in a study: a failed or crashed run never costs another run its result, every failure
keeps its real message, the run id covers every input (file contents included), a corrupt
stored run is computed again, bad output points are refused before any worker starts, and no
worker outlives a killed study."""
from __future__ import annotations

import json
import logging
import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from trainbridge.models.bridge.statics import StaticsError
from trainbridge.models.solvers.coupled import SolverDivergedError
from trainbridge.orchestrator.archive import UnsafeArchiveError
from trainbridge.orchestrator.cli import main
from trainbridge.orchestrator.coupling.errors import CouplingDivergedError, CouplingError
from trainbridge.orchestrator.errors import FMUError, RunFailed, ScenarioError
from trainbridge.orchestrator.study import execute, expand, portable, resolve_study, run_one

DATA = Path(__file__).parent / "data"
TINY = DATA / "tiny_study.toml"


# ----------------------------------------------------------------------------- pickling
class ChannelError(RunFailed):
    """A RunFailed subclass whose __init__ does not take the message (the default pickling fails)."""

    def __init__(self, channel: int, level: float):
        self.channel, self.level = channel, level
        super().__init__(f"channel {channel} saturated at {level} V")


def _with_partial(exc):
    exc.partial = {"t": [0.0, 0.01], "status": "partial"}  # set after construction, as the master does
    return exc


EXCEPTIONS = {
    "ScenarioError": lambda: ScenarioError("train.speed_kmh", -1.0, "a number in [0, 500] km/h"),
    "RunFailed": lambda: RunFailed("dead-load iteration failed", partial={"steps": 3}),
    "FMUError": lambda: _with_partial(FMUError("vehicle01", "fmi2DoStep", 3, step=5, time_s=0.05, detail="boom")),
    "UnsafeArchiveError": lambda: UnsafeArchiveError("FMU 'x.fmu' is not a readable zip archive"),
    "SolverDivergedError": lambda: SolverDivergedError(12, 0.12, "non-finite displacement"),
    "StaticsError": lambda: StaticsError("cable 3 goes slack under dead load (T = -1 N)"),
    "CouplingError": lambda: CouplingError("no FMU state support"),
    "CouplingDivergedError": lambda: _with_partial(CouplingDivergedError(7, 0.07, 1.5e3, iterations=50)),
    "subclass with its own __init__": lambda: _with_partial(ChannelError(2, 9.5)),
}


@pytest.mark.parametrize("name", list(EXCEPTIONS))
def test_exception_survives_pickling(name):
    """Type, message and every attribute (``partial`` included) cross a process boundary."""
    exc = EXCEPTIONS[name]()
    clone = pickle.loads(pickle.dumps(exc))
    assert type(clone) is type(exc)
    assert str(clone) == str(exc) and clone.args == exc.args
    assert vars(clone) == vars(exc)


def test_a_failure_that_cannot_be_pickled_is_sent_as_its_message():
    class Unpicklable(Exception):  # a local class: pickle cannot name it (whatever reducers are installed)
        def __init__(self, a, b):
            super().__init__(f"{a} and {b}")

    sent = portable(Unpicklable(1, 2))
    assert type(sent) is RunFailed and "1 and 2" in str(sent)
    fmu = FMUError("vehicle01", "load", "rejected", detail="bad zip")
    fmu.partial = np.zeros(10**6)  # what was computed before the failure: not shipped back
    assert portable(fmu) is fmu and fmu.partial is None


# ----------------------------------------------------------------------------- failed runs
MIXED = """
name = "mixed"
[bridge]
preset = "simple_beam"
span = 20.0
elements = 6
E = 3.0e10
I = 2.0
mass_per_length = 10000.0
[bridge.damping]
damping_ratios = [0.02, 0.02]
[solver]
dt = 0.01
[fmus]
vehicles = { moving_force_4axle = "not_a_zip.fmu" }
[output]
points = [{ name = "q", x = 10.0 }]
[study]
static_step = 0.5
[[study.groups]]
name = "g"
speeds_kmh = [100, 150]
damping_cases = [2]
trains = ["locomotive"]
models = ["moving_force_4axle"]
methods = ["explicit", "coupled"]
"""


def test_a_bad_user_fmu_refuses_the_study_before_any_run(tmp_path, capsys):
    """A user FMU that is not a zip is found when the study checks its FMUs, before the first run:
    exit 2, one message naming the file, no run computed (the coupled runs would have been wasted
    on a study whose other half cannot run)."""
    (tmp_path / "not_a_zip.fmu").write_text("not a zip archive\n")
    scen = tmp_path / "mixed.toml"
    scen.write_text(MIXED)
    out = tmp_path / "out"
    assert main(["study", str(scen), "--out", str(out), "--workers", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "not_a_zip.fmu" in err and "not a readable zip archive" in err, err
    runs = out / "runs"
    assert not runs.exists() or not list(runs.glob("*.json"))


def crashing_run(scenario: dict, spec: dict, fmu_dir: str | None) -> dict:
    """A study task whose worker process dies: always for the moving force at 60 km/h, and on
    the first attempt only for the 10-DOF car at 120 km/h (a marker file remembers it)."""
    if (spec["model"], spec["speed_kmh"]) == ("moving_force_4axle", 60.0):
        os.kill(os.getpid(), signal.SIGKILL)
    if (spec["model"], spec["speed_kmh"]) == ("car_10dof", 120.0):
        marker = Path(os.environ["TRAINBRIDGE_TEST_CRASH_DIR"]) / spec["run_id"]
        if not marker.exists():
            marker.touch()
            os._exit(3)
    return run_one(scenario, spec, fmu_dir)


def test_a_dying_worker_costs_only_its_own_run(tmp_path, monkeypatch):
    """A worker that dies is replaced; its run is retried once; every other run completes."""
    monkeypatch.setenv("TRAINBRIDGE_TEST_CRASH_DIR", str(tmp_path))  # spawned workers inherit it
    sc = resolve_study(str(DATA / "small_study.toml"))
    runs = expand(sc)
    results, failures = execute(sc, runs, tmp_path / "out", workers=2, task=crashing_run)
    assert len(results) == len(runs) - 1
    assert [(f["model"], f["speed_kmh"]) for f in failures] == [("moving_force_4axle", 60.0)]
    message = failures[0]["message"]
    assert "SIGKILL" in message and "2 times" in message, message
    stored = json.loads((tmp_path / "out" / "runs" / f"{failures[0]['run_id']}.failed.json").read_text())
    assert stored["message"] == message
    assert (tmp_path / next(r["run_id"] for r in runs if (r["model"], r["speed_kmh"]) == ("car_10dof", 120.0))).exists()


# ----------------------------------------------------------------------------- run id
def test_run_id_covers_every_input_and_file_contents(tmp_path):
    profile = tmp_path / "profile.csv"
    profile.write_text("x,r\n0,0\n10,0.001\n20,0\n30,0.001\n")
    fmu = tmp_path / "car.fmu"
    fmu.write_bytes(b"PK first build")
    scen = tmp_path / "s.toml"
    text = TINY.read_text().replace('kind = "sine"\namplitude = 0.002\nwavelength = 11.5',
                                    f'kind = "file"\npath = "{profile.name}"')
    scen.write_text(text)

    def ids(mutate=lambda s: None):
        sc = resolve_study(str(scen)).as_dict()  # the resolved form, edited key by key
        sc["fmus"]["vehicles"] = {"moving_force_4axle": str(fmu)}
        mutate(sc)
        return [r["run_id"] for r in expand(sc)]

    base = ids()
    assert ids() == base  # nothing changed, nothing to recompute
    assert ids(lambda s: s["output"]["points"][0].update(x=6.0)) != base
    assert ids(lambda s: s["output"].update(cables=[1])) != base
    other = tmp_path / "other.fmu"
    other.write_bytes(fmu.read_bytes())
    assert ids(lambda s: s["fmus"]["vehicles"].update(moving_force_4axle=str(other))) != base  # another file
    assert ids(lambda s: s.update(name="renamed")) == base  # a name changes no number
    profile.write_text("x,r\n0,0\n10,0.002\n20,0\n30,0.001\n")  # same size, other contents
    changed = ids()
    assert changed != base and ids() == changed
    fmu.write_bytes(b"PK other build")
    assert ids() != changed


# ----------------------------------------------------------------------------- resume
@pytest.mark.parametrize("damage", ["truncated", "not a result"])
def test_corrupt_stored_run_is_computed_again(tmp_path, caplog, damage):
    out = tmp_path / "out"
    assert main(["study", str(TINY), "--out", str(out), "--workers", "1"]) == 0
    first = (out / "impact_factors.csv").read_bytes()
    rid = expand(resolve_study(str(TINY)))[0]["run_id"]
    path = out / "runs" / f"{rid}.json"
    good = path.read_bytes()
    path.write_bytes(good[: len(good) // 2] if damage == "truncated" else b'{"run_id": "x"}')
    with caplog.at_level(logging.WARNING, logger="trainbridge.orchestrator.study"):
        assert main(["study", str(TINY), "--out", str(out), "--workers", "1"]) == 0
    assert any(rid in r.getMessage() and "computing it again" in r.getMessage() for r in caplog.records)
    redone, before = json.loads(path.read_text()), json.loads(good)
    assert redone.pop("wall_time_s") > 0 and before.pop("wall_time_s") > 0
    assert redone.pop("cpu_time_s") > 0 and before.pop("cpu_time_s") > 0
    assert len(redone.pop("digest")) == len(before.pop("digest")) == 64  # of each one's content, its time included
    assert redone == before
    assert (out / "impact_factors.csv").read_bytes() == first


# ----------------------------------------------------------------------------- bad input
def test_output_point_off_the_deck_is_refused_before_any_worker(tmp_path, capsys):
    scen = tmp_path / "off.toml"
    scen.write_text(TINY.read_text().replace('x = 5.0', 'x = 50.0'))
    with pytest.raises(ScenarioError) as info:
        resolve_study(str(scen))
    assert info.value.path == "output.points[0].x" and info.value.value == 50.0
    assert "0 <= x <= 20 m" in info.value.expected
    out = tmp_path / "out"
    assert main(["study", str(scen), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "output.points[0].x" in err and "50.0" in err and "0 <= x <= 20 m" in err, err
    assert not (out / "runs").exists()  # no run was started


# ----------------------------------------------------------------------------- orphans
LONG = TINY.read_text().replace("dt = 0.01", "dt = 0.0005").replace("speeds_kmh = [80, 120]", "speeds_kmh = [2, 3]")


def _children(pid: int) -> list[int]:
    """Process ids whose parent is ``pid`` (from /proc)."""
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            stat = _stat(int(d))
            if stat and int(stat[1]) == pid:
                out.append(int(d))
    return out


def _stat(pid: int) -> list[str] | None:
    """State and following fields of /proc/<pid>/stat (after the command name), None if gone."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None


def _alive(pid: int) -> bool:
    stat = _stat(pid)
    return stat is not None and stat[0] not in ("Z", "X")  # a zombie has exited already


@pytest.mark.integration
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the parent-death signal and /proc are Linux's")
def test_no_worker_outlives_a_killed_study(tmp_path):
    scen = tmp_path / "long.toml"
    scen.write_text(LONG)
    proc = subprocess.Popen([sys.executable, "-m", "trainbridge.orchestrator.cli", "study", str(scen), "--out",
                             str(tmp_path / "out"), "--workers", "2"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    found: list[int] = []
    try:
        t0 = time.time()
        while time.time() - t0 < 120 and proc.poll() is None:
            kids = _children(proc.pid)
            workers = [k for k in kids if b"spawn_main" in _cmdline(k)]
            if len(workers) >= 2:
                found = kids  # the workers and the resource tracker
                break
            time.sleep(0.05)
        assert len(found) >= 2 and proc.poll() is None, "the study ended before its workers were seen"
        time.sleep(1.0)  # the workers are past their initializer, computing
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        t0 = time.time()
        while time.time() - t0 < 10 and any(_alive(k) for k in found):
            time.sleep(0.1)
        assert not [k for k in found if _alive(k)], "processes left behind by the killed study"
    finally:
        for k in found:
            if _alive(k):
                os.kill(k, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


# ----------------------------------------------------------------------------- the study folder
def test_a_stored_run_edited_by_hand_is_computed_again(tmp_path, caplog):
    out = tmp_path / "s"
    assert main(["study", str(TINY), "--out", str(out), "--workers", "1"]) == 0
    first = (out / "impact_factors.csv").read_bytes()
    stored = sorted(p for p in (out / "runs").glob("*.json") if not p.name.endswith(".failed.json"))
    res = json.loads(stored[0].read_text())
    key = next(iter(res["results"]))
    res["results"][key]["R_d"] *= 1000.0  # a tampered result, with its old digest
    stored[0].write_text(json.dumps(res))
    with caplog.at_level(logging.WARNING, logger="trainbridge"):
        assert main(["study", str(TINY), "--out", str(out), "--workers", "1"]) == 0
    assert "does not match its digest" in caplog.text
    assert (out / "impact_factors.csv").read_bytes() == first  # recomputed: the tampered value did not reach it
    assert json.loads(stored[0].read_text())["results"][key]["R_d"] == pytest.approx(res["results"][key]["R_d"] / 1000)


def test_a_runs_folder_that_is_a_symbolic_link_is_refused(tmp_path, capsys):
    out, elsewhere = tmp_path / "s", tmp_path / "elsewhere"
    elsewhere.mkdir()
    out.mkdir()
    (out / ".trainbridge").write_text("")
    (out / "runs").symlink_to(elsewhere, target_is_directory=True)
    assert main(["study", str(TINY), "--out", str(out), "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert "runs/ is a folder of its own" in err and "symbolic link" in err and "Traceback" not in err
    assert list(elsewhere.iterdir()) == []  # nothing was written through the link


def test_one_folder_named_two_ways_takes_one_lock(tmp_path):
    from trainbridge.orchestrator.outdir import FolderLock

    out = tmp_path / "s"
    (out / "runs").mkdir(parents=True)
    (tmp_path / "alias").symlink_to(out, target_is_directory=True)
    with FolderLock(out):
        for other in (out / "runs" / "..", tmp_path / "alias"):
            with pytest.raises(ScenarioError, match="locked"):
                with FolderLock(other):
                    pass
    with FolderLock(tmp_path / "alias"):  # released: the other name takes it now
        pass


@pytest.mark.parametrize("after_s", [0.5, 2.0, 5.0])
def test_ctrl_c_at_any_moment_of_a_study_is_one_line_and_no_traceback(tmp_path, after_s):
    """SIGINT to the study's process group (as a terminal's Ctrl-C) while it imports, while its
    workers start and while they compute: one 'interrupted' line, exit 130, no traceback from the
    study or its workers, and no worker left running."""
    out = tmp_path / "s"
    proc = subprocess.Popen([sys.executable, "-m", "trainbridge.orchestrator.cli", "study", str(DATA / "slow_study.toml"),
                             "--out", str(out), "--workers", "2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True, text=True)
    time.sleep(after_s)
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    if proc.returncode == 0:
        pytest.skip("the study finished before the interruption")
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    if proc.returncode == -signal.SIGINT and err == "":
        # the signal came before the interpreter had installed any handler (a loaded machine's slow
        # start): the default action, as for any program, and nothing was begun (a shell shows 130)
        assert not out.exists()
    else:
        # 130 otherwise: once the command has ended the program ignores SIGINT, so a signal landing in
        # the interpreter's shutdown cannot kill it (it did, with -SIGINT, after a study had completed)
        assert proc.returncode == 130 and err.rstrip().splitlines()[-1] == "trainbridge: interrupted", err
    deadline = time.time() + 15  # the workers are terminated: they end within moments
    while (alive := subprocess.run(["pgrep", "-g", str(proc.pid)], capture_output=True, text=True).stdout.split()):
        if time.time() > deadline:
            break
        time.sleep(0.2)
    assert alive == [], f"processes of the study still running: {alive}"
