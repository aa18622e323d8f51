"""The examples use only the public API, and the tuning harnesses live apart from them."""

import ast
import importlib
import importlib.util
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").rglob("*.py"))


def _private_uses(path: pathlib.Path) -> list[str]:
    """Names an example takes from solcasadi that are private (a leading underscore) or not in
    their module's ``__all__``."""
    tree = ast.parse(path.read_text(), str(path))
    bad = []
    aliases = {}                                  # local name -> solcasadi module it stands for
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "solcasadi":
            mod = importlib.import_module(node.module)
            public = getattr(mod, "__all__", None)
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                if hasattr(mod, "__path__") and importlib.util.find_spec(sub) is not None:   # a submodule
                    aliases[a.asname or a.name] = sub
                    continue
                if a.name.startswith("_") or (public is not None and a.name not in public):
                    bad.append(f"from {node.module} import {a.name}")
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "solcasadi":
                    aliases[a.asname or a.name.split(".")[0]] = a.name if a.asname else "solcasadi"
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases:
            if node.attr.startswith("_"):
                bad.append(f"{node.value.id}.{node.attr}")
    return bad


def test_there_are_examples():
    assert any(p.name == "pendulum.py" for p in EXAMPLES)


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: str(p.relative_to(ROOT)))
def test_example_uses_only_the_public_api(path):
    if "gym" in path.name:
        pytest.importorskip("gymnasium")
    assert _private_uses(path) == []


def test_private_use_is_detected(tmp_path):
    p = tmp_path / "x.py"
    p.write_text("from solcasadi.runs import _simulate\nimport solcasadi as sc\nsc._x\n")
    assert _private_uses(p) == ["from solcasadi.runs import _simulate", "sc._x"]
