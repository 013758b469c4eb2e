"""The vehicles of a scenario: ``[[train.vehicles]]``, ``[trains.<name>]``, built-in models and user FMUs.

A vehicle table is a built-in model (``model = "car_10dof"``, ...) or a user's vehicle FMU
(``fmu = "my_wagon.fmu"``); a list may mix them in any order. A user FMU is described by the FMU
itself (its axles, their positions and static loads are read from it at initialisation,
:mod:`.vehicle_fmus`); what the scenario states of it (``n_axles``, ``static_loads``) is
checked against what the FMU reports.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from trainbridge.fmus.interface import VERSION_PARAMETER

from .errors import ScenarioError
from .schema import (
    CAR_KEYS,
    CAR_PRESETS,
    TRAIN_MODELS,
    TRAIN_PRESETS,
    VEHICLE_MODELS,
    Table,
)

#: Most vehicles in one train.
MAX_VEHICLES = 200
#: Most axles of a train: the contact system (axles x axles) is solved densely every step.
MAX_AXLES = 256
#: Longest car or point vehicle, m.
MAX_VEHICLE_LENGTH = 1000.0
#: Upper bounds (and units) of custom car data: far beyond any rail vehicle, to keep the numerics finite.
CAR_BOUNDS = {"m_v": (1e7, "kg"), "I_v": (1e10, "kg m^2"), "m_f": (1e7, "kg"), "I_f": (1e10, "kg m^2"),
              "m_w": (1e7, "kg"), "k_1": (1e12, "N/m"), "c_1": (1e10, "N s/m"), "k_2": (1e12, "N/m"),
              "c_2": (1e10, "N s/m"), "l_1": (MAX_VEHICLE_LENGTH, "m"), "l_2": (MAX_VEHICLE_LENGTH, "m"),
              "l_3": (MAX_VEHICLE_LENGTH, "m")}
#: Largest static axle load a scenario may state, N.
MAX_AXLE_LOAD = 1e8
#: Parameters of a vehicle FMU that the master sets itself (from ``[train]`` and ``[solver]``).
MASTER_PARAMETERS = ("x0", "speed", "dt", VERSION_PARAMETER)
#: The keys of a user-FMU vehicle in a resolved scenario, in order (None: not stated).
FMU_VEHICLE_KEYS = ("fmu", "name", "length", "parameters", "n_axles", "static_loads", "compare_with")


def existing_file(t: Table, key: str, base_dir: Path | None, expected: str) -> str:
    """The resolved path of the file named by ``t[key]`` (relative to ``base_dir``, the scenario's folder)."""
    path = t.string(key, path=True)
    p = Path(path)
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    if not p.is_file():
        raise ScenarioError(t._p(key), path, expected)
    return str(p.resolve())


def fmu_parameter_values(value: Any, path: str, reserved: tuple[str, ...] = ()) -> dict[str, Any]:
    """A table ``{name = value}`` of FMU parameter values: finite numbers, booleans or strings."""
    if not isinstance(value, Mapping):
        raise ScenarioError(path, value, "a table {name = value} of FMU parameter values")
    out = {}
    for name, v in value.items():
        if name in reserved:
            raise ScenarioError(f"{path}.{name}", v, f"a parameter the master does not set itself ({', '.join(reserved)} "
                                "come from [train] and [solver])")
        if isinstance(v, (list, dict)) or (isinstance(v, float) and not math.isfinite(v)):
            raise ScenarioError(f"{path}.{name}", v, "a finite number, boolean or string")
        out[str(name)] = v
    return out


def built_in_vehicle(t: Table, default_damping_case: int) -> dict:
    """A built-in vehicle model: a car (preset or data), a simplified car or a point vehicle."""
    model = t.choice("model", VEHICLE_MODELS)
    out: dict[str, Any] = {"model": model}
    if model in TRAIN_MODELS:
        preset = t.choice("preset", CAR_PRESETS, None)
        if preset is not None:
            out["preset"] = preset
            out["damping_case"] = t.integer("damping_case", default_damping_case, low=1, high=3)
        else:
            for k in CAR_KEYS:
                optional = k in ("c_1", "c_2")
                low_open = k not in ("c_1", "c_2")
                v = t.number(k, 0.0 if optional else ..., low=0, low_open=low_open, high=CAR_BOUNDS[k][0],
                             unit=CAR_BOUNDS[k][1])
                out[k] = v
            if t.has("rayleigh_alpha") or t.has("rayleigh_beta"):
                out["rayleigh_alpha"] = t.number("rayleigh_alpha", 0.0, low=0, unit="1/s")
                out["rayleigh_beta"] = t.number("rayleigh_beta", 0.0, low=0, unit="s")
            if out["l_2"] >= out["l_1"] or out["l_1"] + out["l_2"] > out["l_3"]:
                raise ScenarioError(f"{t.path}.l_1", out["l_1"], "axle base l_2 < bogie spacing l_1 and l_1 + l_2 <= body length l_3")
    elif model == "sprung_mass":
        out["mass"] = t.number("mass", low=0, low_open=True, high=1e7, unit="kg")
        out["wheel_mass"] = t.number("wheel_mass", 0.0, low=0, high=1e7, unit="kg")
        out["stiffness"] = t.number("stiffness", low=0, low_open=True, high=1e12, unit="N/m")
        out["damping"] = t.number("damping", 0.0, low=0, high=1e10, unit="N s/m")
    elif model == "moving_mass":
        out["mass"] = t.number("mass", low=0, low_open=True, high=1e7, unit="kg")
    elif model == "moving_force":
        out["force"] = t.number("force", low=0, low_open=True, high=1e9, unit="N")
    if model in ("sprung_mass", "moving_mass", "moving_force"):
        out["length"] = t.number("length", 0.0, low=0, high=MAX_VEHICLE_LENGTH, unit="m")
    t.done()
    return out


def fmu_vehicle(t: Table, default_damping_case: int, base_dir: Path | None) -> dict:
    """A user's vehicle FMU: the file, its parameter values, and what the scenario states of it.

    ``length`` (m) is the distance from its leading axle to the front end of the next vehicle
    (the FMU knows its axles, not its body); ``n_axles`` and ``static_loads`` (N), if stated,
    must agree with what the FMU reports; ``compare_with`` is an equivalent built-in vehicle
    for ``trainbridge compare`` (the coupled solver cannot take a black box).
    """
    out: dict[str, Any] = {"fmu": existing_file(t, "fmu", base_dir, "an existing vehicle FMU file (.fmu)")}
    out["name"] = t.string("name", None)
    out["length"] = t.number("length", None, low=0, high=MAX_VEHICLE_LENGTH, unit="m")
    out["parameters"] = fmu_parameter_values(t.raw("parameters", {}), f"{t.path}.parameters", MASTER_PARAMETERS)
    out["n_axles"] = t.integer("n_axles", None, low=1, high=MAX_AXLES)
    out["static_loads"] = t.number_list("static_loads", None, low=0, low_open=True, high=MAX_AXLE_LOAD, unit="N")
    if out["n_axles"] is not None and out["static_loads"] is not None and len(out["static_loads"]) != out["n_axles"]:
        raise ScenarioError(f"{t.path}.static_loads", out["static_loads"],
                            f"one load per axle: n_axles = {out['n_axles']} numbers (N)")
    if t.has("compare_with"):
        ct = t.table("compare_with")
        if ct.has("fmu"):
            raise ScenarioError(f"{ct.path}.fmu", ct.raw("fmu"), "a built-in vehicle model (model = ...) to compare with")
        out["compare_with"] = built_in_vehicle(ct, default_damping_case)
    else:
        t.seen.add("compare_with")
        out["compare_with"] = None
    t.done()
    return out


def vehicle(t: Table, default_damping_case: int, base_dir: Path | None = None) -> dict:
    """One vehicle table: a user FMU (``fmu = ...``) or a built-in model (``model = ...``)."""
    if t.has("fmu"):
        if t.has("model"):
            raise ScenarioError(f"{t.path}.model", t.raw("model"), "either model (a built-in vehicle) or fmu (your own), not both")
        return fmu_vehicle(t, default_damping_case, base_dir)
    return built_in_vehicle(t, default_damping_case)


def is_fmu_vehicle(v: Mapping[str, Any]) -> bool:
    """Whether a resolved vehicle table is a user's vehicle FMU."""
    return "fmu" in v


def _axles(v: Mapping[str, Any]) -> int:
    """The axles of a resolved vehicle as far as the scenario knows them (a user FMU: its stated count, or 1)."""
    if is_fmu_vehicle(v):
        return v["n_axles"] or 1
    m = v["model"]
    return 4 if m in TRAIN_MODELS or m.endswith("4axle") else 2 if m.endswith("2axle") else 1


def vehicle_list(t: Table, key: str, default_damping_case: int, base_dir: Path | None) -> list[dict]:
    """The non-empty list ``t[key]`` of vehicle tables, front to back."""
    path = f"{t.path}.{key}" if t.path else key
    v = t.raw(key)
    if not isinstance(v, list) or not v:
        raise ScenarioError(path, v, "a non-empty list of vehicle tables")
    if len(v) > MAX_VEHICLES:
        raise ScenarioError(path, f"<{len(v)} vehicles>", f"at most {MAX_VEHICLES} vehicles")
    out = [vehicle(Table(x, f"{path}[{k}]"), default_damping_case, base_dir) for k, x in enumerate(v)]
    axles = sum(_axles(x) for x in out)
    if axles > MAX_AXLES:
        raise ScenarioError(path, f"<{len(v)} vehicles, {axles} axles>",
                            f"at most {MAX_AXLES} axles (the contact system is solved densely every step)")
    for k, x in enumerate(out[:-1]):
        if is_fmu_vehicle(x) and x["length"] is None:
            raise ScenarioError(f"{path}[{k}].length", "<missing>", "the distance (m) from this FMU vehicle's leading axle "
                                "to the front end of the next vehicle: an FMU does not know its body")
    return out


def trains_table(t: Table, default_damping_case: int, base_dir: Path | None) -> dict[str, dict]:
    """``[trains.<name>]``: trains a study group may name beside the presets, each a vehicle list."""
    out = {}
    for name in list(t.data):
        tt = t.table(name)
        if name in TRAIN_PRESETS or name.startswith("hslm_"):
            raise ScenarioError(tt.path, name, f"a name that is not a preset train ({', '.join(TRAIN_PRESETS)}, hslm_*)")
        Table({"name": name}, tt.path).string("name")  # names become CSV cells and titles
        out[name] = {"vehicles": vehicle_list(tt, "vehicles", default_damping_case, base_dir)}
        tt.done()
    t.done()
    return out
