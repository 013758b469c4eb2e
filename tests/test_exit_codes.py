"""Exit codes by class: only the project's input errors are bad input (2); any other exception
is a failed computation (1), with a failed ``summary.json`` and one message, never a traceback."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from trainbridge.models.checks import ModelInputError, positive
from trainbridge.orchestrator import run as run_module
from trainbridge.orchestrator.cli import main
from trainbridge.orchestrator.errors import RunFailed, ScenarioError, classify

BEAM = """
name = "beam"
[bridge]
preset = "simple_beam"
span = 20.0
elements = 6
E = 3.0e10
I = 2.0
mass_per_length = 10000.0
[train]
speed_kmh = {speed}
vehicles = [{{ model = "moving_force", force = 1.0e5 }}]
[solver]
dt = 0.01
[output]
plot = false
"""

#: Programming errors a solver could raise: none of them is the user's fault.
CODE_ERRORS = {"ValueError": ValueError("operands could not be broadcast together with shapes (3,) (4,)"),
               "KeyError": KeyError("deflection:M"), "IndexError": IndexError("index 7 is out of bounds")}


def scenario_file(tmp_path: Path, speed: float = 100.0) -> Path:
    path = tmp_path / "beam.toml"
    path.write_text(BEAM.format(speed=speed))
    return path


@pytest.mark.parametrize("exc", [ScenarioError("train.speed_kmh", -1.0, "a positive number"),
                                 ModelInputError("mass = -1.0: expected a number >= 0"),
                                 RunFailed("an FMU off the interface")], ids=["scenario", "model", "fmu"])
def test_the_projects_input_errors_are_bad_input(exc):
    if isinstance(exc, RunFailed):
        exc.bad_input = True
    assert classify(exc) == (2, str(exc))


@pytest.mark.parametrize("name", list(CODE_ERRORS))
def test_any_other_exception_is_a_failure_that_names_its_class(name):
    code, message = classify(CODE_ERRORS[name])
    assert code == 1 and message.startswith(f"internal error ({name}): ")
    assert str(CODE_ERRORS[name]).strip("'") in message


def test_the_model_checks_raise_the_model_input_error():
    with pytest.raises(ModelInputError, match="span = -2.0: expected a number > 0"):
        positive("span", -2.0)


@pytest.mark.parametrize("name", list(CODE_ERRORS))
def test_a_programming_error_in_the_solver_exits_1_with_a_failed_summary(name, tmp_path, monkeypatch, capsys):
    def broken(*args, **kwargs):
        raise CODE_ERRORS[name]

    monkeypatch.setattr(run_module, "solve_coupled", broken)
    out = tmp_path / "out"
    assert main(["run", str(scenario_file(tmp_path)), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"trainbridge: error: internal error ({name}): ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["message"] == err.split("error: ", 1)[1].strip()
    assert not (out / "history.csv").exists()


def test_a_model_input_error_in_a_run_exits_2_and_writes_nothing(tmp_path, monkeypatch, capsys):
    def refused(*args, **kwargs):
        raise ModelInputError("wheel_mass = -1.0: expected a number >= 0")

    monkeypatch.setattr(run_module, "solve_coupled", refused)
    out = tmp_path / "out"
    assert main(["run", str(scenario_file(tmp_path)), "--out", str(out)]) == 2
    assert capsys.readouterr().err == "trainbridge: error: wheel_mass = -1.0: expected a number >= 0\n"
    assert not out.exists()


def test_bad_input_still_exits_2_with_its_message(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", str(scenario_file(tmp_path, speed=-5.0)), "--out", str(out)]) == 2
    assert capsys.readouterr().err == ("trainbridge: error: scenario key 'train.speed_kmh': got -5.0, "
                                       "expected a number in (0, 500] (km/h)\n")
    assert not out.exists()


DT_ZERO = Path(__file__).parent / "data" / "bad" / "dt_zero.toml"  # a valid beam scenario but for its dt


@pytest.mark.parametrize("args, option, expected", [
    (["run", "paper", "--out", "."], "--out", "other than the current folder"),
    (["run", "paper", "--out", ".."], "--out", "other than the current folder"),
    (["run", "paper", "--out", ""], "--out", "the path of an output folder"),
    (["run", "paper", "--out", "x" * 300], "--out", "at most 200 bytes"),
    (["run", "paper", "--out", "/".join(["d" * 150] * 30)], "--out", "of at most 3800 bytes"),
    (["fmus", "build", "paper", "--out", "a_file"], "--out", "this is an existing file"),
    (["bridge", "export", "paper", "--out", "a_folder"], "--out", "this is a folder"),
    (["bridge", "export", "paper", "--out", "missing/bridge.json"], "--out", "a file in an existing folder"),
])
def test_bad_output_paths_exit_2_naming_the_option_and_leave_nothing(args, option, expected, tmp_path, monkeypatch,
                                                                     capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a_file").write_text("mine")
    (tmp_path / "a_folder").mkdir()
    before = sorted(p.name for p in tmp_path.iterdir())
    try:
        code = main(args)
    except SystemExit as exc:  # argparse's own refusals exit from the parser
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert option in err and expected in err and "Traceback" not in err and "scenario key" not in err, err
    assert [ln for ln in err.splitlines() if ln.startswith("trainbridge: error:")] == [err.splitlines()[-1]], err
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # no lock file, no staging folder
    assert (tmp_path / "a_file").read_text() == "mine"


def test_no_lock_file_is_left_beside_an_output_folder(tmp_path, capsys):
    """A run takes a lock beside its folder (.NAME.lock) and removes it; a refused one leaves none."""
    assert main(["run", str(DT_ZERO), "--out", str(tmp_path / "refused")]) == 2  # dt = 0
    good = tmp_path / "beam.toml"
    good.write_text(DT_ZERO.read_text().replace("dt = 0.0", "dt = 0.01"))
    assert main(["run", str(good), "--out", str(tmp_path / "ran")]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["beam.toml", "ran"]


@pytest.fixture
def unwritable(tmp_path):
    """A folder nothing can be written into: immutable (chattr +i, refuses root too) or read-only."""
    import shutil
    import subprocess
    import tempfile

    folder = tmp_path / "locked"
    folder.mkdir()
    chattr = shutil.which("chattr")
    immutable = chattr is not None and subprocess.run([chattr, "+i", str(folder)], capture_output=True).returncode == 0
    if not immutable:
        folder.chmod(0o500)
    try:
        try:
            tempfile.NamedTemporaryFile(dir=folder).close()
            pytest.skip("this user can write into a read-only folder and cannot make one immutable")
        except OSError:
            pass
        yield folder
    finally:
        if immutable:
            subprocess.run([chattr, "-i", str(folder)], capture_output=True)
        folder.chmod(0o700)


@pytest.mark.parametrize("command", [["run", str(DT_ZERO)], ["study", "tiny"], ["fmus", "build", str(DT_ZERO)],
                                     ["bridge", "export", str(DT_ZERO)]])
def test_an_output_in_a_folder_that_cannot_be_written_exits_2_before_any_work(command, unwritable, capsys):
    if command[1] == "tiny":
        command = ["study", str(Path(__file__).parent / "data" / "tiny_study.toml")]
    target = unwritable / ("model.json" if command[0] == "bridge" else "out")
    assert main([*command, "--out", str(target)]) == 2
    err = capsys.readouterr().err
    assert "option '--out': got '" in err and f"expected a folder that can be written ({unwritable}:" in err, err
    assert list(unwritable.iterdir()) == []
