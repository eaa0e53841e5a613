"""Sphinx configuration of fbr's documentation site.

Built offline: no intersphinx, no resource from outside in the pages (no MathJax, no widget scripts).
The notebooks in ``tutorials/`` are executed when they have no outputs (``nb_execution_mode = "auto"``);
the test suite executes them once itself and builds the site from those executed copies.
"""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
sys.path.insert(0, str(HERE.parent))

project = "fbr"
author = "the fbr authors"
copyright = "the fbr authors, MIT licence"
release = version = __import__("fbr_core").__version__

extensions = [
    "myst_nb",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "fbr_reference",
]

source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
root_doc = "index"
exclude_patterns = ["_build", "jupyter_execute", "**.ipynb_checkpoints"]

# MyST: GitHub-style tables and definition lists; headings get anchors for links
myst_enable_extensions = ["deflist", "colon_fence"]
myst_heading_anchors = 3

# notebooks: executed only when they carry no outputs; a failing cell (an assert) fails the build
nb_execution_mode = "auto"
nb_execution_timeout = 300
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_ipywidgets_js = {}  # no widget scripts from outside
nb_merge_streams = True

# API from the numpydoc docstrings
autodoc_default_options = {"members": True, "member-order": "bysource"}
autodoc_typehints = "none"
napoleon_numpy_docstring = True
napoleon_google_docstring = False
napoleon_use_rtype = False

html_theme = "furo"
html_title = f"fbr {release}"
html_static_path = []
html_show_sourcelink = False

# Type fields written as shapes ("ndarray (n,) complex") make the Python domain look each word up as a
# name; "n" is also an attribute of two classes, and the look-up's ambiguity would be a warning.
suppress_warnings = ["ref.python"]
