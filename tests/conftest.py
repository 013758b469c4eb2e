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


#: Tests of over about 5 s each on a quiet machine (end-to-end studies, FMU runs, watchdog waits), by file and function: the
#: everyday run leaves them out, ``--slow`` adds them, CI runs them (``.ci/run``). Named here rather
#: than decorated so that the everyday set is reviewed in one place; tests/test_suite_shape.py checks
#: that every name exists. A test may also carry ``@pytest.mark.slow`` itself.
SLOW_TESTS = (
    "test_bridge_file.py::test_an_exported_bridge_read_back_is_the_same_model",
    "test_cable_stayed.py::test_quick_study_of_a_harp_and_a_fan_end_to_end",
    "test_coupled.py::test_damped_sprung_mass_with_wheel_over_a_sine_against_modal_solution",
    "test_dask_faults.py::test_a_killed_worker_costs_its_run_one_more_start_and_every_run_is_stored_once",
    "test_dask_faults.py::test_with_no_retry_the_killed_worker_fails_its_runs_and_a_resumed_study_computes_them",
    "test_dask_fmus.py::test_a_hanging_fmu_on_a_dask_worker_is_stopped_and_its_run_recorded_failed",
    "test_dask_fmus.py::test_a_vehicle_fmu_study_on_two_dask_workers_writes_the_tables_of_one_local_worker",
    "test_en1991_check.py::test_the_shipped_checks_deck_acceleration_is_converged_in_the_time_step",
    "test_en1991_check.py::test_the_study_writes_the_en_report",
    "test_en1991_fmus.py::test_hslm_at_resonance_iterative_is_coupled",
    "test_en1991_fmus.py::test_hslm_on_the_explicit_master_is_coupled",
    "test_examples.py::test_impact_study_runs_and_its_static_moment_is_the_influence_lines",
    "test_fmus.py::test_fmus_built_after_fmus_ran_in_the_process_have_binaries",
    "test_hslm.py::test_hslm_b_in_a_scenario_and_a_study",
    "test_master_fmu.py::test_saved_states_do_not_accumulate",
    "test_own_vehicle_fmu.py::test_a_study_run_whose_fmu_hangs_is_stopped_and_recorded_failed",
    "test_own_vehicle_fmu.py::test_a_vehicle_fmu_that_hangs_exits_or_crashes_fails_the_run",
    "test_own_vehicle_fmu.py::test_an_fmu_equal_to_a_built_in_vehicle_gives_its_forces_and_impact_factors",
    "test_own_vehicle_fmu.py::test_the_example_runs_compares_and_studies_from_its_own_commands",
    "test_reliability.py::test_concurrent_runs_into_one_folder_never_mix",
    "test_study.py::test_dask_cluster_gives_the_same_numbers",
    "test_study.py::test_killed_study_resumes_with_identical_results",
    "test_study_faults.py::test_a_dying_worker_costs_only_its_own_run",
    "test_study_faults.py::test_a_stored_run_edited_by_hand_is_computed_again",
    "test_study_faults.py::test_corrupt_stored_run_is_computed_again",
)


def pytest_addoption(parser):
    parser.addoption("--slow", action="store_true", default=False,
                     help="also run the slow tests (the default run leaves them out; CI runs them)")


def _is_slow(item) -> bool:
    name = f"{Path(str(item.fspath)).name}::{item.originalname or item.name}"
    return name in SLOW_TESTS or item.get_closest_marker("slow") is not None


def pytest_collection_modifyitems(config, items):
    """Slow tests (:data:`SLOW_TESTS`, or marked ``slow``) are marked, and deselected unless
    ``--slow`` is given: the everyday run stays short and CI (``.ci/run``) runs the whole suite."""
    for item in items:
        if _is_slow(item) and item.get_closest_marker("slow") is None:
            item.add_marker(pytest.mark.slow)
    if config.getoption("--slow"):
        return
    slow = [item for item in items if item.get_closest_marker("slow")]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [item for item in items if not item.get_closest_marker("slow")]
