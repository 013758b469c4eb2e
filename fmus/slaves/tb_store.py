"""The variable store of the trainbridge slaves: every FMI variable value in one float64 buffer.

Copied into every FMU (as ``_tb_store_<hash>``). ``getReal`` / ``setReal`` are a numpy gather /
scatter on the buffer indexed by value reference (a slice when the value references are
contiguous); the index of every value-reference list seen is validated once and kept.
"""
from __future__ import annotations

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
        self.buf = np.zeros(n)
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
            self._register(k, v)
        #: First value reference whose value is computed lazily (see :meth:`refresh`).
        self.lazy_from = n

    def _register(self, vr: int, v) -> None:
        kind = {"Real": float, "Integer": int, "Boolean": bool}[v.type]
        initial = Fmi2Initial.exact if v.causality in ("output", "parameter") else None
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
            index = self._index(key)
            hit = (index, bool(key) and max(key) >= self.lazy_from)
            remember(self._get_index, key, hit, 64)
        if hit[1] and self.state["lazy"]:
            self.refresh()
        return self.buf[hit[0]].tolist()

    def set_real(self, vrs, values):
        key = tuple(vrs)
        index = self._set_index.get(key)
        if index is None:
            try:
                index = self._index(key)
                ok = bool(self._real_writable[index].all())
            except IndexError:
                ok = False
            if not ok:
                self._reject(vrs, "Real")
                return
            remember(self._set_index, key, index, 64)
        self.buf[index] = values

    def get_integer(self, vrs):
        return [int(self.buf[k]) for k in vrs]

    def set_integer(self, vrs, values):
        self._set_typed(vrs, values, "Integer")

    def get_boolean(self, vrs):
        return [bool(self.buf[k]) for k in vrs]

    def set_boolean(self, vrs, values):
        self._set_typed(vrs, values, "Boolean")

    def _set_typed(self, vrs, values, type_: str) -> None:
        for k, value in zip(vrs, values):
            if not (0 <= k < len(self.variables)) or self._type[k] != type_ or not self._writable[k]:
                self._reject([k], type_)
                continue
            self.buf[k] = float(value)

    def _reject(self, vrs, type_: str) -> None:
        names = [self.variables[k].name if 0 <= k < len(self.variables) else f"<vr {k}>" for k in vrs]
        bad = [n for k, n in zip(vrs, names) if not (0 <= k < len(self.variables)) or not self._writable[k]
               or self._type[k] != type_]
        self.log(f"set{type_} ignored: {bad} cannot be set now (inputs always, parameters only before "
                 "exitInitializationMode; type must match)", Fmi2Status.error, "logStatusError")

    def refresh(self) -> None:
        """Compute the lazily evaluated outputs (from :attr:`lazy_from` on)."""
        self.state["lazy"] = False
