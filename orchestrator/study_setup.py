"""What the runs of a study share, computed once in the whole study instead of once per worker.

Every run of a damping case steps the same linear bridge (its dead-load state, factorisation and
modal basis: 0.2 s of processor time for the paper's bridge), and every speed of a configuration
(damping case, train, model) divides by the same static envelope R_s (0.3 s). A worker keeps
both for the runs it computes next, but with two workers each built all of them: 3 s more in
the second worker of the quick paper study (3 bridges, 8 configurations).

Now the first run that needs one builds it and sends it back, pickled, with its result
(:func:`exported`); the study's main process keeps it and sends it with every later run of that
bridge or configuration (:func:`install` puts it in the worker's registry unless the worker has
it already), and holds back a run whose set-up another worker is building meanwhile
(:class:`SetupPlan`). The objects are the same numbers either way (pickling is exact), so the
results are bit-for-bit those of a study computed in one process.
"""
from __future__ import annotations

import logging
import pickle
from collections import OrderedDict
from dataclasses import dataclass, field, replace
from typing import Any

from .factory import linear_bridge
from .spec import Scenario
from .study_plan import run_scenario_of

log = logging.getLogger(__name__)

#: Kinds of shared set-up: the linear bridge, and the responses, static envelope and train.
BRIDGE, STATIC = "bridge", "static"
#: Most entries a worker keeps of each kind (as the per-worker caches before them).
KEPT = {BRIDGE: 8, STATIC: 64}


def setup_keys(scenario: Scenario, spec: dict) -> dict[str, Any]:
    """The keys of what run ``spec`` shares with other runs, ``{BRIDGE: ..., STATIC: ...}``.

    The bridge's is its ``[bridge]``, gravity and the contents of the bridge file; the static
    envelope's is the run's scenario at a fixed speed with the study's own solver and no seed
    (the envelope knows no rail profile, time step or contact law, so every speed, seed, method
    and contact law of a configuration shares it), the load step and the contents of every
    file the run reads (a user FMU's static loads). A long-lived worker (a Dask cluster's) may
    compute several studies: a key that names everything it depends on is never stale.
    """
    from .inputs import input_digests, input_files

    scenario = Scenario.of(scenario)
    run = run_scenario_of(scenario, {**{k: v for k, v in spec.items() if k != "seed"}, "speed_kmh": 100.0})
    static = replace(run, solver=scenario.solver)
    digests = tuple(sorted(input_digests(static).items()))  # cached while a file is unchanged
    bridge_file = input_files(static).get("bridge.file")
    return {BRIDGE: (static.bridge, static.gravity, tuple(d for d in digests if d[0] == bridge_file)),
            STATIC: (static, scenario.study.static_step, digests)}


# ----------------------------------------------------------------------------- worker side
_REGISTRY: dict[str, OrderedDict] = {BRIDGE: OrderedDict(), STATIC: OrderedDict()}
#: How many of each kind this process built itself (the rest it received).
BUILT = {BRIDGE: 0, STATIC: 0}


def _kept(kind: str, key, make):
    """The registry's entry ``key`` of ``kind``, made by ``make()`` when missing (least recently used dropped)."""
    reg = _REGISTRY[kind]
    if key in reg:
        reg.move_to_end(key)
        return reg[key]
    value = reg[key] = make()
    if len(reg) > KEPT[kind]:
        reg.popitem(last=False)
    return value


def bridge_of(key: tuple):
    """The linear bridge of a bridge key (built here when no other worker sent it)."""
    def build():
        BUILT[BRIDGE] += 1
        return linear_bridge(key[0], key[1])[0]  # not the per-process cache: the file's content is in the key

    return _kept(BRIDGE, key, build)


def static_of(scenario: Scenario, spec: dict):
    """Linear bridge, responses, static envelope and train of run ``spec``'s configuration."""
    scenario = Scenario.of(scenario)
    keys = setup_keys(scenario, spec)
    bridge = bridge_of(keys[BRIDGE])

    def build():
        from trainbridge.models.eurocode.impact import static_envelope

        from .factory import make_train, monitored_responses

        BUILT[STATIC] += 1
        run = keys[STATIC][0]
        responses = monitored_responses(run, bridge)
        train = make_train(run)
        return responses, static_envelope(bridge, train, responses, ds=scenario.study.static_step), train

    responses, env, train = _kept(STATIC, keys[STATIC], build)
    return bridge, responses, env, train


def install(shared: dict[str, tuple[Any, bytes]]) -> None:
    """Put the set-up the main process sent (``{kind: (key, pickled object)}``) in this worker's
    registry; what it holds already is kept (its caches of derived data stay valid)."""
    for kind, (key, blob) in shared.items():
        _kept(kind, key, lambda blob=blob: pickle.loads(blob))


def exported(scenario: Scenario, spec: dict, kinds: tuple[str, ...]) -> dict[str, tuple[Any, bytes]]:
    """The set-up of ``kinds`` of run ``spec``, pickled for the main process (what this worker holds)."""
    keys = setup_keys(scenario, spec)
    out = {}
    for kind in kinds:
        if keys[kind] in _REGISTRY[kind]:
            out[kind] = (keys[kind], pickle.dumps(_REGISTRY[kind][keys[kind]], protocol=pickle.HIGHEST_PROTOCOL))
    return out


def prepare(scenario: Scenario, spec: dict, kinds: tuple[str, ...]) -> dict[str, tuple[Any, bytes]]:
    """A set-up task (in a worker): build the set-up of ``kinds`` of run ``spec`` and export it."""
    if STATIC in kinds:
        static_of(scenario, spec)
    else:
        bridge_of(setup_keys(scenario, spec)[BRIDGE])
    return exported(scenario, spec, kinds)


# ----------------------------------------------------------------------------- main process side
@dataclass
class SetupPlan:
    """The main process's record of the shared set-up: what it holds (pickled), what a set-up task
    in flight is building, and what could not be built (each run then builds its own, and fails
    with its own message as it would have alone)."""

    scenario: Scenario
    held: dict[str, dict] = field(default_factory=lambda: {BRIDGE: {}, STATIC: {}})
    building: dict[str, set] = field(default_factory=lambda: {BRIDGE: set(), STATIC: set()})
    unshared: dict[str, set] = field(default_factory=lambda: {BRIDGE: set(), STATIC: set()})

    def ticket(self, spec: dict) -> tuple[str, dict, tuple[str, ...]]:
        """What to do with run ``spec`` now, ``(what, send, kinds)``: ``what`` is ``"run"`` (send
        it with ``send``), ``"build"`` (first a set-up task of ``kinds``, sent with ``send``; the run
        waits) or ``"wait"`` (a set-up task in flight is building its set-up)."""
        keys = setup_keys(self.scenario, spec)
        send, build = {}, []
        for kind in (BRIDGE, STATIC):
            key = keys[kind]
            if key in self.held[kind]:
                send[kind] = (key, self.held[kind][key])
            elif key in self.building[kind]:
                return "wait", {}, ()
            elif key not in self.unshared[kind]:
                build.append(kind)
        return ("build" if build else "run"), send, tuple(build)

    def started(self, spec: dict, kinds: tuple[str, ...]) -> None:
        """A set-up task of ``kinds`` for run ``spec``'s keys was sent off."""
        keys = setup_keys(self.scenario, spec)
        for kind in kinds:
            self.building[kind].add(keys[kind])

    def ended(self, spec: dict, kinds: tuple[str, ...], shared: dict[str, tuple[Any, bytes]] | None) -> None:
        """The set-up task of ``kinds`` for run ``spec`` ended, with ``shared`` (None: it failed)."""
        keys = setup_keys(self.scenario, spec)
        shared = shared or {}
        for kind in kinds:
            self.building[kind].discard(keys[kind])
            if kind in shared:
                self.held[kind][keys[kind]] = shared[kind][1]
            else:
                self.unshared[kind].add(keys[kind])
                log.info("study: the %s set-up of run %s is not shared (its runs build their own)", kind,
                         spec["run_id"])
