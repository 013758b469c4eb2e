"""The ``[study]`` table of a scenario: speeds, groups of damping cases, trains, models and methods."""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .errors import ScenarioError
from .schema import (
    CONTACTS,
    HSLM_MODELS,
    HSLM_PRESETS,
    METHODS,
    TRAIN_MODELS,
    TRAIN_PRESETS,
    Table,
)
from .spec import STUDY_KINDS, EnCheckSpec, StudySpec
from .study_seeds import group_seeds, study_fractile
from .train_schema import is_fmu_vehicle


def _speeds(t: Table, key: str, default: Any = ...) -> list[float] | None:
    v = t.raw(key, None)
    path = f"{t.path}.{key}"
    if v is None:
        if default is ...:
            raise ScenarioError(path, "<missing>", "a list of speeds in km/h or a table {start, stop, step}")
        return default
    if isinstance(v, dict):
        r = Table(v, path)
        start = r.number("start", 0.0, low=0, high=500, unit="km/h")
        stop = r.number("stop", low=0, high=500, unit="km/h")
        step = r.number("step", low=0.01, high=500, unit="km/h")
        r.done()
        if stop < start:
            raise ScenarioError(f"{path}.stop", stop, f"at least start = {start}")
        n = int(round((stop - start) / step))
        if n > 2000:
            raise ScenarioError(f"{path}.step", step, "a step giving at most 2000 speeds")
        return [round(start + k * step, 9) for k in range(n + 1) if start + k * step <= stop + 1e-9]
    if not isinstance(v, list) or not v:
        raise ScenarioError(path, v, "a non-empty list of speeds (km/h) or a table {start, stop, step}")
    out = []
    for k, s in enumerate(v):
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not (0 <= s <= 500):
            raise ScenarioError(f"{path}[{k}]", s, "a speed in [0, 500] km/h")
        out.append(float(s))
    return out


def _str_list(t: Table, key: str, options: tuple[str, ...], default: list[str]) -> list[str]:
    v = t.raw(key, default)
    if not isinstance(v, list) or not v or any(x not in options for x in v):
        raise ScenarioError(f"{t.path}.{key}", v, f"a non-empty list from {list(options)}")
    return list(v)


def _low_speed_dt(t: Table) -> dict | None:
    """``low_speed_dt = { up_to_kmh = 60.0, dt = 0.005 }``: a longer step for the slow runs.

    A slow passage lasts long, yet excites the bridge no more finely than a fast one; a larger
    step there is a choice a convergence check must support (README, "Time step").
    """
    if not t.has("low_speed_dt"):
        t.seen.add("low_speed_dt")
        return None
    r = t.table("low_speed_dt")
    out = {"up_to_kmh": r.number("up_to_kmh", low=0, high=500, unit="km/h"),
           "dt": r.number("dt", low=0, high=1.0, low_open=True, unit="s")}
    r.done()
    return out


#: The static load models an EN 1991-2 check may set beside the dynamic result.
STATIC_MODELS = ("LM71", "SW/0", "SW/2")


def _en1991(t: Table) -> dict:
    """``[study.en1991]``: alpha, the track's maintenance, the static load models, the track form
    and the time-step rule (defaults in :class:`.spec.EnCheckSpec`)."""
    d = EnCheckSpec()
    r = t.table("en1991")
    out = {
        "alpha": r.number("alpha", d.alpha, low=0.75, high=1.46),
        "track": r.choice("track", ("careful", "standard"), d.track),
        "static_models": _str_list(r, "static_models", STATIC_MODELS, ["LM71"]) if r.has("static_models")
        else list(d.static_models),
        "ballasted": r.boolean("ballasted", d.ballasted),
        "steps_per_cutoff_period": r.number("steps_per_cutoff_period", d.steps_per_cutoff_period, low=10.0,
                                            high=1000.0),
    }
    r.done()
    return out


#: The ``model`` of a study run whose train is one of the scenario's own (``[trains.<name>]``): its
#: vehicles are as the train lists them.
OWN_VEHICLES = "own_vehicles"


def validate_study(t: Table, contact: str = "bilateral", trains: Mapping[str, Any] | None = None,
                   listed_train: bool = False, irregularity: str = "none") -> dict:
    """Validate a ``[study]`` table (called by :func:`scenario.validate`); ``contact`` is the
    scenario's ``[solver] contact``, a group's default ``contacts``; ``trains`` the scenario's
    own trains (``[trains.<name>]``, resolved), which a group may name beside the presets;
    ``listed_train`` whether its ``[train]`` lists vehicles (then a group must name its trains:
    the default, the paper's train, would silently not be that one); ``irregularity`` the
    ``[track.irregularity] kind``, which a group's ``seeds`` need random (:mod:`.study_seeds`)."""
    own = dict(trains or {})
    d = StudySpec(groups=())  # the defaults
    out: dict[str, Any] = {
        "dt": t.number("dt", d.dt, low=0, high=1.0, low_open=True, unit="s"),
        "static_step": t.number("static_step", d.static_step, low=0, high=10.0, low_open=True, unit="m"),
        "quick_speeds_kmh": _speeds(t, "quick_speeds_kmh", list(d.quick_speeds_kmh)),
        "low_speed_dt": _low_speed_dt(t),
        # EN 1991-2 Table 6.2; by default the main girders' rule applied to the bridge's spans
        "determinant_length_m": t.number("determinant_length_m", None, low=0, low_open=True, high=5000.0, unit="m"),
    }
    kind = t.choice("kind", STUDY_KINDS, "paper")
    if kind != "paper":  # the paper's studies (and their resolved form) stay as they were
        out["kind"] = kind
        out["en1991"] = _en1991(t)
    elif t.has("en1991"):
        raise ScenarioError(f"{t.path}.en1991", "<table>", "no [study.en1991] table: it belongs to kind = 'en1991'")
    groups = t.raw("groups", None)
    if not isinstance(groups, list) or not groups:
        raise ScenarioError(f"{t.path}.groups", groups, "a non-empty list of [[study.groups]] tables")
    out["groups"] = []
    names = set()
    for k, g in enumerate(groups):
        gt = Table(g, f"{t.path}.groups[{k}]")
        name = gt.string("name")
        if name in names:
            raise ScenarioError(f"{gt.path}.name", name, "a name not used by another group")
        names.add(name)
        cases = gt.raw("damping_cases", [2])
        if not isinstance(cases, list) or not cases or any(isinstance(c, bool) or c not in (1, 2, 3) for c in cases):
            raise ScenarioError(f"{gt.path}.damping_cases", cases, "a non-empty list from [1, 2, 3]")
        if not gt.has("trains") and (own or listed_train):
            mine = f"its own trains {sorted(own)}" if own else "a [trains.<name>] table with [train]'s vehicles"
            raise ScenarioError(f"{gt.path}.trains", "<missing>", f"the trains of this group: {mine} or presets "
                                f"{list(TRAIN_PRESETS)} (a study's runs do not take [train]'s vehicles)")
        trains = _str_list(gt, "trains", TRAIN_PRESETS + HSLM_PRESETS + tuple(own), ["paper"])
        hslm = [tr in HSLM_PRESETS for tr in trains]
        if any(hslm) and not all(hslm):
            raise ScenarioError(f"{gt.path}.trains", trains, "either HSLM trains or the others in one group")
        black_boxes = [tr for tr in trains if tr in own and any(is_fmu_vehicle(v) for v in own[tr]["vehicles"])]
        if all(hslm):  # axle loads only: moving forces or moving masses
            models = _str_list(gt, "models", HSLM_MODELS, ["moving_force"])
            methods = _str_list(gt, "methods", METHODS, ["coupled"])
        else:
            if all(tr in own for tr in trains) and gt.has("models"):
                raise ScenarioError(f"{gt.path}.models", gt.raw("models"), "no models: the group's trains are the "
                                    f"scenario's own ({', '.join(trains)}), whose vehicles are as listed")
            models = _str_list(gt, "models", TRAIN_MODELS, ["car_10dof"])
            methods = _str_list(gt, "methods", METHODS, ["iterative"] if black_boxes else ["coupled"])
            if black_boxes and "coupled" in methods:
                raise ScenarioError(f"{gt.path}.methods", methods, f"'iterative' or 'explicit': train {black_boxes[0]!r} has a "
                                    "vehicle FMU, a black box the coupled solver cannot take")
        contacts = _str_list(gt, "contacts", CONTACTS, [contact])
        out["groups"].append({"name": name, "speeds_kmh": _speeds(gt, "speeds_kmh"), "damping_cases": list(cases),
                              "trains": trains, "models": models, "methods": methods, "contacts": contacts})
        seeds = group_seeds(gt, irregularity)
        if seeds is not None:
            out["groups"][-1]["seeds"] = seeds
        gt.done()
    out.update(study_fractile(t, out["groups"]))
    t.done()
    return out
