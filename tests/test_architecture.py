"""The package's import graph: every module imports, no cycles, arrows point down only.

The graph is read from each module's source: module-level ``import`` statements (including
those under ``if``/``try`` at module level), not imports inside functions, which are lazy by
design (optional extras, agents loaded by name).
"""

import ast
import importlib
import pkgutil
from pathlib import Path

import pytest

import deeppack

ROOT = Path(deeppack.__file__).parent

# The core: what the env and the transition rule need, importing nothing above them.
CORE = {
    "deeppack.types",
    "deeppack.grid",
    "deeppack.transition",
    "deeppack.paper",
    "deeppack.generators",
    "deeppack.rewards",
    "deeppack.render",
    "deeppack.env",
    "deeppack.vector",
    "deeppack.limits",
    "deeppack.vecenv",
}


def _modules() -> list[str]:
    names = ["deeppack"]
    for info in pkgutil.walk_packages([str(ROOT)], prefix="deeppack."):
        names.append(info.name)
    return sorted(names)


def _path(name: str) -> Path:
    rel = Path(*name.split(".")[1:])
    pkg = ROOT / rel / "__init__.py"
    return pkg if pkg.exists() else (ROOT / rel).with_suffix(".py")


def _resolve(module: str, node: ast.ImportFrom) -> list[str]:
    is_pkg = _path(module).name == "__init__.py"
    parts = module.split(".")
    if node.level:
        base = parts if is_pkg else parts[:-1]
        base = base[: len(base) - (node.level - 1)]
        stem = ".".join(base + ([node.module] if node.module else []))
    else:
        stem = node.module or ""
    out = []
    for alias in node.names:  # `from . import grid` imports the submodule deeppack.grid
        cand = f"{stem}.{alias.name}"
        if _path(cand).exists():
            out.append(cand)
    if node.module or len(out) < len(node.names):  # names taken from the module itself
        out.append(stem)
    return out


def _module_level(tree: ast.Module):
    """Statements run at import time: the module body, and the bodies of top-level if/try."""
    stack = list(tree.body)
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.If, ast.Try)):
            stack += node.body + node.orelse + getattr(node, "finalbody", [])
            for h in getattr(node, "handlers", []):
                stack += h.body
        else:
            yield node


def import_graph() -> dict[str, set[str]]:
    """``{module: deeppack modules it imports at module level}``."""
    mods = set(_modules())
    graph: dict[str, set[str]] = {}
    for name in mods:
        tree = ast.parse(_path(name).read_text())
        deps: set[str] = set()
        for node in _module_level(tree):
            if isinstance(node, ast.Import):
                deps |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                deps |= set(_resolve(name, node))
        graph[name] = {d for d in deps if d in mods and d != name}
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        path.append(n)
        for d in sorted(graph[n]):
            if state.get(d) == 1:
                return path[path.index(d) :] + [d]
            if d not in state and (c := visit(d)):
                return c
        state[n] = 2
        path.pop()
        return None

    for n in sorted(graph):
        if n not in state and (c := visit(n)):
            return c
    return None


def _closure(graph: dict[str, set[str]], start: str) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        for d in graph[todo.pop()]:
            if d not in seen:
                seen.add(d)
                todo.append(d)
    return seen


@pytest.mark.parametrize("name", [m for m in _modules() if m != "deeppack.__main__"])
def test_every_module_imports(name):
    importlib.import_module(name)


def test_import_graph__has_no_cycle():
    # A package's __init__ importing its own submodules is not a cycle by itself; any loop is.
    graph = import_graph()
    assert _cycle(graph) is None, " -> ".join(_cycle(graph) or [])


@pytest.mark.parametrize("name", sorted(CORE))
def test_import_graph__core_imports_nothing_above_it(name):
    above = _closure(import_graph(), name) - CORE - {"deeppack"}
    assert not above, f"{name} imports {sorted(above)} at module level"


FORBIDDEN = {
    "deeppack.policies": ("deeppack.agents", "deeppack.training"),
    "deeppack.solvers": ("deeppack.policies", "deeppack.agents", "deeppack.training"),
}


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_import_graph__package_never_imports_what_sits_above_it(package):
    # policies load agents by name, lazily; solvers are references, not policies
    graph = import_graph()
    for name in graph:
        if name == package or name.startswith(package + "."):
            bad = {d for d in _closure(graph, name) if d.startswith(FORBIDDEN[package])}
            assert not bad, f"{name} imports {sorted(bad)}"


def test_import_graph__finds_a_known_edge():
    # The checker itself: the env imports the transition rule, and `from . import grid` counts.
    graph = import_graph()
    assert "deeppack.transition" in graph["deeppack.env"]
    assert "deeppack.grid" in graph["deeppack.transition"]
    assert _cycle({"a": {"b"}, "b": {"a"}}) == ["a", "b", "a"]
