"""The fmpy adapter of the master's slave protocol: one FMI 2.0 co-simulation instance.

:class:`FmpyLoader` makes the slaves of one run. It unpacks each distinct FMU once (the process's
:data:`~trainbridge.orchestrator.archive.UNPACKED` cache, the run's FMUs within one size limit),
reads its model description once and checks it (:mod:`.fmu_checks`) against each instance's
role, all before any shared library is loaded: an :class:`FmpySlave` loads its FMU's library,
the checked file, only in :meth:`FmpySlave.start`, which the master calls once every slave exists.

Value references are resolved once by name; real values travel through preallocated buffers
whose ctypes pointers are made once. A slave that has not changed since its state was saved or
restored (no ``setReal``, no ``doStep``) is not restored again.
"""
from __future__ import annotations

import ctypes
import logging
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import isolation
from .archive import UNPACKED, UnpackLease
from .errors import FMUError, RunFailed
from .fmu_checks import (
    Problem,
    Requirements,
    description_size_problems,
    identifier_problems,
    library_path,
    raise_first,
    variable_problems,
    vehicle_interface_problems,
)

log = logging.getLogger(__name__)


def raw_function(fmu: Any, name: str) -> Callable | None:
    """The C function ``name`` (e.g. ``"fmi2SetReal"``) of an fmpy instance, or None.

    fmpy's Python wrappers convert every value list on each call, which costs more than the
    model's own work on the master's hot path. fmpy keeps the loaded C functions in the private
    mapping ``_functions``; this is the one place that reads it. Without it (another fmpy
    version) the adapter falls back to the public wrappers.
    """
    return getattr(fmu, "_functions", {}).get(name)


@dataclass(frozen=True)
class CheckedFMU:
    """An unpacked FMU whose model description passed the checks common to every role.

    Attributes
    ----------
    path : Path
        The FMU file.
    folder : Path
        Where it is unpacked (shared by its instances).
    md : fmpy ModelDescription
    library : Path
        Its shared library, checked to be a regular file inside ``folder``.
    """

    path: Path
    folder: Path
    md: Any
    library: Path


#: The model descriptions checked in this process, by unpacked folder: the unpack cache keys a
#: folder by the FMU's path and content, so a folder's description never changes. A study's runs
#: read each FMU's description once (fmpy's parser takes about 0.2 s for the bridge FMU).
_CHECKED: dict[Path, CheckedFMU] = {}
MAX_CHECKED = 64


def checked_fmu(fmu: Path, folder: Path, instance: str = "") -> CheckedFMU:
    """:func:`check_unpacked`, once per unpacked folder and process."""
    checked = _CHECKED.get(folder)
    if checked is None or checked.path != Path(fmu) or not folder.is_dir():
        checked = check_unpacked(fmu, folder, instance)
        while len(_CHECKED) >= MAX_CHECKED:
            _CHECKED.pop(next(iter(_CHECKED)))
        _CHECKED[folder] = checked
    return checked


def check_unpacked(fmu: Path, folder: Path, instance: str = "") -> CheckedFMU:
    """Read and check the model description of ``fmu``, unpacked in ``folder``; nothing is loaded.

    Raises
    ------
    ~trainbridge.orchestrator.fmu_checks.FMUCheckError
        The model description is too large, not an FMI 2.0 co-simulation one, or names a library
        that is not a regular file in ``folder/binaries/<platform>/``.
    FMUError
        The model description cannot be read.
    """
    from fmpy import platform, read_model_description, sharedLibraryExtension

    raise_first(description_size_problems(folder), fmu, instance)
    try:
        md = read_model_description(str(folder))
    except Exception as exc:  # fmpy raises bare Exceptions and ValidationErrors for bad XML
        text = "; ".join(line.strip(" -") for line in str(exc).splitlines() if line.strip())  # one line
        raise FMUError(instance, "load", "error", detail=f"FMU file '{fmu}': modelDescription.xml: {text}",
                       bad_input=True) from None
    raise_first(identifier_problems(md), fmu, instance)
    library, problems = library_path(folder, md.coSimulation.modelIdentifier, platform, sharedLibraryExtension)
    raise_first(problems, fmu, instance)
    return CheckedFMU(Path(fmu), Path(folder), md, library)


class FmpyLoader:
    """The slave factory of one run (``loader(instance, workdir) -> FmpySlave``).

    Parameters
    ----------
    requirements : mapping, optional
        What the master needs of each instance, by instance name
        (:func:`~trainbridge.orchestrator.fmu_checks.vehicle_requirements`, ...); an instance
        without an entry gets only the checks common to every FMU.
    lease : UnpackLease, optional
        Where the FMUs are unpacked; default a new lease of the process's cache, which
        :meth:`close` ends.
    """

    def __init__(self, requirements: Mapping[str, Requirements] | None = None, lease: UnpackLease | None = None):
        self.requirements = dict(requirements or {})
        self._own_lease = lease is None
        self.lease = UNPACKED.lease() if lease is None else lease
        self._checked: dict[Path, CheckedFMU] = {}  # by unpacked folder: one per distinct FMU
        self._instances: Counter[Path] = Counter()

    def check(self, instance) -> CheckedFMU:
        """Unpack (once) and check the FMU of ``instance`` for its role; nothing is loaded.

        Raises
        ------
        FMUError
            The file is missing or unreadable, the archive is unsafe or too large (with the run's
            other FMUs), or (:class:`~.fmu_checks.FMUCheckError`) its model description does not fit.
        """
        name = instance.name
        fmu = None if instance.fmu is None else Path(instance.fmu)
        if fmu is None or not fmu.is_file():
            raise FMUError(name, "load", "missing", detail=f"no FMU file at {fmu}", bad_input=True)
        try:
            folder = self.lease.unpack(fmu)
        except RunFailed as exc:  # an unsafe or oversized archive: the file's fault
            raise FMUError(name, "load", "rejected", detail=str(exc), bad_input=exc.bad_input) from None
        except OSError as exc:
            raise FMUError(name, "load", "error", detail=f"FMU file '{fmu}': {exc}") from None
        checked = self._checked.get(folder)
        if checked is None:
            checked = self._checked[folder] = checked_fmu(fmu, folder, name)
        self._instances[folder] += 1
        problems = self._instance_problems(checked, self._instances[folder])
        req = self.requirements.get(name)
        if req is not None:
            problems += variable_problems(checked.md, req)
            if req.role == "vehicle":
                problems += vehicle_interface_problems(checked.md)
        raise_first(problems, fmu, name)
        return checked

    @staticmethod
    def _instance_problems(checked: CheckedFMU, n_instances: int) -> list[Problem]:
        # the instances of one FMU share its folder, so its library is loaded once for all of them
        if n_instances > 1 and getattr(checked.md.coSimulation, "canBeInstantiatedOnlyOncePerProcess", False):
            return [Problem("canBeInstantiatedOnlyOncePerProcess", f"true, and {n_instances} instances in this run",
                            "one instance of an FMU that can be instantiated only once per process")]
        return []

    def __call__(self, instance, _workdir: Path | None = None) -> FmpySlave:
        """The slave of ``instance`` (``_workdir``, of the factory protocol, is not needed: see :meth:`check`)."""
        return FmpySlave(instance.name, self.check(instance), instance.parameters)

    def close(self) -> None:
        """End the lease (if it is the loader's own): its folders may be reused or removed."""
        if self._own_lease:
            self.lease.close()


#: Instances left unfreed after fmi2Fatal: kept for the process's life.
_ABANDONED: list = []


class FmpySlave:
    """An fmpy co-simulation instance with vectorised access to its real variables.

    Parameters
    ----------
    name : str
        Instance name.
    fmu : CheckedFMU
        The unpacked and checked FMU (:meth:`FmpyLoader.check`); its library is loaded by
        :meth:`start`.
    parameters : dict
        Start values of parameters, set before initialisation.
    """

    def __init__(self, name: str, fmu: CheckedFMU, parameters: dict[str, Any]):
        self.name = name
        self._beacon_name = name.encode("utf-8")[: isolation.NAME_BYTES - 1]  # for the watchdog's messages
        self._failed: str | None = None  # "fatal" or "error" once a call failed so: what close() may still call
        self.checked = fmu
        self.md = fmu.md
        self.fmu: Any = None  # the fmpy FMU2Slave, once the library is loaded
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.params = parameters
        self._state = None
        self._component = None  # the fmi2Component, once instantiated
        self._dirty = True  # changed since its state was last saved or restored
        self._ptrs: dict[int, tuple[np.ndarray, Any]] = {}  # id(buffer) -> (buffer, ctypes pointer)
        self._set = self._get = self._step = self._get_state = self._set_state = self._free_state = None

    def _load(self) -> None:
        """Load the library by its checked path, so that fmpy never makes one from ``modelIdentifier`` itself."""
        from fmpy.fmi2 import FMU2Slave

        c = self.checked
        try:
            self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=str(c.folder),
                                 modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=self.name,
                                 libraryPath=str(c.library))
        except Exception as exc:
            raise FMUError(self.name, "load", "error", detail=f"FMU file '{c.path}': {exc}") from None
        self._set = raw_function(self.fmu, "fmi2SetReal")
        self._get = raw_function(self.fmu, "fmi2GetReal")
        self._step = raw_function(self.fmu, "fmi2DoStep")
        self._get_state = raw_function(self.fmu, "fmi2GetFMUstate")
        self._set_state = raw_function(self.fmu, "fmi2SetFMUstate")
        self._free_state = raw_function(self.fmu, "fmi2FreeFMUstate")

    def c_functions(self) -> dict[str, Callable | None]:
        """The loaded C functions the master's hot path calls, by FMI name (None where fmpy does
        not expose one): ``fmi2SetReal``, ``fmi2GetReal``, ``fmi2DoStep``, ``fmi2GetFMUstate``,
        ``fmi2SetFMUstate``, ``fmi2FreeFMUstate``."""
        return {"fmi2SetReal": self._set, "fmi2GetReal": self._get, "fmi2DoStep": self._step,
                "fmi2GetFMUstate": self._get_state, "fmi2SetFMUstate": self._set_state,
                "fmi2FreeFMUstate": self._free_state}

    @property
    def component(self) -> int | None:
        """The ``fmi2Component`` pointer once instantiated (an integer), else None."""
        return None if self._component is None else int(self._component)

    @property
    def state_handle(self) -> int:
        """The ``fmi2FMUstate`` saved last (its pointer; 0: none)."""
        return 0 if self._state is None else int(self._state.value or 0)

    def adopt_state(self, handle: int) -> None:
        """Take ``handle`` (0: none) as the saved state, saved by a caller of the C functions, with
        the instance changed since: the next :meth:`restore` sets it and :meth:`close` frees it."""
        self._state = ctypes.c_void_p(handle) if handle else None
        self._dirty = True

    @property
    def can_roll_back(self) -> bool:
        """Whether the FMU declares ``canGetAndSetFMUstate`` (an iterating master needs it)."""
        return bool(getattr(self.md.coSimulation, "canGetAndSetFMUstate", False))

    def _ptr(self, a: np.ndarray):
        """ctypes ``double*`` of a float64 C-contiguous array (made once per preallocated buffer)."""
        hit = self._ptrs.get(id(a))
        if hit is not None and hit[0] is a:
            return hit[1]
        ptr = a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        if len(self._ptrs) > 64:
            self._ptrs.clear()
        self._ptrs[id(a)] = (a, ptr)  # keeps the buffer alive, so its id is not reused
        return ptr

    def vr(self, names: list[str]) -> ctypes.Array:
        """Value references of ``names`` as a C array (resolved once, reused every call)."""
        missing = [n for n in names if n not in self.vars]
        if missing:
            raise FMUError(self.name, "connect", "error", detail=f"no variable {missing[0]!r} in its modelDescription")
        refs = [self.vars[n].valueReference for n in names]
        return (ctypes.c_uint * len(refs))(*refs)

    def _check(self, call: str, status, step=None, t=None):
        if isinstance(status, int) and status > 1:
            self.failed(status)
            raise FMUError(self.name, call, status, step, t)

    def failed(self, status: int) -> None:
        """A call returned ``status`` (> fmi2Warning): after fmi2Error the instance may only be
        freed, after fmi2Fatal not even that (FMI 2.0, 4.2.4); :meth:`close` keeps to it."""
        if status >= 4:
            self._failed = "fatal"
        elif status == 3 and self._failed is None:
            self._failed = "error"

    def _set_parameter(self, name: str, value: Any) -> None:
        if name not in self.vars:
            raise FMUError(self.name, "set parameter", "error", detail=f"no parameter {name!r}")
        v = self.vars[name]
        ref = [v.valueReference]
        if v.type == "Real":
            self.fmu.setReal(ref, [float(value)])
        elif v.type in ("Integer", "Enumeration"):
            self.fmu.setInteger(ref, [int(value)])
        elif v.type == "Boolean":
            self.fmu.setBoolean(ref, [bool(value)])
        else:
            self.fmu.setString(ref, [str(value)])

    def start(self, t0: float) -> None:
        """Load the library, instantiate, set parameters, initialise at ``t0`` (s)."""
        if isolation.BEACON is not None:
            isolation.BEACON.calling(self._beacon_name)
        self._load()
        try:
            self.fmu.instantiate(loggingOn=False)
            self._component = self.fmu.component
            self.fmu.setupExperiment(startTime=t0)
            for name, value in self.params.items():
                self._set_parameter(name, value)
            self.fmu.enterInitializationMode()
            self.fmu.exitInitializationMode()
        except FMUError:
            raise
        except Exception as exc:
            # FMI 2.0: after fmi2Fatal no call may follow (a PythonFMU instance crashes on terminate);
            # after fmi2Error the instance may only be freed
            self._failed = "fatal" if "fatal" in str(exc) else "error"
            raise FMUError(self.name, "initialisation", "error", detail=str(exc)) from None

    # --- hot path: raw FMI calls with preallocated buffers
    def _buffer(self, a: np.ndarray):
        """ctypes pointer of ``a``: cached for a preallocated buffer, else of a float64 copy."""
        hit = self._ptrs.get(id(a))
        if hit is not None and hit[0] is a:
            return hit[1], a
        if type(a) is np.ndarray and a.dtype == np.float64 and a.flags.c_contiguous:
            return self._ptr(a), a
        a = np.ascontiguousarray(a, dtype=np.float64)  # not reusable: not cached
        return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), a

    def set_real(self, vr: ctypes.Array, values: np.ndarray, step=None, t=None) -> None:
        self._dirty = True
        if self._set is None:
            self.fmu.setReal(list(vr), np.asarray(values, dtype=np.float64).tolist())
            return
        ptr, _keep = self._buffer(values)
        status = self._set(self._component, vr, len(vr), ptr)
        if status > 1:
            self._check("fmi2SetReal", status, step, t)

    def get_real(self, vr: ctypes.Array, out: np.ndarray, step=None, t=None) -> np.ndarray:
        if self._get is None or not (out.dtype == np.float64 and out.flags.c_contiguous):
            out[:] = self.fmu.getReal(list(vr))
            return out
        status = self._get(self._component, vr, len(vr), self._ptr(out))
        if status > 1:
            self._check("fmi2GetReal", status, step, t)
        return out

    def do_step(self, t: float, h: float, step: int) -> None:
        self._dirty = True
        if isolation.BEACON is not None:  # a watched run: say whose doStep may not return
            isolation.BEACON.calling(self._beacon_name)
        try:
            status = (self._step(self._component, t, h, 0) if self._step is not None
                      else self.fmu.doStep(t, h, noSetFMUStatePriorToCurrentPoint=False))
        except Exception as exc:
            raise FMUError(self.name, "fmi2DoStep", "error", step, t, str(exc)) from None
        self._check("fmi2DoStep", status, step, t)

    def save(self, step=None, t=None) -> None:
        """Save the FMU's state, freeing the one saved before.

        FMI allows ``fmi2GetFMUstate`` to update a saved state in place, but PythonFMU's export
        library then makes a new state and loses the old one (about 57 kB a step for the paper's
        FMUs), so the old state is freed first and a new one taken.
        """
        try:
            if self._state is not None:
                old, self._state = self._state, None
                if self._free_state is not None:
                    self._check("fmi2FreeFMUstate", self._free_state(self._component, ctypes.byref(old)), step, t)
                else:
                    self.fmu.freeFMUstate(old)
            if self._get_state is None:
                self._state = self.fmu.getFMUstate()
            else:
                state = ctypes.c_void_p()
                self._check("fmi2GetFMUstate", self._get_state(self._component, ctypes.byref(state)), step, t)
                self._state = state
        except FMUError:
            raise
        except Exception as exc:
            raise FMUError(self.name, "fmi2GetFMUstate", "error", step, t, str(exc)) from None
        self._dirty = False

    def restore(self, step=None, t=None) -> None:
        """Set the saved state, unless nothing was set or stepped since it was saved or set."""
        if not self._dirty or self._state is None:  # nothing to undo, or nothing saved (explicit)
            return
        try:
            status = (self._set_state(self._component, self._state) if self._set_state is not None
                      else self.fmu.setFMUstate(self._state))
        except Exception as exc:
            raise FMUError(self.name, "fmi2SetFMUstate", "error", step, t, str(exc)) from None
        self._check("fmi2SetFMUstate", status, step, t)
        self._dirty = False

    def close(self) -> None:
        if getattr(self.fmu, "component", None) is None:  # never loaded or instantiated: nothing to free
            return
        if self._failed == "fatal":  # no call may follow: the instance is left as it is
            _ABANDONED.append(self.fmu)  # what it may still call back stays alive
            self.fmu.component = self._component = None
            return
        if self._failed == "error":
            try:
                self.fmu.freeInstance()
            except Exception:
                log.debug("freeing %s failed", self.name, exc_info=True)
            self.fmu.component = self._component = None
            return
        try:
            if self._state is not None:
                self.fmu.freeFMUstate(self._state)
                self._state = None
            self.fmu.terminate()
            self.fmu.freeInstance()
            self.fmu.component = self._component = None
        except Exception:  # closing after a failure must not hide the failure
            log.debug("closing %s failed", self.name, exc_info=True)
