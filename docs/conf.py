"""Sphinx configuration of the solcasadi documentation.

Build (warnings are errors, as in the tests)::

    sphinx-build -W --keep-going -b html docs docs/_build/html
"""

import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))        # the package, without installing it
sys.path.insert(0, os.path.join(HERE, "_ext"))   # the CLI reference directive

import solcasadi  # noqa: E402

project = "solcasadi"
author = "solcasadi contributors"
copyright = "2026, solcasadi contributors"
version = release = solcasadi.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
    "cliref",
    "settingsref",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "figures/t1", "**/README.md"]
templates_path = []

# Markdown: $...$ math, ::: fences, and anchors for "page.md#section" links.
myst_enable_extensions = ["dollarmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

# API reference: numpydoc renders the docstrings; the members are listed by autodoc,
# so numpydoc's own class-member tables (which would need autosummary stubs) are off.
autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "show-inheritance": False}
autodoc_typehints = "none"
autosummary_generate = False
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_validation_checks = set()

# No network: no intersphinx, and unresolved Python references are not errors.
nitpicky = False
suppress_warnings = ["myst.header"]

html_theme = "alabaster"
html_title = f"solcasadi {release}"
html_static_path = []
html_theme_options = {"description": "Structured Online Learning control with CasADi",
                      "page_width": "1100px", "sidebar_width": "230px"}


# The docstrings write norms and bounds as plain text (``|u| ≤ 300``); in reST a
# pair of bars is a substitution reference.  Escape bars outside ``literals`` and
# outside table rows before numpydoc and docutils read the docstring.
import re  # noqa: E402

_LITERAL = re.compile(r"(``.*?``)")


def _escape_bars(app, what, name, obj, options, lines):
    for i, line in enumerate(lines):
        row = line.strip()
        if "|" not in line or (row.startswith("|") and row.endswith("|") and row.count("|") > 2) \
                or row.startswith("+-"):
            continue
        parts = _LITERAL.split(line)
        lines[i] = "".join(p if p.startswith("``") else re.sub(r"(?<!\\)\|", r"\\|", p) for p in parts)


def setup(app):
    app.connect("autodoc-process-docstring", _escape_bars, priority=400)
