"""Sphinx configuration of the sb3-hits documentation (``sphinx-build -W -b html docs docs/_build/html``)."""

from __future__ import annotations

import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # document this checkout, not another installed copy

import sb3_hits  # noqa: E402

project = "sb3-hits"
author = "sb3-hits contributors"
copyright = "2025, sb3-hits contributors"
release = sb3_hits.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "myst_parser",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build"]
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3

# The code documents its parameters with reST ``:param:`` fields; type hints go into those descriptions.
autodoc_typehints = "description"
autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "show-inheritance": True}
autoclass_content = "class"

html_theme = "sphinx_rtd_theme"
html_title = f"sb3-hits {release}"
html_static_path: list[str] = []
html_theme_options = {"navigation_depth": 3}
