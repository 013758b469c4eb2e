"""User vehicle FMUs in a study on a Dask cluster (a LocalCluster of worker processes, which are
daemonic, so they cannot start multiprocessing children):

* the per-step watchdog still stops an FMU whose ``doStep`` never returns: the run is recorded
  failed naming the FMU instance, the step and the time, and the study ends;
* a well-behaved FMU gives, on two Dask workers, the tables of one local worker byte for byte
  (each worker builds the bridge FMU from its content key in the shared build cache).
"""
from __future__ import annotations

import csv
import io
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from test_own_vehicle_fmu import BRIDGE, CAR, EXAMPLE, RUN_FAULTS, _toml_table, equivalent_wagon
from test_vehicle_fmu_example import _tool, readme_build_command

from trainbridge.orchestrator.errors import RunFailed
from trainbridge.orchestrator.study import run_study

distributed = pytest.importorskip("dask.distributed")
dask = pytest.importorskip("dask")

pytestmark = pytest.mark.integration


def build(source: Path, work: Path) -> Path:
    """A vehicle FMU built from a PythonFMU source with the example README's options (CLI, in a subprocess)."""
    options = [a for a in readme_build_command()[2:] if a.startswith("--")]
    subprocess.run([_tool("pythonfmu"), "build", "-f", str(source), "-d", str(work), *options], check=True,
                   capture_output=True, timeout=300)
    (fmu,) = work.glob("*.fmu")
    return fmu


@pytest.fixture
def cluster(tmp_path, monkeypatch):
    """Two single-thread Dask worker processes sharing one FMU build cache (set before they start)."""
    monkeypatch.setenv("TRAINBRIDGE_FMU_CACHE", str(tmp_path / "fmu_cache"))
    with dask.config.set({"distributed.comm.timeouts.connect": "5s"}):
        c = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0")
    try:
        yield c
    finally:
        c.close()


def daemonic_workers(address: str) -> list[bool]:
    def daemonic() -> bool:
        import multiprocessing as mp

        return mp.current_process().daemon

    with distributed.Client(address, timeout="10s") as client:
        return list(client.run(daemonic).values())


def study_file(tmp_path: Path, vehicle: str, speeds: list[float], timeout: float | None = None) -> Path:
    limit = f"[fmus]\nstep_timeout_s = {timeout}\n" if timeout else ""
    path = tmp_path / "study.toml"
    path.write_text(f'name = "own"\n{BRIDGE}\n[solver]\ndt = 0.004\n{limit}[study]\nstatic_step = 0.1\n'
                    f'[trains.own]\nvehicles = [{vehicle}]\n'
                    f'[[study.groups]]\nname = "g"\ntrains = ["own"]\nspeeds_kmh = {json.dumps(speeds)}\n')
    return path


def test_a_hanging_fmu_on_a_dask_worker_is_stopped_and_its_run_recorded_failed(tmp_path, cluster):
    assert daemonic_workers(cluster.scheduler_address) == [True, True]  # no multiprocessing child possible
    fmu = build(RUN_FAULTS / "hangs.py", tmp_path / "build")
    study = study_file(tmp_path, _toml_table({"fmu": str(fmu)}), [120.0], timeout=3.0)
    with pytest.raises(RunFailed, match="1 of 1 runs failed"):
        run_study(str(study), tmp_path / "s", scheduler=cluster.scheduler_address,
                  fmu_dir=tmp_path / "fmu_cache")
    (failed,) = (tmp_path / "s" / "runs").glob("*.failed.json")
    message = json.loads(failed.read_text())["message"]
    assert "no step completed for 3 s" in message and re.search(r"at step \d+ \(t = \d+\.\d+ s\)", message), message
    assert "FMU instance 'vehicle" in message, message


def test_a_vehicle_fmu_study_on_two_dask_workers_writes_the_tables_of_one_local_worker(tmp_path, cluster):
    d = tmp_path / "wagon"
    d.mkdir()
    shutil.copy(EXAMPLE / "wagon.py", d / "wagon.py")
    subprocess.run([_tool("pythonfmu"), *readme_build_command()[1:]], cwd=d, check=True, capture_output=True,
                   timeout=300)
    wagon = d / "build" / "TwoAxleWagon.fmu"
    study = study_file(tmp_path, _toml_table({"fmu": str(wagon), "parameters": equivalent_wagon(CAR)}),
                       [60.0, 90.0, 120.0])
    assert run_study(str(study), tmp_path / "local", workers=1, fmu_dir=tmp_path / "fmu_cache") == 0
    assert run_study(str(study), tmp_path / "dask", scheduler=cluster.scheduler_address,
                     fmu_dir=tmp_path / "fmu_cache") == 0
    local = (tmp_path / "local" / "impact_factors.csv").read_text()
    rows = list(csv.DictReader(io.StringIO(local)))
    assert {float(r["speed_kmh"]) for r in rows} == {60.0, 90.0, 120.0} and {r["model"] for r in rows} == {"own_vehicles"}
    assert (tmp_path / "dask" / "impact_factors.csv").read_text() == local
    assert sorted(p.name for p in (tmp_path / "dask" / "runs").iterdir()) == \
        sorted(p.name for p in (tmp_path / "local" / "runs").iterdir())
