"""The typed scenario: frozen dataclasses of a resolved scenario, its defaults in one place.

:func:`.scenario.validate` checks a scenario file and resolves it into the nested dict written
back into each run's ``summary.json``; :meth:`Scenario.of` types that dict once
(:func:`.scenario.load` does both for a file), and every module downstream reads attributes,
never keys with defaults. :meth:`Scenario.as_dict` gives the resolved dict back, key for key
and in the same order (the summary's ``"scenario"`` and the content a study's run ids hash).
Every field is immutable and hashable, so a study derives its runs with
:func:`dataclasses.replace` (:meth:`Scenario.with_solver`, :meth:`Scenario.with_train`) and caches
what they share by value.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

#: The contact law of a scenario that names none (the paper's).
DEFAULT_CONTACT = "bilateral"


def _frozen(value: Any) -> Any:
    """``value`` with its lists as tuples and its tables as :class:`Entries` (hashable, immutable)."""
    if isinstance(value, Mapping):
        return Entries.of(value)
    if isinstance(value, (list, tuple)):
        return tuple(_frozen(v) for v in value)
    return value


def _plain(value: Any) -> Any:
    """The inverse of :func:`_frozen`: lists and dicts, as a resolved scenario holds them."""
    if isinstance(value, Entries):
        return value.as_dict()
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


@dataclass(frozen=True)
class Entries:
    """An immutable table whose keys depend on a kind or a model (a vehicle, a profile, FMU parameters).

    Attributes
    ----------
    items : tuple of (str, object)
        The keys and values, in the table's order (lists as tuples, tables as ``Entries``).
    """

    items: tuple[tuple[str, Any], ...] = ()

    @classmethod
    def of(cls, table: Mapping[str, Any]) -> Entries:
        return cls(tuple((str(k), _frozen(v)) for k, v in table.items()))

    def as_dict(self) -> dict[str, Any]:
        return {k: _plain(v) for k, v in self.items}

    def __getitem__(self, key: str) -> Any:
        for k, v in self.items:
            if k == key:
                return v
        raise KeyError(key)

    def __contains__(self, key: object) -> bool:
        return any(k == key for k, _ in self.items)

    def keys(self) -> tuple[str, ...]:
        return tuple(k for k, _ in self.items)


@dataclass(frozen=True)
class ReductionSpec:
    """``[bridge] reduction = "modal"``: the modes kept (a count, or all up to ``cutoff_hz``)."""

    kind: str
    modes: int | None = None
    cutoff_hz: float | None = None
    static_correction: bool = True


@dataclass(frozen=True)
class BridgeSpec:
    """``[bridge]``: a preset with its dimensions (m, Pa, m^4, m^2, kg/m), damping and reduction.

    ``damping`` holds one form: ``damping_case`` (Table 3), ``rayleigh_alpha`` (1/s) and
    ``rayleigh_beta`` (s), or ``damping_ratios``; ``reduction`` None is the full model.
    ``parameters`` holds the keys of a preset with its own (``cable_stayed``:
    :mod:`.cable_stayed_schema`), in the resolved table's order.
    """

    preset: str
    damping: Entries
    span: float | None = None
    spans: tuple[float, ...] | None = None
    elements: int | None = None
    E: float | None = None
    I: float | None = None  # noqa: E741  (the second moment of area, as the scenario names it)
    A: float | None = None
    mass_per_length: float | None = None
    reduction: ReductionSpec | None = None
    file: str | None = None  # preset "file": the bridge file (resolved path)
    parameters: Entries = field(default_factory=Entries)  # a parametric preset's keys (cable_stayed)


@dataclass(frozen=True)
class TrainSpec:
    """``[train]``: speed (km/h), damping case, the leading axle at t = 0 (m), and either a preset
    with a model (and HSLM-B's ``{n, d}``) or an explicit list of vehicle tables."""

    speed_kmh: float
    damping_case: int
    start_x: float = 0.0
    preset: str | None = None
    model: str | None = None
    vehicles: tuple[Entries, ...] | None = None
    hslm_b: Entries | None = None


@dataclass(frozen=True)
class SolverSpec:
    """``[solver]``: method, integrator, step dt (s), tail (s), the coupling's iteration and contact law."""

    method: str = "coupled"
    integrator: str = "newmark"
    dt: float = 0.005
    tail: float = 0.0
    wilson_theta: float = 1.4
    scheme: str = "gauss-seidel"
    acceleration: str = "newton"
    relaxation: float = 0.5
    tolerance: float = 1e-8
    abs_tolerance: float = 1e-6
    max_iterations: int = 50
    on_nonconvergence: str = "fail"
    iqn_reuse: int = 8
    contact: str = DEFAULT_CONTACT

    @classmethod
    def of(cls, data: SolverSpec | Mapping[str, Any]) -> SolverSpec:
        """The typed ``[solver]`` of a resolved scenario; a SolverSpec as it is."""
        if isinstance(data, SolverSpec):
            return data
        return cls(**{k: data[k] for k in _SOLVER_KEYS}, contact=data.get("contact", DEFAULT_CONTACT))


@dataclass(frozen=True)
class PointSpec:
    """``[[output.points]]``: a named deck point at x (m)."""

    name: str
    x: float


@dataclass(frozen=True)
class OutputSpec:
    """``[output]``: extra deck points, the cables monitored (None: the bridge's own), every
    k-th step of the history written, and whether to plot it."""

    points: tuple[PointSpec, ...] = ()
    cables: tuple[int, ...] | None = None
    history_every: int = 1
    plot: bool = True


@dataclass(frozen=True)
class FmuSpec:
    """``[fmus]``: user FMU files by vehicle model, extra parameters by instance, slot count."""

    vehicles: Entries = field(default_factory=Entries)
    parameters: Entries = field(default_factory=Entries)
    slots: int | None = None
    step_timeout_s: float = 60.0


@dataclass(frozen=True)
class GroupSpec:
    """``[[study.groups]]``: the grid of speeds (km/h), damping cases, trains, models, methods, contact laws,
    and the seeds of a random rail profile (None: no seed axis, one run per grid point)."""

    name: str
    speeds_kmh: tuple[float, ...]
    damping_cases: tuple[int, ...]
    trains: tuple[str, ...]
    models: tuple[str, ...]
    methods: tuple[str, ...]
    contacts: tuple[str, ...]
    seeds: tuple[int, ...] | None = None


#: The kinds of study: the paper's section 5 and the EN 1991-2 dynamic check.
STUDY_KINDS = ("paper", "en1991")


@dataclass(frozen=True)
class EnCheckSpec:
    """``[study.en1991]`` of an EN 1991-2 check (``[study] kind = "en1991"``).

    Attributes
    ----------
    alpha : float
        Classification factor of LM71 and SW/0 (EN 1991-2 §6.3.2(3)).
    track : str
        ``"careful"`` (carefully maintained: Phi_2 and phi''/2) or ``"standard"`` (Phi_3 and phi'').
    static_models : tuple of str
        The static load models set beside the dynamic result: ``"LM71"``, ``"SW/0"``, ``"SW/2"``;
        empty: the standard's, LM71 and, on a continuous bridge, SW/0 (EN 1991-2 §6.3.3(3)).
    ballasted : bool
        Ballasted track (deck acceleration limit 3.5 m/s^2) or directly fastened (5 m/s^2).
    steps_per_cutoff_period : float
        The time step is ``1 / (steps_per_cutoff_period * cutoff)`` unless ``[study] dt`` is given.
    """

    alpha: float = 1.0
    track: str = "careful"
    static_models: tuple[str, ...] = ()
    ballasted: bool = True
    steps_per_cutoff_period: float = 60.0


@dataclass(frozen=True)
class StudySpec:
    """``[study]``: its steps (s), the static step (m), the quick speeds (km/h), the groups.

    ``low_speed_dt`` holds ``up_to_kmh`` and ``dt``; ``determinant_length_m`` None is the main
    girders' rule of EN 1991-2 Table 6.2; ``hslm_b`` the ``{n, d}`` of HSLM-B runs; ``fractile``
    the probability of the fractile of I in ``statistics.csv`` (None: no group has seeds).
    """

    groups: tuple[GroupSpec, ...]
    dt: float | None = None
    static_step: float = 0.05
    quick_speeds_kmh: tuple[float, ...] = tuple(20.0 * k for k in range(1, 11))
    low_speed_dt: Entries | None = None
    determinant_length_m: float | None = None
    hslm_b: Entries | None = None
    fractile: float | None = None
    kind: str = "paper"
    en1991: EnCheckSpec | None = None


_BRIDGE_KEYS = ("file", "span", "spans", "elements", "E", "I", "A", "mass_per_length")
_SOLVER_KEYS = ("method", "integrator", "dt", "tail", "wilson_theta", "scheme", "acceleration", "relaxation",
                "tolerance", "abs_tolerance", "max_iterations", "on_nonconvergence", "iqn_reuse")
_GROUP_KEYS = ("name", "speeds_kmh", "damping_cases", "trains", "models", "methods", "contacts")


@dataclass(frozen=True)
class Scenario:
    """A resolved scenario (see module docstring); ``train`` None: a bridge alone, ``study`` None: one run."""

    name: str
    gravity: float
    bridge: BridgeSpec
    track: Entries
    solver: SolverSpec
    output: OutputSpec
    fmus: FmuSpec = field(default_factory=FmuSpec)
    train: TrainSpec | None = None
    study: StudySpec | None = None
    trains: Entries = field(default_factory=Entries)  # [trains.<name>]: {"vehicles": (...)} by name

    @property
    def irregularity(self) -> Entries:
        """``[track.irregularity]``: its ``kind`` and that kind's parameters."""
        return self.track["irregularity"]

    @classmethod
    def of(cls, data: Scenario | Mapping[str, Any]) -> Scenario:
        """The typed form of a resolved scenario (:func:`.scenario.validate`'s dict); a Scenario as it is."""
        if isinstance(data, Scenario):
            return data
        b = data["bridge"]
        red = b.get("reduction")
        own = {k: v for k, v in b.items() if k not in _BRIDGE_KEYS and k not in ("preset", "damping", "reduction")}
        bridge = BridgeSpec(preset=b["preset"], damping=Entries.of(b["damping"]),
                            reduction=None if red is None else ReductionSpec(**red), parameters=Entries.of(own),
                            **{k: _frozen(b[k]) for k in _BRIDGE_KEYS if k in b})
        solver = SolverSpec.of(data["solver"])
        out = data["output"]
        output = OutputSpec(points=tuple(PointSpec(p["name"], p["x"]) for p in out["points"]),
                            cables=_frozen(out["cables"]), history_every=out["history_every"], plot=out["plot"])
        f = data.get("fmus") or {}  # a scenario edited by hand may leave out [fmus]
        fmus = FmuSpec(Entries.of(f.get("vehicles") or {}), Entries.of(f.get("parameters") or {}), f.get("slots"),
                       float(f.get("step_timeout_s", FmuSpec.step_timeout_s)))
        return cls(name=data["name"], gravity=data["gravity"], bridge=bridge, track=Entries.of(data["track"]),
                   solver=solver, output=output, fmus=fmus, train=_train_of(data.get("train")),
                   study=_study_of(data.get("study")), trains=Entries.of(data.get("trains") or {}))

    def with_solver(self, **changes: Any) -> Scenario:
        """This scenario with the given ``[solver]`` fields changed (:func:`dataclasses.replace`).

        Parameters
        ----------
        **changes
            Fields of :class:`SolverSpec`, e.g. ``dt`` (s) or ``acceleration``.
        """
        return replace(self, solver=replace(self.solver, **changes))

    def with_train(self, **changes: Any) -> Scenario:
        """This scenario with the given ``[train]`` fields changed, e.g. ``speed_kmh`` (km/h).

        Raises
        ------
        ValueError
            If the scenario has no train.
        """
        if self.train is None:
            raise ValueError("a scenario without [train] has no train to change")
        return replace(self, train=replace(self.train, **changes))

    def as_dict(self) -> dict[str, Any]:
        """The resolved scenario as :func:`.scenario.validate` returns it (keys in its order)."""
        out: dict[str, Any] = {"name": self.name, "gravity": self.gravity, "bridge": _bridge_dict(self.bridge)}
        if self.train is not None:
            out["train"] = _train_dict(self.train)
        out["track"] = self.track.as_dict()
        sv = self.solver
        out["solver"] = {k: getattr(sv, k) for k in _SOLVER_KEYS}
        if sv.contact != DEFAULT_CONTACT:  # bilateral scenarios (and their run ids) stay as they were
            out["solver"]["contact"] = sv.contact
        o = self.output
        out["output"] = {"points": [{"name": p.name, "x": p.x} for p in o.points], "cables": _plain(o.cables),
                         "history_every": o.history_every, "plot": o.plot}
        out["fmus"] = {"vehicles": self.fmus.vehicles.as_dict(), "parameters": self.fmus.parameters.as_dict(),
                       "slots": self.fmus.slots}
        if self.fmus.step_timeout_s != FmuSpec.step_timeout_s:  # scenarios (and run ids) without it stay as they were
            out["fmus"]["step_timeout_s"] = self.fmus.step_timeout_s
        if self.study is not None:
            out["study"] = _study_dict(self.study)
        if self.trains.items:  # scenarios without user trains (and their run ids) stay as they were
            out["trains"] = self.trains.as_dict()
        return out


def _entries(table: Mapping[str, Any] | None) -> Entries | None:
    """An optional table, typed (None stays None)."""
    return None if table is None else Entries.of(table)


def _train_of(t: Mapping[str, Any] | None) -> TrainSpec | None:
    if t is None:
        return None
    vehicles = t.get("vehicles")
    return TrainSpec(speed_kmh=t["speed_kmh"], damping_case=t["damping_case"], start_x=t["start_x"],
                     preset=t.get("preset"), model=t.get("model"),
                     vehicles=None if vehicles is None else tuple(Entries.of(v) for v in vehicles),
                     hslm_b=_entries(t.get("hslm_b")))


def _study_of(s: Mapping[str, Any] | None) -> StudySpec | None:
    if s is None:
        return None
    low, hslm_b = s["low_speed_dt"], s.get("hslm_b")
    return StudySpec(groups=tuple(GroupSpec(**{k: _frozen(g[k]) for k in _GROUP_KEYS}, seeds=_frozen(g.get("seeds")))
                                  for g in s["groups"]),
                     dt=s["dt"], static_step=s["static_step"], quick_speeds_kmh=_frozen(s["quick_speeds_kmh"]),
                     low_speed_dt=_entries(low),
                     determinant_length_m=s["determinant_length_m"],
                     hslm_b=_entries(hslm_b), fractile=s.get("fractile"),
                     kind=s.get("kind", "paper"),
                     en1991=None if s.get("en1991") is None else EnCheckSpec(**{k: _frozen(v) for k, v in s["en1991"].items()}))


def _bridge_dict(b: BridgeSpec) -> dict[str, Any]:
    out: dict[str, Any] = {"preset": b.preset}
    out.update({k: _plain(getattr(b, k)) for k in _BRIDGE_KEYS if getattr(b, k) is not None})
    out.update(b.parameters.as_dict())
    out["damping"] = b.damping.as_dict()
    if b.reduction is not None:
        r = b.reduction
        out["reduction"] = {"kind": r.kind} if r.kind != "modal" else {
            "kind": r.kind, "modes": r.modes, "cutoff_hz": r.cutoff_hz, "static_correction": r.static_correction}
    return out


def _train_dict(t: TrainSpec) -> dict[str, Any]:
    out: dict[str, Any] = {"speed_kmh": t.speed_kmh, "damping_case": t.damping_case, "start_x": t.start_x}
    if t.vehicles is not None:
        out["vehicles"] = [v.as_dict() for v in t.vehicles]
    else:
        out["preset"], out["model"] = t.preset, t.model
        if t.hslm_b is not None:
            out["hslm_b"] = t.hslm_b.as_dict()
    return out


def _study_dict(s: StudySpec) -> dict[str, Any]:
    out: dict[str, Any] = {"dt": s.dt, "static_step": s.static_step, "quick_speeds_kmh": list(s.quick_speeds_kmh),
                           "low_speed_dt": None if s.low_speed_dt is None else s.low_speed_dt.as_dict(),
                           "determinant_length_m": s.determinant_length_m}
    if s.kind != "paper":  # the paper's studies stay as they were
        out["kind"] = s.kind
        out["en1991"] = None if s.en1991 is None else {k: _plain(getattr(s.en1991, k)) for k in _EN_KEYS}
    out["groups"] = [_group_dict(g) for g in s.groups]
    if s.fractile is not None:  # studies without seeds (and their resolved tables) stay as they were
        out["fractile"] = s.fractile
    if s.hslm_b is not None:
        out["hslm_b"] = s.hslm_b.as_dict()
    return out


def _group_dict(g: GroupSpec) -> dict[str, Any]:
    out = {k: _plain(getattr(g, k)) for k in _GROUP_KEYS}
    if g.seeds is not None:  # groups without a seed axis stay as they were
        out["seeds"] = list(g.seeds)
    return out


_EN_KEYS = ("alpha", "track", "static_models", "ballasted", "steps_per_cutoff_period")
