"""Sphinx configuration of the granmix documentation.

Build (offline, warnings as errors, notebooks executed):

    python -m sphinx -W --keep-going -b html docs docs/_build/html
"""

import granmix

project = "granmix"
author = "granmix developers"
copyright = "granmix developers, MIT licence"
release = granmix.__version__
version = release

extensions = [
    "myst_nb",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "sphinx_click",
]

# pages: every Markdown page of docs/ (picked up by the glob of index.md) and the
# tutorials, MyST notebooks executed at every build
source_suffix = {".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "**.ipynb_checkpoints", "figures"]
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence"]
myst_heading_anchors = 3

# notebooks: run on every build, any error fails it
nb_execution_mode = "force"
nb_execution_raise_on_error = True
nb_execution_timeout = 300
nb_execution_show_tb = True
nb_merge_streams = True

# API reference from the numpydoc docstrings
autosummary_generate = False
autodoc_member_order = "bysource"
autodoc_typehints = "none"
numpydoc_show_class_members = False
numpydoc_validation_checks = set()
numpydoc_xref_param_type = False

html_theme = "pydata_sphinx_theme"
html_title = f"granmix {release}"
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
}
html_static_path = []
html_last_updated_fmt = None
