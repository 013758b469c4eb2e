"""The time left of a run and of a study: shown only once it rests on work measured after the
start-up (kernel compilation, FMU and worker start), checked on a fake clock against the time the
fake work really takes."""
from __future__ import annotations

import heapq
import io
import re

import pytest

from trainbridge.orchestrator.executors import StudyProgress
from trainbridge.orchestrator.progress import ESTIMATING, RUN_OVERHEAD, Rate, RunProgress, run_work


class Clock:
    t = 0.0

    def __call__(self) -> float:
        return self.t


class Stream(io.StringIO):
    def isatty(self):
        return True  # a terminal: a line every 0.5 s


def left_of(line: str) -> float | None:
    m = re.search(r"about (\d+) s left", line)
    return None if m is None else float(m.group(1))


# ----------------------------------------------------------------------------- Rate
def test_rate_is_measured_from_the_last_warmup_event():
    r = Rate(warmup=2, min_events=2)
    r.add(10.0, 1.0)  # the start-up: 10 s for 1 unit
    r.add(11.0, 2.0)  # the anchor
    r.add(12.0, 4.0)
    assert r.per_second() is None  # one event after the anchor: not yet
    r.add(13.0, 6.0)
    assert r.per_second() == pytest.approx(2.0)  # 4 units in 2 s, the start-up left out
    assert r.left_s(13.0, 10.0) == pytest.approx(5.0)
    assert r.left_s(14.5, 10.0) == pytest.approx(3.5)  # less the time since the last event
    assert r.left_s(30.0, 10.0) == 0.0  # never negative


def test_rate_waits_for_its_span_and_its_work():
    r = Rate(warmup=1, min_span_s=1.0, min_work=3.0)
    r.add(5.0, 0.0)
    r.add(5.5, 1.0)
    assert r.per_second() is None  # 0.5 s measured
    r.add(6.5, 3.0)
    assert r.per_second() is None  # 3 units: not more than min_work
    r.add(7.0, 4.0)
    assert r.per_second() == pytest.approx(2.0)
    still = Rate()
    still.add(0.0, 5.0)
    still.add(1.0, 5.0)
    assert still.per_second() is None  # no work done: no rate (not an infinite time)


# ----------------------------------------------------------------------------- one run
def test_a_run_says_estimating_until_steps_after_its_start_up_are_measured():
    """The co-simulation master reports step 0 after an 18 s start-up, then every 500 steps at
    1 000 steps/s: no time left at step 0 (it said "about 121875 s left"), then the true one."""
    clock, stream = Clock(), Stream()
    p = RunProgress("paper (iterative)", stream=stream, clock=clock)
    n = 6825
    clock.t = 18.0
    p(0, n)
    assert stream.getvalue().endswith(f"(0/6,825 steps, 18 s, {ESTIMATING})\x1b[K")
    for k in range(500, n, 500):
        clock.t = 18.0 + k / 1000.0
        p(k, n)
        left = left_of(stream.getvalue().rsplit("\r", 1)[-1])
        truth = (n - k) / 1000.0
        if k < 1000:  # under MIN_MEASURED_S of measured steps
            assert left is None, k
        else:
            assert left == pytest.approx(truth, abs=0.5), k


def test_a_short_run_with_a_long_compile_is_not_given_hours():
    """701 steps in blocks of 100, the first block 5.5 s (compilation), the rest 0.4 s each: it
    said 6 284 s; no line now says more than the time really left, rounded."""
    clock, stream = Clock(), Stream()
    p = RunProgress("beam (coupled)", stream=stream, clock=clock)
    t, said = 0.0, []
    for k in (100, 200, 300, 400, 500, 600, 700, 701):
        t += 5.5 if k == 100 else (0.4 if k < 701 else 0.004)
        clock.t = t
        before = len(stream.getvalue())
        p(k, 701)
        line = stream.getvalue()[before:]
        if "steps" in line:  # a line written now
            said.append(line)
            left, truth = left_of(line), 5.5 + 6 * 0.4 + 0.004 - t
            assert left is None or left <= truth + 0.5, (k, line, truth)
    assert ESTIMATING in said[0] and left_of(said[-1]) is not None  # estimated once steps were measured


# ----------------------------------------------------------------------------- a study
def schedule(specs, workers=2, startup=20.0):
    """Completion times of a study's runs (longest first, as the study queues them) on ``workers``
    processes, each run costing 0.35 s + 0.68 s / (v dt) (the paper's quick study, measured) or
    0.3 s at zero speed, and each worker's first run ``startup`` more (spawn, compile)."""
    def cost(r):
        v, dt = r["speed_kmh"], r["dt_s"]
        return 0.3 if v == 0 else 0.35 + 0.68 / (v * dt)

    free = [(0.0, w, True) for w in range(workers)]
    done = []
    for r in sorted(specs, key=lambda r: -1.0 / max(r["speed_kmh"], 1.0)):
        t, w, first = heapq.heappop(free)
        end = t + cost(r) + (startup if first else 0.0)
        done.append((end, r))
        heapq.heappush(free, (end, w, False))
    return sorted(done, key=lambda x: x[0])


SPEEDS = (0, 20, 40, 60, 80, 90, 100, 110, 115, 120, 140, 160, 180, 200)
QUICK = [{"speed_kmh": float(v), "dt_s": 0.005 if v <= 60 else 0.0025} for v in SPEEDS for _ in range(11)]


def study_lines(weighted: bool):
    events = schedule(QUICK)
    clock, stream = Clock(), io.StringIO()
    p = StudyProgress(len(QUICK), 0, warmup=2, stream=stream, clock=clock,
                      todo_work=sum(map(run_work, QUICK)) if weighted else None)
    out = []
    for t, spec in events:
        clock.t = t
        before = len(stream.getvalue())
        p.update(True, run_work(spec) if weighted else 1.0)
        out.append((t, stream.getvalue()[before:]))
    return out, events[-1][0]


def hms_s(text: str) -> float:
    m = re.fullmatch(r"(?:(\d+)h)?(\d+)m(\d+)s", text)
    h, mi, s = (int(x or 0) for x in m.groups())
    return 3600 * h + 60 * mi + s


def test_a_study_weighs_its_runs_by_their_steps_and_waits_for_the_start_up():
    """The quick paper study's 154 runs on 2 workers: "ETA estimating..." through the start-up
    and the zero-speed runs, then within a factor 0.8-1.5 of the time really left (the count of
    runs, with the slow runs first, said 27 min for 7)."""
    lines, end = study_lines(weighted=True)
    shown = [(t, ln) for t, ln in lines if ln]
    assert shown[0][1].startswith("study: 1/154 runs done, 0 failed, ETA estimating...")
    first = next(k for k, (_, ln) in enumerate(shown) if "estimating" not in ln)
    assert first >= 1
    for t, ln in shown[first:]:
        eta = hms_s(re.search(r"ETA (\S+)", ln).group(1))
        truth = end - t
        if truth > 10:
            assert 0.8 * truth <= eta <= 1.5 * truth, (t, ln, truth)
    assert shown[-1][1] == "study: 154/154 runs done, 0 failed, ETA 0m00s\n"


def test_a_study_counted_by_runs_still_waits_for_its_warmup():
    """Without the runs' work (one unit each) the line keeps its form and says nothing of the
    time left before 2 runs past the 2 of the start-up."""
    lines, _ = study_lines(weighted=False)
    texts = [ln for _, ln in lines]
    assert all("estimating" in ln for ln in texts[:3] if ln)
    assert "estimating" not in texts[3]


def test_a_resumed_study_counts_its_stored_runs_done_and_measures_the_new_ones():
    clock, stream = Clock(), io.StringIO()
    p = StudyProgress(10, 6, warmup=1, stream=stream, clock=clock)
    for k, t in enumerate((30.0, 32.0, 34.0, 36.0)):  # the first one holds the start-up
        clock.t = t
        p.update(k != 1)
    lines = stream.getvalue().splitlines()
    assert lines[0] == "study: 7/10 runs done, 0 failed, ETA estimating..."
    assert lines[-1] == "study: 9/10 runs done, 1 failed, ETA 0m00s"
    p2 = StudyProgress(10, 6, warmup=1, stream=io.StringIO(), clock=clock)
    clock.t = 30.0
    p2.update(True)
    clock.t = 32.0
    p2.update(True)
    assert p2.rate.left_s(32.0, p2.todo_work - p2.work_done) == pytest.approx(4.0)  # 2 runs at 2 s each


def test_run_work_follows_the_steps_of_a_passage():
    """The steps of a passage go as 1 / (v dt): the 20 km/h runs of the paper study (dt 5 ms)
    five times the 200 km/h ones (dt 2.5 ms); the set-up adds the same to each."""
    slow, fast = run_work({"speed_kmh": 20.0, "dt_s": 0.005}), run_work({"speed_kmh": 200.0, "dt_s": 0.0025})
    assert (slow - RUN_OVERHEAD) / (fast - RUN_OVERHEAD) == pytest.approx(5.0)
    # measured stepping times of those runs in the quick paper study: 7.18 s and 1.69 s (ratio 4.25)
    assert slow / fast == pytest.approx(7.18 / 1.69, rel=0.05)
    assert run_work({"speed_kmh": 0.0, "dt_s": 0.005}) == RUN_OVERHEAD  # quasi-static: set-up only
