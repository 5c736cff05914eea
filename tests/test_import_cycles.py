"""No import cycle among the project's modules.

An import statement is an edge of a graph of the project's modules (``from pkg import name`` goes
to ``pkg.name`` when that is a module, else to ``pkg``, whose ``__init__`` it runs); a strongly
connected component of more than one module is a file-level circle, and the tests name it:

* every package: no cycle of the imports a module runs when it is imported (its top-level
  statements, ``try:`` blocks and class bodies; not those inside functions nor the type-only ones
  under ``if TYPE_CHECKING:``);
* ``bench/`` (and ``common/``): no cycle at all — lazy imports inside functions and the
  ``TYPE_CHECKING`` ones count too, so no circle is hidden behind a deferred import.

(import-linter's layers contract checks the packages against each other; this checks every file.)
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("common", "models", "vision", "drivers", "bench")


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_type_checking(node: ast.AST) -> bool:
    test = getattr(node, "test", None)
    return isinstance(node, ast.If) and (
        isinstance(test, ast.Name) and test.id == "TYPE_CHECKING"
        or isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.Module, *, every: bool):
    """The import statements of a module: `every` one, or those it runs on import (not inside a
    function or a lambda, not under ``if TYPE_CHECKING:``)."""
    if every:
        yield from (n for n in ast.walk(tree) if isinstance(n, ast.Import | ast.ImportFrom))
        return
    stack: list[ast.AST] = list(tree.body)
    while stack:
        node = stack.pop()
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
            continue
        if _is_type_checking(node):
            stack.extend(getattr(node, "orelse", []))
            continue
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
            continue
        stack.extend(ast.iter_child_nodes(node))


def import_graph(root: Path = ROOT, packages=PACKAGES, *, every: bool = False) -> dict[str, set[str]]:
    files = {module_name(p, root): p for pkg in packages for p in (root / pkg).rglob("*.py")}
    graph: dict[str, set[str]] = {m: set() for m in files}
    for mod, path in files.items():
        here = mod.split(".")
        is_pkg = path.name == "__init__.py"
        for node in _imports(ast.parse(path.read_text(encoding="utf-8"), filename=str(path)), every=every):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                if node.level:
                    base = here if is_pkg else here[:-1]
                    base = base[: len(base) - (node.level - 1)]
                    src = ".".join(base + ([node.module] if node.module else []))
                else:
                    src = node.module or ""
                targets = [f"{src}.{a.name}" if f"{src}.{a.name}" in files else src for a in node.names]
            for t in targets:
                while t and t not in files:  # `import a.b.c` of a non-module attribute: its module
                    t = t.rpartition(".")[0]
                if t and t != mod:
                    graph[mod].add(t)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    sys.setrecursionlimit(max(10_000, sys.getrecursionlimit()))
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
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
    return sorted(out)


def _path(graph: dict[str, set[str]], comp: list[str]) -> str:
    """One circle through the component, for the message: a -> b -> ... -> a."""
    members = set(comp)
    start = comp[0]
    seen = {start: None}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph[v] & members):
                if w == start:
                    chain = [v]
                    while seen[chain[-1]] is not None:
                        chain.append(seen[chain[-1]])
                    return " -> ".join([*reversed(chain), start])
                if w not in seen:
                    seen[w] = v
                    nxt.append(w)
        frontier = nxt
    return ", ".join(comp)


def test_no_module_level_import_cycle():
    graph = import_graph()
    found = cycles(graph)
    assert not found, "module-level import cycles:\n" + "\n".join(_path(graph, c) for c in found)


def test_no_import_cycle_at_all_in_bench():
    graph = import_graph(packages=("common", "bench"), every=True)
    found = cycles(graph)
    assert not found, "import cycles in bench/ (lazy and TYPE_CHECKING imports included):\n" + \
        "\n".join(_path(graph, c) for c in found)


@pytest.mark.parametrize("files, cyclic, every", [
    ({"bench/a.py": "from bench.b import x\n", "bench/b.py": "import bench.a\n"}, True, False),
    ({"bench/a.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from bench.b import X\n",
      "bench/b.py": "from bench import a\n"}, False, False),
    ({"bench/a.py": "import typing\nif typing.TYPE_CHECKING:\n    from bench.b import X\n",
      "bench/b.py": "from bench import a\n"}, True, True),
    ({"bench/a.py": "def f():\n    from bench.b import x\n", "bench/b.py": "import bench.a\n"}, False, False),
    ({"bench/a.py": "def f():\n    from bench.b import x\n", "bench/b.py": "import bench.a\n"}, True, True),
    ({"bench/a.py": "try:\n    import bench.b\nexcept ImportError:\n    pass\n",
      "bench/b.py": "class K:\n    from bench import a\n"}, True, False),
    ({"bench/p/__init__.py": "from bench.p.m import X\n", "bench/p/m.py": "from bench.p import Y\n"},
     True, False),
    ({"bench/p/__init__.py": "from bench.p.m import X\n", "bench/p/m.py": "from bench.p import q\n",
      "bench/p/q.py": "Z = 1\n"}, False, True),
    ({"bench/a.py": "from .b import x\n", "bench/b.py": "from . import a\n"}, True, False),
])
def test_the_detector_finds_cycles(tmp_path, files, cyclic, every):
    """The check itself: relative imports, package __init__, try blocks and class bodies count at
    import time; lazy and TYPE_CHECKING imports count for `every`."""
    (tmp_path / "bench").mkdir()
    (tmp_path / "bench" / "__init__.py").write_text("")
    for rel, code in files.items():
        f = tmp_path / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(code)
    assert bool(cycles(import_graph(tmp_path, ("bench",), every=every))) is cyclic
