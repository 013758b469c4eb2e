"""The documentation builds with warnings as errors, offline.

The ordinary suite builds every page but the API reference (``TRAINBRIDGE_DOCS_API=0``: the
pages from the docstrings take most of the build's time); the slow suite builds the whole site.
A broken cross-reference, a page left out of every table of contents, a bad directive or a
docstring that does not parse fails the build. Network access is refused in the build's
process, so a build that tried to fetch anything (intersphinx, a remote image) fails too.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
TIMEOUT = 900  # s

#: Run by the build's interpreter before Sphinx: any socket connection to a host raises.
NO_NETWORK = """
import socket, sys
def _refuse(*args, **kwargs):
    raise OSError("the documentation build must not use the network")
socket.socket.connect = _refuse
socket.create_connection = _refuse
from sphinx.cmd.build import main
sys.exit(main(sys.argv[1:]))
"""


def build(out: Path, *, api: bool) -> subprocess.CompletedProcess:
    """``sphinx -b html -W --keep-going docs OUT/html``, with or without the API pages, on a copy
    of ``docs/`` and ``examples/`` under ``out`` (the API stubs are written beside the sources)."""
    ignore = shutil.ignore_patterns("_build", "generated", "results", "build", "fmus", "__pycache__")
    for folder in ("docs", "examples"):
        shutil.copytree(ROOT / folder, out / folder, ignore=ignore)
    env = dict(os.environ, TRAINBRIDGE_DOCS_API="1" if api else "0", OPENBLAS_NUM_THREADS="1",
               MPLBACKEND="Agg")
    argv = [sys.executable, "-c", NO_NETWORK, "-b", "html", "-W", "--keep-going", "-q",
            "-d", str(out / ".doctrees"), str(out / "docs"), str(out / "html")]
    return subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, timeout=TIMEOUT)


def _pages(html: Path) -> set[str]:
    return {str(p.relative_to(html)) for p in html.rglob("*.html")}


def test_docs_build_without_warnings(tmp_path):
    run = build(tmp_path, api=False)
    assert run.returncode == 0, run.stdout + run.stderr
    pages = _pages(tmp_path / "html")
    for page in ("index.html", "user_guide/install.html", "user_guide/en1991_check.html",
                 "fmu_interface.html", "theory/equations.html", "verification.html",
                 "performance.html", "reliability.html", "development.html"):
        assert page in pages, f"{page} was not built"
    assert not any(p.startswith("api/generated/") for p in pages)


@pytest.mark.slow
def test_docs_build_with_the_api_reference(tmp_path):
    run = build(tmp_path, api=True)
    assert run.returncode == 0, run.stdout + run.stderr
    pages = _pages(tmp_path / "html")
    for module in ("trainbridge.models.solvers.coupled", "trainbridge.fmus.interface",
                   "trainbridge.orchestrator.master"):
        assert f"api/generated/{module}.html" in pages, f"no API page for {module}"
    coupled = (tmp_path / "html" / "api" / "generated" / "trainbridge.models.solvers.coupled.html").read_text()
    assert "CoupledSolver" in coupled


def test_every_page_is_in_a_table_of_contents():
    """Sphinx warns of an orphan page; this says which, before a build."""
    pages = {str(p.relative_to(DOCS).with_suffix("")) for p in DOCS.rglob("*.md")} - {"index"}
    listed = set()
    for page in DOCS.rglob("*.md"):
        text = page.read_text()
        for block in text.split("```{toctree}")[1:]:
            for line in block.split("```", 1)[0].splitlines():
                entry = line.strip()
                if entry and not entry.startswith(":"):
                    listed.add(str((page.parent / entry).relative_to(DOCS)))
    assert pages <= listed, f"pages in no toctree: {sorted(pages - listed)}"


def test_readme_names_the_build_this_file_makes():
    assert "python -m sphinx -b html docs docs/_build/html" in (ROOT / "README.md").read_text()


def _conf():
    """``docs/conf.py`` as a module."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("trainbridge_docs_conf", DOCS / "conf.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_only_the_named_docstring_defects_are_let_through():
    """The build's filter drops a known defect of its own module, and nothing else."""
    import logging

    conf = _conf()
    keep = conf._KnownDefects().filter

    def record(message: str, location: str, level: int = logging.WARNING) -> logging.LogRecord:
        r = logging.LogRecord("sphinx", level, "", 0, message, None, None)
        r.location = location
        return r

    where = "/src/orchestrator/study.py:docstring of trainbridge.orchestrator.study.write_en1991:2"
    assert not keep(record("more than one target found for cross-reference 'en1991': a, b", where))
    assert keep(record("Unknown target name: 'x'", where))  # another defect of that module
    assert keep(record("more than one target found for cross-reference 'x'",
                       "docs/user_guide/commands.md:3"))  # a page of our own
    assert keep(record("more than one target found for cross-reference 'x'",
                       "x.py:docstring of trainbridge.orchestrator.studyplan.f:1"))  # a module of a longer name
    assert not keep(record("Citation [R1-1] is not referenced.",
                           "/tmp/docs/api/generated/trainbridge.orchestrator.coupling.accelerations.iqnils.rst:5"))
    assert keep(record("Citation [R1-1] is not referenced.",
                       "/tmp/docs/api/generated/trainbridge.orchestrator.coupling.accelerations.iqnilsx.rst:5"))
