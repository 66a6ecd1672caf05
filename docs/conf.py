"""Sphinx configuration of the sb3-npg documentation; built by ``python -m sphinx -W --keep-going -b html docs OUT``."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent / "_ext"))

import sb3_npg  # noqa: E402

project = "sb3-npg"
author = "sb3-npg contributors"
copyright = "sb3-npg contributors"
release = sb3_npg.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
    "myst_parser",
    "sphinxarg.ext",
    "hyperparameters",
    "command_help",
    "pretrained_gallery",
    "tasks",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
# docs/results/README.md points GitHub readers at index.md (the data folders' reports are pages: results/data.md).
exclude_patterns = ["_build", "results/README.md"]
# The races' reports (results/race/*/race.md) are tables without a title; the study pages link each of them.
suppress_warnings = ["toc.no_title"]

myst_enable_extensions = ["colon_fence", "dollarmath"]
myst_heading_anchors = 3

autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"show-inheritance": True}
napoleon_google_docstring = False
napoleon_numpy_docstring = False

html_theme = "alabaster"
html_static_path: list[str] = []
html_title = f"sb3-npg {release}"
