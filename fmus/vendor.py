"""Stage the code of one FMU under hashed module names and run PythonFMU's builder (cached).

Every FMU is self-contained: its resources hold the slave script, the slave-side helper modules
(:data:`HELPERS`: loader, variable store, slave bases and :mod:`trainbridge.fmus.resources`),
the interface module and a copy of ``trainbridge.models``, all under names that carry a hash of
their content and of the FMU type (``tb_vehicle_car_10dof_<h>``, ``_tb_slavebase_<h>``,
``_tb_resources_<h>``, ``_tb_interface_<h>``, ``_tb_models_<h>``), so FMUs of different types or
versions never share entries of ``sys.modules`` when they run in one process. The slave sources
import the helpers by their plain names (``from tb_slavebase import ...``); staging rewrites
those names to the hashed ones. The interface and the models are loaded by the slaves under the
names the manifest (:data:`resources.MANIFEST`) gives.

Builds are cached: an FMU whose stored build key (a hash of the code, the configuration and the
embedded data) matches is not rebuilt.

After PythonFMU's builder, the FMU's linux64 library is put behind the front library of
:mod:`trainbridge.fmus.status_shim`, so that invalid variable accesses return ``fmi2Error``.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import re
import shutil
import sys
import tempfile
import zipfile
from collections.abc import Mapping
from importlib import metadata
from pathlib import Path
from typing import Any

from trainbridge import models as _models_pkg

from . import interface as I
from . import native, status_shim
from . import resources as R


def _is_pythonfmu(name: str) -> bool:
    return name == "pythonfmu" or name.startswith("pythonfmu.")


def _has_binaries(builder) -> bool:
    """Whether a ``pythonfmu.builder`` module has PythonFMU's libraries beside it."""
    src = Path(builder.__file__).parent / "resources" / "binaries"
    return src.is_dir() and any(p.suffix in (".so", ".dll", ".dylib") for p in src.rglob("*"))


# The installed PythonFMU, imported as early as possible: an FMU's runtime puts its own embedded
# copy (sources only, no binaries) under the name ``pythonfmu`` into sys.modules, and a builder
# taken from that copy writes FMUs without their library (see _installed_pythonfmu).
import pythonfmu.builder as _pythonfmu_builder  # noqa: E402

_INSTALLED: dict[str, Any] = ({m: mod for m, mod in sys.modules.items() if _is_pythonfmu(m)}
                              if _has_binaries(_pythonfmu_builder) else {})

log = logging.getLogger(__name__)

SLAVES = Path(__file__).parent / "slaves"
#: Helper modules copied into every FMU: the plain name the slave sources import -> source file.
HELPERS = {
    "tb_loader": SLAVES / "tb_loader.py",
    "tb_store": SLAVES / "tb_store.py",
    "tb_slavebase": SLAVES / "tb_slavebase.py",
    "tb_vehiclebase": SLAVES / "tb_vehiclebase.py",
    "tb_resources": Path(R.__file__),
}
_HELPER_NAMES = re.compile(r"\b(" + "|".join(HELPERS) + r")\b")
_MODELS_DIR = Path(_models_pkg.__file__).parent
_INTERFACE_FILE = Path(I.__file__)


def _version() -> str:
    try:
        return metadata.version("trainbridge")
    except metadata.PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "0"


def _code_files(module: str) -> list[tuple[str, Path]]:
    """(label, path) of every source file that goes into the FMU of slave ``module``."""
    files = [(f"slave/{module}.py", SLAVES / f"{module}.py")]
    files += [(f"helper/{name}.py", path) for name, path in HELPERS.items()]
    files.append(("interface.py", _INTERFACE_FILE))
    for p in sorted(_MODELS_DIR.rglob("*")):
        if p.is_file() and "__pycache__" not in p.parts and p.suffix in (".py", ".toml", ".json", ".txt"):
            files.append((f"models/{p.relative_to(_MODELS_DIR).as_posix()}", p))
    missing = [str(p) for _, p in files if not p.is_file()]
    if missing:
        raise FileNotFoundError(f"FMU sources missing: {missing}")
    return files


def code_hash(module: str) -> str:
    """Hash (12 hex digits) of the code of slave ``module`` and everything vendored with it.

    Kept per process while no file changes (its name, size and modification time): every run
    of a study asks for it, and reading the sources took a tenth of the run's set-up.
    """
    files = _code_files(module)
    stamp = tuple((label, st.st_size, st.st_mtime_ns) for label, p in files for st in (p.stat(),))
    hit = _CODE_HASHES.get(module)
    if hit is not None and hit[0] == stamp:
        return hit[1]
    h = hashlib.sha256(module.encode())
    for label, path in files:
        h.update(label.encode())
        h.update(path.read_bytes())
    digest = h.hexdigest()[:12]
    _CODE_HASHES[module] = (stamp, digest)
    return digest


#: ``code_hash`` by slave module: (the files' stamp, the hash).
_CODE_HASHES: dict[str, tuple[tuple, str]] = {}


def vendored_names(module: str, h: str) -> dict[str, Any]:
    """Module names inside the FMU of slave ``module`` with code hash ``h`` (the manifest's)."""
    return {"module": f"{module}_{h}", "interface": f"_tb_interface_{h}", "models": f"_tb_models_{h}",
            "helpers": {name: f"_{name}_{h}" for name in HELPERS}}


def stored_key(fmu: Path) -> str | None:
    """The build key stored in an FMU's manifest (None if unreadable)."""
    try:
        with zipfile.ZipFile(fmu) as zf:
            return json.loads(zf.read(f"resources/{R.MANIFEST}")).get("build_key")
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None


def _rename_helpers(source: str, helpers: Mapping[str, str]) -> str:
    return _HELPER_NAMES.sub(lambda m: helpers[m.group(1)], source)


def _stage(stage: Path, module: str, names: Mapping[str, Any], manifest: Mapping[str, Any],
           data: Mapping[str, bytes]) -> Path:
    """Write the sources, the manifest and the data of one FMU into ``stage``; the script's path."""
    source = (SLAVES / f"{module}.py").read_text(encoding="utf-8")
    if not _HELPER_NAMES.search(source):
        raise RuntimeError(f"slave {module}.py imports none of the slave helpers {sorted(HELPERS)}")
    script = stage / f"{names['module']}.py"
    script.write_text(_rename_helpers(source, names["helpers"]), encoding="utf-8")
    for name, path in HELPERS.items():
        text = _rename_helpers(path.read_text(encoding="utf-8"), names["helpers"])
        (stage / f"{names['helpers'][name]}.py").write_text(text, encoding="utf-8")
    shutil.copy2(_INTERFACE_FILE, stage / f"{names['interface']}.py")
    shutil.copytree(_MODELS_DIR, stage / names["models"], ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    (stage / R.MANIFEST).write_text(json.dumps(manifest, indent=1), encoding="utf-8")
    for name, blob in data.items():
        (stage / name).write_bytes(blob)
    return script


@contextlib.contextmanager
def _installed_pythonfmu():
    """PythonFMU's ``FmuBuilder`` of the installed package, with that package in ``sys.modules``
    for the build, never an FMU's embedded copy.

    The copy an FMU's runtime puts into ``sys.modules`` has no ``resources/binaries``, and a
    builder taken from it writes FMUs without their library. That copy is what ``import
    pythonfmu`` finds if this module was first imported after an FMU ran in the process, and it
    stays on disk while the unpacked FMU is cached. The builder and the slave script it imports
    must see one package (it looks for subclasses of its own ``Fmi2Slave``), so the installed
    modules stand in for the copy during the build; the copy is put back afterwards, for the
    FMUs that run on it.
    """
    saved = {name: sys.modules.pop(name) for name in [m for m in sys.modules if _is_pythonfmu(m)]}
    try:
        sys.modules.update(_installed_modules())
        yield sys.modules["pythonfmu.builder"].FmuBuilder
    finally:
        for name in [m for m in sys.modules if _is_pythonfmu(m)]:
            del sys.modules[name]
        sys.modules.update(saved)


def _installed_modules() -> dict[str, Any]:
    """The installed ``pythonfmu`` package's modules, kept apart from ``sys.modules``.

    Normally those of the import at the top of this module; if that import already found an
    FMU's copy, the package is imported from its installed location (``sys.modules`` holds no
    ``pythonfmu`` entry while this runs: see the caller).
    """
    if not _INSTALLED:
        root = str(Path(metadata.distribution("pythonfmu").locate_file("")))
        sys.path.insert(0, root)
        try:
            import pythonfmu.builder as builder
        finally:
            sys.path.remove(root)
        if not _has_binaries(builder):
            raise RuntimeError(f"the installed PythonFMU at {root} has no resources/binaries: reinstall pythonfmu")
        _INSTALLED.update({m: mod for m, mod in sys.modules.items() if _is_pythonfmu(m)})
    return dict(_INSTALLED)


def _has_library(fmu: Path) -> bool:
    """Whether an FMU file holds a linux64 shared library (a build without one is broken)."""
    try:
        with zipfile.ZipFile(fmu) as zf:
            return any(n.startswith("binaries/linux64/") and n.endswith(".so") for n in zf.namelist())
    except (OSError, zipfile.BadZipFile):
        return False


def build_fmu(module: str, class_name: str, out: Path, stem: str, config: dict[str, Any],
              data: Mapping[str, bytes], force: bool, keyed: bool = False) -> Path:
    """Stage the sources and data of one FMU and run PythonFMU's builder (cached by build key).

    Parameters
    ----------
    module, class_name : str
        Slave script (in ``slaves/``) and its slave class (the model identifier).
    out : Path
        Output folder.
    stem : str
        File stem: the FMU is ``out / f"{stem}.fmu"``, or ``out / f"{stem}_{key}.fmu"`` if
        ``keyed`` (FMUs that embed scenario data: different data never share, or overwrite, one
        file).
    config : dict
        Build configuration, written into the manifest (JSON).
    data : mapping
        Resource files by name (bytes).
    force : bool
        Rebuild even if an up-to-date FMU exists.
    """
    h = code_hash(module)
    names = vendored_names(module, h)
    front = {"function": status_shim.FLAG_FUNCTION, "fast": status_shim.FAST_FUNCTION,
             "fast_flags": [status_shim.FAST_READ, status_shim.FAST_WRITE], "platforms": list(status_shim.PLATFORMS),
             "source": status_shim.source_hash(), "packaging": status_shim.PACKAGING}
    manifest = {"code_hash": h, "version": _version(), "class": class_name, "front": front,
                "native_loader": native.NATIVE_LOADER_VERSION, **names, **config}
    key = hashlib.sha256(json.dumps(manifest, sort_keys=True).encode())
    for name in sorted(data):
        key.update(name.encode())
        key.update(data[name])
    manifest["build_key"] = key.hexdigest()
    target = Path(out) / (f"{stem}_{manifest['build_key'][:10]}.fmu" if keyed else f"{stem}.fmu")
    if not force and target.is_file() and stored_key(target) == manifest["build_key"] and _has_library(target):
        log.info("%s is up to date", target)
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    saved_path = list(sys.path)
    # FMUs of this code that run in the process hold modules of the same hashed names, bound to
    # the PythonFMU they run on: hidden during the build, so the builder imports the staged ones
    hidden = {m: sys.modules.pop(m) for m in [m for m in sys.modules if h in m]}
    with tempfile.TemporaryDirectory(prefix="tb_fmu_", dir=target.parent) as tmp:
        stage = Path(tmp) / "stage"
        stage.mkdir()
        script = _stage(stage, module, names, manifest, data)
        project = [p for p in stage.iterdir() if p != script]
        built = Path(tmp) / target.name
        try:
            with _installed_pythonfmu() as FmuBuilder:
                FmuBuilder.build_FMU(script, dest=built, project_files=project,
                                     canGetAndSetFMUstate=True, canSerializeFMUstate=True)
        finally:
            sys.path[:] = saved_path
            for mod in [m for m in sys.modules if h in m]:
                del sys.modules[mod]  # imported by the builder from the staging folder
            sys.modules.update(hidden)
        if not _has_library(built):  # never cache a broken build
            raise RuntimeError(f"PythonFMU built {target.name} without its linux64 library")
        status_shim.install(built)
        # Native (non-Python) FMI hosts: ship the libpython loader shim (fmus/native.py); after
        # the front library, whose install expects PythonFMU's library alone in binaries/linux64.
        native.make_native_loadable(built)
        os.replace(built, target)
    log.info("built %s (%s, code %s)", target, class_name, h)
    return target
