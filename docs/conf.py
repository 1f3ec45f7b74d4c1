"""Sphinx configuration of hera's documentation (``make docs``: offline, warnings as errors).

Pages are MyST Markdown; the API reference is autodoc with numpydoc; the examples of the pages
run at build time (the ``hera-example`` directive of ``_ext/hera_docs.py``, which also draws
their figures) and the data-format tables are generated from the loaders' own schemas (its
``hera-schema`` directive).
"""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))

project = "hera"
author = "the hera developers"
copyright = "2026, the hera developers"  # noqa: A001 -- Sphinx's name
extensions = ["myst_parser", "sphinx.ext.autodoc", "numpydoc", "sphinx.ext.mathjax",
              "hera_docs"]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "_generated/*.py"]
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3
numpydoc_show_class_members = False
numpydoc_validation_checks = set()
autodoc_default_options = {"members": True, "member-order": "bysource"}
autodoc_typehints = "none"
html_theme = "furo"
html_title = "hera"
html_static_path = []
