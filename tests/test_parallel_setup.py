"""The set-up a study's runs share (orchestrator/study_setup.py): the linear bridge of each damping
case and the static envelope of each configuration are built once in the whole study, by set-up
tasks, and sent to the workers with the runs; the numbers are those of one process building its own.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from trainbridge.orchestrator import study as st
from trainbridge.orchestrator import study_setup as su
from trainbridge.orchestrator.executors import LocalProcesses
from trainbridge.orchestrator.study import execute, expand, resolve_study, run_one

DATA = Path(__file__).parent / "data"
SMALL = str(DATA / "small_study.toml")


def three_configurations(tmp_path: Path) -> Path:
    """The small study with a third model: three configurations (damping case, train, model) of one bridge."""
    text = Path(SMALL).read_text().replace('models = ["car_10dof", "moving_force_4axle"]',
                                           'models = ["car_10dof", "moving_force_4axle", "moving_mass_4axle"]')
    assert "moving_mass_4axle" in text
    path = tmp_path / "study.toml"
    path.write_text(text)
    return path


def counted_run(scenario, spec: dict, fmu_dir: str | None) -> dict:
    """:func:`run_one`, with the process that computed it and what that process had built by then."""
    return {**run_one(scenario, spec, fmu_dir), "pid": os.getpid(), "built": dict(su.BUILT)}


def clear_registry() -> None:
    for kind, registry in su._REGISTRY.items():
        registry.clear()
        su.BUILT[kind] = 0


class CountingProcesses(LocalProcesses):
    """Local workers that count the set-up tasks sent to them."""

    sent: list = []

    def submit(self, fn, *args):
        if fn is st.setup_task:
            CountingProcesses.sent.append((args[2], tuple(sorted(args[3]))))
        return super().submit(fn, *args)


def test_two_workers_build_each_setup_once_in_the_study_and_give_the_numbers_of_one(tmp_path, monkeypatch):
    sc = resolve_study(str(three_configurations(tmp_path)))
    runs = expand(sc)
    configs = {(r["damping_case"], r["train"], r["model"]) for r in runs}
    assert len(configs) == 3 and len(runs) == 9
    serial = {}
    clear_registry()
    for r in runs:  # one process, building its own
        serial[r["run_id"]] = run_one(sc, r)["results"]
    monkeypatch.setattr(st, "LocalProcesses", CountingProcesses)
    CountingProcesses.sent = []
    results, failures = execute(sc, runs, tmp_path / "out", workers=2, task=counted_run)
    assert failures == []
    assert {r["run_id"]: r["results"] for r in results} == serial  # bit for bit
    # one set-up task per configuration in the study, the first of the bridge's building it too
    # (the others sent with the bridge that one built)
    assert sorted(CountingProcesses.sent) == sorted([(("bridge", "static"), ())] + [(("static",), ("bridge",))] * 2)
    # and no worker built anything of its own: what each had built is what it was asked to
    built = {}
    for r in results:
        built[r["pid"]] = {k: max(v, built.get(r["pid"], {}).get(k, 0)) for k, v in r["built"].items()}
    assert sum(b["static"] for b in built.values()) <= len(configs)
    assert sum(b["bridge"] for b in built.values()) <= 1


def test_setup_built_in_another_process_gives_the_same_numbers_and_is_not_built_again():
    sc = resolve_study(SMALL)
    runs = expand(sc)
    clear_registry()
    own = {r["run_id"]: run_one(sc, r)["results"] for r in runs}
    ex = LocalProcesses(1)
    try:
        shared = {}
        for r in runs:
            keys = su.setup_keys(sc, r)
            if keys[su.STATIC] not in {k for k, _ in shared.values()} or su.BRIDGE not in shared:
                fut = ex.submit(st.setup_task, sc, r, (su.BRIDGE, su.STATIC))
                got = fut.result(timeout=120)
                ex.release(fut)
                shared.setdefault(su.BRIDGE, got[su.BRIDGE])
                shared[(su.STATIC, keys[su.STATIC])] = got[su.STATIC]
    finally:
        ex.close()
    clear_registry()
    for r in runs:
        keys = su.setup_keys(sc, r)
        st.run_task(run_one, sc, r, None, {su.BRIDGE: shared[su.BRIDGE], su.STATIC: shared[(su.STATIC, keys[su.STATIC])]})
    assert su.BUILT == {su.BRIDGE: 0, su.STATIC: 0}  # installed, never built here
    for r in runs:
        assert run_one(sc, r)["results"] == own[r["run_id"]]
    assert su.BUILT == {su.BRIDGE: 0, su.STATIC: 0}


def test_the_plan_builds_each_key_once_holds_back_the_runs_that_need_it_and_gives_up_on_a_failure(tmp_path):
    sc = resolve_study(str(three_configurations(tmp_path)))
    runs = sorted(expand(sc), key=lambda r: (r["model"], r["speed_kmh"]))
    a1, a2 = [r for r in runs if r["model"] == "car_10dof"][:2]
    b1 = next(r for r in runs if r["model"] == "moving_force_4axle")
    plan = su.SetupPlan(sc)
    assert plan.ticket(a1) == ("build", {}, ("bridge", "static"))
    plan.started(a1, ("bridge", "static"))
    assert plan.ticket(a2) == ("wait", {}, ())  # its configuration is being built
    assert plan.ticket(b1) == ("wait", {}, ())  # another configuration, but its bridge is being built
    plan.ended(a1, ("bridge", "static"), {"bridge": ("kb", b"B"), "static": ("ks", b"S")})
    what, send, kinds = plan.ticket(a2)
    assert what == "run" and send["bridge"][1] == b"B" and send["static"][1] == b"S" and kinds == ()
    what, send, kinds = plan.ticket(b1)  # the bridge is held: only its envelope is built, on the bridge sent
    assert (what, set(send), kinds) == ("build", {"bridge"}, ("static",))
    plan.started(b1, ("static",))
    plan.ended(b1, ("static",), None)  # the set-up task failed: its runs build their own
    what, send, kinds = plan.ticket(b1)
    assert (what, set(send), kinds) == ("run", {"bridge"}, ())


def test_the_keys_name_what_the_setup_depends_on_and_nothing_else(tmp_path):
    """Every speed of a configuration shares its set-up; another load step, damping or train does
    not (a long-lived Dask worker may compute several studies, so a key must never be stale)."""
    from dataclasses import replace

    sc = resolve_study(str(three_configurations(tmp_path)))
    runs = expand(sc)
    car = [r for r in runs if r["model"] == "car_10dof"]
    keys = [su.setup_keys(sc, r) for r in car]
    assert len({k[su.STATIC] for k in keys}) == 1 and len({k[su.BRIDGE] for k in keys}) == 1
    assert len({r["speed_kmh"] for r in car}) == 3
    force = su.setup_keys(sc, next(r for r in runs if r["model"] == "moving_force_4axle"))
    assert force[su.STATIC] != keys[0][su.STATIC] and force[su.BRIDGE] == keys[0][su.BRIDGE]
    coarser = replace(sc, study=replace(sc.study, static_step=0.2))
    assert su.setup_keys(coarser, car[0])[su.STATIC] != keys[0][su.STATIC]
    other_case = {**car[0], "damping_case": 1}
    assert su.setup_keys(sc, other_case)[su.STATIC] != keys[0][su.STATIC]


FAULTS = """
import resource, sys
import numpy as np
from trainbridge.orchestrator.workers import unpin_malloc

def faults():
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(200):
        a = np.ones(1 << 17)  # 1 MiB, allocated and freed as a solver's step arrays are
        del a
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before

pinned = faults()
print(unpin_malloc(), pinned, faults())
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_a_pinned_malloc_threshold_as_dask_sets_it_is_undone_and_arrays_stop_faulting():
    """Dask's nanny starts workers with MALLOC_TRIM_THRESHOLD_=65536: every large array is then mapped
    afresh (a page fault per 4 kB); after :func:`unpin_malloc` the freed memory is reused."""
    env = {**os.environ, "MALLOC_TRIM_THRESHOLD_": "65536"}
    out = subprocess.run([sys.executable, "-c", FAULTS], env=env, capture_output=True, text=True, timeout=120)
    tuned, pinned, after = out.stdout.split()
    assert tuned == "True", out.stderr
    assert int(pinned) > 200 * 200  # about 256 faults per MiB array
    assert int(after) < 1000
    env.pop("MALLOC_TRIM_THRESHOLD_")
    out = subprocess.run([sys.executable, "-c", FAULTS], env=env, capture_output=True, text=True, timeout=120)
    assert out.stdout.split()[0] == "False"  # nothing pinned: glibc's own rule is left alone
