"""The EN 1991-2 dynamic check of a study (``[study] kind = "en1991"``): its numbers.

For every monitored response, over all trains and speeds of the study (EN 1991-2 §6.4.6.5):

* the dynamic effect ``max |y_dyn|`` and ``phi'_dyn = max |y_dyn| / y_stat - 1`` (each run's
  ``I``, against the static effect of the same train);
* the dynamic design value ``(1 + phi'_dyn + phi''/2) y_stat`` (carefully maintained track;
  ``phi''`` in full on standard track), Annex C's ``phi''`` of the speed;
* the static design value ``Phi x alpha x`` LM71 (or SW/0; SW/2 without alpha), placed on the
  influence line (:mod:`trainbridge.models.eurocode.lm71`), with ``Phi_2`` (careful) or ``Phi_3``;
* the governing one of the two, and the train and speed that give the dynamic one.

Then the deck acceleration against 3.5 m/s^2 (ballasted) or 5 m/s^2 (direct fastening), and the
resonance speeds ``v_i = n0 lambda / i`` of each HSLM train (``lambda`` its coach length D, or
HSLM-B's spacing d). :func:`check_context` builds what the bridge gives (once per study);
:func:`en_check` combines it with the study's rows.
"""
from __future__ import annotations

import functools
import logging
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .spec import EnCheckSpec, Scenario

log = logging.getLogger(__name__)

#: Resonance orders listed (v_i = n0 lambda / i).
RESONANCE_ORDERS = 4


def natural_key(name: str) -> tuple:
    """Sort key of a train name: ``hslm_a2`` before ``hslm_a10``."""
    return tuple(int(p) if p.isdigit() else p for p in re.split(r"(\d+)", str(name)))


def train_label(name: str) -> str:
    """``hslm_a5`` -> ``HSLM-A5``; other names as they are."""
    return name.upper().replace("_", "-") if name.startswith("hslm_") else name


@dataclass(frozen=True)
class Where:
    """A largest value over the study and the run that gives it.

    Attributes
    ----------
    value : float
        NaN when no run has one.
    train : str
    speed_kmh : float
    """

    value: float
    train: str = ""
    speed_kmh: float = math.nan

    def as_dict(self) -> dict:
        return {"value": self.value, "train": self.train, "speed_kmh": self.speed_kmh}


NOWHERE = Where(math.nan)


@dataclass(frozen=True)
class CheckContext:
    """What the bridge gives the check, computed once per study.

    Attributes
    ----------
    n0_hz : float
        First bending frequency, Hz.
    L_phi_m : float
        Determinant length, m.
    cutoff_hz : float
        The modes the check keeps go up to this frequency, Hz.
    models : tuple of str
        The static load models set beside the dynamic result.
    static : dict
        Response key -> {model name -> StaticEffect} (alpha applied where it applies, no Phi).
    units : dict
        Response key -> unit.
    """

    n0_hz: float
    L_phi_m: float
    cutoff_hz: float
    models: tuple[str, ...]
    static: Mapping[str, Mapping[str, Any]]
    units: Mapping[str, str]


@dataclass(frozen=True)
class ResponseCheck:
    """The EN 1991-2 check of one response (values in the response's SI unit, magnitudes)."""

    key: str
    unit: str
    dynamic: Where          # max |y_dyn|
    phi_dyn: Where          # max phi'_dyn
    factor: Where           # max 1 + phi'_dyn + w phi''
    design_dynamic: Where   # max (1 + phi'_dyn + w phi'') y_stat
    static: Mapping[str, Any]
    Phi: float
    static_model: str       # the governing static model
    design_static: float    # Phi x |its effect|
    governing: str          # "dynamic" or the static model's name

    @property
    def governing_value(self) -> float:
        return self.design_static if self.governing != "dynamic" else self.design_dynamic.value

    def as_dict(self) -> dict:
        return {"key": self.key, "unit": self.unit, "dynamic": self.dynamic.as_dict(), "phi_dyn": self.phi_dyn.as_dict(),
                "factor": self.factor.as_dict(), "design_dynamic": self.design_dynamic.as_dict(),
                "static": {k: e.as_dict() for k, e in self.static.items()}, "Phi": self.Phi,
                "static_model": self.static_model, "design_static": self.design_static, "governing": self.governing,
                "governing_value": self.governing_value}


@dataclass(frozen=True)
class EnCheck:
    """The whole check of a study."""

    name: str
    options: EnCheckSpec
    context: CheckContext
    Phi2: float
    Phi3: float
    dt_s: float
    trains: tuple[str, ...]
    speeds_kmh: tuple[float, ...]
    responses: tuple[ResponseCheck, ...]
    acceleration: Where
    acceleration_by_train: Mapping[str, Where]
    resonances_kmh: Mapping[str, tuple[float, ...]]

    @property
    def Phi(self) -> float:
        return self.Phi2 if self.options.track == "careful" else self.Phi3

    @property
    def limit_m_s2(self) -> float:
        from trainbridge.models.solvers.deck_acceleration import LIMITS_M_S2

        return LIMITS_M_S2["ballasted" if self.options.ballasted else "direct_fastening"]

    def as_dict(self) -> dict:
        c = self.context
        return {"name": self.name, "track": self.options.track, "alpha": self.options.alpha,
                "n0_hz": c.n0_hz, "L_phi_m": c.L_phi_m, "cutoff_hz": c.cutoff_hz, "dt_s": self.dt_s,
                "Phi2": self.Phi2, "Phi3": self.Phi3, "Phi": self.Phi, "trains": list(self.trains),
                "speeds_kmh": list(self.speeds_kmh), "responses": [r.as_dict() for r in self.responses],
                "deck_acceleration": {**self.acceleration.as_dict(), "limit_m_s2": self.limit_m_s2,
                                      "ok": bool(self.acceleration.value <= self.limit_m_s2),
                                      "by_train": {t: w.as_dict() for t, w in self.acceleration_by_train.items()}},
                "resonances_kmh": {t: list(v) for t, v in self.resonances_kmh.items()}}


# ----------------------------------------------------------------------------- the bridge's part
def static_models(options: EnCheckSpec, n_spans: int) -> tuple[str, ...]:
    """The static load models of a check: those asked for, else LM71 and, on a continuous bridge
    (more than one span), SW/0 (EN 1991-2 §6.3.3(3): SW/0 is the load model of continuous beams)."""
    if options.static_models:
        return tuple(options.static_models)
    return ("LM71", "SW/0") if n_spans > 1 else ("LM71",)


def static_effects(bridge, responses, models: Iterable[str], alpha: float, ds: float = 0.01) -> dict[str, dict[str, Any]]:
    """The static load models' effects on every response's influence line (``alpha`` where it applies).

    ``ds`` is the influence lines' step, m (the load models' distributed parts are exact on it).
    """
    from trainbridge.models.bridge.responses import influence_lines
    from trainbridge.models.eurocode import lm71

    x0, x1 = bridge.x_range
    n = math.ceil((x1 - x0) / ds)
    x = np.linspace(x0, x1, n + 1)
    lines = influence_lines(bridge, responses, x)
    out = {}
    for r, il in zip(responses, lines):
        effects = {}
        for name in models:
            if name == "LM71":
                effects[name] = lm71.lm71_effect(x, il, alpha)
            else:
                effects[name] = lm71.sw_effect(x, il, lm71.SEVER_WEIGHTS[name], alpha)
        out[r.key] = effects
    return out


def check_context(scenario: Scenario) -> CheckContext:
    """n0, L_phi, the cutoff and the static effects of a study's bridge and monitored responses."""
    from trainbridge.models.bridge.modal_bridge import (
        ModalBasis,
        Reduction,
        first_bending_hz,
    )
    from trainbridge.models.eurocode import code_factors as cf

    from .factory import bridge_spans, monitored_responses
    from .factory import shared_linear_bridge as _bridge_of

    bridge = _bridge_of(scenario.bridge, scenario.gravity)
    responses = monitored_responses(scenario, bridge)
    options = scenario.study.en1991 or EnCheckSpec()
    spans = bridge_spans(scenario.bridge)
    L = scenario.study.determinant_length_m or cf.determinant_length(spans)
    cutoff = ModalBasis.of(bridge, Reduction("modal")).cutoff_hz
    models = static_models(options, len(spans))
    return CheckContext(n0_hz=first_bending_hz(bridge), L_phi_m=float(L), cutoff_hz=float(cutoff), models=models,
                        static=static_effects(bridge, responses, models, options.alpha),
                        units={r.key: r.unit for r in responses})


@functools.lru_cache(maxsize=8)
def check_time_step(scenario: Scenario) -> float:
    """The time step of an EN check, s: ``[study] dt`` if given, else one from the cutoff
    (:func:`~trainbridge.models.eurocode.time_step.code_time_step`). A given step coarser than
    that rule is used with a warning stating the expected error of the deck acceleration."""
    from trainbridge.models.bridge.modal_bridge import ModalBasis, Reduction
    from trainbridge.models.eurocode.time_step import (
        code_time_step,
        expected_acceleration_error,
    )

    from .factory import shared_linear_bridge as _bridge_of

    options = scenario.study.en1991 or EnCheckSpec()
    cutoff = ModalBasis.of(_bridge_of(scenario.bridge, scenario.gravity), Reduction("modal")).cutoff_hz
    rule = code_time_step(cutoff, options.steps_per_cutoff_period)
    dt = scenario.study.dt
    if dt is None:
        return rule
    if dt > rule * (1 + 1e-9):
        log.warning("[study] dt = %g s is %.1f steps per period of the cutoff %.1f Hz: expect the deck acceleration "
                    "to be off by about %.1f %% (%.2g s or less keeps it near %.1f %%)", dt, 1.0 / (dt * cutoff), cutoff,
                    100 * expected_acceleration_error(dt, cutoff), rule, 100 * expected_acceleration_error(rule, cutoff))
    return dt


def resonance_speeds(train: str, n0_hz: float, speeds_kmh: Iterable[float], hslm_b=None) -> tuple[float, ...]:
    """``v_i = n0 lambda / i`` (km/h) of an HSLM train within the study's speeds (EN 1991-2 §6.4.6.2)."""
    from trainbridge.models.eurocode.hslm import HSLM_B, TABLE_E1, hslm_number

    if train == HSLM_B:
        if hslm_b is None:
            return ()
        lam = float(hslm_b["d"])
    elif train.startswith("hslm_a"):
        lam = TABLE_E1[hslm_number(train)][1]
    else:
        return ()
    v = [s for s in speeds_kmh]
    lo, hi = (min(v), max(v)) if v else (0.0, 0.0)
    out = [3.6 * n0_hz * lam / i for i in range(1, RESONANCE_ORDERS + 1)]
    return tuple(round(s, 1) for s in out if lo <= s <= hi)


# ----------------------------------------------------------------------------- the rows' part
def _num(x: Any) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def _largest(items: Iterable[tuple[float, str, float]]) -> Where:
    """The largest finite value of ``(value, train, speed)`` items (the first of equal ones)."""
    best = NOWHERE
    for value, train, speed in items:
        if math.isfinite(value) and not (best.value >= value):
            best = Where(value, train, speed)
    return best


def _response_check(key: str, rows: list[dict], ctx: CheckContext, options: EnCheckSpec, Phi: float) -> ResponseCheck:
    """One response's check from its rows (one per run)."""
    from trainbridge.models.eurocode.code_factors import phi_double_prime

    weight = 0.5 if options.track == "careful" else 1.0
    dyn, phi, fac, design = [], [], [], []
    for r in rows:
        v, train = _num(r["speed_kmh"]), str(r["train"])
        Rd, Rs, I = _num(r["R_d"]), _num(r["R_s"]), _num(r["I"])
        pp = float(phi_double_prime(v / 3.6, ctx.L_phi_m, ctx.n0_hz)) if math.isfinite(v) else math.nan
        dyn.append((abs(Rd), train, v))
        phi.append((I, train, v))
        fac.append((1.0 + I + weight * pp, train, v))
        design.append(((1.0 + I + weight * pp) * Rs, train, v))
    static = dict(ctx.static.get(key, {}))
    if static:
        top = max(static.values(), key=lambda e: abs(e.value))
        model, design_static = top.model, Phi * abs(top.value)
    else:
        model, design_static = "", math.nan
    design_dyn = _largest(design)
    governing = "dynamic" if not (design_static >= design_dyn.value) else model
    return ResponseCheck(key=key, unit=ctx.units.get(key, ""), dynamic=_largest(dyn), phi_dyn=_largest(phi),
                         factor=_largest(fac), design_dynamic=design_dyn, static=static, Phi=Phi,
                         static_model=model, design_static=design_static, governing=governing)


def _runs(rows: Iterable[dict]) -> dict[tuple[str, float], dict]:
    """One row per run (its train and speed): the deck acceleration and the step."""
    out: dict[tuple[str, float], dict] = {}
    for r in rows:
        out.setdefault((str(r["train"]), _num(r["speed_kmh"])), r)
    return out


def en_check(scenario: Scenario, rows: list[dict], ctx: CheckContext) -> EnCheck:
    """The EN 1991-2 check of a study from its long-format rows (:func:`.study_rows.rows_of`)."""
    from trainbridge.models.eurocode import code_factors as cf

    options = scenario.study.en1991 or EnCheckSpec()
    Phi2, Phi3 = float(cf.phi2(ctx.L_phi_m)), float(cf.phi3(ctx.L_phi_m))
    Phi = Phi2 if options.track == "careful" else Phi3
    by_response: dict[str, list[dict]] = {}
    for r in rows:
        by_response.setdefault(str(r["response"]), []).append(r)
    keys = [k for k in ctx.units if k in by_response] + [k for k in by_response if k not in ctx.units]
    checks = tuple(_response_check(k, by_response[k], ctx, options, Phi) for k in keys)
    runs = _runs(rows)
    trains = tuple(sorted({t for t, _ in runs}, key=natural_key))
    speeds = tuple(sorted({v for _, v in runs}))
    acc = {t: _largest((_num(r.get("deck_acc_m_s2")), t, v) for (tt, v), r in runs.items() if tt == t) for t in trains}
    hslm_b = scenario.study.hslm_b
    dts = sorted({_num(r["dt_s"]) for r in runs.values()})
    return EnCheck(name=scenario.name, options=options, context=ctx, Phi2=Phi2, Phi3=Phi3,
                   dt_s=dts[-1] if dts else math.nan, trains=trains, speeds_kmh=speeds, responses=checks,
                   acceleration=_largest((w.value, w.train, w.speed_kmh) for w in acc.values()),
                   acceleration_by_train=acc,
                   resonances_kmh={t: resonance_speeds(t, ctx.n0_hz, speeds, hslm_b) for t in trains})


def static_summary(scenario: Scenario) -> dict:
    """For a run's ``summary.json``: n0, L_phi, Phi_2, Phi_3 and each static load model's effect on
    every monitored response (alpha applied where it applies; times Phi in ``design``)."""
    from trainbridge.models.eurocode import code_factors as cf

    ctx = check_context(scenario)
    options = scenario.study.en1991 or EnCheckSpec()
    Phi2, Phi3 = float(cf.phi2(ctx.L_phi_m)), float(cf.phi3(ctx.L_phi_m))
    Phi = Phi2 if options.track == "careful" else Phi3
    return {"n0_hz": ctx.n0_hz, "L_phi_m": ctx.L_phi_m, "Phi2": Phi2, "Phi3": Phi3, "Phi": Phi,
            "alpha": options.alpha, "track": options.track,
            "static": {k: {m: {**e.as_dict(), "design": Phi * abs(e.value)} for m, e in eff.items()}
                       for k, eff in ctx.static.items()}}


def add_static_summary(scenario: Scenario, path) -> None:
    """Add :func:`static_summary` to a run's ``summary.json`` as ``en1991`` (rewritten atomically)."""
    import json

    from .io import atomic_write_text

    summary = json.loads(path.read_text(encoding="utf-8"))
    summary["en1991"] = static_summary(scenario)
    atomic_write_text(path, json.dumps(summary, indent=1, default=float))
