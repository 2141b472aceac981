"""Sphinx configuration of the ringsim documentation.

Build (from the repository root, with ``pip install ".[docs]"``)::

    sphinx-build -W --keep-going -b html docs docs/_build/html

Nothing is downloaded at build time: intersphinx is off unless ``RINGSIM_DOCS_INTERSPHINX=1``
(then the inventories of Python, NumPy, SciPy, matplotlib, pandas and xarray are fetched).
"""

import os
import sys
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")  # the gallery draws off-screen
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))

import ringsim

project = "ringsim"
author = "the ringsim developers"
copyright = "ringsim developers, MIT licence"
release = ringsim.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
    "myst_parser",
    "ringsim_tables",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "**/GALLERY_HEADER.rst", "auto_examples/*.ipynb",
                    "auto_examples/*.py", "auto_examples/*.zip", "sg_execution_times.rst"]
templates_path = ["_templates"]
default_role = "code"  # `x` is inline code, as in Markdown
pygments_style = "sphinx"

# -- API reference -----------------------------------------------------------------------
autosummary_generate = True
autosummary_imported_members = True
autosummary_ignore_module_all = False  # a module page lists its __all__
autodoc_typehints = "none"  # the numpydoc sections carry the types
autodoc_member_order = "bysource"
autodoc_default_options = {}  # the templates ask for members where wanted
numpydoc_show_class_members = False  # the templates list members; no duplicate entries
numpydoc_class_members_toctree = False
numpydoc_attributes_as_param_list = True
numpydoc_xref_param_type = False

# -- MyST (the guide pages taken from the README are Markdown) ---------------------------
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3

# -- gallery ------------------------------------------------------------------------------
sphinx_gallery_conf = {
    "examples_dirs": ["examples"],
    "gallery_dirs": ["auto_examples"],
    "filename_pattern": r"/plot_",          # run every example
    "ignore_pattern": r"__init__\.py",
    "abort_on_example_error": True,          # a broken example fails the build
    "only_warn_on_example_error": False,
    "remove_config_comments": True,
    "download_all_examples": False,
    "plot_gallery": "True",
    "reset_modules": ("matplotlib",),
    "capture_repr": (),
    "within_subsection_order": "FileNameSortKey",
    "show_memory": False,
    "doc_module": ("ringsim",),
    "backreferences_dir": None,
    "write_computation_times": False,
    # an example is re-run when its file changed; RINGSIM_DOCS_RERUN=1 re-runs every one
    "run_stale_examples": os.environ.get("RINGSIM_DOCS_RERUN") == "1",
}

# -- optional intersphinx (needs the network) ---------------------------------------------
if os.environ.get("RINGSIM_DOCS_INTERSPHINX") == "1":
    extensions.append("sphinx.ext.intersphinx")
    intersphinx_mapping = {
        "python": ("https://docs.python.org/3", None),
        "numpy": ("https://numpy.org/doc/stable", None),
        "scipy": ("https://docs.scipy.org/doc/scipy", None),
        "matplotlib": ("https://matplotlib.org/stable", None),
        "pandas": ("https://pandas.pydata.org/docs", None),
        "xarray": ("https://docs.xarray.dev/en/stable", None),
    }

# -- HTML ---------------------------------------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_title = f"ringsim {release}"
html_static_path = ["_static"]
html_css_files = ["ringsim.css"]
html_theme_options = {
    "navigation_depth": 3,
    "show_toc_level": 2,
    "secondary_sidebar_items": ["page-toc"],
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
}
html_sidebars = {"index": []}
html_show_sourcelink = False
