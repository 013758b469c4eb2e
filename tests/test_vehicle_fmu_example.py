"""The user's vehicle FMU template (examples/vehicle_fmu): it builds with the command its README
states, passes FMPy's validation and ``fmutool -check``, gives the axle layout and the static
loads at t = 0, answers a harmonic rail motion as the closed form of a base-excited mass on a
spring and damper says, and restores its saved state exactly.

Only FMPy and PythonFMU are used: the FMU is driven as any FMI master would drive it.
"""
from __future__ import annotations

import math
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "vehicle_fmu"
G = 9.81  # m/s2, the wagon's default g
# the wagon's defaults (wagon.py): kg, kg.m2, m, N/m, N.s/m, kg
BODY_MASS, BODY_INERTIA, WHEELBASE, STIFFNESS, DAMPING, WHEEL_MASS = 40.0e3, 6.5e5, 9.0, 2.5e6, 4.5e4, 1.3e3


def _tool(name: str) -> str | None:
    """The console script ``name`` of this interpreter's environment, else the one on PATH."""
    here = Path(sys.executable).parent / name
    return str(here) if here.exists() else shutil.which(name)


def readme_build_command() -> list[str]:
    """The ``pythonfmu build ...`` line of the example's README, split into arguments."""
    lines = [line.strip() for line in (EXAMPLE / "README.md").read_text().splitlines()
             if line.strip().startswith("pythonfmu build ")]
    assert len(lines) == 1, f"expected one build command in the README, found {lines}"
    return shlex.split(lines[0])


@pytest.fixture(scope="module")
def wagon_fmu(tmp_path_factory) -> Path:
    """TwoAxleWagon.fmu built by the README's command, run in a copy of the example folder."""
    work = tmp_path_factory.mktemp("wagon")
    shutil.copy(EXAMPLE / "wagon.py", work / "wagon.py")
    command = readme_build_command()
    exe = _tool("pythonfmu")
    assert exe, "the pythonfmu command is not installed"
    run = subprocess.run([exe, *command[1:]], cwd=work, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    dest = Path(command[command.index("-d") + 1]) if "-d" in command else Path(".")
    return work / dest / "TwoAxleWagon.fmu"


# ------------------------------------------------------------------------------ validators
def test_readme_command_saves_and_serialises_the_state():
    command = readme_build_command()
    assert command[:2] == ["pythonfmu", "build"] and "--handle-state" in command and "--serialize-state" in command


def test_passes_fmpy_validate(wagon_fmu):
    run = subprocess.run([_tool("fmpy") or "fmpy", "validate", str(wagon_fmu)], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0 and "No problems found" in run.stdout, run.stdout + run.stderr


def test_passes_fmutool_check(wagon_fmu):
    exe = _tool("fmutool")
    if exe is None:
        pytest.skip("fmutool (fmu-manipulation-toolbox) is not installed")
    run = subprocess.run([exe, "-input", str(wagon_fmu), "-check"], capture_output=True, text=True, timeout=300)
    text = run.stdout + run.stderr
    assert run.returncode == 0 and "ERROR" not in text, text
    assert "compliant with FMI-2.0" in text and "No semantic error" in text, text


def test_model_description_has_the_interface(wagon_fmu):
    from fmpy import read_model_description

    md = read_model_description(str(wagon_fmu))
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    v = {sv.name: sv for sv in md.modelVariables}
    version = v["interface_version"]
    assert (version.type, version.causality, version.variability, int(version.start)) == (
        "Integer", "parameter", "fixed", 2)
    for name in ("x0", "speed", "dt", "body_mass", "body_inertia", "wheelbase", "stiffness", "damping",
                 "wheel_mass", "g", "m_w[1]", "m_w[2]"):
        assert (v[name].type, v[name].causality, v[name].variability) == ("Real", "parameter", "fixed"), name
    for base, causality in (("x", "output"), ("v", "output"), ("F", "output"), ("z", "input"), ("zd", "input")):
        names = sorted(n for n in v if n.startswith(base + "["))
        assert names == [f"{base}[1]", f"{base}[2]"], base
        for n in names:
            assert (v[n].type, v[n].causality, v[n].variability) == ("Real", causality, "continuous"), n
    assert not any(n.startswith("zdd") for n in v)


# ------------------------------------------------------------------------------ driven with FMPy
class Wagon:
    """One instance of the wagon FMU through FMPy's FMI 2.0 calls."""

    def __init__(self, fmu: Path, **parameters: float):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(fmu))
        self.vr = {sv.name: sv.valueReference for sv in md.modelVariables}
        self.dir = extract(str(fmu))
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.dir, modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName="wagon")
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.set(**parameters)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.t = 0.0

    def set(self, **values: float) -> None:
        names = list(values)
        self.fmu.setReal([self.vr[n] for n in names], [float(values[n]) for n in names])

    def get(self, *names: str) -> list[float]:
        return self.fmu.getReal([self.vr[n] for n in names])

    def step(self, h: float, z: tuple[float, float], zd: tuple[float, float]) -> list[float]:
        """Rail motion at t + h in, ``F[1], F[2]`` at t + h out."""
        self.fmu.setReal([self.vr[n] for n in ("z[1]", "z[2]", "zd[1]", "zd[2]")], [*z, *zd])
        self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=h)
        self.t += h
        return self.get("F[1]", "F[2]")

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


@pytest.fixture
def wagon(wagon_fmu):
    made = []

    def make(**parameters: float) -> Wagon:
        made.append(Wagon(wagon_fmu, **parameters))
        return made[-1]

    yield make
    for w in made:
        w.close()


def test_axle_layout_and_static_loads_at_t0(wagon):
    x0, speed = 12.5, 30.0
    w = wagon(x0=x0, speed=speed, dt=0.002)
    static = (BODY_MASS / 2 + WHEEL_MASS) * G
    assert w.get("x[1]", "x[2]") == pytest.approx([x0, x0 - WHEELBASE], abs=1e-12)
    assert w.get("v[1]", "v[2]") == [speed, speed]
    assert w.get("F[1]", "F[2]") == pytest.approx([static, static], rel=1e-14)
    assert w.get("m_w[1]", "m_w[2]") == [WHEEL_MASS, WHEEL_MASS]
    w.step(0.002, (0.0, 0.0), (0.0, 0.0))  # at rest on a straight rail nothing moves but the axles
    assert w.get("x[1]", "x[2]") == pytest.approx([x0 + 0.002 * speed, x0 - WHEELBASE + 0.002 * speed], abs=1e-12)
    assert w.get("F[1]", "F[2]") == pytest.approx([static, static], rel=1e-14)


def harmonic_force(m: float, k: float, c: float, z0: float, w: float, t: float) -> float:
    """Steady-state suspension force ``k (z - y) + c (zd - yd) = m ydd`` (N) on a wheelset moving as
    ``z = z0 sin(w t)`` under a mass ``m`` (kg) on a spring ``k`` (N/m) and damper ``c`` (N.s/m)."""
    transfer = complex(k, c * w) / complex(k - m * w * w, c * w)  # Y / Z
    return -m * w * w * (transfer * z0 * complex(math.cos(w * t), math.sin(w * t))).imag


# damping of the harmonic cases: about 30 % of critical, so that the free motion has died out after 3 s
C_TEST = 1.35e5  # N.s/m
H, Z0, OMEGA = 0.002, 0.002, 2 * math.pi * 1.5  # s, m, rad/s
STEPS, COMPARED = 2000, 250  # 4 s, the last 0.5 s compared


def _drive(w: Wagon, signs: tuple[float, float]) -> list[tuple[float, list[float]]]:
    """Run ``STEPS`` steps of ``z_i = signs_i z0 sin(w t)``; (t, F - static) of the last ``COMPARED``."""
    static = (BODY_MASS / 2 + WHEEL_MASS) * G
    out = []
    for n in range(1, STEPS + 1):
        t = n * H
        z, zd = Z0 * math.sin(OMEGA * t), Z0 * OMEGA * math.cos(OMEGA * t)
        F = w.step(H, (signs[0] * z, signs[1] * z), (signs[0] * zd, signs[1] * zd))
        if n > STEPS - COMPARED:
            out.append((t, [f - static for f in F]))
    return out


def test_decoupled_ends_follow_the_base_excited_mass(wagon):
    """body_inertia = body_mass (wheelbase/2)^2: each end is a mass body_mass/2 of its own; moving
    wheel 1 only, F[1] is the closed form (and, to rounding, the Newmark steps of that one mass)
    and F[2] stays static."""
    w = wagon(dt=H, damping=C_TEST, body_inertia=BODY_MASS * (WHEELBASE / 2) ** 2)
    amplitude = BODY_MASS / 2 * OMEGA ** 2 * abs(complex(STIFFNESS, C_TEST * OMEGA)
                                                 / complex(STIFFNESS - BODY_MASS / 2 * OMEGA ** 2, C_TEST * OMEGA)) * Z0
    discrete = dict(sprung_mass_forces(BODY_MASS / 2, STIFFNESS, C_TEST))
    for t, (f1, f2) in _drive(w, (1.0, 0.0)):
        assert abs(f1 - harmonic_force(BODY_MASS / 2, STIFFNESS, C_TEST, Z0, OMEGA, t)) < 1e-3 * amplitude, t
        assert abs(f1 - discrete[t]) < 1e-9 * amplitude, t  # the same discrete steps as one sprung mass
        assert abs(f2) < 1e-9 * amplitude, t


def sprung_mass_forces(m: float, k: float, c: float) -> list[tuple[float, float]]:
    """(t, suspension force) of a single mass ``m`` on ``k``, ``c`` over a wheel moving as
    ``z0 sin(w t)``, stepped by Newmark's average acceleration in predictor-corrector form."""
    u = v = a = 0.0
    out = []
    for n in range(1, STEPS + 1):
        t = n * H
        z, zd = Z0 * math.sin(OMEGA * t), Z0 * OMEGA * math.cos(OMEGA * t)
        u_pred, v_pred = u + H * v + H * H / 4 * a, v + H / 2 * a  # the step with a(t + h) = 0
        a = (k * (z - u_pred) + c * (zd - v_pred)) / (m + c * H / 2 + k * H * H / 4)
        u, v = u_pred + H * H / 4 * a, v_pred + H / 2 * a
        out.append((t, m * a))
    return out


def test_pitch_follows_the_base_excited_inertia(wagon):
    """Wheels in opposition (z[2] = -z[1]) excite the pitch only: each end moves like a mass
    body_inertia / (2 (wheelbase/2)^2) on k, c, and F[2] - static = -(F[1] - static)."""
    w = wagon(dt=H, damping=C_TEST)
    m = BODY_INERTIA / (2 * (WHEELBASE / 2) ** 2)
    amplitude = m * OMEGA ** 2 * abs(complex(STIFFNESS, C_TEST * OMEGA)
                                     / complex(STIFFNESS - m * OMEGA ** 2, C_TEST * OMEGA)) * Z0
    for t, (f1, f2) in _drive(w, (1.0, -1.0)):
        assert abs(f1 - harmonic_force(m, STIFFNESS, C_TEST, Z0, OMEGA, t)) < 1e-3 * amplitude, t
        assert abs(f1 + f2) < 1e-9 * amplitude, t


def test_state_round_trip(wagon):
    """Get the state, step, set it back, step again with the same inputs: the same outputs, bit
    for bit; the same through a serialised copy of the state."""
    w = wagon(dt=H)
    for n in range(1, 51):  # some motion first, so that the state is not the rest state
        w.step(H, (1e-3 * math.sin(0.3 * n), 0.0), (0.0, 1e-2))
    names = ("x[1]", "x[2]", "F[1]", "F[2]")
    state = w.fmu.getFMUstate()
    serialised = w.fmu.serializeFMUstate(state)
    t = w.t
    w.step(H, (2e-3, -1e-3), (0.05, 0.02))
    first = w.get(*names)
    w.step(H, (0.0, 0.0), (0.0, 0.0))  # move on, then go back
    copy = w.fmu.deSerializeFMUstate(serialised)
    for restore in (state, copy):
        w.fmu.setFMUstate(restore)
        w.t = t
        w.step(H, (2e-3, -1e-3), (0.05, 0.02))
        assert w.get(*names) == first
    for saved in (state, copy):
        w.fmu.freeFMUstate(saved)


# ------------------------------------------------------------------------------ the bad corpus
BAD = Path(__file__).parent / "data" / "bad" / "vehicle_fmus"
BAD_CASES = sorted(p.stem for p in BAD.glob("*.py"))


def expected_name(source: Path) -> str:
    """The variable a master's message must name: ``expect: <name>`` at the end of the first line."""
    first = source.read_text().splitlines()[0]
    assert first.startswith('"""') and "; expect: " in first, first
    return first.rsplit("; expect: ", 1)[1].strip()


@pytest.fixture(scope="module")
def bad_fmus(tmp_path_factory) -> dict[str, Path]:
    """Every source of the bad corpus built by the README's command (its -f and -d replaced)."""
    command = readme_build_command()
    options = [a for a in command[2:] if a.startswith("--")]
    out = {}
    for stem in BAD_CASES:
        work = tmp_path_factory.mktemp(stem)
        run = subprocess.run([_tool("pythonfmu"), "build", "-f", str(BAD / f"{stem}.py"), "-d", str(work), *options],
                             capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, run.stdout + run.stderr
        (fmu,) = work.glob("*.fmu")
        out[stem] = fmu
    return out


def _initial_outputs(fmu: Path, x0: float, speed: float) -> dict[str, float]:
    """Every Real output after initialisation with ``x0``, ``speed`` set and the inputs at 0."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    vr = {sv.name: sv.valueReference for sv in md.modelVariables}
    outputs = [sv.name for sv in md.modelVariables if sv.causality == "output"]
    folder = extract(str(fmu))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="bad")
    try:
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.setReal([vr["x0"], vr["speed"]], [x0, speed])
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        values = dict(zip(outputs, slave.getReal([vr[n] for n in outputs])))
        slave.terminate()
    finally:
        slave.freeInstance()
        shutil.rmtree(folder, ignore_errors=True)
    return values


def test_bad_corpus_is_complete():
    assert BAD_CASES == sorted(["version_1", "no_version", "zdd_input", "no_F", "nan_at_init", "axles_ahead",
                                "wrong_speed", "mismatched_arrays"])


@pytest.mark.parametrize("stem", BAD_CASES)
def test_bad_vehicle_has_its_fault_only(stem, bad_fmus, fmu_problems):
    """Each bad source builds into an FMU that FMPy finds valid (the fault is the interface's, for
    the master to find) and shows the fault its first docstring line names."""
    from fmpy import read_model_description

    fmu = bad_fmus[stem]
    assert fmu_problems(fmu) == []
    md = read_model_description(str(fmu))
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    v = {sv.name: sv for sv in md.modelVariables}
    name = expected_name(BAD / f"{stem}.py")
    x0, speed, wheelbase = 3.0, 25.0, 9.0
    out = _initial_outputs(fmu, x0, speed)
    version = v.get("interface_version")
    if stem == "version_1":
        assert name == "interface_version" and int(version.start) == 1
        return
    if stem == "no_version":
        assert name == "interface_version" and version is None
        return
    assert int(version.start) == 2
    if stem == "zdd_input":
        assert name == "zdd[1]" and v["zdd[1]"].causality == v["zdd[2]"].causality == "input"
    elif stem == "no_F":
        assert name == "F[1]" and not any(n.startswith("F[") for n in v) and {"x[1]", "v[1]", "z[1]"} <= set(v)
    elif stem == "nan_at_init":
        assert name == "F[1]" and math.isnan(out["F[1]"]) and math.isfinite(out["F[2]"])
        assert math.isfinite(float(v["F[1]"].start))
    elif stem == "axles_ahead":
        assert name == "x[1]" and out["x[1]"] == x0 + 5.0 and out["x[2]"] == x0 + 5.0 - wheelbase
    elif stem == "wrong_speed":
        assert name == "v[1]" and out["v[1]"] == out["v[2]"] == 2 * speed and out["x[1]"] == x0
    elif stem == "mismatched_arrays":
        assert name == "x[3]" and sorted(n for n in out if n.startswith("x[")) == ["x[1]", "x[2]", "x[3]"]
        assert sorted(n for n in out if n.startswith("F[")) == ["F[1]", "F[2]"]
    else:
        pytest.fail(f"no check for {stem}")
    if stem not in ("no_F", "nan_at_init"):  # the others load the wheels as a valid vehicle does
        assert [out["F[1]"], out["F[2]"]] == pytest.approx([(20.0e3 + 1.3e3) * G] * 2, rel=1e-14)
