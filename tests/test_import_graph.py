"""The import graph of hdtfusion (core, application and adapters) has no circles, and the core
imports without the application.

Every ``import`` and ``from ... import`` counts, at module level and inside functions alike: an
import hidden in a function still ties the two modules together.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: Where each installed package's sources are (the adapters install as hdtfusion.adapters).
TREES = {"hdtfusion": ROOT / "src" / "hdtfusion", "hdtfusion.adapters": ROOT / "adapters"}


def _modules() -> dict[str, Path]:
    out: dict[str, Path] = {}
    for prefix, top in TREES.items():
        for path in top.rglob("*.py"):
            parts = list(path.relative_to(top).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join([prefix, *parts])] = path
    return out


def _resolve(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def import_graph() -> dict[str, set[str]]:
    """Module -> the hdtfusion modules it imports (a name imported from a package that is itself a
    module counts as that module)."""
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for mod, path in mods.items():
        is_package = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(mod, is_package, node)
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
            for t in targets:
                while t and t not in mods:  # `import hdtfusion.x.y` of a name inside a module
                    t = t.rpartition(".")[0]
                if t and t != mod:
                    graph[mod].add(t)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_graph_sees_function_level_imports():
    graph = import_graph()
    # hdtfusion.app.commands imports the adapters only inside its commands
    assert any(m.startswith("hdtfusion.adapters") for m in graph["hdtfusion.app.commands"])
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_circles():
    assert _cycles(import_graph()) == []


def test_core_modules_never_import_the_application_or_an_adapter():
    graph = import_graph()
    core = [m for m in graph if not m.startswith(("hdtfusion.app", "hdtfusion.adapters")) and m != "hdtfusion.__main__"]
    bad = {m: sorted(t for t in graph[m] if t.startswith(("hdtfusion.app", "hdtfusion.adapters"))) for m in core}
    assert {m: t for m, t in bad.items() if t} == {}


def test_every_core_module_imports_with_the_application_unimportable():
    core = sorted(
        m
        for m in import_graph()
        if not m.startswith(("hdtfusion.app", "hdtfusion.adapters")) and m != "hdtfusion.__main__"
    )
    code = (
        "import importlib, sys\n"
        "sys.modules['hdtfusion.app'] = None  # any import of the application now fails\n"
        f"for m in {core!r}:\n"
        "    importlib.import_module(m)\n"
        "print(len(sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
