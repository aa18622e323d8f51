"""The documentation builds with warnings as errors (the ``docs`` extra: sphinx, numpydoc, myst-parser).

The build imports the package from this checkout (``docs/conf.py`` puts it on
``sys.path``), renders every docstring through numpydoc, and generates the CLI
reference from the argument parser, so a malformed docstring, a broken
cross-reference, a page missing from the toctree or a CLI change that breaks the
reference fails here.
"""

import importlib.util
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
_MISSING = [m for m in ("sphinx", "numpydoc", "myst_parser") if importlib.util.find_spec(m) is None]


@pytest.mark.skipif(bool(_MISSING), reason=f"documentation build needs the 'docs' extra "
                                           f"(pip install -e '.[docs]'); missing: {', '.join(_MISSING)}")
def test_sphinx_build_has_no_warnings(tmp_path):
    cmd = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
           "-d", str(tmp_path / "doctrees"), os.path.join(ROOT, "docs"), str(tmp_path / "html")]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, f"sphinx-build failed (exit {r.returncode}):\n{r.stderr[-6000:]}"
    for page in ("index", "getting_started", "method", "own_system", "settings", "codegen",
                 "embedded", "gym", "cli", "api", "results", "contract", "robustness"):
        assert (tmp_path / "html" / f"{page}.html").is_file(), page
    cli = (tmp_path / "html" / "cli.html").read_text(encoding="utf-8")
    for sub in ("run", "compare-lqr", "sweep", "reproduce", "codegen", "bench"):
        assert f"solcasadi {sub}" in cli, f"CLI reference lacks the subcommand {sub!r}"
