"""Scenario files (TOML): schema, loading and validation at the boundary.

Every problem is reported as one :class:`ScenarioError` naming the key path, the value and what
was expected. Validated scenarios are plain nested dicts with every default filled in (the
*resolved* scenario, written back into each run's ``summary.json``).
"""
from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from .errors import ScenarioError
from .schema import (
    ACCELERATIONS,
    BRIDGE_PRESETS,
    CAR_KEYS,
    CAR_PRESETS,
    INTEGRATORS,
    IRREGULARITY_KINDS,
    MAX_SPEED_KMH,
    METHODS,
    PSD_SPECTRA,
    SCHEMES,
    TRAIN_MODELS,
    TRAIN_PRESETS,
    VEHICLE_MODELS,
    Table,
)
from .study_schema import validate_study

__all__ = ["ScenarioError", "METHODS", "validate", "load", "shipped_scenarios"]


# ----------------------------------------------------------------------------- sections
def _bridge(t: Table) -> dict:
    preset = t.choice("preset", BRIDGE_PRESETS)
    out: dict[str, Any] = {"preset": preset}
    if preset == "simple_beam":
        out["span"] = t.number("span", low=0, low_open=True, high=5000.0, unit="m")
    elif preset == "continuous_beam":
        out["spans"] = t.number_list("spans", low=0, low_open=True, high=5000.0, unit="m")
        if len(out["spans"]) > 100:
            raise ScenarioError(f"{t.path}.spans", f"<{len(out['spans'])} spans>", "at most 100 spans")
    if preset != "paper":
        out["elements"] = t.integer("elements", 20, low=1, high=2000)
        # bounds far outside any bridge, to keep the numerics meaningful
        out["E"] = t.number("E", low=1e6, high=1e13, unit="Pa")
        out["I"] = t.number("I", low=1e-8, high=1e6, unit="m^4")
        out["A"] = t.number("A", 1.0, low=1e-6, high=1e5, unit="m^2")
        out["mass_per_length"] = t.number("mass_per_length", low=1.0, high=1e7, unit="kg/m")
    d = t.table("damping")
    forms = [k for k in ("damping_case", "rayleigh_alpha", "damping_ratios") if d.has(k)]
    if d.has("rayleigh_beta") and "rayleigh_alpha" not in forms:
        forms.append("rayleigh_alpha")
    if len(forms) > 1:
        raise ScenarioError(f"{d.path}.{forms[1]}", d.data[forms[1]] if forms[1] in d.data else None,
                            "only one of damping_case, rayleigh_alpha/rayleigh_beta or damping_ratios")
    damping: dict[str, Any]
    if "damping_case" in forms or (not forms and preset == "paper"):
        if preset != "paper" and "damping_case" in forms:
            raise ScenarioError(f"{d.path}.damping_case", d.data["damping_case"], "damping_case only with preset = 'paper' (Table 3)")
        damping = {"damping_case": d.integer("damping_case", 1, low=1, high=3)}
    elif "rayleigh_alpha" in forms:
        damping = {"rayleigh_alpha": d.number("rayleigh_alpha", 0.0, low=0, unit="1/s"),
                   "rayleigh_beta": d.number("rayleigh_beta", 0.0, low=0, unit="s")}
    elif "damping_ratios" in forms:
        damping = {"damping_ratios": d.number_list("damping_ratios", length=2, low=0, high=1)}
    else:
        damping = {"rayleigh_alpha": 0.0, "rayleigh_beta": 0.0}
    d.done()
    out["damping"] = damping
    t.done()
    return out


def _vehicle(t: Table, default_damping_case: int) -> dict:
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
                v = t.number(k, 0.0 if optional else ..., low=0, low_open=low_open)
                out[k] = v
            if t.has("rayleigh_alpha") or t.has("rayleigh_beta"):
                out["rayleigh_alpha"] = t.number("rayleigh_alpha", 0.0, low=0, unit="1/s")
                out["rayleigh_beta"] = t.number("rayleigh_beta", 0.0, low=0, unit="s")
            if out["l_2"] >= out["l_1"] or out["l_1"] + out["l_2"] > out["l_3"]:
                raise ScenarioError(f"{t.path}.l_1", out["l_1"], "axle base l_2 < bogie spacing l_1 and l_1 + l_2 <= body length l_3")
    elif model == "sprung_mass":
        out["mass"] = t.number("mass", low=0, low_open=True, unit="kg")
        out["wheel_mass"] = t.number("wheel_mass", 0.0, low=0, unit="kg")
        out["stiffness"] = t.number("stiffness", low=0, low_open=True, unit="N/m")
        out["damping"] = t.number("damping", 0.0, low=0, unit="N s/m")
    elif model == "moving_mass":
        out["mass"] = t.number("mass", low=0, low_open=True, unit="kg")
    elif model == "moving_force":
        out["force"] = t.number("force", low=0, low_open=True, unit="N")
    if model in ("sprung_mass", "moving_mass", "moving_force"):
        out["length"] = t.number("length", 0.0, low=0, unit="m")
    t.done()
    return out


def _train(t: Table, bridge: dict) -> dict:
    out: dict[str, Any] = {"speed_kmh": t.number("speed_kmh", low=0, high=MAX_SPEED_KMH, low_open=True, unit="km/h")}
    bridge_case = bridge["damping"].get("damping_case", 1)
    out["damping_case"] = t.integer("damping_case", bridge_case, low=1, high=3)
    out["start_x"] = t.number("start_x", 0.0, high=0.0, unit="m")
    has_vehicles = t.has("vehicles")
    if has_vehicles and (t.has("preset") or t.has("model")):
        raise ScenarioError(f"{t.path}.vehicles", "...", "either preset (+ model) or an explicit vehicles list, not both")
    if has_vehicles:
        v = t.raw("vehicles")
        if not isinstance(v, list) or not v:
            raise ScenarioError(f"{t.path}.vehicles", v, "a non-empty list of vehicle tables")
        if len(v) > 200:
            raise ScenarioError(f"{t.path}.vehicles", f"<{len(v)} vehicles>", "at most 200 vehicles")
        out["vehicles"] = [_vehicle(Table(x, f"{t.path}.vehicles[{k}]"), out["damping_case"]) for k, x in enumerate(v)]
    else:
        out["preset"] = t.choice("preset", TRAIN_PRESETS, "paper")
        out["model"] = t.choice("model", TRAIN_MODELS, "car_10dof")
    t.done()
    return out


def _track(t: Table) -> dict:
    irr = t.table("irregularity")
    kind = irr.choice("kind", IRREGULARITY_KINDS, "none")
    out: dict[str, Any] = {"kind": kind}
    if kind == "sine":
        out["amplitude"] = irr.number("amplitude", 0.005, low=0, high=1.0, unit="m")
        out["wavelength"] = irr.number("wavelength", 11.5, low=0, low_open=True, unit="m")
    elif kind == "psd":
        out["spectrum"] = irr.choice("spectrum", PSD_SPECTRA)
        out["seed"] = irr.integer("seed", 0, low=0)
        out["wavelength_min"] = irr.number("wavelength_min", 1.0, low=0, low_open=True, unit="m")
        out["wavelength_max"] = irr.number("wavelength_max", 80.0, low=0, low_open=True, unit="m")
        if out["wavelength_max"] <= out["wavelength_min"]:
            raise ScenarioError(f"{irr.path}.wavelength_max", out["wavelength_max"], f"more than wavelength_min = {out['wavelength_min']}")
    elif kind == "file":
        out["path"] = irr.string("path")
    irr.done()
    t.done()
    return {"irregularity": out}


def _solver(t: Table) -> dict:
    out = {
        "method": t.choice("method", METHODS, "coupled"),
        "integrator": t.choice("integrator", INTEGRATORS, "newmark"),
        "dt": t.number("dt", 0.005, low=0, high=1.0, low_open=True, unit="s"),
        "tail": t.number("tail", 0.0, low=0, high=600.0, unit="s"),
        "wilson_theta": t.number("wilson_theta", 1.4, low=1.37, high=2.0),
        "scheme": t.choice("scheme", SCHEMES, "gauss-seidel"),
        "acceleration": t.choice("acceleration", ACCELERATIONS, "newton"),
        "relaxation": t.number("relaxation", 0.5, low=0, high=1.0, low_open=True),
        "tolerance": t.number("tolerance", 1e-8, low=0, high=1.0, low_open=True),
        "abs_tolerance": t.number("abs_tolerance", 1e-6, low=0, unit="N"),
        "max_iterations": t.integer("max_iterations", 50, low=1, high=10000),
        "on_nonconvergence": t.choice("on_nonconvergence", ("fail", "accept"), "fail"),
        "iqn_reuse": t.integer("iqn_reuse", 8, low=0, high=100),
    }
    if out["acceleration"] == "newton" and out["scheme"] != "gauss-seidel":
        raise ScenarioError(f"{t.path}.acceleration", "newton",
                            "'newton' with scheme 'gauss-seidel' (with 'jacobi' choose e.g. 'iqn-imvj')")
    if out["method"] != "coupled" and out["integrator"] != "newmark":
        raise ScenarioError(f"{t.path}.integrator", out["integrator"],
                            "'newmark' with the iterative and explicit methods (the FMUs integrate with Newmark)")
    t.done()
    return out


def _output(t: Table, bridge: dict) -> dict:
    pts = t.raw("points", [])
    if not isinstance(pts, list):
        raise ScenarioError(f"{t.path}.points", pts, "a list of {name, x} tables ([[output.points]])")
    points = []
    names = set()
    for k, p in enumerate(pts):
        pt = Table(p, f"{t.path}.points[{k}]")
        name = pt.string("name")
        if name in names:
            raise ScenarioError(f"{pt.path}.name", name, "a name not used by another point")
        names.add(name)
        points.append({"name": name, "x": pt.number("x", low=0, unit="m")})
        pt.done()
    cables = t.raw("cables", None)
    if cables is not None:
        if not isinstance(cables, list) or any(isinstance(c, bool) or not isinstance(c, int) or c < 1 for c in cables):
            raise ScenarioError(f"{t.path}.cables", cables, "a list of cable numbers (positive integers)")
    out = {"points": points, "cables": cables, "history_every": t.integer("history_every", 1, low=1, high=100000),
           "plot": t.boolean("plot", True)}
    t.done()
    return out


def _fmus(t: Table, base_dir: Path | None) -> dict:
    """``[fmus]``: FMU files replacing the shipped vehicle FMUs, extra parameters, slot count K."""
    v = t.raw("vehicles", {})
    if not isinstance(v, Mapping):
        raise ScenarioError(f"{t.path}.vehicles", v, "a table {model = \"file.fmu\"}")
    out = {}
    for model, path in v.items():
        key = f"{t.path}.vehicles.{model}"
        if model not in VEHICLE_MODELS:
            raise ScenarioError(key, model, f"a vehicle model type from {list(VEHICLE_MODELS)}")
        if not isinstance(path, str) or not path:
            raise ScenarioError(key, path, "the path of an FMU file")
        p = Path(path)
        if not p.is_absolute() and base_dir is not None:
            p = base_dir / p
        if not p.is_file():
            raise ScenarioError(key, path, "an existing FMU file implementing the vehicle interface")
        out[model] = str(p.resolve())
    params = t.raw("parameters", {})
    if not isinstance(params, Mapping) or not all(isinstance(v, Mapping) for v in params.values()):
        raise ScenarioError(f"{t.path}.parameters", params, "a table {instance = {name = value}} of extra FMU parameters")
    extra = {}
    for inst, table in params.items():
        for name, value in table.items():
            if isinstance(value, (list, dict)) or (isinstance(value, float) and not math.isfinite(value)):
                raise ScenarioError(f"{t.path}.parameters.{inst}.{name}", value, "a finite number, boolean or string")
        extra[inst] = dict(table)
    slots = t.integer("slots", None, low=1, high=10000)
    t.done()
    return {"vehicles": out, "parameters": extra, "slots": slots}


def validate(data: Mapping[str, Any], base_dir: Path | None = None) -> dict:
    """Validate a parsed scenario and return it resolved (every default filled in).

    Raises
    ------
    ScenarioError
        The first problem found, naming its key path.
    """
    root = Table(data, "")
    out: dict[str, Any] = {"name": root.string("name", "scenario")}
    out["gravity"] = root.number("gravity", 9.81, low=0, high=100, low_open=True, unit="m/s^2")
    out["bridge"] = _bridge(root.table("bridge", required=True))
    if root.has("train"):
        out["train"] = _train(root.table("train"), out["bridge"])
    out["track"] = _track(root.table("track"))
    irr = out["track"]["irregularity"]
    if irr["kind"] == "file":
        p = Path(irr["path"])
        if not p.is_absolute() and base_dir is not None:
            p = base_dir / p
        if not p.is_file():
            raise ScenarioError("track.irregularity.path", irr["path"], "an existing file with columns x, r (m)")
        irr["path"] = str(p.resolve())
    out["solver"] = _solver(root.table("solver"))
    out["output"] = _output(root.table("output"), out["bridge"])
    out["fmus"] = _fmus(root.table("fmus"), base_dir)
    if root.has("study"):
        out["study"] = validate_study(root.table("study"))
    root.done()
    return out


def shipped_scenarios() -> dict[str, Path]:
    """Scenario files shipped with the package, by name."""
    folder = resources.files("trainbridge.orchestrator") / "scenarios"
    return {Path(str(p)).stem: Path(str(p)) for p in folder.iterdir() if str(p).endswith(".toml")}


def load(source: str | Path) -> dict:
    """Load and validate a scenario file, or a shipped scenario by name (e.g. ``paper``).

    Raises
    ------
    ScenarioError
        If the file is missing, not TOML, or invalid.
    """
    path = Path(source)
    if not path.exists():
        shipped = shipped_scenarios()
        if str(source) in shipped:
            path = shipped[str(source)]
        else:
            raise ScenarioError("<file>", str(source), f"an existing TOML file or a shipped scenario name {sorted(shipped)}")
    if path.is_dir():
        raise ScenarioError("<file>", str(source), "a TOML file, not a folder")
    try:
        raw = path.read_bytes()
        if len(raw) > 5_000_000:
            raise ScenarioError("<file>", str(source), "a scenario file under 5 MB")
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise ScenarioError("<file>", str(source), "a UTF-8 text file in TOML format") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("<file>", str(source), f"valid TOML ({exc})") from None
    except OSError as exc:
        raise ScenarioError("<file>", str(source), f"a readable file ({exc.strerror})") from None
    if not data:
        raise ScenarioError("<file>", str(source), "a scenario with at least a [bridge] table")
    return validate(data, base_dir=path.parent)
