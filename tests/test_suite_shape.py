"""The suite's own shape: every test named slow in conftest.py exists (a renamed test would
otherwise drop out of the list silently)."""
from __future__ import annotations

import ast
from pathlib import Path

from conftest import SLOW_TESTS

HERE = Path(__file__).resolve().parent


def _test_functions(path: Path) -> set[str]:
    return {n.name for n in ast.walk(ast.parse(path.read_text())) if isinstance(n, ast.FunctionDef)}


def test_every_slow_test_named_exists():
    missing = []
    for name in SLOW_TESTS:
        file, function = name.split("::")
        if not (HERE / file).is_file() or function not in _test_functions(HERE / file):
            missing.append(name)
    assert missing == []


def test_the_check_sees_a_missing_name():
    assert "test_every_slow_test_named_exists" in _test_functions(Path(__file__))
    assert "no_such_test" not in _test_functions(Path(__file__))
