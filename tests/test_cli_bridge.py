"""CLI commands of the bridge model: modes, export, and bad input (``modes paper``: tests/test_bridge_model.py)."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from trainbridge.orchestrator.cli import main

BEAM = """
[bridge]
preset = "simple_beam"
span = 25.0
elements = 20
E = 2.87e9
I = 2.9
A = 1.0
mass_per_length = 2303.0
"""


def test_modes_simple_beam(tmp_path, capsys):
    f = tmp_path / "beam.toml"
    f.write_text(BEAM)
    assert main(["modes", str(f), "--count", "2"]) == 0
    assert "4.77" in capsys.readouterr().out  # Yang & Yau: 4.78 Hz (4.7779 here)


def test_export_format(tmp_path):
    out = tmp_path / "b.json"
    assert main(["bridge", "export", "paper", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["schema"] == "trainbridge.bridge" and d["version"] == 1
    assert {"units", "nodes", "elements", "supports", "ties", "deck", "sections", "damping", "results"} <= set(d)
    assert len(d["results"]["frequencies_hz"]) == 20
    e = d["elements"][-1]
    assert e["kind"] == "cable" and e["cable_no"] == 88 and set(e) >= {"id", "nodes", "E", "A", "mass_per_length", "group"}
    assert e["pretension"] > 0  # N: the dead-load fit's, so that the file read back is the same model
    assert len(d["results"]["dead_load"]["cable_tension"]) == 88
    assert all(v > 0 for v in d["results"]["dead_load"]["cable_tension"].values())
    assert {"nodes", "dofs"} == set(d["ties"][0])


@pytest.mark.parametrize(
    "text, key",
    [
        (BEAM.replace("span = 25.0", "span = -3.0"), "bridge.span"),
        (BEAM.replace("elements = 20", "elements = 0"), "bridge.elements"),
        (BEAM.replace("E = 2.87e9", 'E = "steel"'), "bridge.E"),
        (BEAM + "colour = 3\n", "bridge.colour"),
        (BEAM.replace('"simple_beam"', '"suspension"'), "bridge.preset"),
        ("this is [not toml", "<file>"),
        ("", "<file>"),
        (BEAM.replace("I = 2.9", "I = nan"), "bridge.I"),
        (BEAM + "[bridge.damping]\ndamping_case = 2\n", "bridge.damping.damping_case"),
    ],
)
def test_bad_input_one_message_exit_2(tmp_path, text, key):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    r = subprocess.run([sys.executable, "-m", "trainbridge.orchestrator.cli", "modes", str(f)], capture_output=True, text=True)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert key in r.stderr and r.stderr.count("\n") == 1, r.stderr


def test_missing_file_and_binary_junk(tmp_path):
    assert main(["modes", str(tmp_path / "nope.toml")]) == 2
    f = tmp_path / "junk.toml"
    f.write_bytes(bytes(range(256)))
    assert main(["modes", str(f)]) == 2
