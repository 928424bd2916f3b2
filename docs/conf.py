"""Sphinx configuration of the pictl documentation (``make docs``; warnings are errors there).

The API reference is generated from the numpydoc docstrings of ``pictl``, ``pictl.learning`` and
``solvers``; the gallery is built by sphinx-gallery from ``examples/`` (every script executed at
build time, the PNG files it writes shown under it); the math and architecture pages are the
Markdown files of the repository, read with MyST.
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MPLBACKEND", "Agg")

import pictl  # noqa: E402

project = "pictl"
author = "the pictl developers"
copyright = "2026, the pictl developers"  # noqa: A001 - Sphinx's name
release = version = pictl.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "auto_examples/*.ipynb", "auto_examples/*.py", "auto_examples/*.zip",
                    "sg_execution_times.rst"]
myst_enable_extensions = ["dollarmath"]
myst_heading_anchors = 3

autosummary_generate = True
autodoc_default_options = {"members": True, "inherited-members": False,
                           "exclude-members": "maketrans"}  # str's static method on string enums
autodoc_typehints = "none"  # the numpydoc Parameters sections say it
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_validation_checks: set[str] = set()
# cross-references to names in docstrings are written as plain text (``T + V C``), not resolved
default_role = "literal"

html_theme = "pydata_sphinx_theme"
html_title = f"pictl {release}"
html_theme_options = {"show_toc_level": 2, "navigation_with_keys": False}
html_static_path: list[str] = []
templates_path = ["_templates"]

# -- the gallery: examples/*.py run at build time, their PNG output shown -------------------------

OUTPUTS = ROOT / "docs" / "_build" / "gallery-output"
#: Scripts that take an output directory as their first argument (they write PNGs there).
WRITE_FIGURES = {"continuous_arm.py", "parameter_sweep.py"}


def _argv(gallery_conf: dict[str, Any], script_vars: dict[str, Any]) -> list[str]:
    name = Path(script_vars["src_file"]).name
    if name not in WRITE_FIGURES:
        return []
    out = OUTPUTS / Path(name).stem
    shutil.rmtree(out, ignore_errors=True)
    return [str(out)]


class PngScraper:
    """Show the PNG files a script wrote into its output directory (the scripts close their figures)."""

    def __repr__(self) -> str:  # a stable repr: Sphinx compares configurations between builds
        return "PngScraper"

    def __call__(self, block: Any, block_vars: dict[str, Any], gallery_conf: dict[str, Any]) -> str:
        from sphinx_gallery.scrapers import figure_rst

        out = OUTPUTS / Path(block_vars["src_file"]).stem
        names = []
        for png in sorted(out.glob("*.png")) if out.is_dir() else []:
            target = Path(next(block_vars["image_path_iterator"]))
            shutil.move(png, target)
            names.append(str(target))
        return figure_rst(names, gallery_conf["src_dir"])


sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "examples"),
    "gallery_dirs": "auto_examples",
    "filename_pattern": r".*\.py$",  # execute every example, not only plot_*.py
    "ignore_pattern": r"__init__\.py",
    "reset_argv": _argv,
    "image_scrapers": ("matplotlib", PngScraper()),
    "within_subsection_order": "FileNameSortKey",
    "download_all_examples": False,
    "remove_config_comments": True,
    "abort_on_example_error": True,
    "plot_gallery": "True",
}
# sphinx-gallery's configuration holds functions, which Sphinx cannot pickle into its cache
suppress_warnings = ["config.cache"]
