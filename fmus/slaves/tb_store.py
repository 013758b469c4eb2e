"""The variable store of the trainbridge slaves: every FMI variable value in one float64 buffer.

Copied into every FMU (as ``_tb_store_<hash>``). ``getReal`` / ``setReal`` are a numpy gather /
scatter on the buffer indexed by value reference (a slice when the value references are
contiguous); the index of every value-reference list seen is validated once and kept.

An invalid call (an unknown value reference, a variable of another type, a set of an output or
of a parameter after initialisation, any String access) changes nothing, is logged
(``logStatusError``) and calls :attr:`VariableStore.reject_hook`, which makes the FMU's front
library return ``fmi2Error`` (``trainbridge.fmus.status_shim``). It never raises: an exception
escaping a PythonFMU 0.7 access method is ``fmi2Fatal`` and frees the Python slave.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

_VARIABLE_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
_CAUSALITY = {"input": Fmi2Causality.input, "output": Fmi2Causality.output, "parameter": Fmi2Causality.parameter}
_VARIABILITY = {"fixed": Fmi2Variability.fixed, "continuous": Fmi2Variability.continuous,
                "discrete": Fmi2Variability.discrete}


def remember(cache: dict, key, value, size: int = 4) -> None:
    """Put ``value`` in ``cache``, dropping the oldest entries beyond ``size``."""
    cache[key] = value
    while len(cache) > size:
        cache.pop(next(iter(cache)))


class VariableStore(Fmi2Slave):
    """FMI variable access of a slave whose values live in the float array :attr:`buf`.

    A subclass calls :meth:`bind_variables` once in its constructor (interface ``Variable``
    objects, in value-reference order) and keeps in :attr:`state` the keys ``mode`` (FMI mode:
    parameters are writable until ``running``) and ``lazy`` (the outputs from :attr:`lazy_from`
    on are stale until :meth:`refresh`, which the subclass overrides to compute them).
    """

    def bind_variables(self, variables) -> None:
        """Register ``variables`` with PythonFMU and lay out :attr:`buf` (start values)."""
        self.variables = list(variables)
        n = len(self.variables)
        source = getattr(self, "buffer_source", None)
        fast = source(n) if source is not None else None
        # with a front library the values live in its memory, so that it serves valid real
        # access without entering Python (``trainbridge.fmus.status_shim``); buf is never replaced
        self.buf, self._fast_flags, self._fast_ctl, self._fast_struct = (fast if fast is not None
                                                                         else (np.zeros(n), None, None, None))
        self.vr = {v.name: k for k, v in enumerate(self.variables)}
        self._var_blocks: dict[str, list[int]] = {}  # "z" -> value references of z[1], z[2], ...
        for name, k in self.vr.items():
            if name.endswith("]"):
                self._var_blocks.setdefault(name.split("[", 1)[0], []).append(k)
        self._type = [v.type for v in self.variables]
        self._input = np.array([v.causality == "input" for v in self.variables], dtype=bool)
        self._param = np.array([v.causality == "parameter" for v in self.variables], dtype=bool)
        self._is_real = np.array([v.type == "Real" for v in self.variables], dtype=bool)
        self._get_index: dict[tuple, tuple] = {}  # value-reference tuple -> (index, reads lazy outputs)
        self._set_index: dict[tuple, Any] = {}  # value-reference tuple -> index (validated as writable)
        self._mask_mode = None
        for k, v in enumerate(self.variables):
            self.buf[k] = float(v.start)
        # PythonFMU's variable objects serve only its model description (get/set are this store's):
        # made when it is written (:meth:`register_all`), not at every instantiation, where the
        # bridge's thousands of them cost a tenth of a second
        self._registered = False
        #: First value reference whose value is computed lazily (see :meth:`refresh`).
        self.lazy_from = n
        #: Called (no arguments) when an access is rejected: marks the FMI call as fmi2Error.
        self.reject_hook = None

    def register_all(self) -> None:
        """Register :attr:`variables` with PythonFMU (once), for its model description."""
        if not self._registered:
            for k, v in enumerate(self.variables):
                self._register(k, v)
            self._registered = True

    def _register(self, vr: int, v) -> None:
        kind = {"Real": float, "Integer": int, "Boolean": bool}[v.type]
        # outputs are computed at initialisation (x = x0, F = static load, z = r(x)): calculated
        initial = {"output": Fmi2Initial.calculated, "parameter": Fmi2Initial.exact}.get(v.causality)
        var = _VARIABLE_TYPES[v.type](
            v.name, causality=_CAUSALITY[v.causality], variability=_VARIABILITY[v.variability], initial=initial,
            description=v.description or None,
            getter=lambda: kind(self.buf[vr]),
            setter=(lambda value: self.buf.__setitem__(vr, float(value))) if v.causality != "output" else None,
        )
        self.register_variable(var, nested=False)
        if var.value_reference != vr:
            raise RuntimeError(f"value reference of {v.name!r} is {var.value_reference}, expected {vr}")

    def _update_mask(self) -> None:
        """Writable variables for the current mode: inputs always, parameters until running."""
        mode = self.state["mode"]
        if mode != self._mask_mode:
            self._writable = self._input.copy() if mode == "running" else self._input | self._param
            self._real_writable = self._writable & self._is_real
            self._set_index.clear()
            self._mask_mode = mode
            if self._fast_flags is not None:
                read, write = getattr(self, "fast_bits", (0, 0))
                self._fast_flags[:] = np.where(self._is_real, read, 0) | np.where(self._real_writable, write, 0)
        self.sync_fast()

    def sync_fast(self) -> None:
        """Tell the front library whether the lazy outputs are stale (after anything that may change it)."""
        ctl = self._fast_ctl
        if ctl is not None:
            ctl[1], ctl[2] = self.lazy_stale(), min(int(self.lazy_from), 2**31 - 1)
            ctl[0] = 1

    def block_slice(self, block: str) -> slice:
        """Slice of ``buf`` holding ``block[1], block[2], ...`` (e.g. ``"z"``)."""
        idx = self._var_blocks[block]
        return slice(idx[0], idx[-1] + 1)

    def inputs(self, *blocks: str) -> list[np.ndarray]:
        """Copies of input blocks, e.g. ``inputs("z", "zd", "zdd")``."""
        return [self.buf[self.block_slice(b)].copy() for b in blocks]

    def write(self, block: str, values: np.ndarray) -> None:
        self.buf[self.block_slice(block)] = values

    def parameters(self) -> dict[str, Any]:
        """Current parameter values by name (Python int / bool / float)."""
        cast = {"Real": float, "Integer": int, "Boolean": bool}
        return {v.name: cast[v.type](self.buf[k]) for k, v in enumerate(self.variables) if v.causality == "parameter"}

    # --- vectorised access (the C++ wrapper passes and expects Python lists) ---------------
    def _index(self, vrs) -> Any:
        """A slice for contiguous ascending value references, else an index array.

        Raises ``IndexError`` for a value reference outside the model's variables.
        """
        n = len(self.variables)
        idx = np.asarray(vrs, dtype=np.intp).reshape(-1)
        if idx.size and (idx.min() < 0 or idx.max() >= n):
            raise IndexError(f"value references {list(vrs)} outside 0..{n - 1}")
        if idx.size and idx[-1] - idx[0] == idx.size - 1 and (idx.size == 1 or bool(np.all(np.diff(idx) == 1))):
            return slice(int(idx[0]), int(idx[-1]) + 1)
        return idx

    def get_real(self, vrs):
        key = tuple(vrs)
        hit = self._get_index.get(key)
        if hit is None:
            index = self._checked_index(key, self._is_real)
            if index is None:
                self._reject(key, "Real", "get")
                return [math.nan] * len(key)
            hit = (index, bool(key) and max(key) >= self.lazy_from)
            remember(self._get_index, key, hit, 64)
        if hit[1] and self.lazy_stale():
            self.refresh()
            self.sync_fast()
        return self.buf[hit[0]].tolist()

    def set_real(self, vrs, values):
        key = tuple(vrs)
        index = self._set_index.get(key)
        if index is None:
            index = self._checked_index(key, self._real_writable)
            if index is None:
                self._reject(key, "Real", "set")
                return
            remember(self._set_index, key, index, 64)
        self.buf[index] = values

    def get_integer(self, vrs):
        return self._get_typed(vrs, "Integer", int)

    def set_integer(self, vrs, values):
        self._set_typed(vrs, values, "Integer")

    def get_boolean(self, vrs):
        return self._get_typed(vrs, "Boolean", bool)

    def set_boolean(self, vrs, values):
        self._set_typed(vrs, values, "Boolean")

    def get_string(self, vrs):
        self._reject(vrs, "String", "get")  # no String variables
        return [""] * len(vrs)

    def set_string(self, vrs, values):
        self._reject(vrs, "String", "set")

    def _checked_index(self, vrs, allowed: np.ndarray) -> Any:
        """Index of ``vrs`` (see :meth:`_index`) if every one is ``allowed``, else None."""
        try:
            index = self._index(vrs)
        except IndexError:
            return None
        return index if bool(allowed[index].all()) else None

    def _get_typed(self, vrs, type_: str, cast) -> list:
        n = len(self.variables)
        if not all(0 <= k < n and self._type[k] == type_ for k in vrs):
            self._reject(vrs, type_, "get")
            return [cast(0)] * len(vrs)
        return [cast(self.buf[k]) for k in vrs]

    def _set_typed(self, vrs, values, type_: str) -> None:
        n = len(self.variables)
        if not all(0 <= k < n and self._type[k] == type_ and self._writable[k] for k in vrs):
            self._reject(vrs, type_, "set")  # all or nothing, as for setReal
            return
        for k, value in zip(vrs, values):
            self.buf[k] = float(value)

    def _reject(self, vrs, type_: str, what: str) -> None:
        """Log an invalid access and make the call return ``fmi2Error`` (nothing was changed)."""
        n = len(self.variables)
        bad = []
        for k in vrs:
            if not 0 <= k < n:
                bad.append(f"<vr {k}>")
            elif self._type[k] != type_ or (what == "set" and not self._writable[k]):
                bad.append(self.variables[k].name)
        rule = ("inputs always, parameters only before exitInitializationMode; type must match" if what == "set"
                else "unknown value reference or another type")
        verdict = "cannot be set now" if what == "set" else "cannot be read"
        self.log(f"{what}{type_} rejected: {bad} {verdict} ({rule})", Fmi2Status.error, "logStatusError")
        hook = self.reject_hook
        if hook is not None:
            hook()

    def lazy_stale(self) -> bool:
        """Whether the outputs from :attr:`lazy_from` on are stale (``state["lazy"]``; a subclass
        may keep the flag elsewhere in its rollback state)."""
        return bool(self.state["lazy"])

    def refresh(self) -> None:
        """Compute the lazily evaluated outputs (from :attr:`lazy_from` on)."""
        self.state["lazy"] = False
