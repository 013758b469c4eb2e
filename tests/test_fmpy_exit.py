"""The FMUs leave their host process cleanly: the same SSP run by FMPy in 20 fresh processes exits
0 every time (a crash at exit, "corrupted double-linked list", was once seen in one FMPy run in
three). Runs ``benchmarks/fmpy_exit_repeat.py``, which prints each process's exit status."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("fmpy")
SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "fmpy_exit_repeat.py"


@pytest.mark.slow
@pytest.mark.integration
def test_the_same_ssp_twenty_times_in_fmpy_exits_normally_every_time():
    proc = subprocess.run([sys.executable, str(SCRIPT), "--runs", "20", "--stop", "0.2"], capture_output=True,
                          text=True, timeout=1800)
    statuses = [line for line in proc.stdout.splitlines() if line.startswith("run ")]
    assert len(statuses) == 20, proc.stdout + proc.stderr
    assert proc.returncode == 0 and all(s.endswith("exit status 0") for s in statuses), proc.stdout
