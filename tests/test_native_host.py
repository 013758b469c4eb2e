"""FMUs load in a native FMI host: a C program without Python (tests/native_host/host.c).

The host dlopens the FMU's linux64 library with RTLD_LOCAL, as FMI checkers and simulators'
FMU imports do, and runs it in a clean environment (no LD_PRELOAD, no PYTHONPATH/PYTHONHOME,
a PATH whose first ``python3`` may be another installation). It works only with the loader shim
of :mod:`trainbridge.fmus.native`, which the build adds.
"""
from __future__ import annotations

import logging
import os
import shutil
import subprocess
import sys
import sysconfig
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

from trainbridge.fmus import native

HOST_SOURCE = Path(__file__).parent / "native_host" / "host.c"
STEPS, DT = 4, 0.005


def _compiler() -> str | None:
    return next((found for found in map(shutil.which, ("cc", "gcc", "clang")) if found), None)


needs_native = pytest.mark.skipif(
    not sys.platform.startswith("linux") or _compiler() is None or not sysconfig.get_config_var("Py_ENABLE_SHARED"),
    reason="the native-host loader needs Linux, a C compiler (cc/gcc/clang) and a shared libpython")


@pytest.fixture(scope="module")
def unpacked(tmp_path_factory):
    """The sprung-mass vehicle FMU, built here and unpacked: (folder, modelDescription root)."""
    from trainbridge.fmus.build import build_vehicle_fmu

    tmp = tmp_path_factory.mktemp("native")
    fmu = build_vehicle_fmu("sprung_mass", tmp / "fmus", force=True)
    folder = tmp / "unpacked"
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(folder)
    return fmu, folder, ET.parse(folder / "modelDescription.xml").getroot()


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    """The C host, compiled with the system compiler."""
    exe = tmp_path_factory.mktemp("host") / "host"
    run = subprocess.run([_compiler(), "-O1", "-Wall", "-o", str(exe), str(HOST_SOURCE), "-ldl"],
                         capture_output=True, text=True, check=False)
    assert run.returncode == 0, run.stderr
    return exe


def _variables(root) -> dict[str, tuple[int, str | None]]:
    """Name -> (value reference, start) of the FMU's scalar variables."""
    out = {}
    for sv in root.iter("ScalarVariable"):
        real = sv.find("Real")
        out[sv.get("name")] = (int(sv.get("valueReference")), None if real is None else real.get("start"))
    return out


def _clean_env() -> dict[str, str]:
    # Nothing of this Python's environment: the host must find libpython and its paths itself.
    return {"PATH": "/usr/bin:/bin", "LANG": "C.UTF-8"}


@needs_native
def test_fmu_ships_the_loader_and_links_libpython(unpacked):
    fmu, folder, root = unpacked
    tc = native.toolchain()
    assert isinstance(tc, native.Toolchain), tc  # a compiler is here: only a broken setup (patchelf) is left
    linux64 = folder / "binaries" / "linux64"
    assert (linux64 / native.SHIM_NAME).is_file()
    python_libs = [p for p in linux64.glob("*.so") if b"\0Py_Initialize\0" in p.read_bytes()]
    assert len(python_libs) == 1
    needed = subprocess.run([tc.patchelf, "--print-needed", str(python_libs[0])], capture_output=True, text=True,
                            check=True).stdout.split()
    assert tc.soname in needed and native.SHIM_NAME in needed
    rpath = subprocess.run([tc.patchelf, "--print-rpath", str(python_libs[0])], capture_output=True, text=True,
                           check=True).stdout.strip()
    assert rpath.split(":") == ["$ORIGIN", str(tc.libpython.parent)]
    # Post-processing twice changes nothing (no second DT_NEEDED, no second shim).
    before = fmu.read_bytes()
    assert native.make_native_loadable(fmu)
    assert fmu.read_bytes() == before


@needs_native
def test_c_host_steps_the_fmu_without_python_in_the_environment(unpacked, host):
    fmu, folder, root = unpacked
    variables = _variables(root)
    model = root.find("CoSimulation").get("modelIdentifier")
    library = folder / "binaries" / "linux64" / f"{model}.so"
    outputs = ["x[1]", "v[1]", "F[1]"]
    cmd = [str(host), str(library), (folder / "resources").as_uri(), root.get("guid"), str(STEPS), str(DT),
           *(str(variables[name][0]) for name in outputs)]
    run = subprocess.run(cmd, capture_output=True, text=True, env=_clean_env(), timeout=120, check=False)
    assert run.returncode == 0, f"host failed ({run.returncode}):\n{run.stdout}\n{run.stderr}"
    lines = run.stdout.strip().splitlines()
    assert lines[-1] == "ok" and len(lines) == STEPS + 1, run.stdout
    mass, g, speed = (float(variables[name][1]) for name in ("mass", "g", "speed"))
    for k, line in enumerate(lines[:-1], start=1):
        t, x, v, force = map(float, line.split())
        assert t == pytest.approx(k * DT)
        assert x == pytest.approx(speed * k * DT, rel=1e-12)
        assert v == pytest.approx(speed, rel=1e-12)
        # Smooth rail at rest: the car's force on the wheelset is its static weight.
        assert force == pytest.approx(mass * g, rel=1e-9)


@needs_native
def test_python_host_runs_the_post_processed_fmu_as_before(unpacked):
    fmu, _, _ = unpacked
    # In a fresh interpreter: fmpy in-process, the FMU's Python in this Python's process.
    code = ("import sys; from fmpy import simulate_fmu; from fmpy.validation import validate_fmu; "
            "assert validate_fmu(sys.argv[1]) == []; "
            "r = simulate_fmu(sys.argv[1], stop_time=0.02, step_size=0.005, output_interval=0.005); "
            "print(repr(float(r['F[1]'][-1])))")
    run = subprocess.run([sys.executable, "-c", code, str(fmu)], capture_output=True, text=True, timeout=300,
                         check=False, env={k: v for k, v in os.environ.items() if k != "LD_PRELOAD"})
    assert run.returncode == 0, run.stderr
    assert float(run.stdout.strip().splitlines()[-1]) == pytest.approx(5750.0 * 9.81, rel=1e-12)


def test_without_a_toolchain_the_fmu_is_left_alone_with_one_warning(tmp_path, monkeypatch, caplog):
    fmu = tmp_path / "M.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.writestr("modelDescription.xml", "<fmiModelDescription/>")
        zf.writestr("binaries/linux64/M.so", b"\0Py_Initialize\0")
    before = fmu.read_bytes()
    monkeypatch.setattr(native, "toolchain", lambda: "no C compiler (test)")
    monkeypatch.setattr(native, "_warned", set())
    with caplog.at_level(logging.WARNING, logger="trainbridge.fmus.native"):
        assert native.make_native_loadable(fmu) is False
        assert native.make_native_loadable(fmu) is False
    assert fmu.read_bytes() == before
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1
    assert "no C compiler (test)" in warnings[0].getMessage() and "LD_PRELOAD=" in warnings[0].getMessage()


def test_preload_recipe_names_libpython_and_the_home():
    recipe = native.preload_recipe()
    assert recipe.startswith("LD_PRELOAD=") and f"PYTHONHOME={sys.base_prefix}" in recipe
    assert "libpython" in recipe.split()[0]
