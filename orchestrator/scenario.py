"""Scenario files (TOML): schema, loading and validation at the boundary.

Every problem is reported as one :class:`ScenarioError` naming the key path, the value and what
was expected. :func:`validate` resolves a scenario into plain nested dicts with every default
filled in (the *resolved* scenario, written back into each run's ``summary.json``);
:func:`load` reads a scenario file and returns it typed, once, as the frozen
:class:`~.spec.Scenario` that the runs and studies use.
"""
from __future__ import annotations

import math
import stat
import tomllib
from collections.abc import Mapping
from dataclasses import replace
from importlib import resources
from pathlib import Path
from typing import Any

from .cable_stayed_schema import cable_stayed_table
from .errors import ScenarioError
from .schema import (
    ACCELERATIONS,
    BRIDGE_PRESETS,
    CONTACTS,
    HSLM_MODELS,
    HSLM_PRESETS,
    INTEGRATORS,
    INTERPOLATIONS,
    IRREGULARITY_KINDS,
    MAX_SPEED_KMH,
    METHODS,
    PSD_SPECTRA,
    REDUCTIONS,
    SCHEMES,
    TRAIN_MODELS,
    TRAIN_PRESETS,
    VEHICLE_MODELS,
    Table,
)
from .spec import FmuSpec, OutputSpec, ReductionSpec, Scenario, SolverSpec
from .study_schema import validate_study
from .train_schema import existing_file, is_fmu_vehicle, trains_table, vehicle_list

__all__ = ["METHODS", "ScenarioError", "load", "shipped_scenarios", "validate"]

#: Largest scenario file read, bytes.
MAX_SCENARIO_BYTES = 5_000_000
#: Most output points (and cables) monitored in one run.
MAX_POINTS = 200


# ----------------------------------------------------------------------------- sections
def _bridge(t: Table, base_dir: Path | None = None) -> dict:
    if t.has("file"):  # a user's bridge, in the bridge file schema
        if t.has("preset"):
            raise ScenarioError(f"{t.path}.preset", t.raw("preset"), "either preset or file, not both")
        from .bridge_file import load as load_bridge_file

        path = existing_file(t, "file", base_dir, "an existing bridge file (.json or .toml) in the bridge schema")
        preset, out = "file", {"preset": "file", "file": path}
        own_damping = load_bridge_file(path).damping
    else:
        preset = t.choice("preset", BRIDGE_PRESETS)
        out = {"preset": preset}
        own_damping = None
    if preset == "simple_beam":
        out["span"] = t.number("span", low=0, low_open=True, high=5000.0, unit="m")
    elif preset == "continuous_beam":
        out["spans"] = t.number_list("spans", low=0, low_open=True, high=5000.0, unit="m")
        if len(out["spans"]) > 100:
            raise ScenarioError(f"{t.path}.spans", f"<{len(out['spans'])} spans>", "at most 100 spans")
    elif preset == "cable_stayed":
        out.update(cable_stayed_table(t))
    if preset not in ("paper", "file", "cable_stayed"):
        out["elements"] = t.integer("elements", 20, low=1, high=2000)
        n_spans = len(out.get("spans", [0]))
        if out["elements"] * n_spans > 2000:  # the deck-restricted inverse is dense: (3 n) x (2 n) floats
            raise ScenarioError(f"{t.path}.elements", out["elements"],
                                f"at most 2000 elements in all ({n_spans} spans x {out['elements']} elements per span)")
        # bounds far outside any bridge, to keep the numerics meaningful
        out["E"] = t.number("E", low=1e6, high=1e13, unit="Pa")
        out["I"] = t.number("I", low=1e-8, high=1e6, unit="m^4")
        out["A"] = t.number("A", 1.0, low=1e-6, high=1e5, unit="m^2")
        out["mass_per_length"] = t.number("mass_per_length", low=1.0, high=1e7, unit="kg/m")
    d = t.table("damping")
    forms = [k for k in ("damping_case", "rayleigh_alpha", "damping_ratios", "ratio") if d.has(k)]
    if d.has("rayleigh_beta") and "rayleigh_alpha" not in forms:
        forms.append("rayleigh_alpha")
    if len(forms) > 1:
        raise ScenarioError(f"{d.path}.{forms[1]}", d.data[forms[1]] if forms[1] in d.data else None,
                            "only one of damping_case, rayleigh_alpha/rayleigh_beta, damping_ratios or ratio")
    damping: dict[str, Any]
    if "damping_case" in forms or (not forms and preset == "paper"):
        if preset not in ("paper", "cable_stayed") and "damping_case" in forms:
            raise ScenarioError(f"{d.path}.damping_case", d.data["damping_case"], "damping_case only with preset = 'paper' (Table 3)")
        damping = {"damping_case": d.integer("damping_case", 1, low=1, high=3)}
    elif "rayleigh_alpha" in forms:
        damping = {"rayleigh_alpha": d.number("rayleigh_alpha", 0.0, low=0, unit="1/s"),
                   "rayleigh_beta": d.number("rayleigh_beta", 0.0, low=0, unit="s")}
    elif "damping_ratios" in forms:
        damping = {"damping_ratios": d.number_list("damping_ratios", length=2, low=0, high=1)}
    elif "ratio" in forms:  # a code check's one ratio for every mode (models/bridge/damping.py)
        damping = {"ratio": d.number("ratio", low=0, high=0.5, unit="-")}
    elif own_damping is not None:  # the bridge file's own
        damping = dict(own_damping)
    else:
        damping = {"rayleigh_alpha": 0.0, "rayleigh_beta": 0.0}
    d.known("damping_case", "rayleigh_alpha", "rayleigh_beta", "damping_ratios")
    d.done()
    out["damping"] = damping
    reduction = _reduction(t)
    if reduction["kind"] != "none":  # the full model's scenarios (and their run ids) stay as they were
        out["reduction"] = reduction
    t.done()
    return out


def set_contact(scenario: Scenario | Mapping[str, Any], law: str) -> Scenario:
    """``--contact``: the scenario with this contact law for its run, or for every run of its study."""
    if law not in CONTACTS:
        raise ScenarioError("--contact", law, f"one of {list(CONTACTS)}")
    s = Scenario.of(scenario)
    if law != "bilateral" and s.solver.integrator != "newmark":
        raise ScenarioError("--contact", law, "integrator = 'newmark' in [solver] (a flying wheel is integrated by "
                            "Newmark)")
    s = replace(s, solver=replace(s.solver, contact=law))
    if s.study is None:
        return s
    groups = tuple(replace(g, contacts=(law,)) for g in s.study.groups)
    return replace(s, study=replace(s.study, groups=groups))


def set_reduction(scenario: Scenario | Mapping[str, Any], kind: str) -> Scenario:
    """``--reduction``: the scenario with the full model (``"none"``) or the modal bridge at its default cutoff."""
    if kind not in REDUCTIONS:
        raise ScenarioError("--reduction", kind, f"one of {list(REDUCTIONS)}")
    s = Scenario.of(scenario)
    return replace(s, bridge=replace(s.bridge, reduction=None if kind == "none" else ReductionSpec(kind)))


def _reduction(t: Table) -> dict:
    """``reduction = "none" | "modal"`` with ``modes`` or ``cutoff_hz`` and ``static_correction``."""
    kind = t.choice("reduction", REDUCTIONS, "none")
    if kind != "modal":
        for k in ("modes", "cutoff_hz", "static_correction"):
            if t.has(k):
                raise ScenarioError(f"{t.path}.{k}", t.data[k], "only with reduction = 'modal'")
        return {"kind": kind}
    out = {"kind": kind, "modes": t.integer("modes", None, low=1, high=2000),
           "cutoff_hz": t.number("cutoff_hz", None, low=0, low_open=True, high=1e4, unit="Hz"),
           "static_correction": t.boolean("static_correction", True)}
    if out["modes"] is not None and out["cutoff_hz"] is not None:
        raise ScenarioError(f"{t.path}.cutoff_hz", out["cutoff_hz"], "either modes or cutoff_hz, not both")
    return out


def _train(t: Table, bridge: dict, base_dir: Path | None) -> dict:
    out: dict[str, Any] = {"speed_kmh": t.number("speed_kmh", low=0, high=MAX_SPEED_KMH, low_open=True, unit="km/h")}
    bridge_case = bridge["damping"].get("damping_case", 1)
    out["damping_case"] = t.integer("damping_case", bridge_case, low=1, high=3)
    out["start_x"] = t.number("start_x", 0.0, low=-1e5, high=0.0, unit="m")
    has_vehicles = t.has("vehicles")
    if has_vehicles and (t.has("preset") or t.has("model")):
        raise ScenarioError(f"{t.path}.vehicles", "...", "either preset (+ model) or an explicit vehicles list, not both")
    if has_vehicles:
        out["vehicles"] = vehicle_list(t, "vehicles", out["damping_case"], base_dir)
    else:
        out["preset"] = t.choice("preset", TRAIN_PRESETS + HSLM_PRESETS, "paper")
        if out["preset"] in HSLM_PRESETS:  # axle loads only: moving forces or moving masses
            out["model"] = t.choice("model", HSLM_MODELS, "moving_force")
            if out["preset"] == "hslm_b":
                out["hslm_b"] = _hslm_b(t, bridge)
        else:
            out["model"] = t.choice("model", TRAIN_MODELS, "car_10dof")
    t.done()
    return out


def _hslm_b(t: Table, bridge: dict) -> dict:
    """HSLM-B's ``{n, d}``: ``[train] hslm_b = { n, d }``, or Figure E.4 at a simple span it labels."""
    from trainbridge.models.eurocode.hslm import (
        HSLM_B_COUNTS,
        HSLM_B_SPACINGS,
        hslm_b_of_span,
    )

    if t.has("hslm_b"):
        h = t.table("hslm_b")
        out = {"n": h.integer("n", low=HSLM_B_COUNTS[0], high=HSLM_B_COUNTS[1]),
               "d": h.number("d", low=HSLM_B_SPACINGS[0], high=HSLM_B_SPACINGS[1], unit="m")}
        h.done()
        return out
    t.seen.add("hslm_b")
    if bridge["preset"] != "simple_beam":
        raise ScenarioError(f"{t.path}.hslm_b", "<missing>", "{ n, d } of EN 1991-2 Figure E.4 (HSLM-B is for "
                            "simple spans; its N and d depend on the span)")
    try:
        n, d = hslm_b_of_span(bridge["span"])
    except ValueError as exc:
        raise ScenarioError(f"{t.path}.hslm_b", "<missing>", f"{{ n, d }} of EN 1991-2 Figure E.4 ({exc})") from None
    return {"n": n, "d": d}


def _track(t: Table) -> dict:
    irr = t.table("irregularity")
    kind = irr.choice("kind", IRREGULARITY_KINDS, "none")
    out: dict[str, Any] = {"kind": kind}
    if kind == "sine":
        out["amplitude"] = irr.number("amplitude", 0.005, low=0, high=1.0, unit="m")
        out["wavelength"] = irr.number("wavelength", 11.5, low=0, low_open=True, high=1e4, unit="m")
    elif kind == "psd":
        out["spectrum"] = irr.choice("spectrum", PSD_SPECTRA)
        out["seed"] = irr.integer("seed", 0, low=0)
        # the number of harmonics grows as 1 / wavelength_min and its cost with its square
        out["wavelength_min"] = irr.number("wavelength_min", 1.0, low=0.25, unit="m")
        out["wavelength_max"] = irr.number("wavelength_max", 80.0, low=0, low_open=True, high=1000.0, unit="m")
        if out["wavelength_max"] <= out["wavelength_min"]:
            raise ScenarioError(f"{irr.path}.wavelength_max", out["wavelength_max"], f"more than wavelength_min = {out['wavelength_min']}")
    elif kind == "file":
        out["path"] = irr.string("path", path=True)
        out["interpolation"] = irr.choice("interpolation", INTERPOLATIONS, "cubic")
    irr.done()
    t.done()
    return {"irregularity": out}


def _solver(t: Table, method: str = SolverSpec.method) -> dict:
    """``[solver]``; ``method`` is the default method (a train with a vehicle FMU runs on the FMUs)."""
    d = SolverSpec()  # the defaults
    out = {
        "method": t.choice("method", METHODS, method),
        "integrator": t.choice("integrator", INTEGRATORS, d.integrator),
        "dt": t.number("dt", d.dt, low=0, high=1.0, low_open=True, unit="s"),
        "tail": t.number("tail", d.tail, low=0, high=600.0, unit="s"),
        "wilson_theta": t.number("wilson_theta", d.wilson_theta, low=1.37, high=2.0),
        "scheme": t.choice("scheme", SCHEMES, d.scheme),
        "acceleration": t.choice("acceleration", ACCELERATIONS, d.acceleration),
        "relaxation": t.number("relaxation", d.relaxation, low=0, high=1.0, low_open=True),
        "tolerance": t.number("tolerance", d.tolerance, low=0, high=1.0, low_open=True),
        "abs_tolerance": t.number("abs_tolerance", d.abs_tolerance, low=0, unit="N"),
        "max_iterations": t.integer("max_iterations", d.max_iterations, low=1, high=10000),
        "on_nonconvergence": t.choice("on_nonconvergence", ("fail", "accept"), d.on_nonconvergence),
        "iqn_reuse": t.integer("iqn_reuse", d.iqn_reuse, low=0, high=100),
    }
    if out["acceleration"] == "newton" and out["scheme"] != "gauss-seidel":
        raise ScenarioError(f"{t.path}.acceleration", "newton",
                            "'newton' with scheme 'gauss-seidel' (with 'jacobi' choose e.g. 'iqn-imvj')")
    contact = t.choice("contact", CONTACTS, d.contact)
    if contact != d.contact:  # bilateral scenarios (and their run ids) stay as they were
        out["contact"] = contact
        if out["integrator"] != "newmark":
            raise ScenarioError(f"{t.path}.integrator", out["integrator"],
                                "'newmark' with contact = 'unilateral' (a flying wheel is integrated by Newmark)")
    if out["method"] != "coupled" and out["integrator"] != "newmark":
        raise ScenarioError(f"{t.path}.integrator", out["integrator"],
                            "'newmark' with the iterative and explicit methods (the FMUs integrate with Newmark)")
    t.done()
    return out


def _output(t: Table, bridge: dict) -> dict:
    pts = t.raw("points", [])
    if not isinstance(pts, list):
        raise ScenarioError(f"{t.path}.points", pts, "a list of {name, x} tables ([[output.points]])")
    if len(pts) > MAX_POINTS:
        raise ScenarioError(f"{t.path}.points", f"<{len(pts)} points>", f"at most {MAX_POINTS} output points")
    points = []
    names = set()
    for k, p in enumerate(pts):
        pt = Table(p, f"{t.path}.points[{k}]")
        name = pt.string("name")
        if name in names:
            raise ScenarioError(f"{pt.path}.name", name, "a name not used by another point")
        names.add(name)
        points.append({"name": name, "x": pt.number("x", low=0, high=1e5, unit="m")})
        pt.done()
    cables = t.raw("cables", None)
    if cables is not None:
        if not isinstance(cables, list) or any(isinstance(c, bool) or not isinstance(c, int) or c < 1 for c in cables):
            raise ScenarioError(f"{t.path}.cables", cables, "a list of cable numbers (positive integers)")
        if len(set(cables)) != len(cables) or len(cables) > MAX_POINTS:
            raise ScenarioError(f"{t.path}.cables", cables, f"distinct cable numbers, at most {MAX_POINTS}")
    d = OutputSpec()  # the defaults
    out = {"points": points, "cables": cables,
           "history_every": t.integer("history_every", d.history_every, low=1, high=100000),
           "plot": t.boolean("plot", d.plot)}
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
    timeout = t.number("step_timeout_s", FmuSpec.step_timeout_s, low=0, high=86400, low_open=True, unit="s")
    t.done()
    out_d = {"vehicles": out, "parameters": extra, "slots": slots}
    if timeout != FmuSpec.step_timeout_s:  # scenarios without it (and their run ids) stay as they were
        out_d["step_timeout_s"] = timeout
    return out_d


def _check_user_fmus(scenario: dict) -> None:
    """``[fmus] vehicles`` must be used: by a co-simulation method and by a model the train has."""
    user = scenario["fmus"]["vehicles"]
    if not user:
        return
    groups = scenario.get("study", {}).get("groups", [])
    methods = {scenario["solver"]["method"]} | {m for g in groups for m in g["methods"]}
    model = sorted(user)[0]
    if methods == {"coupled"}:
        raise ScenarioError(f"fmus.vehicles.{model}", user[model],
                            "FMU files only with method 'iterative' or 'explicit' (this scenario runs the coupled solver only)")
    train = scenario.get("train", {})
    listed = list(train.get("vehicles") or []) + [v for tr in scenario.get("trains", {}).values() for v in tr["vehicles"]]
    used = {v["model"] for v in listed if not is_fmu_vehicle(v)}
    if "vehicles" not in train:
        used.add(train.get("model"))
    used |= {m for g in groups for m in g["models"]}
    used.discard(None)
    for model in sorted(user):
        if model not in used:
            raise ScenarioError(f"fmus.vehicles.{model}", user[model],
                                f"an FMU for a vehicle model this scenario's train uses ({sorted(used)})")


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
    out["bridge"] = _bridge(root.table("bridge", required=True), base_dir)
    if root.has("train"):
        out["train"] = _train(root.table("train"), out["bridge"], base_dir)
    if root.has("trains"):  # trains a study group may name beside the presets
        case = out["bridge"]["damping"].get("damping_case", 1)
        out["trains"] = trains_table(root.table("trains"), case, base_dir)
    out["track"] = _track(root.table("track"))
    irr = out["track"]["irregularity"]
    if irr["kind"] == "file":
        p = Path(irr["path"])
        if not p.is_absolute() and base_dir is not None:
            p = base_dir / p
        if not p.is_file():
            raise ScenarioError("track.irregularity.path", irr["path"], "an existing file with columns x, r (m)")
        irr["path"] = str(p.resolve())
    black_boxes = [k for k, v in enumerate(out.get("train", {}).get("vehicles") or []) if is_fmu_vehicle(v)]
    out["solver"] = _solver(root.table("solver"), "iterative" if black_boxes else SolverSpec.method)
    if black_boxes and out["solver"]["method"] == "coupled":
        raise ScenarioError("solver.method", "coupled", f"'iterative' or 'explicit': train.vehicles[{black_boxes[0]}] is a "
                            "vehicle FMU, a black box the coupled solver cannot take")
    out["output"] = _output(root.table("output"), out["bridge"])
    out["fmus"] = _fmus(root.table("fmus"), base_dir)
    if root.has("study"):
        out["study"] = validate_study(root.table("study"), SolverSpec.of(out["solver"]).contact, out.get("trains", {}),
                                      listed_train=bool(out.get("train", {}).get("vehicles")),
                                      irregularity=irr["kind"])
        if any("hslm_b" in g["trains"] for g in out["study"]["groups"]):  # N and d of the span, for every run
            tr = out.get("train", {})
            out["study"]["hslm_b"] = tr["hslm_b"] if "hslm_b" in tr else _hslm_b(Table({}, "train"), out["bridge"])
        uni = [g["name"] for g in out["study"]["groups"] if "unilateral" in g["contacts"]]
        if uni and out["solver"]["integrator"] != "newmark":
            raise ScenarioError("solver.integrator", out["solver"]["integrator"],
                                f"'newmark' for the unilateral contact of study group {uni[0]!r}")
    _check_user_fmus(out)
    root.done()
    if "trains" in out:  # last, as Scenario.as_dict writes it
        out["trains"] = out.pop("trains")
    return out


def shipped_scenarios() -> dict[str, Path]:
    """Scenario files shipped with the package, by name."""
    folder = resources.files("trainbridge.orchestrator") / "scenarios"
    return {Path(str(p)).stem: Path(str(p)) for p in folder.iterdir() if str(p).endswith(".toml")}


def load(source: str | Path, method: str | None = None) -> Scenario:
    """Load, validate and type a scenario file, or a shipped scenario by name (e.g. ``paper``).

    Parameters
    ----------
    source : str or Path
        A TOML file, or the name of a shipped scenario (:func:`shipped_scenarios`). Relative
        paths inside the file (a profile, FMU files) are taken from the file's folder.
    method : str, optional
        ``[solver] method`` given on the command line: it replaces the file's before validation
        (so that, e.g., ``[fmus]`` is accepted for a coupled scenario run with ``--method iterative``).

    Returns
    -------
    Scenario
        The resolved scenario, typed once (:class:`~.spec.Scenario`); its :meth:`~.spec.Scenario.as_dict`
        is :func:`validate`'s dict, the ``"scenario"`` of each run's ``summary.json``.

    Raises
    ------
    ScenarioError
        If the file is missing, not TOML, or invalid.
    """
    data, folder = _parse(source)
    if method is not None:
        solver = data.get("solver", {})
        if isinstance(solver, dict):  # anything else is reported by the validation as it is
            data = {**data, "solver": {**solver, "method": method}}
    return Scenario.of(validate(data, base_dir=folder))


def _parse(source: str | Path) -> tuple[dict[str, Any], Path]:
    """The parsed TOML of a scenario file (or a shipped scenario's) and the file's folder."""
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
        # a regular file of bounded size, checked before reading (a device or a FIFO never ends)
        if not stat.S_ISREG(path.stat().st_mode):
            raise ScenarioError("<file>", str(source), "a regular TOML file (not a device, FIFO or socket)")
        with open(path, "rb") as fh:
            raw = fh.read(MAX_SCENARIO_BYTES + 1)
        if len(raw) > MAX_SCENARIO_BYTES:
            raise ScenarioError("<file>", str(source), "a scenario file under 5 MB")
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise ScenarioError("<file>", str(source), "a UTF-8 text file in TOML format") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("<file>", str(source), f"valid TOML ({exc})") from None
    except RecursionError:
        raise ScenarioError("<file>", str(source), "TOML nested less deeply (arrays or tables within each other)") from None
    except OSError as exc:
        raise ScenarioError("<file>", str(source), f"a readable file ({exc.strerror})") from None
    if not data:
        raise ScenarioError("<file>", str(source), "a scenario with at least a [bridge] table")
    return data, path.parent

