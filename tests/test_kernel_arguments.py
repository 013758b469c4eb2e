"""The compiled functions take named arguments, and the code stays in readable pieces.

Every function that ``models`` compiles (decorated ``@_jit`` or ``@jit``) takes at most ten
parameters and never reads a parameter's entries by position (``coef[3]``): its tuples are named
(numba compiles their attribute access). Functions are at most 80 lines of code (docstrings
apart), files at most 500 lines, in every package (models, fmus, orchestrator).
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = sorted((ROOT / "models").rglob("*.py"))
#: Every package of the program: the length limits hold for all of it.
PACKAGES = sorted(p for pkg in ("models", "fmus", "orchestrator") for p in (ROOT / pkg).rglob("*.py"))


def _functions(path: Path):
    tree = ast.parse(path.read_text())
    return [n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))]


def _compiled(fn) -> bool:
    names = {d.id if isinstance(d, ast.Name) else getattr(d, "attr", "") for d in fn.decorator_list}
    return bool(names & {"_jit", "jit", "njit", "_inlined", "jit_inlined"})


def _code_lines(fn) -> int:
    body = fn.body
    doc = body[0] if body and isinstance(body[0], ast.Expr) and isinstance(getattr(body[0], "value", None), ast.Constant) else None
    lines = set(range(fn.body[0].lineno, fn.end_lineno + 1))
    if doc is not None:
        lines -= set(range(doc.lineno, doc.end_lineno + 1))
    return len(lines)


COMPILED = [(p, f) for p in SOURCES for f in _functions(p) if _compiled(f)]


def test_there_are_compiled_functions_to_check():
    assert len(COMPILED) > 20


@pytest.mark.parametrize("path, fn", COMPILED, ids=[f"{p.stem}.{f.name}" for p, f in COMPILED])
def test_compiled_functions_take_named_arguments(path, fn):
    params = [a.arg for a in fn.args.args]
    assert len(params) <= 10, f"{path.name}:{fn.name} takes {len(params)} parameters"
    for node in ast.walk(fn):
        if (isinstance(node, ast.Subscript) and isinstance(node.value, ast.Name) and node.value.id in params
                and isinstance(node.slice, ast.Constant) and isinstance(node.slice.value, int)):
            pytest.fail(f"{path.name}:{fn.name} line {node.lineno} reads {node.value.id}[{node.slice.value}] by position")


def test_functions_are_short_and_files_are_not_long():
    long_functions = [f"{p.relative_to(ROOT)}:{f.name} ({_code_lines(f)} lines)" for p in PACKAGES for f in _functions(p)
                      if _code_lines(f) > 80]
    long_files = [f"{p.relative_to(ROOT)} ({n} lines)" for p in PACKAGES if (n := len(p.read_text().splitlines())) > 500]
    assert len(PACKAGES) > 140
    assert long_functions == [] and long_files == []


def test_the_probe_sees_a_positional_read_and_a_long_signature():
    """The checks can fail: a kernel in the old style is caught."""
    src = "@_jit\ndef k(a, b, c, d, e, f, g, h, i, j, coef):\n    return coef[3]\n"
    fn = _functions_of(src)[0]
    assert _compiled(fn) and len(fn.args.args) == 11
    assert any(isinstance(n, ast.Subscript) and isinstance(n.slice, ast.Constant) for n in ast.walk(fn))


def _functions_of(src: str):
    return [n for n in ast.walk(ast.parse(src)) if isinstance(n, ast.FunctionDef)]
