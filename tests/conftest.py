"""Fixtures shared by the whole test run.

* ``fmu_cache``: one folder of FMU builds. A build is named by a key of its content (bridge,
  responses, slots, role), so the modules that use this folder build each distinct FMU once.
* ``fmu_problems``: FMPy's validation of an FMU file, computed once per distinct file content.
* ``paper_bridge_model``: the paper's bridge (scenario ``paper``) linearised about its dead load,
  built once.
"""
from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def fmu_cache(tmp_path_factory) -> Path:
    """The folder of FMU builds of the whole test run."""
    return tmp_path_factory.mktemp("fmu_cache")


@pytest.fixture(scope="session")
def fmu_problems() -> Callable[[Path], list[str]]:
    """``problems(fmu)``: what ``fmpy.validation.validate_fmu`` finds in an FMU file (an empty
    list when it is valid), validated once per distinct content (SHA-256 of the file)."""
    seen: dict[str, list[str]] = {}

    def problems(fmu: Path) -> list[str]:
        key = hashlib.sha256(Path(fmu).read_bytes()).hexdigest()
        if key not in seen:
            from fmpy.validation import validate_fmu

            seen[key] = list(validate_fmu(str(fmu)))
        return seen[key]

    return problems


@pytest.fixture(scope="session")
def paper_bridge_model():
    """``(bridge, dead-load state)`` of scenario ``paper`` (``factory.make_bridge``); the bridge is a
    frozen model and is not changed by the tests that share it."""
    from trainbridge.orchestrator import factory, scenario

    return factory.make_bridge(scenario.load("paper"))


def pytest_addoption(parser):
    parser.addoption("--slow", action="store_true", default=False,
                     help="also run the tests marked slow (the default run leaves them out; CI runs them)")


def pytest_collection_modifyitems(config, items):
    """Tests marked ``slow`` are deselected unless ``--slow`` is given: the everyday run stays short
    and CI (``.ci/run``) runs the whole suite."""
    if config.getoption("--slow"):
        return
    slow = [item for item in items if item.get_closest_marker("slow")]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [item for item in items if not item.get_closest_marker("slow")]
