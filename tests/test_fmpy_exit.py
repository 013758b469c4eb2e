"""The FMUs leave their host process cleanly: the FMI-toolchain example's SSP run by FMPy over the
whole passage in 20 fresh processes exits 0 every time. Before the front library released
PythonFMU's interpreter state itself, about half of these exits aborted ("corrupted double-linked
list", a write into freed memory by PythonFMU 0.7's library destructor). Runs
``benchmarks/fmpy_exit_repeat.py``, which prints each process's exit status."""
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
    proc = subprocess.run([sys.executable, str(SCRIPT), "--runs", "20"], capture_output=True,
                          text=True, timeout=1800)
    statuses = [line for line in proc.stdout.splitlines() if line.startswith("run ")]
    assert len(statuses) == 20, proc.stdout + proc.stderr
    assert proc.returncode == 0 and all(s.endswith("exit status 0") for s in statuses), proc.stdout
