"""The watchdog's child process (orchestrator/isolation.py) on its own, with stand-ins for a
co-simulation: a result comes back, an exception comes back as itself, an exit or a signal in the
child is a failure naming how it ended, and a step that does not return is stopped after the
step limit, naming the step, the time and the FMU instance. The same holds inside a daemonic
process (a Dask worker's or a process pool's), which may not start multiprocessing children."""
from __future__ import annotations

import multiprocessing as mp
import os
import signal
import time

import pytest

from trainbridge.orchestrator import isolation
from trainbridge.orchestrator.errors import RunFailed


def doubled(x: float) -> dict:
    return {"x": 2 * x, "pid": os.getpid()}


def raises() -> None:
    raise RunFailed("the coupling diverged at step 7")


def exits(code: int) -> None:
    os._exit(code)


def killed() -> None:
    os.kill(os.getpid(), signal.SIGSEGV)


def hangs_at_step(k: int, t: float, name: bytes) -> None:
    """Completes ``k`` steps (the last at ``t``), then calls into ``name`` and never returns."""
    isolation.BEACON.step(k, t)
    isolation.BEACON.calling(name)
    time.sleep(600)


def test_the_result_comes_back_from_another_process():
    out = isolation.run_watched(doubled, (1.5,), step_limit_s=5.0)
    assert out["x"] == 3.0 and out["pid"] != os.getpid()


def test_an_exception_in_the_child_is_raised_here_as_itself():
    with pytest.raises(RunFailed, match="diverged at step 7"):
        isolation.run_watched(raises, (), step_limit_s=5.0)


@pytest.mark.parametrize("fn, args, how", [(exits, (0,), "exited with code 0 without a result"),
                                           (exits, (3,), "exited with code 3 without a result"),
                                           (killed, (), "was killed by signal SIGSEGV")])
def test_a_child_that_ends_without_a_result_fails_the_run(fn, args, how):
    with pytest.raises(RunFailed) as err:
        isolation.run_watched(fn, args, step_limit_s=5.0)
    assert how in str(err.value) and "while the FMUs were set up" in str(err.value)


def test_a_step_that_does_not_return_is_stopped_after_the_limit_naming_step_time_and_instance():
    t0 = time.monotonic()
    with pytest.raises(RunFailed) as err:
        isolation.run_watched(hangs_at_step, (41, 0.164, b"vehicle02"), step_limit_s=1.0)
    elapsed = time.monotonic() - t0
    message = str(err.value)
    assert "no step completed for 1 s at step 42 (t = 0.1640 s)" in message, message
    assert "FMU instance 'vehicle02'" in message
    assert 1.0 <= elapsed < 1.0 + 10 * isolation.POLL_S + 5.0  # killed soon after the limit, not at 600 s


def _in_daemon(queue, fn, args, limit):
    """In a daemonic process: the outcome of ``run_watched(fn, args)`` as text, or the result."""
    try:
        queue.put(("ok", isolation.run_watched(fn, args, step_limit_s=limit)))
    except Exception as exc:
        queue.put(("error", f"{type(exc).__name__}: {exc}"))


@pytest.mark.parametrize("fn, args, expected", [
    (doubled, (2.0,), ("ok", 4.0)),
    (hangs_at_step, (3, 0.012, b"vehicle01"), ("error", "no step completed for 1 s at step 4 (t = 0.0120 s)"))])
def test_a_daemonic_process_runs_the_child_too(fn, args, expected):
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_in_daemon, args=(queue, fn, args, 1.0), daemon=True)
    proc.start()
    try:
        status, value = queue.get(timeout=60)
    finally:
        proc.join(timeout=10)
    assert status == expected[0], value
    if status == "ok":
        assert value["x"] == expected[1]
    else:
        assert value.startswith("RunFailed") and expected[1] in value and "'vehicle01'" in value, value


def test_the_beacon_carries_steps_time_and_a_truncated_name():
    beacon, fd = isolation.Beacon.new()
    os.close(fd)
    assert (beacon.steps, beacon.time_s, beacon.instance) == (-1, 0.0, "")
    beacon.step(12, 0.048)
    beacon.calling(b"x" * 500)
    assert (beacon.steps, beacon.time_s) == (12, 0.048)
    assert beacon.instance == "x" * (isolation.NAME_BYTES - 1)
    beacon.calling(b"bridge")  # a shorter name leaves nothing of the longer one
    assert beacon.instance == "bridge"
    beacon.close()
