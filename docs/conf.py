"""Sphinx configuration of the trainbridge documentation (offline: nothing is fetched)."""
from __future__ import annotations

import logging
import os
import re
import types
from importlib import metadata

from docutils import nodes
from sphinx.util.logging import get_node_location

project = "trainbridge"
author = "trainbridge contributors"
copyright = "2026, trainbridge contributors"
release = metadata.version("trainbridge")
version = release

extensions = [
    "myst_parser",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build"]

# The API pages take most of the build time; TRAINBRIDGE_DOCS_API=0 builds the pages without
# them (tests/test_docs.py does so in the ordinary suite and builds them in the slow one).
WITH_API = os.environ.get("TRAINBRIDGE_DOCS_API", "1") != "0"

myst_enable_extensions = ["colon_fence", "dollarmath"]
myst_heading_anchors = 3

autosummary_generate = WITH_API
autosummary_imported_members = False
# A package re-exports its modules' names in __all__: document each object once, in its module.
autodoc_default_options = {"members": True, "show-inheritance": False, "ignore-module-all": True}
autodoc_typehints = "none"  # numpydoc states the types in the docstrings
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_validation_checks: set[str] = set()

html_theme = "pydata_sphinx_theme"
html_title = "trainbridge"
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
}
html_static_path: list[str] = []
# No intersphinx and no remote assets: the build runs offline.


API_STUB = """# API reference

This build was made without the API pages (`TRAINBRIDGE_DOCS_API=0`); build the documentation
without that variable for the reference generated from the docstrings.
"""


def _without_api(app, docname, source):
    """Replace the API index by a note when the API pages are not built."""
    if docname == "api/index":
        source[0] = API_STUB


#: Warnings from docstrings outside the documentation's own files, each known and named: the
#: module, and the start of the message. Any other warning fails the build (-W). Each entry goes
#: when its docstring is fixed.
KNOWN_DOCSTRING_DEFECTS = (
    # autosummary's one-line summary cut at the ". " inside ``sqrt(v . v)``
    ("trainbridge.orchestrator.coupling.convergence", "Inline literal start-string without end-string"),
    # |...| read as substitutions: |vertical acceleration|, |I_primary - I_other|
    ("trainbridge.models.solvers.deck_acceleration", "Undefined substitution referenced"),
    ("trainbridge.orchestrator.report.tables", "Undefined substitution referenced"),
    # classes citing [n]_ of their module's References, and those References cited nowhere else
    ("trainbridge.orchestrator.coupling.accelerations.iqnils", "Unknown target name"),
    ("trainbridge.orchestrator.coupling.accelerations.iqnils", "Citation"),
    ("trainbridge.orchestrator.coupling.accelerations.iqnimvj", "Unknown target name"),
    ("trainbridge.orchestrator.coupling.accelerations.iqnimvj", "Citation"),
    ("trainbridge.orchestrator.coupling.accelerations.relaxation", "Unknown target name"),
    ("trainbridge.orchestrator.coupling.accelerations.relaxation", "Citation"),
    # :mod:`.en1991` in write_en1991's docstring: two modules of that name
    ("trainbridge.orchestrator.study", "more than one target found for cross-reference"),
)


class _KnownDefects(logging.Filter):
    """Drop the warnings of :data:`KNOWN_DOCSTRING_DEFECTS`, and only those.

    It runs first on Sphinx's warning handler, before the warning is counted, so it reads a
    node's or a document's location itself (Sphinx translates it later, for the message).
    """

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno < logging.WARNING or os.environ.get("TRAINBRIDGE_DOCS_ALL_WARNINGS"):
            return True
        where, message = _location(getattr(record, "location", None)), str(record.msg)
        return not any(_names_module(where, module) and message.startswith(start)
                       for module, start in KNOWN_DOCSTRING_DEFECTS)


def _location(location) -> str:
    """A warning's location as text: ``path:line`` of a node, ``docname:line`` of a tuple."""
    if isinstance(location, nodes.Node):
        return get_node_location(location) or ""
    if isinstance(location, tuple):
        return ":".join(str(part) for part in location)
    return str(location or "")


def _names_module(where: str, module: str) -> bool:
    """``where`` (a warning's location) is that module's docstring or its generated page."""
    return f"docstring of {module}:" in where or f"docstring of {module}." in where \
        or re.search(rf"generated/{re.escape(module)}(\.rst)?(:|$)", where) is not None


def _skip_aliases(app, what, name, obj, skip, options):
    """Leave out type aliases (``WheelSet = tuple[...]``): autodoc takes them for classes."""
    if isinstance(obj, types.GenericAlias):
        return True
    return None


def setup(app):
    """Connect the hooks: type aliases skipped, the API pages left out of a quick build."""
    app.connect("autodoc-skip-member", _skip_aliases)
    for handler in logging.getLogger("sphinx").handlers:
        handler.filters.insert(0, _KnownDefects())  # before -W turns a warning into an error
    if not WITH_API:
        app.connect("source-read", _without_api)
        app.config.exclude_patterns.append("api/generated/**")
    return {"parallel_read_safe": True}
