"""Sphinx configuration of the drise_opt documentation.

Build: ``python -m sphinx -W --keep-going -b html docs docs/_build/html`` (needs the ``docs`` extra).
``docs/papers`` and ``docs/notebooks`` are symbolic links to the repository's ``papers/`` and
``notebooks/``: the derivations and the executed notebooks are rendered from where they live,
without copies. Notebooks are not executed here (their stored outputs are shown).
"""

from __future__ import annotations

import drise_opt

project = "drise_opt"
author = "drise_opt developers"
copyright = "drise_opt developers, BSD-3-Clause"
version = release = drise_opt.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_nb",
]

# -- sources -------------------------------------------------------------------------------------
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = [
    "_build",
    "**/.ipynb_checkpoints",
    # generated tables of single runs (summarised in papers/drise_ifac/tables.md)
    "papers/drise_ifac/runs/**",
]
root_doc = "index"

# -- notebooks (myst-nb) ---------------------------------------------------------------------------
nb_execution_mode = "off"  # the .ipynb in notebooks/ are executed by notebooks/execute.py
myst_enable_extensions = ["dollarmath", "amsmath"]
myst_heading_anchors = 3

# -- API reference -------------------------------------------------------------------------------
autosummary_generate = True
autodoc_member_order = "bysource"
autodoc_typehints = "none"  # numpydoc sections carry the types and shapes
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

#: Generated tables without a heading of their own (their scripts write them): the title each
#: gets in the docs, added when the page is read, so that the file stays as its script wrote it.
GENERATED_TITLES = {
    "papers/drise_ifac/figures/table": "Vehicle experiment: the table of `drise-opt reproduce`",
    "papers/wang_ye_2022/table": "Wang & Ye (2022): the full table of `run.py`",
    "papers/steady_state/gap": "Steady state: the per-step limit against the stationary SDP",
    "papers/steady_state/minimax": "Steady state: the minimax check of the stationary gain",
    "papers/steady_state/jhy_regret_table": "Steady state: the regret table of `jhy_regret.py`",
}


def _add_title(app, docname, source):
    title = GENERATED_TITLES.get(docname)
    if title is not None and not source[0].lstrip().startswith("#"):
        source[0] = f"# {title}\n\n{source[0]}"


def setup(app):
    app.connect("source-read", _add_title)


# -- output --------------------------------------------------------------------------------------
html_theme = "alabaster"
html_title = f"drise_opt {release}"

autodoc_default_options = {"members": True, "show-inheritance": True}
