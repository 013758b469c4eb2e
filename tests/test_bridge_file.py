"""A user's bridge from a file (orchestrator/bridge_file.py, ``[bridge] file = ...``).

* Round trip: ``bridge export`` of the paper bridge and of a continuous beam, read back with
  ``[bridge] file``, gives the same 20 frequencies (1e-9) and the same passage (contact forces and
  monitored responses, 1e-9) as the preset.
* Physics through the file path alone: a simply supported beam written by hand has the
  closed-form first bending frequency (pi^2 / L^2) sqrt(EI / m).
* The corpus of bad bridge files (tests/data/bad/bridges, written by its make_corpus.py): each
  gives exit 2 and one message naming the item; a mechanism is refused before any analysis.
* The worked example (examples/bridges) runs.
"""
from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from trainbridge.orchestrator import factory
from trainbridge.orchestrator import scenario as sc
from trainbridge.orchestrator.bridge_file import bridge_of
from trainbridge.orchestrator.cli import main
from trainbridge.orchestrator.run import simulate

BAD = Path(__file__).parent / "data" / "bad" / "bridges"
EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "bridges"

BEAM = """
[bridge]
preset = "continuous_beam"
spans = [20.0, 30.0, 20.0]
elements = 12
E = 3.2e10
I = 4.5
A = 6.0
mass_per_length = 18000.0
[bridge.damping]
damping_ratios = [0.02, 0.03]
"""
TRAIN = """
[train]
speed_kmh = 200.0
preset = "locomotive"
[track.irregularity]
kind = "sine"
amplitude = 0.003
wavelength = 20.0
[solver]
dt = 0.01
"""


def _exported(scenario: Path, out: Path) -> Path:
    assert main(["bridge", "export", str(scenario), "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize("case", ["paper", "continuous_beam"])
def test_an_exported_bridge_read_back_is_the_same_model(case, tmp_path):
    preset = tmp_path / "preset.toml"
    bridge = "[bridge]\npreset = \"paper\"\n" if case == "paper" else BEAM
    preset.write_text(f'name = "{case}"\n{bridge}{TRAIN}')
    exported = _exported(preset, tmp_path / "bridge.json")
    read_back = tmp_path / "file.toml"
    read_back.write_text(f'name = "{case}"\n[bridge]\nfile = "{exported.name}"\n{TRAIN}')
    a, b = sc.load(preset), sc.load(read_back)
    fa = factory.make_bridge(a, n_modes=20)[0].frequencies_hz[:20]
    fb = factory.make_bridge(b, n_modes=20)[0].frequencies_hz[:20]
    np.testing.assert_allclose(fb, fa, rtol=1e-9)
    ra, rb = simulate(a), simulate(b)
    assert ra.response_keys == rb.response_keys and len(ra.response_keys) >= 2
    np.testing.assert_allclose(rb.contact, ra.contact, rtol=0, atol=1e-9 * np.abs(ra.contact).max())
    for j in range(len(ra.response_keys)):
        ref = ra.responses[:, j]
        np.testing.assert_allclose(rb.responses[:, j], ref, rtol=0, atol=1e-9 * np.abs(ref).max())
    # and exporting the file bridge writes the same model again
    again = json.loads(_exported(read_back, tmp_path / "again.json").read_text())
    first = json.loads(exported.read_text())
    for key in ("nodes", "supports", "ties", "deck", "sections", "damping"):
        assert again[key] == first[key], key
    assert [{k: v for k, v in e.items() if k != "pretension"} for e in again["elements"]] == \
           [{k: v for k, v in e.items() if k != "pretension"} for e in first["elements"]]


def test_a_simply_supported_beam_from_a_file_has_the_closed_form_frequency(tmp_path):
    """f1 = (pi / (2 L^2)) sqrt(EI / m) of an Euler-Bernoulli beam, from a file written here by hand."""
    L, n, E, I, A, m = 24.0, 24, 3.0e10, 2.0, 5.0, 12000.0
    nodes = [{"id": 100 + k, "x": L * k / n, "y": 0.0} for k in range(n + 1)]  # ids need not start at 0
    elements = [{"id": k, "kind": "beam", "nodes": [100 + k, 101 + k], "E": E, "A": A, "I": I, "mass_per_length": m,
                 "group": "deck"} for k in range(n)]
    data = {"schema": "trainbridge.bridge", "version": 1, "units": {"length": "m", "force": "N", "mass": "kg", "time": "s"},
            "nodes": nodes, "elements": elements,
            "supports": [{"node": 100, "fixed": ["ux", "uy"]}, {"node": 100 + n, "fixed": ["uy"]}],
            "deck": list(range(n)), "sections": [{"name": "mid", "element": n // 2 - 1, "xi": 1.0}]}
    path = tmp_path / "beam.json"
    path.write_text(json.dumps(data))
    s = tmp_path / "s.toml"
    s.write_text('[bridge]\nfile = "beam.json"\n')
    bridge = factory.make_bridge(sc.load(s))[0]
    f1 = math.pi / (2 * L**2) * math.sqrt(E * I / m)
    assert bridge.frequencies_hz[0] == pytest.approx(f1, rel=1e-5)
    assert bridge_of(data, "beam.json").structure.n_nodes == n + 1


def test_toml_and_json_bridge_files_are_the_same_bridge(tmp_path):
    """The same bridge written as TOML (``[[nodes]]`` ...) is read as the JSON one."""
    src = json.loads((EXAMPLES / "single_tower.json").read_text())
    lines = [f'schema = "{src["schema"]}"', f'version = {src["version"]}', f'name = "{src["name"]}"',
             "units = " + _inline(src["units"])]
    for key in ("nodes", "elements", "supports", "ties", "sections"):
        for item in src[key]:
            lines += [f"[[{key}]]"] + [f"{k} = {_value(v)}" for k, v in item.items()]
    lines.insert(4, "deck = " + _value(src["deck"]))
    lines += ["[damping]", f"damping_ratios = {_value(src['damping']['damping_ratios'])}"]
    (tmp_path / "b.toml").write_text("\n".join(lines) + "\n")
    a = bridge_of(src, "single_tower.json")
    from trainbridge.orchestrator.bridge_file import load

    b = load(tmp_path / "b.toml")
    assert a.structure.n_elements == b.structure.n_elements
    np.testing.assert_array_equal(a.structure.coords, b.structure.coords)
    np.testing.assert_array_equal(a.structure.conn, b.structure.conn)
    assert a.structure.kind == b.structure.kind and a.damping == b.damping


def _value(v) -> str:
    return _inline(v) if isinstance(v, dict) else json.dumps(v)


def _inline(d: dict) -> str:
    return "{ " + ", ".join(f"{k} = {_value(v)}" for k, v in d.items()) + " }"


EXPECT = json.loads((BAD / "expect.json").read_text())


@pytest.mark.parametrize("name", sorted(EXPECT))
def test_a_bad_bridge_file_is_refused_naming_the_item(name, tmp_path, capsys):
    shutil.copy(BAD / name, tmp_path / name)
    s = tmp_path / "s.toml"
    s.write_text(f'[bridge]\nfile = "{name}"\n[train]\nspeed_kmh = 100.0\n')
    assert main(["modes", str(s), "--count", "3"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and EXPECT[name] in err, err


def test_there_are_at_least_twelve_bad_bridge_files():
    assert len(EXPECT) >= 12 and all((BAD / name).is_file() for name in EXPECT)


def test_a_mechanism_is_refused_before_any_analysis(tmp_path, monkeypatch, capsys):
    """No dead-load or modal analysis runs: the scenario's load refuses the file."""
    def no_analysis(*args, **kwargs):
        raise AssertionError("an analysis ran on a mechanism")

    monkeypatch.setattr(factory, "build_bridge", no_analysis)
    shutil.copy(BAD / "mechanism.json", tmp_path / "m.json")
    s = tmp_path / "s.toml"
    s.write_text('[bridge]\nfile = "m.json"\n[train]\nspeed_kmh = 100.0\n')
    assert main(["run", str(s), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "mechanism moving node" in err and not (tmp_path / "o").exists()


def test_the_worked_example_bridge_runs(tmp_path, monkeypatch):
    work = tmp_path / "bridges"
    shutil.copytree(EXAMPLES, work)
    monkeypatch.chdir(work)
    assert main(["run", "passage.toml", "--out", str(tmp_path / "out")]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "complete"
    assert {"deflection:M1", "moment:T"} <= set(summary["responses"])


@pytest.mark.integration
def test_a_bridge_from_a_file_runs_on_the_fmus_and_in_its_modes(tmp_path, monkeypatch):
    """The worked example on the FMI master and as a modal bridge: the same contact forces as the
    coupled solver on the full model (the master iterates to the monolithic solution; 30 modes
    with the static correction stay close)."""
    monkeypatch.setenv("TRAINBRIDGE_FMU_CACHE", str(tmp_path / "fmus"))
    # a step that never puts a wheel exactly on a deck node: there the Hermite curvature of the
    # rail acceleration (eq. 19) jumps, and two clocks a rounding apart may take either side
    base = sc.load(EXAMPLES / "passage.toml").with_solver(dt=0.0047)
    ref = simulate(base)
    fmu = simulate(base.with_solver(method="iterative"))
    scale = np.abs(ref.contact).max()
    assert np.abs(fmu.contact - ref.contact).max() / scale < 1e-6
    modal = sc.set_reduction(base, "modal")
    out = simulate(modal)
    assert np.abs(out.contact - ref.contact).max() / scale < 1e-2
