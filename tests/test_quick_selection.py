"""The quick selection (``python -m pytest -m "not heavy"``): what conftest marks ``heavy``
exists, so a renamed suite or test does not slip back into the quick run unnoticed."""

from __future__ import annotations

import ast
from pathlib import Path

import conftest

try:
    import tomllib
except ModuleNotFoundError:                     # Python 3.10: pytest's own TOML reader
    import tomli as tomllib

TESTS = Path(__file__).resolve().parent


def _functions(module: str) -> set[str]:
    tree = ast.parse((TESTS / f"{module}.py").read_text())
    return {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}


def test_heavy_suites_and_tests_exist():
    missing = [m for m in conftest.HEAVY_MODULES if not (TESTS / f"{m}.py").is_file()]
    missing += [f"{m}::{f}" for m, f in conftest.HEAVY_TESTS
                if not (TESTS / f"{m}.py").is_file() or f not in _functions(m)]
    assert not missing, f"marked heavy but not found: {missing}"


def test_the_marker_is_registered_and_documented():
    config = tomllib.loads((TESTS.parent / "pyproject.toml").read_text())
    markers = config["tool"]["pytest"]["ini_options"]["markers"]
    assert any(m.startswith("heavy:") for m in markers)
    for doc in (TESTS.parent / "README.md", TESTS.parent / "docs" / "getting-started.md"):
        assert 'python -m pytest -m "not heavy"' in doc.read_text(), doc.name


def test_is_heavy():
    assert conftest.is_heavy("test_properties", "test_anything")
    assert conftest.is_heavy("test_seams", "test_every_module_imports_first_in_a_fresh_interpreter")
    assert not conftest.is_heavy("test_seams", "test_something_else")
    assert not conftest.is_heavy("test_collection", "test_bad_input")
