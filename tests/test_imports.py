"""Package structure: the layers of ``hera_sym`` as folders in one dependency order, no import
cycle, no function-local import but of a heavy or optional dependency, ``hera_gains`` on top
of ``hera_sym`` and ``hera_study`` on top of both (never the reverse), no private names across
modules, and every module importable by its path."""

from __future__ import annotations

import ast
import importlib
import types
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("hera_sym", "hera_gains", "hera_study")
# the layers of hera_sym, bottom first: a module imports only from its own layer and below
LAYERS = ("core", "model", "analysis", "control", "sim", "campaigns", "optimize", "export",
          "plots", "cli")
# imports allowed inside functions: heavy (seconds to import) or optional dependencies
LOCAL_OK = ("matplotlib", "scipy", "control", "distributed", "dask", "fmpy")


def _sources(package):
    files = sorted((ROOT / package).rglob("*.py"))
    assert files, package
    return files


def _module_name(path):
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path):
    """Yield ``(module, names, lineno, local)`` for every import statement in ``path``;
    ``local`` is True inside a function."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    local_nodes = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            local_nodes.update(id(n) for n in ast.walk(node))
    package = ""
    if path.is_relative_to(ROOT):
        package = _module_name(path) if path.name == "__init__.py" else \
            _module_name(path).rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, (), node.lineno, id(node) in local_nodes
        elif isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if node.level:  # relative import: resolve against the file's package
                module = f"{package}.{module}" if module else package
            yield module, tuple(a.name for a in node.names), node.lineno, id(node) in local_nodes


def _targets(module, names):
    """The hera_sym / hera_gains modules an import statement loads."""
    out = []
    for n in names or ():
        full = f"{module}.{n}"
        if (ROOT / (full.replace(".", "/") + ".py")).exists() or \
                (ROOT / full.replace(".", "/") / "__init__.py").exists():
            out.append(full)
    return out or [module]


def _graph():
    """module -> set of the project's modules it imports (at any depth of the file)."""
    graph = {}
    for pkg in PACKAGES:
        for path in _sources(pkg):
            deps = set()
            for module, names, _, _ in _imports(path):
                if module.split(".")[0] in PACKAGES:
                    deps.update(_targets(module, names))
            graph[_module_name(path)] = deps - {_module_name(path)}
    return graph


def _layer(module):
    parts = module.split(".")
    if parts[0] != "hera_sym" or len(parts) < 2 or parts[1] not in LAYERS:
        return None
    return LAYERS.index(parts[1])


def test_every_module_of_hera_sym_lives_in_a_layer():
    loose = [p.name for p in (ROOT / "hera_sym").glob("*.py")
             if p.name not in ("__init__.py", "__main__.py")]
    assert loose == []
    folders = {p.name for p in (ROOT / "hera_sym").iterdir()
               if p.is_dir() and (p / "__init__.py").exists()}
    assert folders == set(LAYERS)


def test_no_import_against_the_layer_order():
    wrong = []
    for mod, deps in _graph().items():
        lm = _layer(mod)
        for d in deps:
            if d.split(".")[0] == "hera_gains" and mod.startswith("hera_sym"):
                wrong.append(f"{mod} -> {d} (hera_sym never imports hera_gains)")
            if d.split(".")[0] == "hera_study" and not mod.startswith("hera_study"):
                wrong.append(f"{mod} -> {d} (only hera_study imports hera_study)")
            ld = _layer(d)
            if lm is not None and ld is not None and ld > lm:
                wrong.append(f"{mod} ({LAYERS[lm]}) -> {d} ({LAYERS[ld]})")
    assert wrong == []


def _cycles(graph):
    """The import cycles of ``graph`` (module -> modules), each as a closed path."""
    state, stack, cycles = {}, [], []

    def visit(m):
        state[m] = "open"
        stack.append(m)
        for d in sorted(graph.get(m, ())):
            if state.get(d) == "open":
                cycles.append(stack[stack.index(d):] + [d])
            elif d not in state and d in graph:
                visit(d)
        stack.pop()
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m)
    return cycles


def test_the_import_graph_has_no_cycle():
    assert _cycles(_graph()) == []


def test_a_cycle_through_a_function_local_import_would_be_found(tmp_path):
    """The graph holds function-local imports too, and the walk finds a cycle through one
    (two made-up modules: ``a`` imports ``b`` inside a function, ``b`` imports ``a``)."""
    a, b = tmp_path / "a.py", tmp_path / "b.py"
    a.write_text("def f():\n    from hera_sym.core import b\n")
    b.write_text("import hera_sym.core.a\n")
    assert [(m, n, local) for m, n, _, local in _imports(a)] == [("hera_sym.core", ("b",), True)]
    graph = {"hera_sym.core.a": {"hera_sym.core.b"}, "hera_sym.core.b": {"hera_sym.core.a"}}
    assert _cycles(graph) == [["hera_sym.core.a", "hera_sym.core.b", "hera_sym.core.a"]]


@pytest.mark.parametrize("path", [p for pk in PACKAGES for p in _sources(pk)],
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_function_local_imports_only_for_heavy_or_optional_dependencies(path):
    lines = path.read_text(encoding="utf-8").splitlines()
    for module, _, line, local in _imports(path):
        if not local:
            continue
        assert module.split(".")[0] in LOCAL_OK, f"{path.name}:{line} imports {module} locally"
        assert "#" in lines[line - 1], f"{path.name}:{line}: say why the import is local"


@pytest.mark.parametrize("path", [p for pk in PACKAGES for p in _sources(pk)],
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_no_private_names_across_modules(path):
    for module, names, line, _ in _imports(path):
        if module.split(".")[0] not in PACKAGES:
            continue
        private = [n for n in names if n.startswith("_") and not n.startswith("__")]
        assert not private, f"{path.name}:{line} imports {private} from {module}"


@pytest.mark.parametrize("name", sorted(_module_name(p) for pkg in PACKAGES
                                        for p in _sources(pkg) if p.name != "__main__.py"))
def test_every_module_imports_by_its_path(name):
    mod = importlib.import_module(name)
    assert isinstance(mod, types.ModuleType) and mod.__name__ == name
    parent, _, child = name.rpartition(".")
    if parent:
        assert getattr(importlib.import_module(parent), child) is mod


def test_package_names_do_not_shadow_submodules():
    import hera_sym

    for attr in hera_sym.__all__:
        assert not (ROOT / "hera_sym" / f"{attr}.py").exists(), attr
        assert not (ROOT / "hera_sym" / attr).is_dir(), attr
    assert {"Aircraft", "OperatingPoint", "trim_batch", "DataError"} <= set(hera_sym.__all__)


def test_only_our_names_are_importable_from_the_repository_root():
    """No top-level package but hera_sym, hera_gains and hera_study (``tables/`` is data, not
    the package PyTables owns; the command line is inside hera_sym)."""
    top = sorted(p.name for p in ROOT.iterdir()
                 if p.is_dir() and (p / "__init__.py").exists())
    modules = sorted(p.name for p in ROOT.glob("*.py"))
    assert top == ["hera_gains", "hera_study", "hera_sym"] and modules == []
