"""Sphinx configuration of the course site (used by docs/site/build.py; see docs/teaching.md).

The site is Sphinx + MyST-NB + the Sphinx Book Theme, the engine of Jupyter Book 1.x used
directly. The lessons arrive already executed (build.py runs them once, with the widget
stills of widget_snapshot.py), so Sphinx never starts a kernel here.
"""
from __future__ import annotations

project = "rdkit_dance: a course on the Rhythm Dancer method"
author = "rdkit_dance developers"
copyright = "rdkit_dance developers (MIT)"

extensions = ["myst_nb"]

# build.py executes the lessons (with a cache); Sphinx only renders what they hold.
nb_execution_mode = "off"
# Progress bars and library warnings go to stderr: noise on a published page.
nb_output_stderr = "remove"
# No kernel behind a static page: never emit a widget view (it would be an empty box). Each
# widget output also holds a still (text/html) made while the lesson ran, which shows instead.
nb_mime_priority_overrides = [
    (builder, "application/vnd.jupyter.widget-view+json", None)
    for builder in ("html", "dirhtml", "singlehtml", "readthedocs", "readthedocsdirhtml")
]
# Remove the widget manager script myst-nb adds when a notebook holds widget state.
nb_ipywidgets_js = {}

myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3
myst_dmath_double_inline = True

exclude_patterns = ["_build", "**.ipynb_checkpoints", "dev/**"]
# No warning is suppressed: a broken link or image is a warning (build.py counts them and
# lists them in sphinx-warnings.txt; --strict makes them errors).

html_theme = "sphinx_book_theme"
html_title = "rdkit_dance course"
html_theme_options = {
    "use_download_button": True,   # the executed .ipynb of each lesson
    "show_toc_level": 2,
    "home_page_in_toc": True,
}
html_static_path: list[str] = []
html_last_updated_fmt = None
