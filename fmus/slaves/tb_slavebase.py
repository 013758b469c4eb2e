"""The slave base of the trainbridge FMUs: lifecycle, rollback state and model description.

Copied into every FMU (as ``_tb_slavebase_<hash>``). The physics lives in the vendored copy of
``trainbridge.models`` inside the FMU's resources (package ``_tb_models_<hash>``); the slaves
only adapt it to FMI:

* the variable values live in :class:`tb_store.VariableStore` (one buffer by value reference);
* the rollback state of a slave is the buffer, the preallocated array :attr:`TrainbridgeSlave.work`
  (numeric state updated in place) and the dict :attr:`TrainbridgeSlave.state` (time, mode and
  read-only arrays that are replaced, never modified); ``fmi2GetFMUstate`` copies the two arrays
  and the dict (a flat copy: the read-only arrays are shared), ``fmi2SetFMUstate`` copies them
  back, and the codec of ``tb_resources`` serialises them to bytes (raw arrays with a JSON
  header, no pickle); a slave whose running state is all in flat arrays registers them with the
  front library (:meth:`TrainbridgeSlave.serve_states`), which then saves and restores states as
  copies of them without entering Python;
* an exception inside ``doStep`` is logged (category ``logStatusDiscard``) and the step returns
  ``fmi2Discard`` with nothing changed; a failed initialisation is logged (``logStatusError``)
  and every later step is discarded;
* an invalid variable access returns ``fmi2Error`` through the FMU's front library
  (:func:`front_library_hook`; ``trainbridge.fmus.status_shim``);
* the model description declares the outputs ``initial="calculated"`` with their
  initialisation dependencies (``ModelStructure/InitialUnknowns``, :func:`initial_unknowns`),
  no direct feedthrough in ``ModelStructure/Outputs`` (``dependencies=""``: outputs change only
  in ``doStep``) and the build's ``DefaultExperiment``.
"""
from __future__ import annotations

import ctypes
import json
import math
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any
from xml.etree.ElementTree import Element, SubElement

import numpy as np
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status
from tb_loader import load_module, load_package
from tb_resources import MANIFEST, decode, encode
from tb_store import VariableStore

_incref = ctypes.pythonapi.Py_IncRef
_incref.argtypes = [ctypes.py_object]
_incref.restype = None


def hold_namespace(cls: type) -> None:
    """Add one reference to the namespace (``__dict__``) of the module that defines ``cls``.

    PythonFMU 0.7's ``fmi2Instantiate`` (its ``findClass``) executes the slave script again in
    the module's namespace and then releases one reference to that namespace which it does not
    own. Taking one reference whenever a slave class is created (at the import and at every such
    execution) keeps the balance; without it a thin script's namespace is freed and the second
    instance of an FMU in a process fails or crashes.
    """
    module = sys.modules.get(cls.__module__)
    if module is not None:
        _incref(module.__dict__)


def frozen(*arrays: np.ndarray) -> None:
    """Make arrays read-only: state arrays are shared between saved states, never modified."""
    for a in arrays:
        a.setflags(write=False)


def all_finite(a: np.ndarray) -> bool:
    """True if every value of the 1-D float array ``a`` is finite (one dot product, no temporaries).

    ``a . a`` is NaN or infinite as soon as one entry is (or if the entries exceed about 1e154,
    which no physical input of these FMUs does).
    """
    return math.isfinite(float(np.dot(a, a)))


def front_symbol(resources: Path, model_identifier: str, front: Mapping[str, Any] | None, key: str) -> int | None:
    """Address of the front library's function ``front[key]`` for this FMU instance, or None.

    ``front`` is the manifest's description of the front library (function names, ``platforms``).
    Only a library the host has already loaded from this FMU's binaries is used
    (``RTLD_NOLOAD``: nothing is loaded, e.g. when the builder instantiates the class); the
    reference taken by the lookup is released at once, the host keeps the library loaded while
    the instance lives.
    """
    if not front or not front.get(key) or not hasattr(os, "RTLD_NOLOAD"):
        return None
    import _ctypes

    for platform in front.get("platforms", ()):
        lib = Path(resources).parent / "binaries" / platform / f"{model_identifier}.so"
        if not lib.is_file():
            continue
        try:
            handle = ctypes.CDLL(str(lib), mode=os.RTLD_NOLOAD | os.RTLD_LOCAL)
        except OSError:  # not the library the host loaded
            continue
        try:
            address = ctypes.cast(getattr(handle, front[key]), ctypes.c_void_p).value
        except AttributeError:
            address = None
        finally:
            _ctypes.dlclose(handle._handle)
        if address:
            return address
    return None


def front_library_hook(resources: Path, model_identifier: str, front: Mapping[str, Any] | None) -> Callable | None:
    """The front library's "reject this call" function for this FMU instance, or None."""
    address = front_symbol(resources, model_identifier, front, "function")
    return ctypes.CFUNCTYPE(None)(address) if address else None


#: State regions the front library can hold (``TB_REGIONS`` of ``trainbridge.fmus.status_shim``).
REGIONS = 4


class _FastBuffers(ctypes.Structure):
    """The front library's ``tb_fast`` structure of one instance (``trainbridge.fmus.status_shim``)."""

    _fields_ = [("inner", ctypes.c_void_p), ("n", ctypes.c_size_t), ("values", ctypes.POINTER(ctypes.c_double)),
                ("flags", ctypes.POINTER(ctypes.c_uint8)), ("ctl", ctypes.c_int * 8), ("step", ctypes.c_void_p),
                ("step_ctx", ctypes.c_void_p), ("prepare", ctypes.c_void_p), ("refresh", ctypes.c_void_p),
                ("aux_ctx", ctypes.c_void_p), ("n_regions", ctypes.c_size_t),
                ("region", ctypes.c_void_p * REGIONS), ("region_bytes", ctypes.c_size_t * REGIONS)]


def front_buffers(resources: Path, model_identifier: str, front: Mapping[str, Any] | None, n: int):
    """``(values, flags, ctl, structure)`` owned by the front library for ``n`` variables, or None.

    Only inside ``fmi2Instantiate`` of a front library (the call that creates this slave) does
    the front library hand them out; they live until ``fmi2FreeInstance``. ``values`` is the
    slave's variable buffer, ``flags`` a byte per value reference (the bits
    ``front["fast_flags"]``: readable as Real, writable now) and ``ctl`` the eight control integers:
    enabled, lazy outputs stale, first lazy value reference, ``fmi2DoStep`` served by the compiled
    function registered in ``structure`` (:meth:`TrainbridgeSlave.serve_steps`), FMU states saved
    as copies of the registered regions and lazy outputs computed by the registered function
    (:meth:`TrainbridgeSlave.serve_states`), two spare.
    """
    address = front_symbol(resources, model_identifier, front, "fast")
    if not address or n <= 0:
        return None
    alloc = ctypes.CFUNCTYPE(ctypes.POINTER(_FastBuffers), ctypes.c_size_t)(address)
    fast = alloc(n)
    if not fast:
        return None
    s = fast.contents
    values = np.ctypeslib.as_array(s.values, shape=(n,))
    flags = np.ctypeslib.as_array(s.flags, shape=(n,))
    ctl = np.ctypeslib.as_array(ctypes.cast(ctypes.addressof(s) + _FastBuffers.ctl.offset,
                                            ctypes.POINTER(ctypes.c_int)), shape=(8,))
    return values, flags, ctl, s


#: Inputs each output block depends on at initialisation, by FMU kind: output block -> input
#: blocks of the same group (the same car of a vehicle FMU, the same slot of the bridge); ``"*"``
#: is every other output, on all groups; an output block not listed depends on every input.
INITIAL_INPUTS: dict[str, dict[str, tuple[str, ...]]] = {
    # x = x0 + v t - offset, v = speed: parameters only; F: eq. 9 with the wheel motion of its car
    "vehicle": {"x": (), "v": (), "F": ("z", "zd", "zdd"), "dF_dz": (), "dF_dzd": ()},
    # z, zd, zdd: deck at rest plus r(x) and its derivatives (speed); Fc: F at rest (no inertia
    # yet); responses: the point-load terms of the slot forces
    # the step Jacobians: positions and speeds of every slot (zero before the first step);
    # airborne: 0, every wheel starts on the rail
    "bridge": {"z": ("x", "v"), "zd": ("x", "v"), "zdd": ("x", "v"), "Fc": ("F",), "*": ("x", "F"),
               "dz_dF": ("x", "v"), "dzd_dF": ("x", "v"), "airborne": ()},
}


def _split(name: str) -> tuple[str, int | None]:
    """``"F[3]" -> ("F", 3)``, ``"moment_G" -> ("moment_G", None)``, ``"dz_dF[1,2]" -> ("dz_dF", None)``."""
    if name.endswith("]") and "[" in name:
        base, index = name[:-1].split("[", 1)
        return base, (None if "," in index else int(index))
    return name, None


def initial_unknowns(variables: Sequence, table: Mapping[str, tuple[str, ...]], group: int) -> dict[int, list[int]]:
    """``ModelStructure/InitialUnknowns`` of a slave: output index -> indices of its knowns.

    Parameters
    ----------
    variables : sequence of interface ``Variable``
        In value-reference order (index = value reference + 1).
    table : mapping
        Output block -> the input blocks it depends on (see :data:`INITIAL_INPUTS`).
    group : int
        Number of consecutive block elements that share inputs (axles of a car; 1 for slots).

    Every output also depends on every parameter (``initial="exact"`` knowns).
    """
    params = [k + 1 for k, v in enumerate(variables) if v.causality == "parameter"]
    inputs = [(k + 1, *_split(v.name)) for k, v in enumerate(variables) if v.causality == "input"]
    out: dict[int, list[int]] = {}
    for k, v in enumerate(variables):
        if v.causality != "output":
            continue
        base, i = _split(v.name)
        blocks = table.get(base) if i is not None else table.get(base, table.get("*"))
        if blocks is None:
            deps = [j for j, _, _ in inputs]
        else:
            deps = [j for j, b, m in inputs if b in blocks
                    and (i is None or m is None or (m - 1) // group == (i - 1) // group)]
        out[k + 1] = sorted(deps + params)
    return out


# ------------------------------------------------------------------------------------- the slave
class TrainbridgeSlave(VariableStore):
    """Common FMI plumbing of the trainbridge slaves (subclasses add the physics calls).

    Subclasses implement :meth:`define_variables`, :meth:`initialize` and :meth:`step`. What must
    roll back lives in three places, all saved by ``fmi2GetFMUstate``:

    * :attr:`buf`, the variable values (copied);
    * :attr:`work`, a preallocated float array for numeric state updated in place (copied; a
      subclass that replaces it, e.g. to size it in :meth:`initialize`, overrides
      :meth:`bind_work` to rebuild its views);
    * :attr:`state`, a dict of scalars and **read-only** arrays (:func:`frozen`), replaced by new
      arrays, never modified in place; saved as a flat copy of the dict.

    Parameters and inputs are checked once (at initialisation, and with one dot product per
    step for the inputs); nothing else is validated in the stepping path.
    """

    #: Short description put in the model description.
    summary = "trainbridge FMU"

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        hold_namespace(cls)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.res = Path(self.resources) if self.resources else Path(__file__).parent
        self.manifest = json.loads((self.res / MANIFEST).read_text(encoding="utf-8"))
        self.interface = load_module(self.manifest["interface"], self.res / f"{self.manifest['interface']}.py")
        self.description = self.summary
        self.author = "trainbridge"
        self.version = str(self.manifest.get("version", "0"))
        self.work = np.zeros(0)
        front = self.manifest.get("front")
        self.fast_bits = tuple(front.get("fast_flags", (0, 0))) if front else (0, 0)
        self.buffer_source = lambda n: front_buffers(self.res, type(self).__name__, front, n)
        self.bind_variables(self.define_variables())
        self.reject_hook = front_library_hook(self.res, type(self).__name__, front)
        experiment = self.manifest.get("default_experiment")
        if experiment:
            self.default_experiment = DefaultExperiment(start_time=experiment.get("start_time"),
                                                        stop_time=experiment.get("stop_time"),
                                                        step_size=experiment.get("step_size"))
        self.state: dict[str, Any] = {"t": 0.0, "mode": "instantiated", "error": None, "lazy": False}
        self._update_mask()
        self._models = None

    def define_variables(self) -> list:
        """The interface ``Variable`` objects of this FMU, in value-reference order."""
        raise NotImplementedError

    def models(self):
        """The vendored ``trainbridge.models`` package of this FMU."""
        if self._models is None:
            name = self.manifest["models"]
            self._models = load_package(name, self.res / name)
        return self._models

    # --- lifecycle ---------------------------------------------------------------------------
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.state["t"] = float(start_time)

    def enter_initialization_mode(self):
        self.state["mode"] = "initialization"

    def exit_initialization_mode(self):
        try:
            self.initialize()
            self.state["mode"] = "running"
            self._update_mask()
            self._get_index.clear()  # lazy_from may have moved
        except Exception as exc:  # never let an exception reach the C++ wrapper (fatal)
            self.state["error"] = f"initialisation failed: {exc}"
            self.log(f"{self.instance_name}: {self.state['error']}", Fmi2Status.error, "logStatusError")

    def initialize(self) -> None:
        raise NotImplementedError

    def do_step(self, current_time, step_size):
        if self.state["error"] is not None:
            self.log(f"{self.instance_name}: step discarded, {self.state['error']}", Fmi2Status.discard,
                     "logStatusDiscard")
            return False
        try:
            if not (step_size > 0.0 and math.isfinite(step_size)):
                raise ValueError(f"step size must be positive and finite, got {step_size!r} s")
            self.step(float(current_time), float(step_size))
            self.sync_fast()
            return True
        except Exception as exc:
            self.log(f"{self.instance_name}: doStep(t={current_time!r} s, h={step_size!r} s) discarded: "
                     f"{type(exc).__name__}: {exc}", Fmi2Status.discard, "logStatusDiscard")
            return False

    def step(self, t: float, h: float) -> None:
        """Advance from ``t`` to ``t + h``; raise (nothing changed) to discard the step."""
        raise NotImplementedError

    def serve_steps(self, function: int | None, context: int | None) -> bool:
        """Let the front library serve ``fmi2DoStep`` by the compiled ``function`` (its address;
        ``int (void *context, double t, double h)``, 0 when it took the step, else it changed
        nothing and the call goes to :meth:`do_step`), or stop it (None). False without a front
        library. The function must step exactly as :meth:`step` and keep every output and the
        rollback state where :meth:`step` keeps them (``buf``, ``work``): the state dict is not
        updated on that path.
        """
        fast, ctl = getattr(self, "_fast_struct", None), self._fast_ctl
        if fast is None or ctl is None:
            return False
        ctl[3] = 0
        fast.step, fast.step_ctx = (function, context) if function else (None, None)
        ctl[3] = 1 if function else 0
        return True

    def serve_states(self, regions: Sequence[np.ndarray] = (), prepare: int | None = None,
                     refresh: int | None = None, context: int | None = None) -> bool:
        """Let the front library save and restore the FMU state as copies of ``regions`` (arrays
        that hold the slave's whole rollback state while it runs: no Python object in
        :attr:`state` changes then), after the compiled ``prepare`` (``int (void *context)``, 0
        when it completed the state, else the save goes to :meth:`_get_fmu_state`), and compute
        the stale lazy outputs by the compiled ``refresh`` (the same signature; 0 when it did,
        clearing the stale flag, else :meth:`refresh` does). No regions: every state goes to
        Python. False without a front library.

        The arrays must stay in place while registered (register again when one is replaced).
        A state saved as a copy is restored only into an instance whose regions have the same
        sizes (``fmi2Error`` otherwise); states saved by Python stay Python's.
        """
        fast, ctl = getattr(self, "_fast_struct", None), self._fast_ctl
        if fast is None or ctl is None:
            return False
        regions = list(regions)
        if len(regions) > REGIONS or any(not a.flags.c_contiguous for a in regions):
            raise ValueError(f"at most {REGIONS} C-contiguous state regions, got {len(regions)}")
        ctl[4] = ctl[5] = 0
        fast.prepare, fast.refresh, fast.aux_ctx = prepare or None, refresh or None, context or None
        for i, a in enumerate(regions):
            fast.region[i], fast.region_bytes[i] = a.ctypes.data, a.nbytes
        fast.n_regions = len(regions)
        self._keep_regions = regions
        self._serve_flags = (bool(regions), bool(refresh))
        self.sync_fast()
        return True

    def sync_fast(self) -> None:
        super().sync_fast()
        ctl = self._fast_ctl
        if ctl is not None:
            states, refresh = getattr(self, "_serve_flags", (False, False))
            running = self.state["mode"] == "running" and self.state["error"] is None
            ctl[4], ctl[5] = states and running, refresh and running

    @staticmethod
    def finite(name: str, *arrays: np.ndarray) -> None:
        """Raise ``ValueError`` naming ``name`` if any value is NaN or infinite."""
        for a in arrays:
            if not np.all(np.isfinite(a)):
                raise ValueError(f"non-finite {name}: {np.asarray(a).tolist()}")

    # --- FMU state ---------------------------------------------------------------------------
    def before_save(self) -> None:
        """Hook: complete the state before it is saved (e.g. precompute per-step terms)."""

    def bind_work(self) -> None:
        """Hook: :attr:`work` was replaced by an array of another shape (rebuild views of it)."""

    def _get_fmu_state(self):
        try:
            self.before_save()
        except Exception as exc:  # the saved state is still complete, only without the cache
            self.log(f"{self.instance_name}: precomputation before saving the state failed: {exc}",
                     Fmi2Status.warning, "logStatusWarning")
        return {"buf": self.buf.copy(), "work": self.work.copy(), "state": self.state.copy()}

    def _set_fmu_state(self, saved):
        buf, work = saved["buf"], saved.get("work")
        if buf.shape != self.buf.shape:
            raise ValueError(f"FMU state of {buf.size} variables, this FMU has {self.buf.size}")
        np.copyto(self.buf, buf)
        if work is None:
            work = np.zeros(0)
        if work.shape == self.work.shape:
            np.copyto(self.work, work)
        else:  # e.g. a state saved before initialisation: take its layout
            self.work = np.array(work, dtype=float)
            self.bind_work()
        self.state = saved["state"].copy()
        self._update_mask()

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        return encode(state)

    @staticmethod
    def _fmu_state_from_bytes(data: bytes):
        state = decode(data)
        for value in state["state"].values():  # restore the read-only contract of state arrays
            for a in value if isinstance(value, tuple) else (value,):
                if isinstance(a, np.ndarray):
                    frozen(a)
        return state

    # --- model description -------------------------------------------------------------------
    def to_xml(self, model_options: dict | None = None) -> Element:
        """PythonFMU's model description plus units (``UnitDefinitions``, ``unit``), exact start values
        and the model structure of :meth:`_model_structure`."""
        self.register_all()
        root = super().to_xml(model_options or {})
        units = sorted({v.unit for v in self.variables if v.unit})
        if units:
            defs = Element("UnitDefinitions")
            for u in units:
                unit = SubElement(defs, "Unit", name=u)
                SubElement(unit, "BaseUnit", {k: str(e) for k, e in self.interface.UNITS[u].items()})
            after = [k for k, child in enumerate(root) if child.tag in ("ModelExchange", "CoSimulation")]
            root.insert(after[-1] + 1 if after else 0, defs)
        for sv in root.find("ModelVariables"):
            k = self.vr.get(sv.get("name"))
            if k is None or self.variables[k].type != "Real":
                continue
            real, v = sv.find("Real"), self.variables[k]
            if v.unit:
                real.set("unit", v.unit)
            if real.get("start") is not None:  # shortest exact text (PythonFMU writes 16 digits)
                real.set("start", repr(float(self.buf[k])))
        self._model_structure(root.find("ModelStructure"))
        return root

    def initial_group(self) -> int:
        """Consecutive output / input elements that share initialisation inputs (a car's axles)."""
        if self.manifest.get("kind") == "vehicle":
            return int(self.interface.VEHICLE_KINDS[self.manifest["model"]].n_axles)
        return 1

    def _model_structure(self, structure: Element) -> None:
        """No direct feedthrough in ``Outputs``; the calculated outputs in ``InitialUnknowns``."""
        outputs = structure.find("Outputs")
        if outputs is None:
            return
        for unknown in outputs:
            unknown.set("dependencies", "")  # outputs change only in doStep
        table = INITIAL_INPUTS.get(self.manifest.get("kind"), {})
        initial = SubElement(structure, "InitialUnknowns")
        for index, deps in initial_unknowns(self.variables, table, self.initial_group()).items():
            SubElement(initial, "Unknown", index=str(index), dependencies=" ".join(map(str, deps)))
