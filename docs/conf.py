"""Sphinx configuration of the trainbridge documentation (offline: nothing is fetched)."""
from __future__ import annotations

import os
from importlib import metadata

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
autodoc_default_options = {"members": True, "show-inheritance": False}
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


def setup(app):
    """Connect the hook that leaves the API pages out of a quick build."""
    if not WITH_API:
        app.connect("source-read", _without_api)
        app.config.exclude_patterns.append("api/generated/**")
    return {"parallel_read_safe": True}
