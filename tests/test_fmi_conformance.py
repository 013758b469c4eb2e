"""FMI 2.0 conformance of the built FMUs: validators, model structure, default experiment, set-call
statuses and role defaults.

Every FMU type is built into a temporary folder: the bridge and the paper's train (a locomotive and
a consist of seven carriages) on a simple beam, the three point vehicles, and a car built alone.
"""
from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from types import SimpleNamespace

import pytest

from trainbridge.fmus import build as B
from trainbridge.fmus import interface as I
from trainbridge.orchestrator import scenario as sc
from trainbridge.orchestrator.fmu_system import scenario_system

pytestmark = pytest.mark.integration

H = 0.005  # s
BEAM = {"preset": "simple_beam", "span": 25.0, "elements": 10, "E": 2.87e9, "I": 2.9, "A": 1.0e3,
        "mass_per_length": 2303.0}
POINTS = [{"model": "sprung_mass", "mass": 5750.0, "stiffness": 1595e3}, {"model": "moving_mass", "mass": 4000.0},
          {"model": "moving_force", "force": 5.0e4}]
FMI_ERROR = 3  # fmi2Error


def _scenario(name: str, train: dict) -> dict:
    return sc.validate({"name": name, "bridge": BEAM, "train": {"speed_kmh": 100.0, **train},
                        "track": {"irregularity": {"kind": "sine", "amplitude": 0.0005, "wavelength": 6.25}},
                        "solver": {"dt": H}})


@pytest.fixture(scope="module")
def built(fmu_cache):
    out = fmu_cache  # the FMU builds shared by the test run (tests/conftest.py)
    paper = scenario_system(_scenario("paper_train", {"preset": "paper", "model": "car_10dof", "damping_case": 2}))
    points = scenario_system(_scenario("points", {"vehicles": POINTS}))
    train, single = B.build_fmus(paper, out), B.build_fmus(points, out)
    alone = B.build_vehicle_fmu("car_10dof", out)
    loco, cars = train.instances
    by_model = {i.model: single.fmu(i) for i in single.instances}
    fmus = {"bridge": train.bridge, "car": train.fmu(loco), "consist": train.fmu(cars), "car alone": alone,
            **by_model}
    return SimpleNamespace(out=out, paper=paper, points=points, train=train, single=single, loco=loco, cars=cars,
                           fmus=fmus)


def _description(fmu: Path) -> ET.Element:
    with zipfile.ZipFile(fmu) as zf:
        return ET.fromstring(zf.read("modelDescription.xml"))


def _variables(root: ET.Element) -> list[ET.Element]:
    return list(root.find("ModelVariables"))


def _start_values(fmu: Path) -> dict[str, str]:
    return {sv.get("name"): next(iter(sv)).get("start") for sv in _variables(_description(fmu))}


# ------------------------------------------------------------------------------ validators
def _fmutool_check(fmu: Path) -> subprocess.CompletedProcess:
    """``fmutool -input <fmu> -check`` (fmu-manipulation-toolbox) in a subprocess."""
    return subprocess.run([sys.executable, "-m", "fmu_manipulation_toolbox.cli.fmutool", "-input", str(fmu), "-check"],
                          capture_output=True, text=True, timeout=300)


def test_every_fmu_passes_fmpy_validation(built, fmu_problems):
    assert set(built.fmus) == {"bridge", "car", "consist", "car alone", "sprung_mass", "moving_mass", "moving_force"}
    for name, fmu in built.fmus.items():
        assert fmu_problems(fmu) == [], name


def test_every_fmu_claims_only_the_platform_it_works_on(built):
    """Only binaries/linux64 (with the front library): PythonFMU's win64 DLL lacks it, and the FMU's
    Python environment is the building machine's."""
    import zipfile

    for name, fmu in built.fmus.items():
        platforms = {n.split("/")[1] for n in zipfile.ZipFile(fmu).namelist() if n.startswith("binaries/") and n.count("/") > 1}
        assert platforms == {"linux64"}, name


def test_every_fmu_passes_fmutool_check(built):
    """``fmutool -check``: exit status 0 and no ERROR line (a failed check exits 7 with ERROR lines)."""
    pytest.importorskip("fmu_manipulation_toolbox")
    for name, fmu in built.fmus.items():
        run = _fmutool_check(fmu)
        text = run.stdout + run.stderr
        assert run.returncode == 0, f"{name}: {text}"
        assert "ERROR" not in text and "No semantic error" in text and "compliant with FMI-2.0" in text, text


def test_fmutool_check_reports_a_broken_fmu(built, tmp_path):
    """The check above would see a broken model description: an output exact without a start value."""
    pytest.importorskip("fmu_manipulation_toolbox")
    bad = tmp_path / "bad.fmu"
    with zipfile.ZipFile(built.fmus["moving_force"]) as src, zipfile.ZipFile(bad, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "modelDescription.xml":
                data = data.replace(b'initial="calculated"', b'initial="exact"', 1)
            dst.writestr(info, data)
    run = _fmutool_check(bad)
    assert run.returncode != 0 and "ERROR" in run.stdout + run.stderr


# ------------------------------------------------------------------------------ model description
def test_outputs_are_calculated_without_feedthrough(built):
    for name, fmu in built.fmus.items():
        root = _description(fmu)
        variables = _variables(root)
        outputs = [k + 1 for k, sv in enumerate(variables) if sv.get("causality") == "output"]
        for k in outputs:
            sv = variables[k - 1]
            assert sv.get("initial") == "calculated" and next(iter(sv)).get("start") is None, (name, sv.get("name"))
        structure = root.find("ModelStructure")
        listed = [(int(u.get("index")), u.get("dependencies")) for u in structure.find("Outputs")]
        assert listed == [(k, "") for k in outputs], name
        initial = structure.find("InitialUnknowns")
        assert [int(u.get("index")) for u in initial] == outputs, name
        knowns = {k + 1 for k, sv in enumerate(variables) if sv.get("causality") in ("input", "parameter")}
        for u in initial:
            deps = [int(d) for d in u.get("dependencies").split()]
            assert deps == sorted(deps) and set(deps) <= knowns, (name, u.attrib)


def test_initial_dependencies_of_the_coupling_signals(built):
    """Vehicle x, v depend on parameters only, a wheel force on its own car's inputs; bridge z on
    its slot's x and v, never on the forces: no algebraic loop at initialisation either."""
    def deps(fmu):
        """Output name -> (input names, parameter names) it depends on; all parameter names."""
        root = _description(fmu)
        names = [sv.get("name") for sv in _variables(root)]
        causality = {sv.get("name"): sv.get("causality") for sv in _variables(root)}
        out = {}
        for u in root.find("ModelStructure").find("InitialUnknowns"):
            known = {names[int(d) - 1] for d in u.get("dependencies").split()}
            out[names[int(u.get("index")) - 1]] = ({n for n in known if causality[n] == "input"},
                                                   {n for n in known if causality[n] == "parameter"})
        return out, {n for n, c in causality.items() if c == "parameter"}

    d, params = deps(built.fmus["consist"])
    assert d["x[5]"] == d["v[5]"] == (set(), params)
    inputs, p = d["F[5]"]
    assert p == params and inputs and {int(n[:-1].split("[")[1]) for n in inputs} == {5, 6, 7, 8}
    d, params = deps(built.fmus["bridge"])
    assert d["z[2]"] == d["zd[2]"] == ({"x[2]", "v[2]"}, params)
    assert d["Fc[2]"] == ({"F[2]"}, params)  # at rest: the wheelset force, no inertia yet
    assert not any(n.startswith("F[") for q in ("z", "zd", "zdd") for k in (1, 2) for n in d[f"{q}[{k}]"][0])


def _experiment(fmu: Path) -> dict[str, float]:
    return {k: float(v) for k, v in _description(fmu).find("DefaultExperiment").attrib.items()}


def test_default_experiment_is_the_passage(built):
    for system, fmus in ((built.paper, built.train), (built.points, built.single)):
        expected = {"startTime": 0.0, "stopTime": system.duration, "stepSize": system.dt}
        for fmu in [fmus.bridge, *(fmus.fmu(i) for i in fmus.instances)]:
            assert _experiment(fmu) == pytest.approx(expected, rel=1e-15), fmu.name
    dt_default = next(p.start for p in I.VEHICLE_KINDS["car_10dof"].parameters if p.name == "dt")
    assert _experiment(built.fmus["car alone"]) == {"startTime": 0.0, "stopTime": B.STANDALONE_STOP_TIME,
                                                    "stepSize": dt_default}


# ------------------------------------------------------------------------------ set-call statuses
class Slave:
    """One FMU instance through FMPy's low-level calls."""

    def __init__(self, fmu: Path, name: str):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.n = len(md.modelVariables)
        self.dir = extract(str(fmu))
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.dir, modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.fmu.instantiate(loggingOn=False)
        self.fmu.setupExperiment(startTime=0.0)

    def initialise(self) -> None:
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def close(self) -> None:
        import shutil

        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


@pytest.fixture
def slave(built):
    made = []

    def make(key: str, name: str = "s") -> Slave:
        made.append(Slave(built.fmus[key], name))
        return made[-1]

    yield make
    for s in made:
        s.close()


def _status(call, *args) -> int:
    from fmpy.fmi1 import FMICallException

    try:
        call(*args)
    except FMICallException as exc:
        return exc.status
    return 0


@pytest.mark.parametrize("key", ["car", "bridge"])
def test_invalid_set_calls_return_fmi2_error(slave, key):
    s = slave(key)
    first_out = "x[1]" if key == "car" else "z[1]"
    real_param = "x0" if key == "car" else "dt"
    fmu, vr = s.fmu, s.vr
    assert _status(fmu.setReal, [vr[first_out]], [1.0]) == FMI_ERROR  # an output
    assert _status(fmu.setReal, [s.n + 7], [1.0]) == FMI_ERROR  # no such value reference
    assert _status(fmu.setInteger, [vr[real_param]], [1]) == FMI_ERROR  # a Real through setInteger
    assert _status(fmu.setBoolean, [vr[real_param]], [True]) == FMI_ERROR
    assert _status(fmu.setString, [vr[real_param]], ["1"]) == FMI_ERROR
    if key == "car":
        assert _status(fmu.setReal, [vr["preset"]], [2.0]) == FMI_ERROR  # an Integer through setReal
        assert _status(fmu.setInteger, [vr["preset"], s.n + 7], [2, 2]) == FMI_ERROR  # all or nothing
        assert fmu.getInteger([vr["preset"]]) == [1]
        assert _status(fmu.setInteger, [vr["preset"]], [1]) == 0
    before = fmu.getReal([vr[real_param]])
    assert _status(fmu.setReal, [vr[real_param]], before) == 0  # a parameter before initialisation
    s.initialise()
    assert _status(fmu.setReal, [vr[real_param]], [0.01]) == FMI_ERROR  # a parameter after initialisation
    assert fmu.getReal([vr[real_param]]) == before
    assert _status(fmu.getReal, [s.n + 7]) == FMI_ERROR
    first_in = "z[1]" if key == "car" else "x[1]"
    assert _status(fmu.setReal, [vr[first_in]], [0.0]) == 0  # inputs stay writable
    assert _status(fmu.doStep, 0.0, H) == 0  # the instance carries on after the errors


# ------------------------------------------------------------------------------ role defaults
def test_consist_defaults_to_its_role(built):
    cars, loco = built.cars, built.loco
    assert cars.n_cars == 7 and cars.parameters["preset"] == 2 and cars.parameters["damping_case"] == 2
    start = _start_values(built.fmus["consist"])
    assert (int(start["preset"]), int(start["damping_case"])) == (2, 2)
    for name in ("x0", "speed", "dt", "g"):
        assert float(start[name]) == cars.parameters[name], name
    assert float(start["x0"]) < 0.0 and float(start["speed"]) == pytest.approx(100.0 / 3.6, rel=1e-15)
    start = _start_values(built.fmus["car"])
    assert int(start["preset"]) == 1 and float(start["x0"]) == loco.parameters["x0"] == 0.0
    assert float(_start_values(built.fmus["moving_force"])["force"]) == 5.0e4
    assert float(_start_values(built.fmus["moving_mass"])["mass"]) == 4000.0


def test_role_defaults_give_the_bound_run(built, slave):
    """Without any parameter set, the consist FMU runs as the SSD's bindings would make it run."""
    free, bound = slave("consist", "free"), slave("consist", "bound")
    for key, value in built.cars.parameters.items():
        (bound.fmu.setInteger if isinstance(value, int) and not isinstance(value, bool) else bound.fmu.setReal)(
            [bound.vr[key]], [value])
    N = 28
    outs = [free.vr[f"{q}[{i}]"] for q in ("x", "v", "F") for i in range(1, N + 1)]
    z = [free.vr[f"z[{i}]"] for i in range(1, N + 1)]
    results = []
    for s in (free, bound):
        s.initialise()
        rows = [s.fmu.getReal(outs)]
        for k in range(3):
            s.fmu.setReal(z, [-1e-4 * (k + 1)] * N)
            s.fmu.doStep(k * H, H)
            rows.append(s.fmu.getReal(outs))
        results.append(rows)
    assert results[0] == results[1]
    assert results[0][0][0] == built.cars.parameters["x0"]  # x[1] calculated at initialisation
    assert min(results[0][0][2 * N:]) > 0.0  # the static wheel loads


def test_roles_never_share_a_file(built):
    singles = B.build_fmus(built.paper, built.out, consist=False)
    files = [singles.fmu(i) for i in singles.instances]
    assert len(files) == 8 and len(set(files)) == 8  # one locomotive, seven carriages at different x0
    assert all(f.name.startswith("TrainbridgeCar10dof_") and "_x" not in f.name for f in files)
    x0 = [float(_start_values(f)["x0"]) for f in files]
    assert x0 == [i.parameters["x0"] for i in singles.instances]
    again = B.build_fmus(built.paper, built.out, consist=False)  # cached: the same files
    assert [again.fmu(i) for i in again.instances] == files
    assert built.fmus["car alone"].name == "TrainbridgeCar10dof.fmu"
    assert built.fmus["consist"].name.startswith("TrainbridgeCar10dof_x7_")
