"""Sphinx configuration of the mabsense documentation (MyST Markdown, furo, autodoc).

Build: ``python -m sphinx -W --keep-going -b html docs docs/_build/html``
(``pip install -e '.[docs]'``); CI builds with warnings as errors.
"""

from __future__ import annotations

import sys
from pathlib import Path

import mabsense

sys.path.insert(0, str(Path(__file__).parent / "_ext"))

project = "mabsense"
author = "The mabsense developers"
copyright = "2026, The mabsense developers"
release = mabsense.__version__
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "plain_docstrings",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]
myst_enable_extensions = ["dollarmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

autosummary_generate = True
autodoc_typehints = "description"
autodoc_member_order = "bysource"
napoleon_google_docstring = True
napoleon_numpy_docstring = False
nitpicky = False


html_theme = "furo"
html_title = f"mabsense {release}"
templates_path = ["_templates"]
# Each object is documented once, in the module that defines it: a module's re-exports
# (``__all__`` of fast/search/planners.py, say) are not documented again there.
autodoc_default_options = {"ignore-module-all": True}
# Type hints are written unqualified ("Belief", "FactoredProblem"); where the reference and
# the fast side both define a name, Sphinx links the first match and would warn about the
# choice. That warning alone (subtype ref.python) is silenced; every other one fails -W.
suppress_warnings = ["ref.python"]
