"""The files a scenario's runs read (a profile, user FMUs) and the SHA-256 of their contents.

A study's run ids hash them (:func:`.study_plan.run_id`), so an edited file is never mistaken for a
finished run; each file is read once per process while it is unchanged.
"""
from __future__ import annotations

import os
import time

from .errors import ScenarioError
from .io import sha256_file
from .spec import Scenario
from .train_schema import is_fmu_vehicle


def input_files(scenario: Scenario) -> dict[str, str]:
    """The files a study's runs read, by scenario key: the irregularity profile and user FMUs."""
    files = {}
    irr = scenario.irregularity
    if irr["kind"] == "file":
        files["track.irregularity.path"] = irr["path"]
    if scenario.bridge.file is not None:
        files["bridge.file"] = scenario.bridge.file
    for model, path in sorted(scenario.fmus.vehicles.items):
        files[f"fmus.vehicles.{model}"] = path
    listed = [("train.vehicles", scenario.train.vehicles or ())] if scenario.train is not None else []
    listed += [(f"trains.{name}.vehicles", t["vehicles"]) for name, t in scenario.trains.items]
    for key, vehicles in listed:
        for k, v in enumerate(vehicles):
            if is_fmu_vehicle(v):
                files[f"{key}[{k}].fmu"] = v["fmu"]
    return files


def input_digests(scenario: Scenario) -> dict[str, str]:
    """SHA-256 (hex) of the contents of every file of :func:`input_files`, by path.

    Raises
    ------
    ScenarioError
        A file cannot be read.
    """
    out = {}
    for key, path in input_files(scenario).items():
        try:
            out[path] = _sha256_of(path)
        except OSError as exc:
            raise ScenarioError(key, path, f"a readable file ({exc.strerror or exc})") from None
    return out


#: Digests already computed in this process, by (path, size, mtime, inode): a file is read once
#: per study even though several steps (budget check, expansion) need the run ids.
_DIGESTS: dict[tuple, str] = {}

#: A file modified less than this long ago (ns) is hashed again each time: its next edit may
#: keep the same size and mtime (timestamps are as coarse as the kernel's clock tick).
_RACY_NS = 2_000_000_000


def _sha256_of(path: str) -> str:
    st = os.stat(path)
    key = (path, st.st_size, st.st_mtime_ns, st.st_ino)
    if key in _DIGESTS:
        return _DIGESTS[key]
    digest = sha256_file(path)
    if time.time_ns() - st.st_mtime_ns > _RACY_NS:
        _DIGESTS[key] = digest
    return digest
