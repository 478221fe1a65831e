"""Sphinx configuration of the ehsvctl site: pages (MyST Markdown), API reference
(autodoc + numpydoc), executed tutorials (sphinx.ext.doctest, run by every HTML build).

Build: ``python -m sphinx -W --keep-going -b html docs docs/_build/html``
(CONTRIBUTING.md, "Documentation").
"""

import sys
from importlib.metadata import version as _version
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent / "_ext"))

project = "ehsvctl"
author = "ehsvctl contributors"
copyright = "ehsvctl contributors, BSD-3-Clause"
release = _version("ehsvctl")
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.doctest",
    "sphinx.ext.mathjax",
    "numpydoc",
    "ehsvctl_docs",  # docs/_ext: CLI help pages, tutorial doctests in the HTML build
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build", "_templates", "**/_generated_*"]
templates_path = ["_templates"]

# -- pages ------------------------------------------------------------------------
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3  # [text](page.md#a-section) links resolve

# -- API reference ----------------------------------------------------------------
autosummary_generate = True
autosummary_ignore_module_all = False  # document what __all__ exports
autodoc_default_options = {"members": True}
autodoc_typehints = "none"  # numpydoc sections carry the types
autodoc_member_order = "bysource"
numpydoc_show_class_members = False  # autodoc :members: lists them once
numpydoc_class_members_toctree = False

# -- executed examples ------------------------------------------------------------
# Tutorials use {doctest}/{testcode} blocks, run by the doctest builder that every
# HTML build starts (docs/_ext/ehsvctl_docs.py).  Docstring Examples run under
# pytest --doctest-modules instead, so plain doctest blocks are not re-run here.
doctest_test_doctest_blocks = ""
doctest_global_setup = "import matplotlib\nmatplotlib.use('Agg')\n"

# -- HTML -------------------------------------------------------------------------
html_theme = "furo"
html_title = f"ehsvctl {release}"
html_static_path: list[str] = []
html_show_sourcelink = False
