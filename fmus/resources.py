"""Formats of the data inside a trainbridge FMU: the state codec and the bridge resource.

The builder (:mod:`trainbridge.fmus.build`) writes with this module and the slaves read with it:
it is copied into every FMU under a hashed module name (``_tb_resources_<hash>``, as the
interface), so the two sides cannot disagree about a format. It uses only the standard library,
numpy and scipy, and imports nothing of trainbridge.

* :func:`encode` / :func:`decode`: nested dicts, tuples and lists of numpy arrays, sparse
  matrices, dataclasses and Python scalars to bytes and back, bit-exact and without pickle (the
  serialised FMU state, ``fmi2SerializeFMUstate``);
* :func:`write_bridge` / :func:`read_bridge`: a ``LinearBridge`` (with its ``Structure``) as a
  compressed ``npz`` file, the bridge FMU's resource;
* :data:`MANIFEST`: the resource file naming the vendored modules and holding the build
  configuration.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

__all__ = ["MANIFEST", "encode", "decode", "write_bridge", "read_bridge"]

#: File in the FMU's resources naming the vendored modules and holding the build configuration.
MANIFEST = "tb_vendor.json"

_MAGIC = b"TBSTATE1"


def _encode(obj: Any, arrays: dict[str, np.ndarray]) -> Any:
    """JSON description of ``obj``; its arrays go to ``arrays`` under generated keys."""
    def put(a: np.ndarray) -> str:
        key = f"a{len(arrays)}"
        arrays[key] = a
        return key

    if isinstance(obj, np.ndarray):
        return {"t": "array", "k": put(obj)}
    if sp.issparse(obj):
        m = obj.tocsr() if obj.format not in ("csr", "csc") else obj
        return {"t": "sparse", "f": m.format, "shape": list(m.shape),
                "k": [put(m.data), put(m.indices), put(m.indptr)]}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {"t": "dataclass", "cls": type(obj).__name__,
                "f": {f.name: _encode(getattr(obj, f.name), arrays) for f in dataclasses.fields(obj) if f.init}}
    if isinstance(obj, dict):
        return {"t": "dict", "items": {str(k): _encode(v, arrays) for k, v in obj.items()}}
    if isinstance(obj, (tuple, list)):
        return {"t": type(obj).__name__, "items": [_encode(v, arrays) for v in obj]}
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float):
        return {"t": "float", "k": put(np.array(obj))}  # bit-exact, NaN and inf included
    if obj is None or isinstance(obj, (bool, int, str)):
        return {"t": "py", "v": obj}
    raise TypeError(f"cannot serialise a {type(obj).__name__}")


def _decode(desc: Any, arrays, classes: dict[str, type]) -> Any:
    t = desc["t"]
    if t == "array":
        return np.array(arrays[desc["k"]])
    if t == "float":
        return float(arrays[desc["k"]])
    if t == "py":
        return desc["v"]
    if t == "sparse":
        data, indices, indptr = (np.array(arrays[k]) for k in desc["k"])
        make = sp.csr_matrix if desc["f"] == "csr" else sp.csc_matrix
        return make((data, indices, indptr), shape=tuple(desc["shape"]))
    if t == "dict":
        return {k: _decode(v, arrays, classes) for k, v in desc["items"].items()}
    if t in ("tuple", "list"):
        items = [_decode(v, arrays, classes) for v in desc["items"]]
        return tuple(items) if t == "tuple" else items
    if t == "dataclass":
        if desc["cls"] not in classes:
            raise ValueError(f"unknown class {desc['cls']!r} in serialised data")
        return classes[desc["cls"]](**{k: _decode(v, arrays, classes) for k, v in desc["f"].items()})
    raise ValueError(f"unknown entry type {t!r} in serialised data")


def encode(obj: Any) -> bytes:
    """Serialise nested dicts / tuples / lists of numpy arrays, sparse matrices, dataclasses and
    Python scalars to bytes: bit-exact, no pickle.

    Layout: ``TBSTATE1``, the length of a JSON header (8 bytes, little endian), the header (the
    object description plus dtype, shape and offset of every array), then the raw array data.
    """
    arrays: dict[str, np.ndarray] = {}
    desc = _encode(obj, arrays)
    table, chunks, offset = {}, [], 0
    for key, a in arrays.items():
        a = a if a.flags.c_contiguous else a.copy(order="C")  # (ascontiguousarray turns 0-d into 1-d)
        if a.dtype.hasobject:
            raise TypeError(f"cannot serialise an object array ({key})")
        table[key] = [a.dtype.str, list(a.shape), offset]
        chunks.append(a.tobytes())
        offset += a.nbytes
    header = json.dumps({"desc": desc, "arrays": table}).encode("utf-8")
    return b"".join([_MAGIC, len(header).to_bytes(8, "little"), header, *chunks])


def decode(data: bytes, classes: dict[str, type] | None = None) -> Any:
    """Inverse of :func:`encode`; dataclasses are rebuilt from ``classes`` (name -> class)."""
    data = bytes(data)
    if not data.startswith(_MAGIC) or len(data) < len(_MAGIC) + 8:
        raise ValueError("not a trainbridge FMU state (bad header)")
    n = int.from_bytes(data[len(_MAGIC) : len(_MAGIC) + 8], "little")
    start = len(_MAGIC) + 8 + n
    head = json.loads(data[len(_MAGIC) + 8 : start].decode("utf-8"))
    arrays = {}
    for key, (dtype, shape, offset) in head["arrays"].items():
        dt = np.dtype(dtype)
        count = int(np.prod(shape, dtype=np.int64))
        arrays[key] = np.frombuffer(data, dtype=dt, count=count, offset=start + offset).reshape(shape).copy()
    return _decode(head["desc"], arrays, classes or {})


def write_bridge(bridge: Any, path: Path) -> None:
    """Write a ``LinearBridge`` (with its ``Structure``) to ``path`` (compressed ``npz``)."""
    arrays: dict[str, np.ndarray] = {}
    desc = _encode(bridge, arrays)
    np.savez_compressed(path, __desc__=np.frombuffer(json.dumps(desc).encode("utf-8"), dtype=np.uint8), **arrays)


def read_bridge(path: Path, models: Any) -> Any:
    """Read a bridge written by :func:`write_bridge`.

    Parameters
    ----------
    path : Path
        The ``npz`` file.
    models : module
        The ``trainbridge.models`` package (in an FMU: its vendored copy), whose ``structure`` and
        ``bridge`` modules hold the dataclasses to rebuild.
    """
    classes = {}
    for mod in (models.bridge.structure, models.bridge.linear):
        classes.update({n: c for n, c in vars(mod).items() if isinstance(c, type) and dataclasses.is_dataclass(c)})
    with np.load(Path(path), allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    desc = json.loads(arrays.pop("__desc__").tobytes().decode("utf-8"))
    return _decode(desc, arrays, classes)
