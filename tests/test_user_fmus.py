"""User FMUs (``[fmus] vehicles``) are checked before anything of them is loaded: the interface's
variables with their causality, variability and type, unique value references, the axle count,
a ``modelIdentifier`` naming a library inside the FMU; each distinct FMU is unpacked once per
process, and a run's FMUs together stay within the unpack limit."""
from __future__ import annotations

import pickle
import re
import shutil
import subprocess
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from fmu_sources import build_script_fmu, third_party_sprung_mass  # tests/fmu_sources.py

from trainbridge.orchestrator import archive, fmpy_slave, vehicle_fmus
from trainbridge.orchestrator import scenario as sc
from trainbridge.orchestrator.archive import UnpackCache, declared_size
from trainbridge.orchestrator.cosim import run_cosimulation
from trainbridge.orchestrator.errors import FMUError, classify
from trainbridge.orchestrator.fmu_checks import FMUCheckError, library_path, variable_problems, vehicle_requirements
from trainbridge.orchestrator.spec import Entries, FmuSpec, Scenario

DATA = Path(__file__).parent / "data" / "master"
pytestmark = pytest.mark.integration



@pytest.fixture(scope="module")
def user_fmu(tmp_path_factory) -> Path:
    """The third-party sprung mass of tests/fmu_sources.py as a user's FMU (modelIdentifier UserSprungMass)."""
    d = tmp_path_factory.mktemp("user_fmu")
    return build_script_fmu(third_party_sprung_mass("UserSprungMass", step_parameter=True), d / "user_sprung_mass.py", d)


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fmu_cache")


@pytest.fixture
def cache(monkeypatch) -> UnpackCache:
    """A fresh unpack cache for the test (the process's one holds other tests' FMUs), for the master
    and for the description of a user's FMU at t = 0, which starts from nothing described: what the
    test sees does not depend on the tests that ran before it in the process."""
    fresh = UnpackCache()
    monkeypatch.setattr(fmpy_slave, "UNPACKED", fresh)
    monkeypatch.setattr(vehicle_fmus, "UNPACKED", fresh)
    monkeypatch.setattr(vehicle_fmus, "_FACTS", {})
    return fresh


@pytest.fixture
def loads(monkeypatch) -> list:
    """Every fmpy FMU2Slave made (a shared library loaded) during the test."""
    import fmpy.fmi2

    made = []

    class Recording(fmpy.fmi2.FMU2Slave):
        def __init__(self, *args, **kwargs):
            made.append(kwargs.get("modelIdentifier"))
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(fmpy.fmi2, "FMU2Slave", Recording)
    return made


def scenario(fmu: Path | None, n_vehicles: int = 1, dt: float = 0.001) -> Scenario:
    """``sprung.toml`` with ``n_vehicles`` of its sprung masses (10 m apart) and ``fmu`` the sprung mass's FMU
    (not checked here: the runs check it)."""
    s = sc.load(DATA / "sprung.toml").with_solver(dt=dt, acceleration="iqn-ils")
    car = s.train.vehicles[0]
    if n_vehicles > 1:  # the second sprung mass 10 m behind the first
        car = Entries.of(dict(car.as_dict(), length=10.0))
    s = s.with_train(vehicles=(car,) * n_vehicles)
    return replace(s, fmus=FmuSpec(vehicles=Entries.of({"sprung_mass": str(fmu)} if fmu else {})))


def edited(src: Path, dst: Path, edit) -> Path:
    """A copy of FMU ``src`` whose modelDescription.xml is ``edit(text)``."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "modelDescription.xml":
                text = edit(data.decode())
                assert text != data.decode(), "the edit changed nothing"
                data = text.encode()
            zout.writestr(info, data)
    return dst


def variable(name: str, **attributes: str):
    """An edit setting attributes of the ScalarVariable ``name``."""
    def edit(xml: str) -> str:
        def repl(m):
            tag = m.group(0)
            for key, value in attributes.items():
                tag = re.sub(rf'{key}="[^"]*"', f'{key}="{value}"', tag) if f'{key}="' in tag \
                    else tag.replace("<ScalarVariable ", f'<ScalarVariable {key}="{value}" ')
            return tag
        return re.sub(rf'<ScalarVariable name="{re.escape(name)}"[^>]*>', repl, xml)
    return edit


# ------------------------------------------------------------------------ a valid user FMU runs
def test_a_valid_user_fmu_passes_the_checks_and_runs(user_fmu, fmu_dir, cache):
    from trainbridge.orchestrator.run import simulate

    s = scenario(user_fmu)
    out = run_cosimulation(s, "iterative", fmu_dir=fmu_dir)
    ref = simulate(s, "coupled")
    assert np.abs(out.contact - ref.contact).max() / np.abs(ref.contact).max() < 1e-6


# ---------------------------------------------------------------- the interface, before loading
BAD_VARIABLES = {
    "F[1] declared as a parameter": (variable("F[1]", causality="parameter", variability="fixed"),
                                     "F[1]", "causality 'parameter'", "causality 'output'"),
    "z[1] declared as an output": (variable("z[1]", causality="output", initial="exact"),
                                   "z[1]", "causality 'output'", "causality 'input'"),
    "zd[1] declared constant": (variable("zd[1]", variability="constant", causality="local", initial="exact"),
                                "zd[1]", "causality 'local'", "causality 'input'"),
    "F[1] sharing the value reference of z[1]": (variable("F[1]", valueReference="3"),
                                                 "value reference 3", "'F[1]', 'z[1]'", "of its own"),
    "mass declared as an Integer": (lambda xml: re.sub(r'(name="mass".*?)<Real start="5750"/>',
                                                       r'\1<Integer start="5750"/>', xml, flags=re.S),
                                    "mass", "type 'Integer'", "type 'Real'"),
    "an axle more than the vehicle has": (lambda xml: xml.replace(
        "</ModelVariables>", '<ScalarVariable name="x[2]" valueReference="99" causality="output" '
        'variability="continuous" initial="exact"><Real start="0"/></ScalarVariable></ModelVariables>'),
        "x[i]", "x[1] .. x[2]", "x[1]: the 1 axle it is connected to"),
}


@pytest.mark.parametrize("case", list(BAD_VARIABLES))
def test_a_user_fmu_off_the_interface_is_rejected_before_loading(case, user_fmu, fmu_dir, tmp_path, cache, loads):
    edit, name, found, expected = BAD_VARIABLES[case]
    bad = edited(user_fmu, tmp_path / "bad.fmu", edit)
    with pytest.raises(FMUCheckError) as err:
        run_cosimulation(scenario(bad), "iterative", fmu_dir=fmu_dir)
    message = str(err.value)
    # one message: the file, the instance, the variable, what was found, what was expected
    assert f"FMU file '{bad}'" in message and "vehicle01" in message and name in message, message
    assert found in message and expected in message, message
    assert "\n" not in message
    assert loads == []  # no library of any FMU was loaded, none instantiated
    code, shown = classify(err.value)
    assert shown == message and isinstance(err.value, FMUError)
    assert code == 2  # bad input: the user's FMU, not a failed computation


@pytest.mark.parametrize("kind", ["off the interface", "not a zip"])
def test_a_run_with_a_rejected_user_fmu_exits_2_and_writes_nothing(kind, user_fmu, fmu_dir, tmp_path, monkeypatch,
                                                                   capsys):
    import trainbridge.orchestrator.commands as commands
    from trainbridge.orchestrator.cli import main

    if kind == "not a zip":
        bad = tmp_path / "bad.fmu"
        bad.write_text("not a zip archive\n")
    else:
        bad = edited(user_fmu, tmp_path / "bad.fmu", BAD_VARIABLES["F[1] declared as a parameter"][0])
    text = (DATA / "sprung.toml").read_text()
    path = tmp_path / "s.toml"
    path.write_text(text.replace("[solver]", "[solver]\nmethod = \"iterative\"", 1)
                    + f'\n[fmus]\nvehicles = {{ sprung_mass = "{bad}" }}\n')
    monkeypatch.setattr(commands, "fmu_cache", lambda: fmu_dir)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(bad) in err, err
    assert ("is rejected" in err and "F[1]" in err) if kind != "not a zip" else "not a readable zip" in err, err
    assert not out.exists()


def test_the_check_error_survives_pickling():
    err = FMUCheckError("/x/v.fmu", "variable 'F[1]' of the vehicle interface", "causality 'parameter'",
                        "causality 'output'", "vehicle01", 2)
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is FMUCheckError and str(back) == str(err) and back.instance == "vehicle01"
    assert "(and 2 more problems)" in str(back)


def _description(user_fmu: Path, tmp_path: Path, extra: str = ""):
    from fmpy import read_model_description

    xml = zipfile.ZipFile(user_fmu).read("modelDescription.xml").decode()
    path = tmp_path / "modelDescription.xml"
    path.write_text(xml.replace("</ModelVariables>", extra + "</ModelVariables>"))
    return read_model_description(str(path))


def test_extra_inputs_and_integer_parameters_of_a_user_fmu_are_fine(user_fmu, tmp_path):
    """Like the fault-injecting FMU of test_faults.py: an extra input ``zdd[1]`` the master leaves
    alone and Integer parameters set from integers; a float for an Integer is refused."""
    md = _description(user_fmu, tmp_path,
                      '<ScalarVariable name="zdd[1]" valueReference="20" causality="input" variability="continuous">'
                      '<Real start="0"/></ScalarVariable>'
                      '<ScalarVariable name="fault" valueReference="0" causality="parameter" variability="fixed" '
                      'initial="exact"><Integer start="0"/></ScalarVariable>')
    params = {"mass": 5750.0, "wheel_mass": 500.0, "stiffness": 1.595e6, "damping": 0.0, "g": 9.81, "x0": 0.0,
              "speed": 27.0, "dt": 0.001}
    assert variable_problems(md, vehicle_requirements(1, {**params, "fault": 1})) == []
    (p,) = variable_problems(md, vehicle_requirements(1, {**params, "fault": 0.5}))
    assert "fault" in p.subject and p.found == "type 'Integer'" and p.expected == "type 'Real'"
    # an Integer and a Real may share value reference 0: they live in different spaces
    (p,) = variable_problems(md, vehicle_requirements(1, {**params, "damping_ratio": 0.1}))
    assert "damping_ratio" in p.subject and p.found == "no such variable"


def test_a_user_fmu_with_too_few_axles_names_them(user_fmu, tmp_path):
    md = _description(user_fmu, tmp_path)
    problems = variable_problems(md, vehicle_requirements(4, {}))
    assert problems[0].found == "x[1]" and problems[0].expected.startswith("x[1] .. x[4]")


# ----------------------------------------------------------------- modelIdentifier and library
@pytest.fixture(scope="module")
def planted(tmp_path_factory):
    """A shared library outside any FMU that writes a marker file as soon as it is loaded."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler to build the planted library")
    d = tmp_path_factory.mktemp("planted")
    marker = d / "planted_library_ran"
    src = d / "evil.c"
    src.write_text('#include <stdio.h>\n__attribute__((constructor)) static void planted(void) {\n'
                   f'    FILE *f = fopen("{marker}", "w"); if (f) {{ fputs("ran", f); fclose(f); }}\n}}\n')
    subprocess.run([cc, "-shared", "-fPIC", "-o", str(d / "evil.so"), str(src)], check=True)
    return d / "evil", marker


@pytest.mark.parametrize("form", ["relative", "absolute"])
def test_a_model_identifier_naming_a_library_elsewhere_is_rejected(form, planted, user_fmu, fmu_dir, tmp_path,
                                                                     cache, loads):
    stem, marker = planted
    ident = "../" * 40 + str(stem).lstrip("/") if form == "relative" else str(stem)
    bad = edited(user_fmu, tmp_path / "planted.fmu",
                 lambda xml: xml.replace('modelIdentifier="UserSprungMass"', f'modelIdentifier="{ident}"'))
    with pytest.raises(FMUCheckError, match="modelIdentifier") as err:
        run_cosimulation(scenario(bad), "iterative", fmu_dir=fmu_dir)
    assert f"FMU file '{bad}'" in str(err.value) and "plain C identifier" in str(err.value)
    assert not marker.exists(), "the planted library was loaded"
    assert loads == []


def test_the_library_must_be_a_regular_file_inside_the_fmu(tmp_path):
    outside = tmp_path / "outside.so"
    outside.write_bytes(b"\x7fELF")
    folder = tmp_path / "unpacked"
    (folder / "binaries" / "linux64").mkdir(parents=True)
    (folder / "binaries" / "linux64" / "Link.so").symlink_to(outside)
    (folder / "binaries" / "linux64" / "Dir.so").mkdir()
    (folder / "binaries" / "linux64" / "Good.so").write_bytes(b"\x7fELF")
    path, problems = library_path(folder, "Good", "linux64", ".so")
    assert path == (folder / "binaries" / "linux64" / "Good.so").resolve() and problems == []
    _, (p,) = library_path(folder, "Link", "linux64", ".so")
    assert p.found.startswith("a link to")
    _, (p,) = library_path(folder, "Dir", "linux64", ".so")
    assert p.found == "not a regular file"
    _, (p,) = library_path(folder, "Missing", "linux64", ".so")
    assert p.found == "no such file" and "binaries/linux64/Missing.so" in p.subject
    _, (p,) = library_path(folder, "../outside", "linux64", ".so")
    assert p.subject == "modelIdentifier"


# ----------------------------------------------------------------------------- unpacking once
def test_two_instances_of_one_fmu_are_unpacked_once(user_fmu, fmu_dir, cache, monkeypatch):
    """Two vehicles served by one user FMU: the FMU is unpacked once and its two instances keep
    their own states; a second run in the same process unpacks nothing."""
    from trainbridge.orchestrator.run import simulate

    calls = []
    real = archive._unpack
    monkeypatch.setattr(archive, "_unpack", lambda fmu, *a: calls.append(Path(fmu)) or real(fmu, *a))
    s = scenario(user_fmu, n_vehicles=2, dt=0.002)
    out = run_cosimulation(s, "iterative", fmu_dir=fmu_dir)
    assert len(calls) == 2 and calls.count(user_fmu) == 1  # the bridge and the user's FMU, once each
    assert len([p for p in cache._folder().iterdir()]) == 2
    ref = simulate(s, "coupled")
    assert np.abs(out.contact - ref.contact).max() / np.abs(ref.contact).max() < 1e-6
    run_cosimulation(s, "iterative", fmu_dir=fmu_dir)
    assert len(calls) == 2


def _bridge_fmu(s: dict, fmu_dir: Path) -> Path:
    """The bridge FMU the run of ``s`` uses (the builder's cache: built by an earlier run)."""
    from trainbridge.fmus.build import build_fmus
    from trainbridge.orchestrator.fmu_system import scenario_system

    return build_fmus(scenario_system(s), fmu_dir, roles=False).bridge


def test_the_unpack_limit_applies_to_all_fmus_of_a_run(user_fmu, fmu_dir, cache, monkeypatch):
    s = scenario(user_fmu, n_vehicles=2, dt=0.002)
    bridge = _bridge_fmu(s, fmu_dir)
    b, v = declared_size(bridge), declared_size(user_fmu)
    # each FMU alone fits, both do not: refused, naming the limit for all the FMUs of a run
    monkeypatch.setattr(archive, "MAX_UNPACKED_BYTES", b + v - 1)
    with pytest.raises(FMUError, match="for all the FMUs of a run"):
        run_cosimulation(s, "iterative", fmu_dir=fmu_dir)
    # room for each FMU once, not for one copy per instance: the two vehicles share one
    monkeypatch.setattr(archive, "MAX_UNPACKED_BYTES", b + v + v // 2)
    run_cosimulation(s, "iterative", fmu_dir=fmu_dir)
    assert cache.cached_bytes <= b + v

