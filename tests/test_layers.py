"""The package's layers as a checked contract (import-linter, configured in pyproject.toml).

``models`` imports nothing from ``fmus`` or ``orchestrator``, ``fmus`` nothing from
``orchestrator``, and no module imports another that imports it back, function-local imports
included.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _lint_imports() -> subprocess.CompletedProcess:
    exe = shutil.which("lint-imports") or str(Path(sys.executable).with_name("lint-imports"))
    return subprocess.run([exe, "--config", str(ROOT / "pyproject.toml"), "--no-cache"], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


def _lint_with_probe(tmp_path: Path, contract: str) -> subprocess.CompletedProcess:
    """import-linter on the project's contracts plus one named "probe" (the TOML body given)."""
    config = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    probe = tmp_path / "pyproject.toml"
    probe.write_text(config + '\n[[tool.importlinter.contracts]]\nname = "probe"\n' + contract, encoding="utf-8")
    exe = shutil.which("lint-imports") or str(Path(sys.executable).with_name("lint-imports"))
    return subprocess.run([exe, "--config", str(probe), "--no-cache"], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)


def test_import_contracts_hold():
    if not (ROOT / "pyproject.toml").is_file():
        pytest.skip("not run from a source checkout")
    result = _lint_imports()
    assert result.returncode == 0, result.stdout + result.stderr
    assert "0 broken" in result.stdout


def test_contracts_catch_an_upward_import(tmp_path):
    """The checker itself: an extra contract that forbids an import we know exists must break."""
    result = _lint_with_probe(tmp_path, 'type = "forbidden"\nsource_modules = ["trainbridge.orchestrator.run"]\n'
                                        'forbidden_modules = ["trainbridge.models"]\n')
    assert result.returncode != 0
    assert "probe BROKEN" in result.stdout


def test_wing_contract_catches_a_reversed_wing(tmp_path):
    """The wing order inside models is checked: a probe that puts the bridge above the solvers
    (which import it) must break, while the real contract holds (test_import_contracts_hold)."""
    result = _lint_with_probe(tmp_path, 'type = "layers"\ncontainers = ["trainbridge.models"]\n'
                                        'layers = ["bridge", "solvers"]\n')
    assert result.returncode != 0
    assert "probe BROKEN" in result.stdout
    assert "trainbridge.models.solvers" in result.stdout  # the import that breaks it is named


def test_models_top_level_holds_only_shared_modules():
    """models/ keeps its numerics in wings: at most six modules at its top level."""
    top = sorted(p.name for p in (ROOT / "models").glob("*.py"))
    assert len(top) <= 6, top


def test_no_dead_code():
    """vulture finds no unused code at 80 % confidence or more in the three packages."""
    if not (ROOT / "pyproject.toml").is_file():
        pytest.skip("not run from a source checkout")
    exe = shutil.which("vulture") or str(Path(sys.executable).with_name("vulture"))
    result = subprocess.run([exe, "models", "fmus", "orchestrator", "--min-confidence", "80"], cwd=ROOT,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0 and not result.stdout.strip(), result.stdout + result.stderr
