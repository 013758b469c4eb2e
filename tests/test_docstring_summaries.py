"""The API reference's one-line summaries: autosummary cuts a docstring at its first ". ", so a
literal holding ". " (``x[1] .. x[n]``) is cut open and the slow API build fails. Checked here,
in the everyday run, for every public function, class and method of the three packages."""
from __future__ import annotations

import importlib
import inspect
import pkgutil
import re

import pytest

#: Summaries known to be cut (named in docs/conf.py's KNOWN_DOCSTRING_DEFECTS).
KNOWN = {"trainbridge.orchestrator.coupling.convergence.norm2"}


def summary(doc: str) -> str:
    """The first sentence as autosummary takes it: up to the first ". " of the first paragraph."""
    first = inspect.cleandoc(doc).split("\n\n")[0].replace("\n", " ")
    cut = re.search(r"\.\s", first)
    return first[: cut.start() + 1] if cut else first


def public_docstrings():
    for pkg in ("models", "fmus", "orchestrator"):
        base = importlib.import_module(f"trainbridge.{pkg}")
        for info in pkgutil.walk_packages(base.__path__, f"trainbridge.{pkg}."):
            module = importlib.import_module(info.name)
            for name, obj in vars(module).items():
                if name.startswith("_") or getattr(obj, "__module__", None) != info.name:
                    continue
                yield f"{info.name}.{name}", obj.__doc__
                if inspect.isclass(obj):
                    for attr, member in vars(obj).items():
                        if not attr.startswith("_"):
                            yield f"{info.name}.{name}.{attr}", getattr(member, "__doc__", None)


def test_no_summary_is_cut_inside_a_literal():
    cut = [name for name, doc in public_docstrings()
           if isinstance(doc, str) and summary(doc).count("``") % 2 and name not in KNOWN]
    assert cut == []


@pytest.mark.parametrize("doc, bad", [('"""Steps ``k0 .. k1 - 1`` of the block."""', True),
                                      ('"""Steps ``k0`` to ``k1 - 1``. Then more."""', False)])
def test_the_check_sees_a_cut_literal(doc, bad):
    assert bool(summary(doc.strip('"')).count("``") % 2) is bad
