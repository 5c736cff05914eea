"""The registry of experiments: built-ins, installed packages' entry points and files, all equal.

An experiment is a module defining ``EXPERIMENT = Experiment(...)`` (`bench.api.Experiment`,
docs/api.md) with its TOML of values beside it (``NAME.toml``) or in it (a ``TOML`` string).
`get(ref)` finds one by

* a **built-in** name: a module of this package (``shape_vs_length.py`` → "shape-vs-length"),
* an **entry point** of the group ``continuum_bench.experiments`` of an installed package
  (``creep = "lab_project.creep:EXPERIMENT"``; the entry point's name is the experiment's), or
* a **file**: ``path/to/my_experiment.py`` (any ref ending in ``.py`` or naming an existing file);
  once loaded, a file's experiment also answers to its name in this process.

Every command that takes an experiment takes any of the three (run, replay, fit, sweep, report,
``runs list --experiment``). `names()` lists the built-ins and the installed ones.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import pkgutil
import sys
from functools import cache
from pathlib import Path
from typing import Any

from bench.experiments._descriptor import Experiment, Source, parse_override, read_values
from common.errors import ConfigError

__all__ = ["ENTRY_POINT_GROUP", "Experiment", "get", "is_file_ref", "load_file", "loaded_file", "names",
           "parse_override", "ref_of"]

HERE = Path(__file__).resolve().parent
#: the entry-point group an installed package registers its experiments under
ENTRY_POINT_GROUP = "continuum_bench.experiments"


def _builtin_modules() -> dict[str, str]:
    """Command-line name → module name of every built-in (the public modules of this package)."""
    return {m.name.replace("_", "-"): m.name for m in pkgutil.iter_modules([str(HERE)])
            if not m.name.startswith("_") and not m.ispkg}


def _entry_points() -> dict[str, list[Any]]:
    from importlib.metadata import entry_points

    out: dict[str, list[Any]] = {}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        out.setdefault(ep.name, []).append(ep)
    return out


def names() -> list[str]:
    """The built-in experiments, then those of installed packages (each group by name)."""
    builtins = sorted(_builtin_modules())
    return builtins + sorted(n for n in _entry_points() if n not in builtins)


def is_file_ref(ref: str | Path) -> bool:
    """A ref names a file: it ends in .py, or it is a path that exists."""
    text = str(ref)
    return text.endswith(".py") or ("/" in text or "\\" in text) and Path(text).exists()


def get(ref: str | Path | Experiment) -> Experiment:
    """The loaded descriptor (its TOML values attached) of a built-in name, an entry-point name
    or a file; an `Experiment` given is loaded as it is (its values read if it has none)."""
    if isinstance(ref, Experiment):
        return ref if ref.source is not None else read_values(ref)
    if is_file_ref(ref):
        return load_file(ref)
    name = str(ref)
    builtins = _builtin_modules()
    eps = _entry_points().get(name, [])
    if name in builtins:
        if eps:
            where = ", ".join(f"{ep.value} ({_dist_name(ep)})" for ep in eps)
            raise ConfigError(f"experiment {name!r}: the built-in and installed entry point(s) {where} "
                              "have the same name; rename the package's entry point")
        return _builtin(name, builtins[name])
    if len(eps) > 1:
        raise ConfigError(f"experiment {name!r} is registered by {len(eps)} installed packages "
                          f"({', '.join(_dist_name(e) for e in eps)}): uninstall one or rename it")
    if eps:
        return _entry_point(eps[0])
    loaded = [e for e in _FILES.values() if e.name == name]
    if loaded:   # a file loaded in this process answers to its name from then on
        return loaded[-1]
    raise ConfigError(f"unknown experiment {name!r} (known: {', '.join(names())}; or give an experiment "
                      "file, path/to/experiment.py)")


def ref_of(exp: Experiment) -> str:
    """What finds `exp` again in another process: its name, or its file's path."""
    if exp.source is not None and exp.source.kind == "file":
        return exp.source.ref
    return exp.name


@cache
def _builtin(name: str, module: str) -> Experiment:
    mod = importlib.import_module(f"{__name__}.{module}")
    exp = _descriptor_of(mod, f"{__name__}.{module}", name)
    return _with_source(read_values(exp, mod), Source("builtin", mod.__name__))


@cache
def _entry_point_cached(name: str, value: str, dist: str) -> Experiment:
    from importlib.metadata import EntryPoint

    ep = EntryPoint(name=name, value=value, group=ENTRY_POINT_GROUP)
    where = f"entry point {name} = {value!r} ({dist})"
    try:
        obj = ep.load()
    except Exception as exc:
        raise ConfigError(f"experiment {name!r}: {where} cannot be loaded: "
                          f"{type(exc).__name__}: {exc}") from exc
    mod = sys.modules.get(ep.module)
    exp = obj if isinstance(obj, Experiment) else _descriptor_of(obj, where, name)
    if exp.name != name:
        raise ConfigError(f"experiment {name!r}: {where} is the experiment {exp.name!r}: the entry point's "
                          "name must be the experiment's")
    return _with_source(read_values(exp, mod), Source("entry_point", f"{dist}:{value}"))


def _entry_point(ep: Any) -> Experiment:
    return _entry_point_cached(ep.name, ep.value, _dist_name(ep))


def _dist_name(ep: Any) -> str:
    dist = getattr(ep, "dist", None)
    return getattr(dist, "name", None) or "an installed package"


_FILES: dict[tuple[str, str], Experiment] = {}


def load_file(path: str | Path) -> Experiment:
    """The experiment of a Python file (its ``EXPERIMENT``), with its TOML beside it or in it.
    A file is loaded once per content: the same file again gives the same descriptor."""
    p = Path(path).expanduser()
    if not p.is_file():
        raise ConfigError(f"experiment file {p} not found")
    p = p.resolve()
    data = p.read_bytes()
    digest = hashlib.sha256(data).hexdigest()
    key = (str(p), digest)
    if key in _FILES:
        return _FILES[key]
    modname = f"continuum_bench_experiment_{p.stem.replace('-', '_')}_{digest[:10]}"
    spec = importlib.util.spec_from_file_location(modname, p)
    if spec is None or spec.loader is None:
        raise ConfigError(f"experiment file {p}: not a Python module")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[modname] = mod   # dataclasses and type hints look their module up by name
    try:
        spec.loader.exec_module(mod)
    except ConfigError:
        sys.modules.pop(modname, None)
        raise
    except Exception as exc:
        sys.modules.pop(modname, None)
        import traceback

        tb = traceback.extract_tb(exc.__traceback__)
        line = next((f"line {f.lineno}" for f in reversed(tb) if f.filename == str(p)), "")
        at = f": {line}" if line else ""
        raise ConfigError(f"experiment file {p}{at}: {type(exc).__name__}: {exc}") from exc
    exp = _descriptor_of(mod, str(p), None)
    builtins = _builtin_modules()
    if exp.name in builtins or exp.name in _entry_points():
        raise ConfigError(f"experiment file {p}: the name {exp.name!r} is taken by a registered experiment; "
                          "give the file's experiment another name")
    exp = _with_source(read_values(exp, mod, p), Source("file", str(p), digest))
    _FILES[key] = exp
    return exp


def loaded_file(name: str, sha256: str | None) -> Experiment | None:
    """The experiment `name` of a file loaded in this process with that content (None: none)."""
    return next((e for (_, digest), e in _FILES.items() if e.name == name and digest == sha256), None)


def _descriptor_of(obj: Any, where: str, name: str | None) -> Experiment:
    exp = getattr(obj, "EXPERIMENT", None)
    if not isinstance(exp, Experiment):
        raise ConfigError(f"{where}: defines no EXPERIMENT = bench.api.Experiment(...) (docs/api.md)")
    if name is not None and exp.name != name:
        raise ConfigError(f"{where}: its EXPERIMENT is named {exp.name!r}, expected {name!r}")
    return exp


def _with_source(exp: Experiment, source: Source) -> Experiment:
    import dataclasses

    return dataclasses.replace(exp, source=source)
