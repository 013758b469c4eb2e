"""The command line explains itself: a version, help for every argument, an example per command
that parses as written."""
from __future__ import annotations

import argparse
import shlex
import subprocess
import sys
from importlib import metadata

import pytest

from trainbridge.orchestrator import cli

COMMANDS = [("modes",), ("bridge",), ("bridge", "export"), ("run",), ("compare",), ("study",), ("fmus",),
            ("fmus", "build")]


def _subparser(path: tuple[str, ...]) -> argparse.ArgumentParser:
    parser = cli._parser()
    for name in path:
        action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parser = action.choices[name]
    return parser


def test_version_is_the_installed_distributions(capsys):
    with pytest.raises(SystemExit) as stop:
        cli._parser().parse_args(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.strip() == f"trainbridge {metadata.version('trainbridge')}"


def test_version_from_the_program():
    out = subprocess.run([sys.executable, "-m", "trainbridge.orchestrator.cli", "--version"], capture_output=True,
                         text=True, check=True).stdout
    assert out.startswith("trainbridge ") and any(ch.isdigit() for ch in out)


@pytest.mark.parametrize("path", COMMANDS, ids=" ".join)
def test_every_argument_has_help_and_every_command_an_example(path, capsys):
    parser = _subparser(path)
    undocumented = [a.dest for a in parser._actions if not (a.help and a.help != argparse.SUPPRESS)]
    assert undocumented == [], f"trainbridge {' '.join(path)}: no help for {undocumented}"
    with pytest.raises(SystemExit):
        parser.parse_args(["--help"])
    page = capsys.readouterr().out
    assert "example" in page, page
    for action in parser._actions:  # each documented argument is on the page
        if action.option_strings:
            assert action.option_strings[-1] in page


@pytest.mark.parametrize("name", sorted(cli.EXAMPLES))
def test_each_example_parses_as_written(name):
    """An example naming an option that does not exist (or a wrong choice) fails here."""
    lines = [line.split("#")[0].strip() for line in cli.EXAMPLES[name].splitlines()[1:]]
    assert lines and all(line.startswith("trainbridge ") for line in lines), cli.EXAMPLES[name]
    for line in lines:
        args = cli._parser().parse_args(shlex.split(line)[1:])
        assert args.command in {"modes", "bridge", "run", "compare", "study", "fmus"}


def test_an_unknown_option_exits_2_naming_it():
    proc = subprocess.run([sys.executable, "-m", "trainbridge.orchestrator.cli", "run", "paper", "--out", "x",
                           "--metod", "iterative"], capture_output=True, text=True)
    assert proc.returncode == 2 and "--metod" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
