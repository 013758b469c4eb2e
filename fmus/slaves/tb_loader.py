"""Import the code vendored in an FMU's resources under its hashed module names.

Copied into every FMU (as ``_tb_loader_<hash>``). The slave script and its helper modules are
imported by the FMI wrapper from the resources folder; the interface (one file) and the copy of
``trainbridge.models`` (a package) are imported from there by these two functions, under the
names the FMU's manifest gives, so that FMUs of different types or versions never share an entry
of ``sys.modules``.
"""
from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path


def _load(name: str, location: Path, package: Path | None = None):
    """Import ``location`` as ``name`` (a package from folder ``package``, all its
    modules, subpackages included, at once); on failure nothing of ``name`` stays in ``sys.modules``."""
    if name in sys.modules:
        return sys.modules[name]
    extra = {"submodule_search_locations": [str(package)]} if package is not None else {}
    spec = importlib.util.spec_from_file_location(name, location, **extra)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot import {name!r} from {location}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
        for f in sorted(package.rglob("*.py")) if package is not None else ():
            parts = f.relative_to(package).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            if parts and "__pycache__" not in parts:
                importlib.import_module(".".join((name,) + parts))
    except BaseException:
        for key in [k for k in sys.modules if k == name or k.startswith(name + ".")]:
            sys.modules.pop(key, None)
        raise
    return module


def load_module(name: str, path: Path):
    """Import the single-file module at ``path`` as ``name`` (reused if already imported)."""
    return _load(name, path)


def load_package(name: str, folder: Path):
    """Import the package in ``folder`` as ``name`` with all its top-level modules.

    Every module is imported at once, so nothing is read from ``folder`` later (the folder of an
    FMU that was freed may be gone while another instance still uses the code).
    """
    return _load(name, folder / "__init__.py", folder)
