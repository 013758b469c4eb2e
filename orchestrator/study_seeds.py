"""The seed axis of a study: ``seeds`` of a group and ``fractile`` of ``[study]``, and each run's profile.

A group of a study whose rail profile is random (``[track.irregularity] kind = "psd"``) may ask
for ``seeds = N`` (the seeds 0 .. N-1) or a list of distinct seeds. Every seed is one more
independent run of each grid point: its own run id (so a study resumes seed by seed), its
scenario the study's with that seed in ``[track.irregularity]``. :mod:`.study_statistics`
turns the runs of the seeds into the statistics of the impact factor.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

from .errors import ScenarioError
from .schema import Table
from .spec import Entries, GroupSpec, Scenario

#: Irregularity kinds whose profile is drawn at random from a seed.
RANDOM_IRREGULARITIES = ("psd",)

#: Most seeds a group may ask for (each is a run of every grid point of the group).
MAX_SEEDS = 10_000

#: The fractile of I that ``statistics.csv`` gives when ``[study] fractile`` is not set.
DEFAULT_FRACTILE = 0.95


def group_seeds(gt: Table, irregularity: str) -> list[int] | None:
    """``seeds`` of a ``[[study.groups]]`` table: None when absent, else the seeds in order.

    Parameters
    ----------
    gt : Table
        The group's table.
    irregularity : str
        The scenario's ``[track.irregularity] kind``: seeds need a random one
        (:data:`RANDOM_IRREGULARITIES`).

    Raises
    ------
    ScenarioError
        Seeds of a deterministic profile, or not a count in [1, MAX_SEEDS] nor a non-empty
        list of at most MAX_SEEDS distinct integers >= 0.
    """
    if not gt.has("seeds"):
        return None
    v = gt.raw("seeds")
    path = f"{gt.path}.seeds"
    if irregularity not in RANDOM_IRREGULARITIES:
        raise ScenarioError(path, v, f"no seeds: the rail profile ([track.irregularity] kind = {irregularity!r}) is "
                            f"not random; seeds are for kind {' or '.join(map(repr, RANDOM_IRREGULARITIES))}")
    if isinstance(v, int) and not isinstance(v, bool):
        if not 1 <= v <= MAX_SEEDS:
            raise ScenarioError(path, v, f"a number of seeds in [1, {MAX_SEEDS}] (seeds 0 .. N-1) or a list of seeds")
        return list(range(v))
    if not isinstance(v, list) or not v or len(v) > MAX_SEEDS:
        raise ScenarioError(path, v, f"a number of seeds N in [1, {MAX_SEEDS}] or a non-empty list of at most "
                            f"{MAX_SEEDS} distinct integers >= 0")
    for k, s in enumerate(v):
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise ScenarioError(f"{path}[{k}]", s, "a seed: an integer >= 0")
        if s in v[:k]:
            raise ScenarioError(f"{path}[{k}]", s, f"a seed not already in the list (seeds[{v.index(s)}] = {s})")
    return list(v)


def study_fractile(t: Table, groups: Sequence[dict]) -> dict:
    """``[study] fractile``: the probability p (0 < p < 1) of the fractile of I in ``statistics.csv``.

    Returns ``{"fractile": p}`` when a group has seeds (p defaults to :data:`DEFAULT_FRACTILE`),
    else ``{}`` (a study without seeds keeps its resolved table as it was).

    Raises
    ------
    ScenarioError
        A fractile outside (0, 1), or one set in a study whose groups have no seeds.
    """
    seeded = any(g.get("seeds") is not None for g in groups)
    if not seeded:
        if t.has("fractile"):
            raise ScenarioError(f"{t.path}.fractile", t.raw("fractile"), "no fractile: no group of this study has "
                                "seeds (a fractile is of the impact factors of many random profiles)")
        return {}
    p = t.number("fractile", DEFAULT_FRACTILE)
    if not 0.0 < p < 1.0:
        raise ScenarioError(f"{t.path}.fractile", t.raw("fractile"), "a probability p with 0 < p < 1 (e.g. 0.95)")
    return {"fractile": p}


def seeds_of(group: GroupSpec) -> tuple[int | None, ...]:
    """The seeds of a group's runs; ``(None,)`` for a group without a seed axis (one run per grid point)."""
    return (None,) if group.seeds is None else group.seeds


def with_seed(scenario: Scenario, seed: int | None) -> Scenario:
    """``scenario`` with ``seed`` in its ``[track.irregularity]`` (as it is for None)."""
    if seed is None:
        return scenario
    irr = scenario.irregularity.as_dict()
    irr["seed"] = int(seed)
    track = scenario.track.as_dict()
    track["irregularity"] = irr
    return replace(scenario, track=Entries.of(track))

