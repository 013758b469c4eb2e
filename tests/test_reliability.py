"""Reliability: output folders that are absent, complete or marked failed (kill -9 at every phase),
bad --out and scenario files refused before any work, work and memory bounded before a run,
progress without -v, text from the scenario that cannot break a plot or a CSV header."""
from __future__ import annotations

import csv
import io
import json
import os
import stat
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

from trainbridge.orchestrator import budget
from trainbridge.orchestrator import scenario as sc
from trainbridge.orchestrator.cli import main
from trainbridge.orchestrator.errors import RunFailed, ScenarioError
from trainbridge.orchestrator.outdir import FolderLock
from trainbridge.orchestrator.progress import RunProgress

SCEN = """
name = "{name}"
[bridge]
preset = "simple_beam"
span = 20.0
elements = 8
E = 3.0e10
I = 2.0
mass_per_length = 10000.0
[train]
speed_kmh = {speed}
preset = "locomotive"
[solver]
dt = 0.005
[output]
points = [{{ name = "{point}", x = 5.0 }}]
"""


def write(tmp_path: Path, speed: float = 100.0, name: str = "beam", point: str = "q", file: str = "s.toml") -> Path:
    path = tmp_path / file
    path.write_text(SCEN.format(speed=speed, name=name, point=point))
    return path


def read_history(folder: Path) -> tuple[list[str], np.ndarray]:
    text = (folder / "history.csv").read_text()
    header = next(csv.reader(io.StringIO(text)))
    return header, np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, ndmin=2)


def assert_consistent(folder: Path) -> dict:
    """The folder is complete and its files belong together: one run's summary, history and plot."""
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["status"] == "complete"
    header, data = read_history(folder)
    assert data.shape == (summary["steps"] + 1, len(header))
    assert (folder / "history.png").is_file()
    assert not list(folder.glob("*.partial.csv"))
    return summary


# ----------------------------------------------------------------------------- --out and the scenario file
@pytest.mark.parametrize("case", ["existing_file", "empty", "foreign_folder"])
def test_bad_out_is_refused_before_the_scenario_is_read(tmp_path, capsys, case, monkeypatch):
    import trainbridge.orchestrator.scenario as scenario_module

    monkeypatch.setattr(scenario_module, "load", lambda *a, **k: pytest.fail("the scenario was read"))
    out = tmp_path / "out"
    if case == "existing_file":
        out.write_text("mine")
    elif case == "empty":
        out = ""
    else:
        out.mkdir()
        (out / "thesis.tex").write_text("mine")
    if case == "empty":  # refused by the command line's parser, with its usage line
        with pytest.raises(SystemExit) as exc:
            main(["run", str(write(tmp_path)), "--out", str(out)])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert err.splitlines()[-1] == "trainbridge: error: argument --out: got '', expected the path of an output " \
                                       "folder or file", err
        return
    assert main(["run", str(write(tmp_path)), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("trainbridge: error: option '--out'") and err.count("\n") == 1, err
    if case == "foreign_folder":
        assert sorted(p.name for p in out.iterdir()) == ["thesis.tex"]


def test_scenario_from_a_device_or_fifo_is_refused_at_once(tmp_path):
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    for source in ("/dev/zero", str(fifo)):
        r = subprocess.run([sys.executable, "-m", "trainbridge.orchestrator.cli", "run", source, "--out",
                            str(tmp_path / "o")], capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and "a regular TOML file" in r.stderr, r.stderr
        assert not (tmp_path / "o").exists()


def test_an_error_on_a_foreign_file_does_not_echo_its_content(tmp_path, capsys):
    secret = tmp_path / "passwd"
    secret.write_text("root:x:0:0:root:/root:/bin/bash\n" * 3)
    path = write(tmp_path)
    path.write_text(path.read_text() + f'[track.irregularity]\nkind = "file"\npath = "{secret}"\n')
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "root:x" not in err and "not a number" in err, err


def test_ctrl_c_while_starting_is_an_interruption_not_a_traceback(monkeypatch, capsys):
    import trainbridge.orchestrator.cli as cli

    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_parser", interrupted)
    assert cli.main(["run", "x", "--out", "y"]) == 130
    assert capsys.readouterr().err == "trainbridge: interrupted\n"


def test_ctrl_c_after_the_command_ended_changes_nothing(monkeypatch, capsys):
    """The program's entry point: once the command has returned, SIGINT is ignored (the interpreter's
    shutdown must not turn a complete study into death by SIGINT); an interruption caught between
    the command's end and the entry point's frame is one line and 130."""
    import signal

    import trainbridge.orchestrator.cli as cli

    before = signal.getsignal(signal.SIGINT)
    try:
        monkeypatch.setattr(cli, "main", lambda: 0)
        assert cli.program() == 0
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        os.kill(os.getpid(), signal.SIGINT)  # ignored: the test goes on
        assert capsys.readouterr().err == ""

        def late():
            raise KeyboardInterrupt

        monkeypatch.setattr(cli, "main", late)
        assert cli.program() == 130
        assert capsys.readouterr().err == "trainbridge: interrupted\n"
    finally:
        signal.signal(signal.SIGINT, before)


# ----------------------------------------------------------------------------- output folders
def test_a_failed_run_leaves_no_file_of_the_previous_run(tmp_path, monkeypatch, capsys):
    import trainbridge.orchestrator.run as run_module

    out = tmp_path / "out"
    assert main(["run", str(write(tmp_path)), "--out", str(out)]) == 0
    assert_consistent(out)

    def diverging(*args, **kwargs):
        warnings.warn("overflow encountered in multiply", RuntimeWarning)  # as numpy would on divergence
        raise RunFailed("diverged at step 7 (t = 0.035 s)")

    monkeypatch.setattr(run_module, "simulate", diverging)
    assert main(["run", str(write(tmp_path)), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "RuntimeWarning" not in err and err.strip().endswith("diverged at step 7 (t = 0.035 s)"), err
    assert sorted(p.name for p in out.iterdir()) == [".trainbridge", "summary.json"]
    assert json.loads((out / "summary.json").read_text())["status"] == "failed"


def test_a_failed_plot_keeps_the_numbers_and_says_so(tmp_path, monkeypatch):
    import trainbridge.orchestrator.run as run_module

    def broken(*args, **kwargs):
        raise ValueError("no room for the legend")

    monkeypatch.setattr(run_module, "plot_history", broken)
    out = tmp_path / "out"
    assert main(["run", str(write(tmp_path)), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "complete" and "no room for the legend" in summary["plot"]
    assert (out / "history.csv").is_file() and not (out / "history.png").exists()


def test_a_folder_another_run_is_writing_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    with FolderLock(out):
        assert main(["run", str(write(tmp_path)), "--out", str(out)]) == 2
    assert "locked" in capsys.readouterr().err
    assert not out.exists()
    assert main(["run", str(write(tmp_path)), "--out", str(out)]) == 0  # the lock is released


def test_concurrent_runs_into_one_folder_never_mix(tmp_path):
    """Five runs at two speeds at once: each either wins the folder or is refused; the folder is one run's."""
    out = tmp_path / "out"
    paths = [write(tmp_path, speed=80.0 + 10 * k, file=f"s{k}.toml") for k in range(5)]
    procs = [subprocess.Popen([sys.executable, "-m", "trainbridge.orchestrator.cli", "run", str(p), "--out", str(out)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for p in paths]
    errors = [p.communicate(timeout=300)[1] for p in procs]  # waits, and closes the pipes
    codes = [p.returncode for p in procs]
    assert set(codes) <= {0, 2} and 0 in codes, errors
    summary = assert_consistent(out)
    assert summary["scenario"]["train"]["speed_kmh"] in {80.0 + 10 * k for k, c in enumerate(codes) if c == 0}


KILL_AT = {
    # phase -> (module attribute to wrap, when to kill)
    "computing": ("trainbridge.orchestrator.run:simulate", "before"),
    "writing": ("trainbridge.orchestrator.run:atomic_write_text", "after"),
    "plotting": ("trainbridge.orchestrator.run:plot_history", "before"),
    "swapping": ("trainbridge.orchestrator.outdir:_exchange", "before"),
    "cleaning": ("trainbridge.orchestrator.outdir:shutil.rmtree", "before"),
}

KILLER = textwrap.dedent("""
    import importlib, os, signal, sys
    target, when = sys.argv[1], sys.argv[2]
    module, attr = target.split(":")
    owner = importlib.import_module(module)
    *path, name = attr.split(".")
    for p in path:
        owner = getattr(owner, p)
    real = getattr(owner, name)

    def wrapped(*args, **kwargs):
        if when == "before":
            os.kill(os.getpid(), signal.SIGKILL)
        result = real(*args, **kwargs)
        os.kill(os.getpid(), signal.SIGKILL)
        return result

    setattr(owner, name, wrapped)
    from trainbridge.orchestrator.cli import main
    sys.exit(main(sys.argv[3:]))
""")


@pytest.mark.parametrize("phase", list(KILL_AT))
def test_kill_9_at_every_phase_leaves_the_folder_whole(tmp_path, phase):
    """A complete run at 100 km/h, then a run at 120 km/h killed at ``phase``: the folder is one run's, whole."""
    out = tmp_path / "out"
    assert main(["run", str(write(tmp_path)), "--out", str(out)]) == 0
    target, when = KILL_AT[phase]
    r = subprocess.run([sys.executable, "-c", KILLER, target, when, "run", str(write(tmp_path, 120.0, file="b.toml")),
                        "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == -9, r.stderr
    summary = assert_consistent(out)
    assert summary["scenario"]["train"]["speed_kmh"] in (100.0, 120.0)
    # the next run clears the killed run's staging folder and replaces the folder
    assert main(["run", str(write(tmp_path, 90.0, file="c.toml")), "--out", str(out)]) == 0
    assert assert_consistent(out)["scenario"]["train"]["speed_kmh"] == 90.0
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".part")]


def test_output_files_follow_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        assert main(["run", str(write(tmp_path)), "--out", str(tmp_path / "out")]) == 0
    finally:
        os.umask(old)
    for name in ("summary.json", "history.csv", "history.png"):
        assert stat.S_IMODE((tmp_path / "out" / name).stat().st_mode) == 0o644, name
    assert stat.S_IMODE((tmp_path / "out").stat().st_mode) == 0o755


# ----------------------------------------------------------------------------- text from the scenario
def test_names_with_tex_and_csv_delimiters_are_written_as_they_are(tmp_path):
    out = tmp_path / "out"
    path = write(tmp_path, name=r"cost $\\frac{$", point=r'a,b \"c\"')  # TOML escapes: the name is a,b "c"
    assert main(["run", str(path), "--out", str(out)]) == 0
    summary = assert_consistent(out)
    header, data = read_history(out)
    assert len(header) == data.shape[1]
    assert 'deflection:a,b "c"[m]' in header and 'moment:a,b "c"[N m]' in header
    assert summary["scenario"]["name"] == r"cost $\frac{$"


# ----------------------------------------------------------------------------- work and memory
def test_the_estimated_steps_are_the_solvers(tmp_path):
    from trainbridge.orchestrator.run import simulate

    for speed in (60.0, 100.0):
        s = sc.load(write(tmp_path, speed=speed)).with_solver(tail=0.37)
        need = budget.estimate(s)
        assert need.steps == simulate(s).n_steps
        assert need.axles == 4 and need.dofs == 27 and need.deck_dofs == 18


@pytest.mark.parametrize("change, key", [
    ({"solver": {"dt": 1e-7}}, "solver.dt"),
    ({"train": {"speed_kmh": 0.001}}, "train.speed_kmh"),
    ({"solver": {"dt": 1e-5, "tail": 600.0}}, "solver.tail"),
])
def test_long_runs_are_refused_naming_the_key_unless_allowed(tmp_path, change, key):
    s = sc.load(write(tmp_path))
    for table, values in change.items():
        s = s.with_solver(**values) if table == "solver" else s.with_train(**values)
    need = budget.estimate(s)
    with pytest.raises(ScenarioError) as err:
        budget.check(s, need)
    assert err.value.path == key and "--allow-large" in err.value.expected
    budget.check(s, need, allow_large=True)


def test_memory_limit_names_the_bridge_when_its_block_dominates(tmp_path):
    s = sc.load(write(tmp_path))
    big = budget.Budget(steps=10, dofs=200_000, deck_dofs=2000, axles=4, responses=4, history_bytes=10**4,
                        dense_bytes=16 * 200_000 * 2001, psd_work=0.0)
    with pytest.raises(ScenarioError, match="dense deck block") as err:
        budget.check(s, big)
    assert err.value.path == "bridge.elements"


def test_a_refused_run_writes_nothing_and_allow_large_runs_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(budget.LIMITS, "steps", (100, "steps", "test"))
    out = tmp_path / "out"
    assert main(["run", str(write(tmp_path)), "--out", str(out)]) == 2
    assert "solver.dt" in capsys.readouterr().err and not out.exists()
    assert main(["run", str(write(tmp_path)), "--out", str(out), "--allow-large"]) == 0


def test_study_runs_are_checked_before_any_worker(tmp_path, capsys, monkeypatch):
    import trainbridge.orchestrator.study as study_module

    monkeypatch.setattr(study_module, "run_study", lambda *a, **k: pytest.fail("the study started"))
    study = Path(__file__).parent / "data" / "small_study.toml"
    text = study.read_text().replace("dt = 0.004", "dt = 1e-7")
    assert text != study.read_text()
    path = tmp_path / "study.toml"
    path.write_text(text)
    assert main(["study", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "study run at" in err and "solver.dt" in err, err
    assert not (tmp_path / "o").exists()


def test_study_speed_step_must_be_usable(tmp_path, capsys):
    text = (Path(__file__).parent / "data" / "small_study.toml").read_text()
    path = tmp_path / "study.toml"
    path.write_text(text + "\n")
    data = sc.tomllib.loads(text)
    data["study"]["groups"][0]["speeds_kmh"] = {"start": 10.0, "stop": 20.0, "step": 5e-324}
    with pytest.raises(ScenarioError) as err:
        sc.validate(data, path.parent)
    assert err.value.path.endswith("speeds_kmh.step")


# ----------------------------------------------------------------------------- progress
class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


class Stream(io.StringIO):
    def __init__(self, tty: bool):
        super().__init__()
        self.tty = tty

    def isatty(self):
        return self.tty


@pytest.mark.parametrize("tty", [False, True])
def test_progress_is_silent_for_short_runs_and_shown_for_long_ones(tty):
    clock, stream = Clock(), Stream(tty)
    p = RunProgress("paper (coupled)", stream=stream, clock=clock)
    for k in range(1, 5):
        clock.t = k
        p(k * 100, 1000)
    assert stream.getvalue() == ""  # a run of under 5 s says nothing
    clock.t = 6.0
    p(600, 1000)
    line = stream.getvalue()
    assert "paper (coupled):  60% (600/1,000 steps, 6 s, about 4 s left)" in line
    assert line.startswith("\r") if tty else line.endswith("\n")
    clock.t = 10.0
    p(1000, 1000)
    if tty:
        assert stream.getvalue().endswith("\r\x1b[K")  # the line is cleared for what follows


# ----------------------------------------------------------------------------- profile interpolation
def test_a_profile_given_by_its_corners_is_interpolated_linearly(tmp_path):
    """A 10 mm ramp from L/3 to L/2 on a 25 m beam, 4 points: linear gives the ramp exactly, no overshoot."""
    from trainbridge.models.track.measured import FileIrregularity

    L = 25.0
    path = tmp_path / "ramp.csv"
    path.write_text(f"x,r\n0,0\n{L / 3!r},0\n{L / 2!r},0.010\n{L!r},0.010\n")
    lin = FileIrregularity(path, 0.0, L, interpolation="linear")
    x = np.linspace(0.0, L, 2001)
    r, r1, r2 = lin.evaluate(x)
    expected = np.interp(x, [0, L / 3, L / 2, L], [0, 0, 0.010, 0.010])
    np.testing.assert_allclose(r, expected, atol=1e-15)
    on_ramp = (x > L / 3 + 1e-9) & (x < L / 2 - 1e-9)
    np.testing.assert_allclose(r1[on_ramp], 0.010 / (L / 6), rtol=1e-12)
    assert np.all(r2 == 0.0)
    cubic = FileIrregularity(path, 0.0, L).evaluate(x)[0]
    assert cubic.max() > 0.0105 and cubic.min() < -0.0005  # the spline's over- and undershoot
    with pytest.raises(ValueError, match="interpolation"):
        FileIrregularity(path, 0.0, L, interpolation="quadratic")


# ----------------------------------------------------------------------------- history at history_every
def test_the_recorder_keeps_every_kth_row_and_the_extremes_of_all():
    """Blocks of random rows with a separation in the third block: rows, extremes and the first
    separation equal those computed from all rows at once."""
    from trainbridge.models.solvers.results import (
        HistoryRecorder,
        _contact_range,
        detect_separation,
    )

    rng = np.random.default_rng(3)
    n_steps, every, dt, x_range = 1000, 7, 0.01, (0.0, 50.0)
    r = rng.standard_normal((n_steps + 1, 3))
    F = 1e5 + 1e4 * rng.standard_normal((n_steps + 1, 4))
    x = np.linspace(-10, 60, n_steps + 1)[:, None] - np.array([0.0, 2.5, 10.0, 12.5])
    F[0, 2] = -1.0  # row 0 is not checked for separation
    F[613, 3] = F[700, 1] = -5.0
    F[612, 1] = -5.0 if x[612, 1] > 0 else F[612, 1]
    rec = HistoryRecorder(n_steps, 3, 4, x_range, every, dt)
    for lo, hi in [(0, 1), (1, 256), (256, 600), (600, 1001)]:
        rec.add(r[lo:hi], np.hstack([F[lo:hi], np.zeros((hi - lo, 2))]), np.hstack([x[lo:hi], np.zeros((hi - lo, 2))]))
    t, rr, FF, xx = rec.histories()
    np.testing.assert_array_equal(t, (np.arange(n_steps + 1) * dt)[::every])
    np.testing.assert_array_equal(rr, r[::every])
    np.testing.assert_array_equal(FF, F[::every])
    np.testing.assert_array_equal(xx, x[::every])
    ext = rec.extremes()
    np.testing.assert_array_equal(ext.response_min, r.min(axis=0))
    np.testing.assert_array_equal(ext.response_max, r.max(axis=0))
    assert ext.contact_range == _contact_range(x, F, x_range)
    assert ext.separation == detect_separation(np.arange(n_steps + 1) * dt, x, F, x_range)
    assert ext.separation.occurred and ext.n_steps == n_steps


@pytest.mark.parametrize("method", ["coupled", "explicit"])
def test_history_every_bounds_the_history_and_keeps_the_results(tmp_path, method):
    """history_every = 7: the summary of every step, and every 7th row of the full history.csv."""
    outs = {}
    for every in (1, 7):
        path = write(tmp_path, file=f"s{every}.toml")
        path.write_text(path.read_text().replace("[output]", f"[output]\nhistory_every = {every}"))
        out = tmp_path / f"out{every}"
        assert main(["run", str(path), "--method", method, "--out", str(out)]) == 0
        outs[every] = out
    full, thin = (json.loads((outs[k] / "summary.json").read_text()) for k in (1, 7))
    for s in (full, thin):
        s.pop("wall_time_s"), s.pop("scenario")
        assert s.pop("timing")["steps"] == s["steps"]  # times differ from run to run; the step count does not
    assert full == thin
    full_rows, thin_rows = ((outs[k] / "history.csv").read_text().splitlines() for k in (1, 7))
    assert thin_rows[0] == full_rows[0] and thin_rows[1:] == full_rows[1:][::7] and len(thin_rows) > 10


@pytest.mark.parametrize("method", ["coupled", "explicit"])
def test_the_solvers_hold_only_the_rows_asked_for(tmp_path, method):
    from trainbridge.orchestrator.run import simulate

    s = sc.load(write(tmp_path))
    full, thin = simulate(s, method, record_every=1), simulate(s, method, record_every=50)
    assert thin.n_steps == full.n_steps and len(thin.t) == full.n_steps // 50 + 1
    assert thin.responses.shape[0] == thin.contact.shape[0] == thin.axle_x.shape[0] == len(thin.t)
    np.testing.assert_array_equal(thin.response_range[1], full.responses.max(axis=0))


def test_a_profile_file_too_large_or_too_long_is_refused_before_parsing(tmp_path, monkeypatch):
    from trainbridge.models.track import measured as track_file

    path = tmp_path / "p.csv"
    path.write_text("x,r\n" + "".join(f"{k},0\n" for k in range(100)))
    monkeypatch.setattr(track_file, "MAX_PROFILE_BYTES", 200)
    with pytest.raises(ValueError, match="larger than"):
        track_file.read_profile(path)
    monkeypatch.setattr(track_file, "MAX_PROFILE_BYTES", 10**6)
    monkeypatch.setattr(track_file, "MAX_PROFILE_ROWS", 50)
    with pytest.raises(ValueError, match="more than 50 rows"):
        track_file.read_profile(path)


def test_a_study_key_that_does_nothing_is_refused(tmp_path):
    data = sc.tomllib.loads((Path(__file__).parent / "data" / "small_study.toml").read_text())
    data["study"]["groups"][0]["responses"] = ["moment:G"]
    with pytest.raises(ScenarioError) as err:
        sc.validate(data, tmp_path)
    assert err.value.path.endswith("responses")


def test_a_study_folder_another_study_is_writing_is_refused(tmp_path, capsys, monkeypatch):
    import trainbridge.orchestrator.study as study_module

    monkeypatch.setattr(study_module, "run_study", lambda *a, **k: pytest.fail("the study started"))
    out = tmp_path / "study"
    with FolderLock(out):
        assert main(["study", str(Path(__file__).parent / "data" / "small_study.toml"), "--out", str(out)]) == 2
    assert "locked" in capsys.readouterr().err


def test_a_bad_worker_count_writes_no_study_folder(tmp_path, capsys):
    out = tmp_path / "study"
    assert main(["study", str(Path(__file__).parent / "data" / "small_study.toml"), "--workers", "0",
                 "--out", str(out)]) == 2
    assert "--workers" in capsys.readouterr().err and not out.exists()


# ----------------------------------------------------------------------------- study budget
def _study_with_groups(tmp_path: Path, n_groups: int, group: str) -> Path:
    base = (Path(__file__).parent / "data" / "tiny_study.toml").read_text()
    head = base[: base.index("[[study.groups]]")]
    path = tmp_path / "big_study.toml"
    path.write_text(head + "".join(group.format(i=i) for i in range(n_groups)))
    return path


def test_a_study_of_millions_of_runs_is_refused_before_they_are_built(tmp_path, capsys):
    group = ('[[study.groups]]\nname = "g{i}"\nspeeds_kmh = {{ start = 1.0, stop = 400.0, step = 0.2 }}\n'
             'damping_cases = [1, 2, 3]\ntrains = ["locomotive", "paper"]\n'
             'models = ["car_10dof", "sprung_4axle", "moving_mass_4axle", "moving_force_4axle"]\n'
             'methods = ["coupled", "iterative", "explicit"]\n')
    path = _study_with_groups(tmp_path, 50, group)
    assert main(["study", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "scenario key 'study.groups': got '7,185,600 runs', expected a study of at most 100,000 runs" in err, err
    assert not (tmp_path / "out").exists()


def test_a_study_beyond_its_step_budget_is_refused_or_allowed(tmp_path, capsys, monkeypatch):
    from trainbridge.orchestrator import commands

    group = '[[study.groups]]\nname = "g{i}"\nspeeds_kmh = [60, 80]\ndamping_cases = [2]\ntrains = ["locomotive"]\n' \
            'models = ["moving_force_4axle"]\n'
    path = _study_with_groups(tmp_path, 3, group)
    monkeypatch.setitem(commands.STUDY_LIMITS, "steps", 100)  # the tiny study's two runs have more
    assert main(["study", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "a study of at most 100 time steps in all its runs; or --allow-large" in err, err
    assert main(["study", str(path), "--out", str(tmp_path / "out"), "--allow-large", "--workers", "1"]) == 0


def test_a_toml_header_of_20000_dotted_keys_is_bad_input(tmp_path, capsys):
    path = tmp_path / "dotted.toml"
    path.write_text("[" + ".".join(["a"] * 20000) + "]\nx = 1\n")
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("trainbridge: error: ") and err.count("\n") == 1 and "Recursion" not in err, err


def test_the_runs_a_study_asks_for_count_its_seeds():
    from trainbridge.orchestrator.commands import requested_runs
    from trainbridge.orchestrator.study import expand, resolve_study

    s = resolve_study(str(Path(__file__).parent / "data" / "seed_study.toml"))
    assert requested_runs(s) == len(expand(s)) > 1  # one run per seed and speed, no two alike
