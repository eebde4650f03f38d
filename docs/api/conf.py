"""Sphinx configuration of flexitraj's API reference (generated from the docstrings).

    python3 -m sphinx -W --keep-going -b html docs/api docs/api/_build

Docstrings are numpydoc style (napoleon); the pages are ``index.rst`` (the public API,
``import flexitraj as ft``) and one page per subpackage (its modules, ``automodule``
with ``:members:``).
"""
from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))            # document this checkout, not an installed copy

import flexitraj  # noqa: E402

project = "flexitraj"
author = "the flexitraj developers"
copyright = "the flexitraj developers"
release = version = flexitraj.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
]

# numpydoc-style sections (Parameters, Returns, Raises, Attributes)
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_param = False           # types as text: no ambiguous cross-references
napoleon_use_rtype = False
# attributes in the style of parameters: a field list with their types as text (not
# ``.. attribute::`` entries whose shape types, "(m, n)", would be cross-referenced)
napoleon_custom_sections = [("Attributes", "params_style"),
                            ("Parameters and attributes", "params_style")]

autosummary_generate = False             # summary tables only: every object has its page
autodoc_member_order = "bysource"
autodoc_typehints = "none"               # the numpydoc sections state the types
autodoc_default_options: dict = {}       # every directive says what it documents (:members:)

exclude_patterns = ["_build"]
templates_path: list[str] = []
html_theme = "alabaster"
html_static_path: list[str] = []
html_title = f"flexitraj {release} API"
