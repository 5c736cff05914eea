"""The composition root: the one place that chooses a backend mode and opens a Rig on it.

::

    rig = open_bench(config, mode="hardware" | "sim" | "replay", hub=None, **mode options)
    rig = open_bench_from_args(args)        # a command's --config / --sim / --replay arguments

The modes are registered in `bench.backends.modes.BACKENDS` (one class each, its flags declared
once): ``hardware`` (`bench.backends.hardware`: the config's buses), ``sim``
(`bench.backends.sim`: the simulated bench, its camera calibrated as an operator would; config
None = the shipped ``drivers/bench.sim.toml``; options seed, fixture, faults, options), ``replay``
(`bench.backends.replay`: the frames of ``log``; option rate). `hub`: the run's event stream the
rig emits into (subscribed before the rig opens, its subscribers see the first frame).

`bench.running.runner.run_experiment` and every CLI command that opens devices (devices, jog, tare,
run, demo, sweep) come through here; drivers never import drivers.sim or bench.
"""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Any

from bench.backends.modes import (
    add_bench_arguments,
    bench_config,
    bench_mode,
    load_config_arg,
    mode_class,
    mode_names,
    open_bench_from_args,
)
from bench.backends.sim import DEFAULT_SEED, sim_spec
from common.errors import ConfigError
from common.events import EventHub
from drivers.config import SIM_CONFIG_PATH, BenchConfig
from drivers.rig import Rig
from drivers.sim.options import SimOptions

__all__ = ["DEFAULT_SEED", "SimOptions", "add_bench_arguments", "bench_config", "bench_mode", "mode_names",
           "open_bench", "open_bench_from_args", "sim_spec"]


def open_bench(config: BenchConfig | str | Path | None = None, *, mode: str = "hardware",
               hub: EventHub | None = None, **options: Any) -> Rig:
    """A Rig on the backend of `mode` (see the module docstring)."""
    cls = mode_class(mode)
    if isinstance(config, BenchConfig):
        cfg = config
    elif config is None or isinstance(config, str | Path):
        cfg = load_config_arg(config, default=SIM_CONFIG_PATH if mode == "sim" else None)
    else:
        raise ConfigError(f"open_bench: config must be a path or a BenchConfig, got {type(config).__name__}")
    takes = [n for n, p in inspect.signature(cls.open).parameters.items()
             if p.kind is p.KEYWORD_ONLY and n != "hub"]
    unknown = sorted(set(options) - set(takes))
    if unknown:
        raise ConfigError(f"open_bench(mode={mode!r}): {', '.join(unknown)} is not an option of "
                          f"{cls.summary} (its options: {', '.join(takes) or 'none'})")
    return cls.open(cfg, hub=hub, **options)


