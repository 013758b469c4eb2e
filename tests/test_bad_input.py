"""Bad input: every broken scenario ends with exit code 2 and one message naming the key path;
no traceback, no output left behind. Plus a property-based fuzz test over the scenario schema."""
from __future__ import annotations

import copy
import math
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from trainbridge.orchestrator import scenario as sc
from trainbridge.orchestrator.cli import main

BAD = Path(__file__).parent / "data" / "bad"
CASES = sorted(p for p in BAD.glob("*.toml"))


def expected_key(path: Path) -> str | None:
    text = path.read_bytes()
    if text.startswith(b"# expect: "):
        return text.split(b"\n", 1)[0][len(b"# expect: "):].decode()
    return "<file>"  # empty file, binary junk


def test_corpus_is_large_enough():
    assert len(CASES) >= 30


@pytest.mark.parametrize("path", CASES, ids=[p.stem for p in CASES])
def test_bad_scenario_exit_2_one_message(path, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["run", str(path), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("trainbridge: error: "), err
    assert expected_key(path) in err, err
    assert "Traceback" not in err
    assert not out.exists()  # nothing written


@pytest.mark.parametrize("name", ["junk", "speed_nan", "irr_file_unsorted"])
def test_bad_scenario_in_a_fresh_process(name, tmp_path):
    r = subprocess.run([sys.executable, "-m", "trainbridge.orchestrator.cli", "run", str(BAD / f"{name}.toml"),
                        "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr and r.stderr.count("\n") == 1, r.stderr


VALID = {
    "bridge": {"preset": "simple_beam", "span": 20.0, "elements": 8, "E": 3.0e10, "I": 2.0, "mass_per_length": 1e4,
               "damping": {"damping_ratios": [0.02, 0.02]}},
    "train": {"speed_kmh": 100.0, "preset": "locomotive", "model": "car_10dof"},
    "track": {"irregularity": {"kind": "sine", "amplitude": 0.005, "wavelength": 11.5}},
    "solver": {"dt": 0.005, "method": "coupled"},
    "output": {"points": [{"name": "q", "x": 5.0}]},
}

junk = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12), st.lists(st.floats(allow_nan=True), max_size=3), st.dictionaries(st.text(max_size=5), st.integers(), max_size=2),
)


def _paths(d, prefix=()):
    for k, v in d.items():
        yield prefix + (k,)
        if isinstance(v, dict):
            yield from _paths(v, prefix + (k,))


PATHS = list(_paths(VALID))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(path=st.sampled_from(PATHS), value=junk, extra=st.booleans())
def test_fuzz_schema_only_raises_scenario_errors(path, value, extra):
    data = copy.deepcopy(VALID)
    node = data
    for p in path[:-1]:
        node = node[p]
    if extra:
        node["unexpected_" + path[-1]] = value
    else:
        node[path[-1]] = value
    if value is None:  # TOML has no null: a None leaf means the key is absent
        node.pop("unexpected_" + path[-1] if extra else path[-1])
    try:
        resolved = sc.validate(data)
    except sc.ScenarioError as exc:
        msg = str(exc)
        assert msg.startswith("scenario key '") and "expected" in msg and "\n" not in msg
        return
    # accepted input must be buildable or be rejected by the factory with a ScenarioError too
    from trainbridge.orchestrator.factory import make_bridge, make_track, make_train, monitored_responses

    try:
        b, _ = make_bridge(resolved)
        if "train" in resolved:
            make_train(resolved)
        make_track(resolved, b)
        monitored_responses(resolved, b)
    except sc.ScenarioError:
        pass
    for leaf in _leaves(resolved):
        assert not (isinstance(leaf, float) and not math.isfinite(leaf))


def _leaves(d):
    if isinstance(d, dict):
        for v in d.values():
            yield from _leaves(v)
    elif isinstance(d, list):
        for v in d:
            yield from _leaves(v)
    else:
        yield d


def _typo(key: str) -> str:
    """A plausible typing mistake: the last two letters swapped (or one doubled for short keys)."""
    return key[:-2] + key[-1] + key[-2] if len(key) > 2 and key[-1] != key[-2] else key + key[-1]


@pytest.mark.parametrize("path", [p for p in PATHS if len(p) > 1], ids=lambda p: ".".join(p))
def test_a_mistyped_key_is_named_as_unknown_with_the_key_meant(path):
    """``speed_kph`` for ``speed_kmh``: one message naming the key typed as unknown and suggesting the
    key meant, in every table (before any message about the key meant being missing)."""
    data = copy.deepcopy(VALID)
    node = data
    for p in path[:-1]:
        node = node[p]
    typed = _typo(path[-1])
    node[typed] = node.pop(path[-1])
    with pytest.raises(sc.ScenarioError) as exc:
        sc.validate(data)
    where = ".".join((*path[:-1], typed))
    assert exc.value.path == where and f"did you mean '{path[-1]}'?" in str(exc.value), str(exc.value)


def test_speed_kph_is_unknown_and_speed_kmh_suggested(tmp_path, capsys):
    path = tmp_path / "kph.toml"
    path.write_text('[bridge]\npreset = "simple_beam"\nspan = 20.0\nelements = 8\nE = 3.0e10\nI = 2.0\n'
                    'mass_per_length = 1e4\n[train]\nspeed_kph = 100.0\npreset = "locomotive"\n')
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err == ("trainbridge: error: scenario key 'train.speed_kph': got 100.0, expected a key "
                                       "of this table (unknown key; did you mean 'speed_kmh'?)\n")
