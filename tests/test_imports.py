"""Package structure: submodules are reachable by name, and the dependency direction holds
(``tuning`` imports ``hera_sym``, never the reverse; no private names across modules)."""

from __future__ import annotations

import ast
import importlib
import types
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("hera_sym", "tuning")


def _imports(path):
    """Yield ``(module, names, lineno)`` for every import statement in the file at ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = path.parent.name
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, (), node.lineno
        elif isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if node.level:  # relative import: resolve against the file's package
                module = f"{package}.{module}" if module else package
            yield module, tuple(a.name for a in node.names), node.lineno


@pytest.mark.parametrize("name", ["hera_sym.trim", "hera_sym.linearize", "hera_sym.plant",
                                  "hera_sym.gain_schedule", "hera_sym.envelope_schedule"])
def test_submodules_are_modules(name):
    """``import hera_sym.X`` and the attribute ``hera_sym.X`` both give the module."""
    mod = importlib.import_module(name)
    assert isinstance(mod, types.ModuleType)
    parent, _, child = name.rpartition(".")
    assert getattr(importlib.import_module(parent), child) is mod


def test_package_names_do_not_shadow_submodules():
    import hera_sym

    for attr in hera_sym.__all__:
        assert not (ROOT / "hera_sym" / f"{attr}.py").exists(), attr
    assert {"Aircraft", "OperatingPoint", "trim_batch", "DataError"} <= set(hera_sym.__all__)


def _sources(package):
    files = sorted((ROOT / package).glob("*.py"))
    assert files, package
    return files


@pytest.mark.parametrize("path", _sources("hera_sym"), ids=lambda p: p.name)
def test_hera_sym_never_imports_tuning(path):
    for module, _, line in _imports(path):
        assert module.split(".")[0] != "tuning", f"{path.name}:{line} imports {module}"


def test_grid_and_schedule_do_not_import_each_other():
    for a, b in (("grid", "schedule"), ("schedule", "grid")):
        for module, names, line in _imports(ROOT / "tuning" / f"{a}.py"):
            assert module != f"tuning.{b}", f"tuning/{a}.py:{line} imports tuning.{b}"
            assert not (module == "tuning" and b in names), f"tuning/{a}.py:{line}"


@pytest.mark.parametrize("path", _sources("hera_sym") + _sources("tuning"),
                         ids=lambda p: f"{p.parent.name}/{p.name}")
def test_no_private_names_across_modules(path):
    for module, names, line in _imports(path):
        if module.split(".")[0] not in PACKAGES:
            continue
        private = [n for n in names if n.startswith("_") and not n.startswith("__")]
        assert not private, f"{path.parent.name}/{path.name}:{line} imports {private} from {module}"
