"""The layers are one-way: every import of every module (lazy ones inside functions too) is checked.

    bench/  ─► drivers/sim/ ─► drivers/ ─► models/ ─► common/
       │            └────────► vision/ ─► models/
       └─► drivers/, vision/, models/, common/

common imports nothing of the project (every layer may import it); models imports nothing of the
project but common; vision never imports bench or drivers; drivers (outside drivers/sim) never
imports bench or drivers.sim; drivers.sim never imports bench.
(`.ci/run` checks the same rules with import-linter, pyproject.toml [tool.importlinter].)
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("bench", "drivers", "vision", "models", "common")

#: layer -> the layers it must never import
FORBIDDEN = {
    "common": {"bench", "drivers", "drivers.sim", "vision", "models"},
    "models": {"bench", "drivers", "drivers.sim", "vision"},
    "vision": {"bench", "drivers", "drivers.sim"},
    "drivers": {"bench", "drivers.sim"},
    "drivers.sim": {"bench"},
    "bench": set(),
}


def layer_of(module: str) -> str | None:
    """The layer of a dotted module name (None: not the project's)."""
    parts = module.split(".")
    if parts[0] not in PACKAGES:
        return None
    if parts[:2] == ["drivers", "sim"]:
        return "drivers.sim"
    return parts[0]


def module_name(path: Path, root: Path) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imported_modules(path: Path, root: Path) -> list[tuple[int, str]]:
    """(line, absolute module) of every import statement in the file, at any depth."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    here = module_name(path, root).split(".")
    is_pkg = path.name == "__init__.py"
    out: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against this module's package
                base = here if is_pkg else here[:-1]
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.append((node.lineno, mod))
            # `from drivers import sim` imports drivers.sim
            out += [(node.lineno, f"{mod}.{a.name}") for a in node.names if a.name != "*"]
    return out


def forbidden_edges(root: Path = ROOT) -> list[str]:
    problems = []
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            src = layer_of(module_name(path, root))
            for line, mod in imported_modules(path, root):
                dst = layer_of(mod)
                if dst is not None and dst in FORBIDDEN[src]:
                    problems.append(f"{path.relative_to(root)}:{line}: {src} imports {mod} ({dst})")
    return problems


def test_no_forbidden_imports():
    problems = forbidden_edges()
    assert not problems, "forbidden imports (see tests/test_layers.py):\n" + "\n".join(problems)


@pytest.mark.parametrize("src, code, bad", [
    ("drivers/x.py", "def f():\n    from drivers.sim.bench import open_sim_rig\n", True),
    ("drivers/x.py", "from drivers import sim\n", True),
    ("drivers/x.py", "import bench.record\n", True),
    ("drivers/x.py", "from drivers.clock import Clock\nimport models.bcm\n", False),
    ("drivers/sim/x.py", "from . import bench\nfrom drivers.rig import Rig\n", False),
    ("drivers/sim/x.py", "def f():\n    import bench.backends.simcal\n", True),
    ("vision/x.py", "from ..bench import record\n", True),
    ("vision/x.py", "from drivers.camera import Frame\n", True),
    ("models/x.py", "from vision import measure\n", True),
    ("models/x.py", "from common.errors import ConfigError\nimport numpy\n", False),
    ("common/x.py", "from models.params import load\n", True),
    ("common/x.py", "def f():\n    import drivers.clock\n", True),
    ("common/x.py", "from .errors import ConfigError\nimport numpy\n", False),
    ("vision/x.py", "from common.files import atomic_write\n", False),
    ("bench/x.py", "from drivers.sim.bench import open_sim_rig\n", False),
])
def test_the_walker_finds_forbidden_edges(tmp_path, src, code, bad):
    """The check itself: lazy, relative and `from pkg import sub` imports are all seen."""
    for pkg in PACKAGES:
        (tmp_path / pkg).mkdir()
    f = tmp_path / src
    f.parent.mkdir(parents=True, exist_ok=True)
    f.write_text(code)
    found = forbidden_edges(tmp_path)
    assert bool(found) is bad, found


def import_cycles(root: Path = ROOT, package: str = "drivers",
                  exclude: str = "drivers.sim") -> list[list[str]]:
    """The module-level import cycles (lazy and TYPE_CHECKING imports count) among the modules of
    `package` outside `exclude` (Tarjan's strongly connected components of the import graph)."""
    mods = {module_name(p, root): p for p in (root / package).rglob("*.py")}
    mods = {m: p for m, p in mods.items() if not (m == exclude or m.startswith(exclude + "."))}
    graph: dict[str, set[str]] = {}
    for m, p in mods.items():
        deps = set()
        for _, d in imported_modules(p, root):
            while d and d not in mods:
                d = d.rpartition(".")[0]
            if d and d != m:
                deps.add(d)
        graph[m] = deps
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return cycles


def test_the_host_drivers_have_no_import_cycle():
    """drivers/ outside the simulator imports one way: config → device_protocols ⇢ the protocols'
    packages by name (no drivers.config ↔ drivers.canopen.config, no rig → canopen → backend → rig)."""
    assert import_cycles() == []


def test_the_cycle_finder_finds_a_cycle(tmp_path):
    (tmp_path / "drivers").mkdir()
    (tmp_path / "drivers" / "a.py").write_text("def f():\n    from drivers import b\n")
    (tmp_path / "drivers" / "b.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                                              "    import drivers.a\n")
    (tmp_path / "drivers" / "c.py").write_text("import drivers.a\n")
    assert import_cycles(tmp_path) == [["drivers.a", "drivers.b"]]
