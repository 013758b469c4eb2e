"""Make the linux64 binary of an FMU load in native (non-Python) FMI hosts.

PythonFMU's linux64 export library leaves the CPython symbols unresolved: it relies on a Python
process to provide them. A C host (an FMI checker, a simulator's FMU import) that dlopens the
FMU's ``binaries/linux64/<modelIdentifier>.so`` fails with ``undefined symbol: _Py_NoneStruct``.
Linking libpython in (``DT_NEEDED``) is not enough: the host opens the FMU with
``RTLD_LOCAL``, so libpython's symbols stay invisible to the extension modules (numpy, scipy)
the embedded interpreter imports later.

:func:`make_native_loadable`, run on every FMU when it is built, therefore

* compiles a small shim library (:data:`SHIM_SOURCE`, ``cc -shared -fPIC``) and ships it in
  ``binaries/linux64/`` (:data:`SHIM_NAME`);
* adds libpython and the shim to the ``DT_NEEDED`` of the library that embeds Python (PythonFMU's,
  ``<modelIdentifier>.so`` or, behind a front library, the library the front forwards to) and
  sets its run path to ``$ORIGIN`` and the folder of the building Python's libpython (patchelf);
* the shim's constructor, which runs before the host calls any FMI function, re-opens libpython
  with ``RTLD_GLOBAL`` (so extension modules resolve against it) and, when no interpreter is
  running yet, sets the program name of the embedded interpreter to the building Python's
  executable (``Py_SetProgramName``): PythonFMU calls a bare ``Py_Initialize``, whose path
  calculation starts from the program name, so without it the interpreter finds whatever
  ``python3`` is first on the host's ``PATH`` (another installation's stdlib and site-packages)
  or none at all. With the building executable it finds that installation's stdlib,
  site-packages and ``.pth`` files, and a virtual environment's ``pyvenv.cfg``.

In a Python host nothing changes: libpython is already loaded (same soname), the interpreter is
running, and the shim does nothing.

Where this is impossible (not Linux, a Python without a shared libpython, no C compiler, no
patchelf) the FMU is left as PythonFMU wrote it, one warning per reason is logged, and native
hosts need libpython preloaded (:func:`preload_recipe`).
"""
from __future__ import annotations

import functools
import logging
import os
import shlex
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

log = logging.getLogger(__name__)

#: File name of the shim in the FMU's ``binaries/linux64/`` folder.
SHIM_NAME = "libtrainbridge_pyhost.so"
#: Changes whenever the shim or the way it is linked changes (for build keys).
NATIVE_LOADER_VERSION = 2
# In the dynamic string table of a library that embeds Python (names are NUL-separated).
_PY_SYMBOL = b"\0Py_Initialize\0"

#: C source of the shim; the TB_* macros are defined on the compiler's command line.
SHIM_SOURCE = r"""
/* Loader shim of a trainbridge FMU: makes the model library usable in a host without Python. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>
#include <wchar.h>

typedef int (*tb_is_initialized_t)(void);
typedef wchar_t *(*tb_decode_t)(const char *, size_t *);
typedef void (*tb_set_t)(const wchar_t *);

static void tb_name_interpreter(void *py)
{
    tb_decode_t decode = (tb_decode_t)dlsym(py, "Py_DecodeLocale");
    tb_set_t set_name = (tb_set_t)dlsym(py, "Py_SetProgramName");
    if (access(TB_PROGRAM, X_OK) != 0) {
        if (getenv("PYTHONHOME") == NULL) /* a PYTHONHOME set by the user is their choice: say nothing */
            fprintf(stderr, "trainbridge FMU: the Python it was built with (%s) is missing; "
                            "set PYTHONHOME to a Python " TB_PY_VERSION " installation with numpy and scipy\n",
                    TB_PROGRAM);
        return;
    }
    if (decode && set_name) {
        set_name(decode(TB_PROGRAM, NULL)); /* kept for the process' lifetime, as Python requires */
    } else {
        setenv("PYTHONHOME", TB_HOME, 0); /* a libpython without the legacy setter */
    }
}

static void __attribute__((constructor)) tb_pyhost_init(void)
{
    /* Already loaded as a dependency of the model library: only promote it to global scope. */
    void *py = dlopen(TB_LIBPYTHON_SONAME, RTLD_NOW | RTLD_GLOBAL | RTLD_NOLOAD);
    if (!py) py = dlopen(TB_LIBPYTHON, RTLD_NOW | RTLD_GLOBAL);
    if (!py) {
        fprintf(stderr, "trainbridge FMU: cannot load %s: %s\n", TB_LIBPYTHON, dlerror());
        return;
    }
    tb_is_initialized_t running = (tb_is_initialized_t)dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (running && running()) return; /* a Python host: its interpreter, its paths */
    tb_name_interpreter(py);
}
"""


@dataclass(frozen=True)
class Toolchain:
    """What the native post-processing needs, found on the building machine.

    Attributes
    ----------
    cc : tuple of str
        C compiler command (``$CC`` or ``cc``/``gcc``/``clang``).
    patchelf : str
        Path of the patchelf executable.
    libpython : Path
        The shared libpython of the building Python.
    soname : str
        Its soname (``libpython3.X.so.1.0``).
    program : str
        The building Python's executable (the embedded interpreter's program name).
    home : str
        ``sys.base_prefix`` (PYTHONHOME fallback).
    """

    cc: tuple[str, ...]
    patchelf: str
    libpython: Path
    soname: str
    program: str
    home: str


def _libpython() -> tuple[Path | None, str]:
    """(path of the shared libpython or None, soname); a static build gives None."""
    soname = sysconfig.get_config_var("INSTSONAME") or ""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED") or not soname.startswith("libpython") or ".so" not in soname:
        return None, soname
    path = Path(libdir) / soname
    return (path if path.is_file() else None), soname


def _compiler() -> tuple[str, ...] | None:
    if os.environ.get("CC"):
        cmd = tuple(shlex.split(os.environ["CC"]))
        return cmd if cmd and shutil.which(cmd[0]) else None
    for name in ("cc", "gcc", "clang"):
        found = shutil.which(name)
        if found:
            return (found,)
    return None


def _patchelf() -> str | None:
    # The PyPI wheel installs it into this Python's scripts folder, which need not be on PATH.
    local = Path(sysconfig.get_path("scripts")) / "patchelf"
    return str(local) if local.is_file() else shutil.which("patchelf")


@functools.lru_cache(maxsize=None)
def toolchain() -> Toolchain | str:
    """The :class:`Toolchain` of this machine, or why the shim cannot be built here (a str)."""
    if not sys.platform.startswith("linux"):
        return f"the FMU is built on {sys.platform}, the native loader is for Linux"
    libpython, soname = _libpython()
    if libpython is None:
        return f"this Python ({sys.executable}) has no shared libpython (built without --enable-shared)"
    cc = _compiler()
    if cc is None:
        return "no C compiler (cc, gcc, clang or $CC) to build the loader shim"
    patchelf = _patchelf()
    if patchelf is None:
        return "no patchelf (pip install patchelf)"
    program = sys.executable if sys.executable and Path(sys.executable).is_file() else ""
    if not program:
        return "the building Python's executable is unknown (sys.executable is empty)"
    return Toolchain(cc, patchelf, libpython, soname, program, sys.base_prefix)


def preload_recipe() -> str:
    """How to run a native host on an FMU without the shim (the LD_PRELOAD of libpython)."""
    libdir = sysconfig.get_config_var("LIBDIR") or "<libdir>"
    soname = sysconfig.get_config_var("INSTSONAME") or "libpython3.X.so.1.0"
    recipe = f"LD_PRELOAD={Path(libdir) / soname} PYTHONHOME={sys.base_prefix}"
    if sys.prefix != sys.base_prefix:  # a virtual environment: its site-packages are not the home's
        recipe += f" PYTHONPATH={sysconfig.get_path('purelib')}"
    return recipe + " <host> ..."


def _c_string(text: str) -> str:
    """``text`` as a C string literal for a -D option (no shell in between)."""
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


@functools.lru_cache(maxsize=None)
def compile_shim(tc: Toolchain) -> bytes:
    """Compile :data:`SHIM_SOURCE` for ``tc``; the shared library's bytes.

    Raises
    ------
    RuntimeError
        If the compiler fails (its output in the message).
    """
    defines = {"TB_LIBPYTHON": str(tc.libpython), "TB_LIBPYTHON_SONAME": tc.soname, "TB_PROGRAM": tc.program,
               "TB_HOME": tc.home, "TB_PY_VERSION": sysconfig.get_python_version()}
    with tempfile.TemporaryDirectory(prefix="tb_shim_") as tmp:
        src, lib = Path(tmp) / "shim.c", Path(tmp) / SHIM_NAME
        src.write_text(SHIM_SOURCE, encoding="utf-8")
        cmd = [*tc.cc, "-shared", "-fPIC", "-O2", "-o", str(lib), str(src), "-ldl",
               f"-Wl,-soname,{SHIM_NAME}", *(f"-D{k}={_c_string(v)}" for k, v in defines.items())]
        run = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if run.returncode != 0 or not lib.is_file():
            raise RuntimeError(f"compiling the loader shim failed ({shlex.join(cmd)}): {run.stderr.strip()}")
        return lib.read_bytes()


def patch_library(tc: Toolchain, library: Path) -> None:
    """Add libpython and the shim to ``library``'s DT_NEEDED; run path ``$ORIGIN`` + libpython's folder."""
    rpath = f"$ORIGIN:{tc.libpython.parent}"
    cmd = [tc.patchelf, "--add-needed", tc.soname, "--add-needed", SHIM_NAME, "--set-rpath", rpath, str(library)]
    run = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if run.returncode != 0:
        raise RuntimeError(f"patchelf failed on {library.name}: {run.stderr.strip()}")


def _python_library(zf: zipfile.ZipFile) -> str | None:
    """The archive name of the linux64 library that holds PythonFMU's code (None unless one).

    That is the library importing ``Py_Initialize``: ``<modelIdentifier>.so`` as PythonFMU writes
    it, or the library behind a front library that took that name.
    """
    libs = [n for n in zf.namelist() if n.startswith("binaries/linux64/") and n.endswith(".so")
            and not n.endswith("/" + SHIM_NAME)]
    python = [n for n in libs if _PY_SYMBOL in zf.read(n)]
    return python[0] if len(python) == 1 else None


def _rewrite(fmu: Path, member: str, library: bytes, shim: bytes) -> None:
    """Write ``fmu`` anew with ``member`` replaced by ``library`` and the shim beside it."""
    tmp = fmu.with_name(fmu.name + ".native")
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(tmp, "w") as dst:
        for info in src.infolist():
            if info.filename == member:
                dst.writestr(info, library)
                # Same date and attributes as the model library: the archive stays reproducible.
                extra = zipfile.ZipInfo(member.rsplit("/", 1)[0] + "/" + SHIM_NAME, info.date_time)
                extra.compress_type, extra.external_attr = info.compress_type, info.external_attr
                extra.create_system = info.create_system
                dst.writestr(extra, shim)
            elif not info.filename.endswith("/" + SHIM_NAME):
                dst.writestr(info, src.read(info))
    os.replace(tmp, fmu)


_warned: set[str] = set()


def _warn_once(reason: str, fmu: Path) -> None:
    if reason not in _warned:
        _warned.add(reason)
        log.warning("FMUs are built without the native-host loader (%s): they work in Python hosts; a native "
                    "FMI host needs libpython preloaded: %s", reason, preload_recipe())
    log.debug("%s: no native-host loader (%s)", fmu.name, reason)


def make_native_loadable(fmu: Path) -> bool:
    """Post-process the ``.fmu`` at ``fmu`` in place so native hosts can load its linux64 binary.

    Parameters
    ----------
    fmu : Path
        An FMU written by PythonFMU's builder.

    Returns
    -------
    bool
        True if the shim was added; False (with one warning per reason and process) where it
        cannot be built here, the FMU then being left unchanged.
    """
    tc = toolchain()
    if isinstance(tc, str):
        _warn_once(tc, fmu)
        return False
    with zipfile.ZipFile(fmu) as zf:
        member = _python_library(zf)
        if member is None:
            _warn_once("the FMU has no single binaries/linux64/*.so that embeds Python", fmu)
            return False
        library = zf.read(member)
    if SHIM_NAME.encode() in library:
        return True  # post-processed already
    try:
        shim = compile_shim(tc)
        with tempfile.TemporaryDirectory(prefix="tb_native_") as tmp:
            path = Path(tmp) / Path(member).name
            path.write_bytes(library)
            patch_library(tc, path)
            library = path.read_bytes()
    except (OSError, RuntimeError) as exc:
        _warn_once(str(exc), fmu)
        return False
    _rewrite(fmu, member, library, shim)
    log.debug("%s: native-host loader added (%s, %s)", fmu.name, SHIM_NAME, tc.soname)
    return True
