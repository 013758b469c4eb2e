"""Work and memory of a run, estimated from the scenario before anything is computed.

Small valid inputs can ask for unbounded work: a time step of 1e-7 s, a speed of 0.001 km/h, a
tail of minutes, a PSD profile down to millimetre wavelengths. :func:`estimate` counts what a
run will need from the scenario alone (the bridge's geometry and the train, both cheap to
build, and built once per run: :class:`~.factory.RunModels`; no dead-load analysis), and :func:`check` stops a run beyond the documented
:data:`LIMITS` with a :class:`ScenarioError` that names the key to change, unless the user
allows large runs (``--allow-large``).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from .errors import ScenarioError
from .spec import Entries, Scenario

#: Limits of a run without ``--allow-large``: name -> (limit, unit, what it bounds).
LIMITS = {
    "steps": (2_000_000, "steps", "time steps of the passage (an hour of train at dt = 2 ms)"),
    "memory": (4 * 2**30, "bytes", "the history kept for the output and the deck block of the bridge solver"),
    "psd_work": (2e9, "products", "components x interpolation nodes of a PSD profile"),
}
#: Fewer steps than this over a passage cannot describe it (a step as long as the passage gives one
#: step and a response of zero): refused even with ``--allow-large``.
MIN_STEPS = 10
#: Any larger step count is shown as this (a speed of 1e-308 km/h gives an infinite one).
_HUGE = 10**18
#: Bytes of one number of the history CSV (``%.10g`` and a comma).
_CSV_BYTES = 17


@dataclass(frozen=True)
class Budget:
    """What one run needs.

    Attributes
    ----------
    steps : int
        Time steps over the passage.
    dofs, deck_dofs, axles, responses : int
        Bridge DOFs, DOFs of the deck (vertical and rotation), train axles, monitored responses.
    history_bytes : int
        The time histories held in memory and their CSV text (every ``history_every``-th step).
    dense_bytes : int
        The deck-restricted inverse of the bridge solver, dense (DOFs x deck DOFs), bytes.
    psd_work : float
        PSD components times interpolation nodes (0 without a PSD profile).
    """

    steps: int
    dofs: int
    deck_dofs: int
    axles: int
    responses: int
    history_bytes: int
    dense_bytes: int
    psd_work: float

    @property
    def memory_bytes(self) -> int:
        return self.history_bytes + self.dense_bytes


def estimate(scenario: Scenario | Mapping[str, Any], models=None) -> Budget:
    """The :class:`Budget` of a validated scenario (see module docstring).

    ``models`` are the run's :class:`~.factory.RunModels` when the caller has built them (a run
    hands the same ones to the solver); else they are built here.

    Raises
    ------
    ScenarioError
        The scenario has no ``[train]``: there is no run to estimate; or it asks for an HSLM train
        on the FMUs.
    """
    from trainbridge.models.presets.paper import MONITORED_CABLES

    from .factory import run_models

    s = Scenario.of(scenario)
    refuse(s)
    models = run_models(s) if models is None else models
    structure, train = models.structure, models.train
    x0, x1 = (float(v) for v in structure.deck_x)
    steps = _count(models, s.solver.dt)
    dofs = 3 * len(structure.coords)
    deck_nodes = len(set(structure.conn[structure.deck_elements].ravel().tolist()))
    deck_dofs = 2 * deck_nodes
    out = s.output
    cables = out.cables if out.cables is not None else (MONITORED_CABLES if structure.name == "paper" else ())
    responses = 2 * len(structure.sections) + 2 * len(out.points) + len(cables)
    axles = int(train.n_axles)
    columns = 1 + responses + 2 * axles
    history = (8 + _CSV_BYTES) * columns * (steps // out.history_every + 1)  # arrays and CSV text
    return Budget(steps=int(steps), dofs=dofs, deck_dofs=deck_dofs, axles=axles, responses=responses,
                  history_bytes=int(history), dense_bytes=16 * dofs * (deck_dofs + 1),
                  psd_work=_psd_work(s.irregularity, x1 - x0))


def refuse(scenario: Scenario) -> None:
    """Refuse a scenario that has no run before any model is built.

    Raises
    ------
    ScenarioError
        No ``[train]``.
    """
    from .factory import train_of

    train_of(scenario)


def _count(models, h: float) -> int:
    """Steps of the passage as the solvers count them (:meth:`~.factory.RunModels.n_steps`); a
    huge (even infinite) count stays a number."""
    try:
        return min(models.n_steps(h), _HUGE)
    except OverflowError:  # a speed of 1e-308 km/h: an infinite count
        return _HUGE


def _psd_work(irr: Entries, length: float) -> float:
    """Components x nodes of a PSD profile (as :class:`~trainbridge.models.track.psd.PSDIrregularity`)."""
    if irr["kind"] != "psd":
        return 0.0
    lam_min, lam_max = irr["wavelength_min"], irr["wavelength_max"]
    components = max(1024.0, 2.0 * (1.0 / lam_min - 1.0 / lam_max) * length)  # cycles/m band x 2 L
    nodes = length * 8 / lam_min + 1
    return components * nodes


def check(scenario: Scenario | Mapping[str, Any], budget: Budget, allow_large: bool = False) -> None:
    """Raise :class:`ScenarioError` naming the key to change if ``budget`` exceeds :data:`LIMITS`.

    Parameters
    ----------
    scenario : Scenario
        The validated scenario the budget was estimated from (for the keys and values named).
    budget : Budget
    allow_large : bool
        Skip the check (``--allow-large``).
    """
    s = Scenario.of(scenario)
    t, sv = s.train, s.solver
    if budget.steps >= _HUGE:  # not even --allow-large: no machine runs it
        key, value = _steps_key(s, budget)
        raise ScenarioError(key, value, f"a passage of a countable number of steps (dt = {sv.dt:g} s, "
                                        f"speed {t.speed_kmh:g} km/h, tail {sv.tail:g} s)")
    if budget.steps < MIN_STEPS:
        raise ScenarioError("solver.dt", sv.dt, f"a time step of at most 1/{MIN_STEPS} of the passage (this one gives "
                                                f"{budget.steps} step{'s' if budget.steps != 1 else ''} over the "
                                                f"passage at {t.speed_kmh:g} km/h)")
    if allow_large:
        return
    hint = "; or --allow-large to run it anyway"
    max_steps = LIMITS["steps"][0]
    if budget.steps > max_steps:
        key, value = _steps_key(s, budget)
        raise ScenarioError(key, value, f"a run of at most {max_steps:,} steps (this one has {budget.steps:,}: "
                                        f"dt = {sv.dt:g} s, speed {t.speed_kmh:g} km/h, tail {sv.tail:g} s){hint}")
    max_psd = LIMITS["psd_work"][0]
    if budget.psd_work > max_psd:
        irr = s.irregularity
        raise ScenarioError("track.irregularity.wavelength_min", irr["wavelength_min"],
                            f"a PSD profile of at most {max_psd:.0e} components x nodes (this one needs "
                            f"{budget.psd_work:.1e}; the work grows as 1 / wavelength_min^2){hint}")
    max_mem = LIMITS["memory"][0]
    if budget.memory_bytes > max_mem:
        gib = f"{budget.memory_bytes / 2**30:.1f} GiB"
        if budget.dense_bytes > budget.history_bytes:
            elements = s.bridge.elements if s.bridge.elements is not None else "<preset>"
            raise ScenarioError("bridge.elements", elements,
                                f"a bridge whose dense deck block fits in {max_mem / 2**30:.0f} GiB (this one needs "
                                f"{gib}: {budget.dofs} DOFs x {budget.deck_dofs} deck DOFs){hint}")
        key, value = _steps_key(s, budget)
        raise ScenarioError(key, value, f"a run whose history fits in {max_mem / 2**30:.0f} GiB (this one needs {gib}: "
                                        f"{budget.steps:,} steps x {budget.responses} responses and "
                                        f"{budget.axles} axles){hint}")


def _steps_key(scenario: Scenario, budget: Budget) -> tuple[str, Any]:
    """The key most responsible for a long run: the tail if it dominates, a crawling train, else dt."""
    t, sv = scenario.train, scenario.solver
    if sv.tail > 0.5 * budget.steps * sv.dt:
        return "solver.tail", sv.tail
    if t.speed_kmh < 1.0:
        return "train.speed_kmh", t.speed_kmh
    return "solver.dt", sv.dt


def describe(budget: Budget) -> str:
    """One line for the log: what the run will do."""
    return (f"{budget.steps:,} steps, {budget.dofs} DOFs ({budget.deck_dofs} on the deck), {budget.axles} axles, "
            f"{budget.responses} responses, about {budget.memory_bytes / 2**20:.0f} MiB")
