"""The layers are one-way: every import of every module (lazy ones inside functions too) is checked.

    bench/  ─► drivers/sim/ ─► drivers/ ─► models/ ─► common/
       │            └────────► vision/ ─► models/
       └─► drivers/, vision/, models/, common/

common imports nothing of the project (every layer may import it); models imports nothing of the
project but common; vision never imports bench or drivers; drivers (outside drivers/sim) never
imports bench or drivers.sim; drivers.sim never imports bench; bench.experiments never imports
drivers (plans ask the backend through its capabilities; analyses read closed logs).
Inside bench/, every child has a layer along the run's flow (BENCH_LAYERS; only the experiment
registry's lookups by name go upward, BENCH_UPWARD).
(`.ci/run` checks the same rules with import-linter, pyproject.toml [tool.importlinter]; a test
below keeps the two declarations equal.)
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from tests.test_import_cycles import _is_type_checking

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("bench", "drivers", "vision", "models", "common")

#: layer -> the layers it must never import
FORBIDDEN = {
    "common": {"bench", "drivers", "drivers.sim", "vision", "models"},
    "models": {"bench", "drivers", "drivers.sim", "vision"},
    "vision": {"bench", "drivers", "drivers.sim"},
    "drivers": {"bench", "drivers.sim"},
    "drivers.sim": {"bench"},
    "bench.experiments": {"drivers", "drivers.sim"},   # plans ask the backend's capabilities
    "bench": set(),
}


#: (module, imported module) edges the layers allow (pyproject.toml ignored_imports says why)
ALLOWED = {("bench.experiments._descriptor", "drivers.limits")}


def layer_of(module: str) -> str | None:
    """The layer of a dotted module name (None: not the project's)."""
    parts = module.split(".")
    if parts[0] not in PACKAGES:
        return None
    if parts[:2] == ["drivers", "sim"]:
        return "drivers.sim"
    if parts[:2] == ["bench", "experiments"]:
        return "bench.experiments"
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
            here = module_name(path, root)
            src = layer_of(here)
            for line, mod in imported_modules(path, root):
                if (here, mod) in ALLOWED or (here, mod.rpartition(".")[0]) in ALLOWED:
                    continue
                dst = layer_of(mod)
                if dst is not None and (dst in FORBIDDEN[src] or dst.split(".")[0] in FORBIDDEN[src]):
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
    ("bench/experiments/x.py", "def f():\n    from drivers.sim.plants.gccr import GccrPlant\n", True),
    ("bench/experiments/x.py", "from bench.running.plan import Move\nimport models.gccr\n", False),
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


# -- bench/ along the run's flow: every subpackage in a declared order (exhaustive) ----------------

#: bench's children, top → bottom; names in one tuple are independent siblings (neither imports
#: the other). A module may import its own child or one of a lower layer, never a higher one.
#: The same order is pyproject.toml's "bench/ is layered" contract (checked below).
BENCH_LAYERS: tuple[tuple[str, ...], ...] = (
    ("__main__",),
    ("cli",),
    ("commands", "api", "testing"),
    ("live", "campaigns"),
    ("experiments",),
    ("running",),
    ("analysis", "sitl"),
    ("backends",),
    ("record",),
    ("termination", "exit_codes"),
)

#: the upward imports allowed: lookups of the experiment registry by name from below it (the
#: runner loads the experiment it runs; the log analyses find the experiment of a log)
BENCH_UPWARD: frozenset[tuple[str, str]] = frozenset({
    ("bench.running.runner", "bench.experiments"),
    ("bench.analysis.demo_report", "bench.experiments"),
    ("bench.analysis.fit", "bench.experiments"),
    ("bench.analysis.fit", "bench.experiments._common"),
    ("bench.analysis.replaying", "bench.experiments"),
    ("bench.analysis.report", "bench.experiments"),
    ("bench.analysis.vision_log", "bench.experiments"),
    ("bench.analysis.vision_log", "bench.experiments._common"),
})


#: drivers' children, top → bottom (pyproject.toml's "drivers/ is layered" contract): the simulator,
#: the Protocols and flag helpers, the Rig, the CANopen drivers, the device drivers and safety, their
#: helpers, the camera and the CAN link, the bench protocol, the config, and the bottom
DRIVERS_LAYERS: tuple[tuple[str, ...], ...] = (
    ("sim", "interfaces", "cli_args"),
    ("rig",),
    ("canopen",),
    ("actuator", "force", "backend", "imu", "host_heartbeat", "safety"),
    ("genicam", "node", "stop_confirm", "operator"),
    ("camera", "can_link"),
    ("protocol",),
    ("config",),
    ("device_protocols", "limits", "clock", "fixtures"),
)


def children(container: str, root: Path = ROOT) -> set[str]:
    """The modules and packages directly inside `container`/ (what the layers must list)."""
    base = root / container
    out = {p.stem for p in base.glob("*.py") if p.name != "__init__.py"}
    out |= {p.name for p in base.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    return out


def bench_children(root: Path = ROOT) -> set[str]:
    return children("bench", root)


def layer_problems(container: str, layers, upward=frozenset(), root: Path = ROOT,
                   skip_type_checking: bool = False) -> list[str]:
    """Every import of a child of `container` that goes to a higher layer or an independent sibling,
    and every child in no layer."""
    rank = {child: (i, j) for i, layer in enumerate(layers) for j, child in enumerate(layer)}
    problems = [f"{container}/{c}: in no layer of the declared layers"
                for c in sorted(children(container, root) - set(rank))]
    mods = {module_name(p, root) for p in (root / container).rglob("*.py")}
    for path in sorted((root / container).rglob("*.py")):
        src = module_name(path, root)
        parts = src.split(".")
        if len(parts) < 2 or parts[1] not in rank:
            continue
        skip = type_checking_lines(path) if skip_type_checking else set()
        for line, mod in imported_modules(path, root):
            if line in skip:
                continue
            while mod and mod not in mods:  # `from bench.x import name` → bench.x
                mod = mod.rpartition(".")[0]
            dparts = mod.split(".")
            if len(dparts) < 2 or dparts[1] == parts[1] or dparts[1] not in rank or (src, mod) in upward:
                continue
            (si, sj), (di, dj) = rank[parts[1]], rank[dparts[1]]
            if di < si or (di == si and sj != dj):
                why = "a higher layer" if di < si else "an independent sibling"
                problems.append(f"{path.relative_to(root)}:{line}: {src} imports {mod} ({why})")
    return problems


def type_checking_lines(path: Path) -> set[int]:
    """The lines inside `if TYPE_CHECKING:` blocks (for the type checker, not imports at run time)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    out: set[int] = set()
    for node in ast.walk(tree):
        if _is_type_checking(node):   # the predicate of the import-cycle check
            for sub in node.body:
                out.update(range(sub.lineno, (sub.end_lineno or sub.lineno) + 1))
    return out


def bench_layer_problems(root: Path = ROOT, layers=BENCH_LAYERS, upward=BENCH_UPWARD) -> list[str]:
    return layer_problems("bench", layers, upward, root)


def test_drivers_are_layered_from_the_bench_to_the_bus():
    problems = layer_problems("drivers", DRIVERS_LAYERS, skip_type_checking=True)
    assert not problems, "drivers/ layer order broken (DRIVERS_LAYERS):\n" + "\n".join(problems)


def test_import_linter_declares_the_same_drivers_layers():
    import tomllib

    tool = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["importlinter"]
    (drv,) = [c for c in tool["contracts"] if c.get("containers") == ["drivers"]]
    assert drv["type"] == "layers" and drv["exhaustive"] is True and not drv.get("ignored_imports")
    assert [tuple(s.strip() for s in layer.split("|")) for layer in drv["layers"]] == list(DRIVERS_LAYERS)


def test_bench_is_layered_along_the_run():
    problems = bench_layer_problems()
    assert not problems, "bench/ layer order broken (BENCH_LAYERS):\n" + "\n".join(problems)


def test_import_linter_declares_the_same_bench_layers():
    """pyproject's exhaustive layers contract for bench/ says what BENCH_LAYERS says, and the top-level
    contract lists every root package."""
    import tomllib

    tool = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["importlinter"]
    assert sorted(tool["root_packages"]) == sorted(PACKAGES)
    contracts = {c["name"]: c for c in tool["contracts"]}
    top = [c for c in contracts.values() if c["type"] == "layers" and not c.get("containers")]
    assert [sorted(c["layers"]) for c in top] == [sorted(PACKAGES)]
    (bench,) = [c for c in contracts.values() if c.get("containers") == ["bench"]]
    assert bench["type"] == "layers" and bench["exhaustive"] is True
    assert [tuple(s.strip() for s in layer.split("|")) for layer in bench["layers"]] == list(BENCH_LAYERS)
    ignored = {tuple(s.strip() for s in i.split("->")) for i in bench.get("ignored_imports", [])}
    assert ignored == set(BENCH_UPWARD)


@pytest.mark.parametrize("files, bad", [
    ({"bench/record/x.py": "from bench.running.plan import Step\n"}, "a higher layer"),
    ({"bench/live/x.py": "def f():\n    from bench.campaigns import sweep\n"}, "an independent sibling"),
    ({"bench/new_thing.py": ""}, "in no layer"),
    ({"bench/running/x.py": "from bench.analysis.score import Scores\nfrom ..record import messages\n"},
     None),
    ({"bench/running/runner.py": "from bench import experiments\n"}, None),
    ({"bench/running/other.py": "from bench import experiments\n"}, "a higher layer"),
])
def test_the_bench_layer_check_finds_upward_imports(tmp_path, files, bad):
    for pkg in ("bench", *(c for layer in BENCH_LAYERS for c in layer)):
        d = tmp_path / "bench" / pkg if pkg != "bench" else tmp_path / "bench"
        d.mkdir(parents=True, exist_ok=True)
        (d / "__init__.py").write_text("")
    for name, code in files.items():
        (tmp_path / name).write_text(code)
    for d in ("running", "analysis", "record", "experiments"):
        for m in ("plan", "score", "messages", "_common"):
            (tmp_path / "bench" / d / f"{m}.py").touch()
    found = bench_layer_problems(tmp_path)
    if bad is None:
        assert not found, found
    else:
        assert found and all(bad in p for p in found), found
