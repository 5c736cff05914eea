"""Backend modes: how a command runs the bench, registered like python-can's ``BACKENDS``.

A mode is one class (`BackendMode`) that declares its command-line flags once and opens a Rig on
its backend; `BACKENDS` maps its name to (module, class), imported when used. Adding a backend mode
is one class and one line in `BACKENDS` (docs/contracts.md "Backend modes").

The one rule of every command that takes a bench (`add_bench_arguments`):

* ``--config FILE`` is the bench config, in every mode;
* a mode's flag chooses it: ``--sim`` the simulated bench (FILE's devices simulated; without
  ``--config`` the shipped drivers/bench.sim.toml), ``--replay LOG`` the recorded traffic of LOG
  (FILE, or else the config the log recorded);
* no mode flag and ``--config FILE``: the hardware of FILE;
* no mode flag and no ``--config``: the command's default mode, when it has one (a command that
  runs in one mode only implies it; `bench layout` reads the simulated bench's config), else an
  error naming the choices — nothing is opened by guess;
* a mode's options (``--seed``, ``--fixture``, ``--sim-preset`` of ``--sim``) without that mode,
  or a mode the command does not run in, are errors.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from common.errors import ConfigError
from common.events import EventHub
from drivers.config import BenchConfig, load_config
from drivers.rig import Rig

__all__ = ["BACKENDS", "BackendMode", "Flag", "add_bench_arguments", "bench_config", "bench_mode",
           "load_config_arg", "mode_class", "mode_names", "open_bench_from_args"]

#: mode name → (module, class): adding a backend mode is one class and one line here
BACKENDS: dict[str, tuple[str, str]] = {
    "hardware": ("bench.backends.hardware", "HardwareMode"),
    "sim": ("bench.backends.sim", "SimMode"),
    "replay": ("bench.backends.replay", "ReplayMode"),
}


@dataclass(frozen=True)
class Flag:
    """One command-line flag of a mode: ``parser.add_argument(name, **kwargs)``."""

    name: str
    kwargs: dict[str, Any] = field(default_factory=dict)

    @property
    def dest(self) -> str:
        return self.kwargs.get("dest") or self.name.lstrip("-").replace("-", "_")


class BackendMode:
    """A way to run the bench. Subclasses set `name`, `summary`, `selector` (the flag that chooses
    the mode; None: chosen by ``--config FILE`` alone) and `options`, and implement `open`."""

    name: ClassVar[str]
    #: one line for `--help` and the table of docs/contracts.md
    summary: ClassVar[str]
    selector: ClassVar[Flag | None] = None
    options: ClassVar[tuple[Flag, ...]] = ()

    @classmethod
    def flags(cls) -> tuple[Flag, ...]:
        return (cls.selector, *cls.options) if cls.selector is not None else cls.options

    @classmethod
    def chosen(cls, args: argparse.Namespace) -> bool:
        """The mode's flag is on the command line."""
        return cls.selector is not None and getattr(args, cls.selector.dest, None) not in (None, False)

    @classmethod
    def config(cls, args: argparse.Namespace) -> BenchConfig:
        """The bench config the mode runs for these arguments (``--config FILE`` when given)."""
        return load_config_arg(args.config)

    @classmethod
    def open(cls, config: BenchConfig, args: argparse.Namespace | None = None, *,
             hub: EventHub | None = None) -> Rig:
        """A Rig on this mode's backend for `config` (`args`: the command line, for the mode's options;
        a subclass adds its own keyword-only options, which `open_bench` passes on)."""
        raise NotImplementedError


def mode_names() -> list[str]:
    return list(BACKENDS)


def mode_class(name: str) -> type[BackendMode]:
    """The mode class of `name` (imported on first use, as python-can's interfaces)."""
    try:
        module, cls = BACKENDS[name]
    except KeyError:
        raise ConfigError(f"unknown backend mode {name!r} (one of {', '.join(BACKENDS)})") from None
    mode = getattr(importlib.import_module(module), cls)
    if not (isinstance(mode, type) and issubclass(mode, BackendMode)) or mode.name != name:
        raise ConfigError(f"backend mode {name!r}: {module}.{cls} is not a BackendMode named {name!r}")
    return mode


def add_bench_arguments(parser: argparse.ArgumentParser, *, modes: Sequence[str] = ("hardware", "sim"),
                        default: str | None = None, exclude: Sequence[str] = ()) -> None:
    """The bench flags of a command that runs in `modes` (`default`: the mode without any flag):
    ``--config FILE`` and every flag of every mode, each declared by its mode class; `exclude`: mode
    options the command does not take (e.g. ``--fixture`` where the experiment mounts its own)."""
    classes = [mode_class(m) for m in modes]
    if default is not None and default not in modes:
        raise ValueError(f"add_bench_arguments: default {default!r} is not one of {modes}")
    where = "the hardware, or the devices the other modes run" if "hardware" in modes else "its devices"
    parser.add_argument("--config", metavar="FILE", default=None,
                        help=f"bench config TOML ({where}, and its [robot] description of a lab's own "
                             "robot; see drivers/bench.example.toml, examples/own-robot/bench.sim.toml)")
    group = parser.add_mutually_exclusive_group()
    for cls in classes:
        for flag in cls.flags():
            if flag.name not in exclude:
                (group if flag is cls.selector else parser).add_argument(flag.name, **flag.kwargs)
    parser.set_defaults(bench_modes=tuple(modes), bench_default=default)


def bench_mode(args: argparse.Namespace) -> type[BackendMode]:
    """The mode the arguments choose, by the one rule of the module docstring."""
    modes: tuple[str, ...] = getattr(args, "bench_modes", ("hardware", "sim"))
    classes = {m: mode_class(m) for m in modes}
    chosen = [c for c in classes.values() if c.chosen(args)]
    if chosen:
        mode = chosen[0]
    elif "hardware" in classes and args.config is not None:
        mode = classes["hardware"]
    elif getattr(args, "bench_default", None) is not None:
        mode = classes[args.bench_default]
    else:
        raise ConfigError("no bench given: " + _choices(classes))
    for other in classes.values():
        if other is mode:
            continue
        for flag in other.options:
            if getattr(args, flag.dest, None) is not None:
                raise ConfigError(f"{flag.name} only applies to {other.summary} ({other.selector.name})"
                                  if other.selector is not None else f"{flag.name} only applies to "
                                  f"{other.summary}")
    return mode


def bench_config(args: argparse.Namespace) -> BenchConfig:
    """The bench config the arguments name (the chosen mode's)."""
    return bench_mode(args).config(args)


def open_bench_from_args(args: argparse.Namespace, **kw: Any) -> Rig:
    """Open the Rig the arguments name (their mode on its config)."""
    mode = bench_mode(args)
    return mode.open(mode.config(args), args, **kw)


def _choices(classes: dict[str, type[BackendMode]]) -> str:
    parts = []
    if "hardware" in classes:
        parts.append("--config FILE for hardware")
    for c in classes.values():
        if c.selector is not None:
            meta = c.selector.kwargs.get("metavar")
            parts.append(f"{c.selector.name}{' ' + meta if meta else ''} for {c.summary}")
    return " or ".join([", ".join(parts[:-1]), parts[-1]] if len(parts) > 1 else parts)


def load_config_arg(path: str | Path | None, *, default: Path | None = None) -> BenchConfig:
    """The bench config of ``--config FILE`` (else `default`); a clear error when it is missing."""
    if path is None:
        if default is None:
            raise ConfigError("give --config FILE (the bench config, see drivers/bench.example.toml)")
        path = default
    if not Path(path).exists():
        raise ConfigError(f"bench config {path} not found")
    return load_config(path)

