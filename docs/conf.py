"""Sphinx configuration of the vbpsmc-gym docs site.

``make docs`` builds it into ``out/docs/`` (``python -m sphinx -W --keep-going -b html docs
out/docs``): Markdown pages through MyST, the Furo theme, rendered maths (MathJax) and an API
reference generated from the package's Google-style docstrings.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

# Headless: importing the envs' modules must not look for a display.
os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from vbpsmc_gym import __version__  # noqa: E402

project = "vbpsmc-gym"
author = "the vbpsmc-gym authors"
copyright = "the vbpsmc-gym authors, MIT licence"
release = version = __version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
]

source_suffix = {".md": "markdown"}
root_doc = "index"
# Only the pages: docs/ also holds the figures and data files the pages show or link.
exclude_patterns = ["_build", "**/.ipynb_checkpoints"]

# MyST: $...$ and $$...$$ maths, LaTeX environments (aligned, cases), ::: fences, and
# anchors for the headings down to ###, so that page.md#heading links resolve.
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence"]
myst_heading_anchors = 3
myst_dmath_double_inline = True

# The API reference: each object where it is defined (``:ignore-module-all:`` on the modules
# whose ``__all__`` re-exports others'), in the source's order, type hints in the signature.
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_preserve_defaults = True
autodoc_default_options = {"show-inheritance": False}
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_rtype = False
# The env's docstring follows Gymnasium's env pages; napoleon renders these as headings
# (rubrics) of the class's documentation, and its "Arguments" as a list of the keywords.
napoleon_custom_sections = [
    ("Arguments", "params_style"),
    "Description",
    "Action Space",
    "Observation Space",
    "Rewards",
    "Cost",
    "Starting State",
    "Episode End",
    "Version History",
]

html_theme = "furo"
html_title = f"vbpsmc-gym {release}"
html_static_path: list[str] = []
pygments_style = "sphinx"
pygments_dark_style = "monokai"
