"""Sphinx configuration of hydroflex's documentation site (docs/_build/html).

Build: ``python3 -m sphinx -W -b html docs docs/_build/html`` from the repository's root. The
pages are the README, the guides in ``docs/*.md``, the notebooks (executed at build time, with
their figures) and an API reference generated from the docstrings.
"""
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

project = "hydroflex"
author = "the hydroflex developers"
copyright = "2026, the hydroflex developers"

extensions = [
    "myst_nb",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.viewcode",
]

# the notebooks live in ../notebooks; docs/notebooks is a link to them
exclude_patterns = ["_build", "**/.ipynb_checkpoints", "make_*.py"]
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
myst_enable_extensions = ["colon_fence"]
myst_heading_anchors = 3

# notebooks run at build time, each in its own kernel; a failing cell fails the build
nb_execution_mode = os.environ.get("HYDROFLEX_DOCS_EXECUTE", "force")
nb_execution_timeout = 900
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_merge_streams = True

autosummary_generate = True
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": True,
                           "ignore-module-all": True}   # a name documented in its home module
autodoc_member_order = "bysource"
autodoc_typehints = "description"

html_theme = "furo" if __import__("importlib.util").util.find_spec("furo") else "alabaster"
html_title = "hydroflex"


def _plain_bars(app, what, name, obj, options, lines):
    """Docstrings write absolute values and norms with bars (``p|p|``, ``|r_b - r_a|``), never
    reStructuredText substitutions: escape the bars so they read as written."""
    lines[:] = [line.replace("|", "\\|") for line in lines]


def setup(app):
    app.connect("autodoc-process-docstring", _plain_bars)
