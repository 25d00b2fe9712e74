"""The package's import graph: no cycles, and no module importing through its own package.

Every ``import`` statement counts, the ones inside functions too: a lazy import hides a
cycle from Python's start-up but not from the reader, who still cannot understand either
module without the other.
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"


def _modules() -> dict[str, Path]:
    out = {}
    for path in (SRC / "vsvio").rglob("*.py"):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _imports(module: str, path: Path, modules: dict[str, Path]) -> list[tuple[str, str]]:
    """``(the module a statement names, the vsvio module it loads)`` for every import."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found += [(a.name, a.name) for a in node.names if a.name in modules]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            for alias in node.names:
                full = f"{base}.{alias.name}"
                if full in modules:  # ``from pkg import submodule`` runs pkg's __init__ too
                    found.append((base, full))
                elif base in modules:
                    found.append((base, base))
    return found


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {
        m: {target for _, target in _imports(m, p, modules) if target != m}
        for m, p in modules.items()
    }


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_checker_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles():
    assert _cycles(_graph()) == []


def test_no_module_imports_through_its_own_subpackage():
    """``from vsvio.sim import texture`` inside ``vsvio.sim`` runs the package's
    ``__init__`` (which imports the pipeline, which imports this module) mid-import."""
    modules = _modules()
    offenders = []
    for module, path in modules.items():
        for statement, _ in _imports(module, path, modules):
            if module.startswith(statement + ".") and statement != "vsvio":
                offenders.append(f"{module}: from {statement} import …")
    assert offenders == []
