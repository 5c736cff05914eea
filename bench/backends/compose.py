"""The composition root: the one place that chooses a backend and opens a Rig on it.

::

    rig = open_bench(config, mode="hardware" | "sim" | "replay", seed=1, fixture=None, log=None)
    rig = open_rig_from_args(args)          # the device commands' --config / --sim arguments

* ``hardware``: `drivers.backend.HardwareBackend` on the config's buses (`drivers.rig.open_rig`);
* ``sim``: the simulated bench (`drivers.sim.bench.open_sim_rig`, a `SimBackend`), with the
  simulated camera calibrated as an operator would (`bench.backends.simcal`); config None = the
  shipped ``drivers/bench.sim.toml``;
* ``replay``: `bench.backends.replay.ReplayBackend` on the frames of ``log``.

`bench.running.runner.run_experiment` and every CLI command that opens devices (devices, jog, tare,
run, demo) come through here; drivers never import drivers.sim or bench.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from bench.backends.simcal import sim_calibration
from common.errors import ConfigError
from drivers.config import SIM_CONFIG_PATH, BenchConfig, load_config, load_sim_config
from drivers.rig import Rig, open_rig
from drivers.sim import bench as simbench
from drivers.sim.options import SimOptions

MODES = ("hardware", "sim", "replay")

__all__ = ["MODES", "SimOptions", "add_rig_arguments", "open_bench", "open_rig_from_args", "open_sim_bench"]


def _config(config: BenchConfig | str | Path | None, mode: str) -> BenchConfig:
    if config is None:
        if mode == "sim":
            return load_sim_config()
        raise ConfigError("give --sim or --config FILE (the bench config, see drivers/bench.example.toml)")
    if isinstance(config, BenchConfig):
        return config
    if isinstance(config, str | Path):
        if not Path(config).exists():
            raise ConfigError(f"bench config {config} not found")
        return load_config(config)
    raise ConfigError(f"open_bench: config must be a path or a BenchConfig, got {type(config).__name__}")


def open_sim_bench(config: BenchConfig | str | Path | None = None, *, seed: int | None = None,
                   fixture: str | None = None, faults: Iterable[Mapping[str, Any]] = (),
                   options: SimOptions | None = None) -> Rig:
    """The simulated bench (what ``open_rig(config, sim=True|SimOptions)`` used to open)."""
    cfg = _config(config, "sim")
    return simbench.open_sim_rig(cfg, seed=seed, fixture=fixture, faults=faults, options=options,
                                 calibrator=sim_calibration)


def open_bench(config: BenchConfig | str | Path | None = None, *, mode: str = "hardware",
               seed: int | None = None, fixture: str | None = None, options: SimOptions | None = None,
               log: str | Path | None = None, rate: float | None = None) -> Rig:
    """A Rig on the backend of `mode` (see the module docstring)."""
    if mode not in MODES:
        raise ConfigError(f"open_bench: mode must be one of {', '.join(MODES)}, got {mode!r}")
    if mode == "sim":
        return open_sim_bench(config, seed=seed, fixture=fixture, options=options)
    if fixture is not None or options is not None:
        raise ConfigError("a fixture and simulation options only apply to the simulated bench (mode 'sim')")
    cfg = _config(config, mode)
    if mode == "replay":
        from bench.backends.replay import ReplayBackend, replay_config

        if log is None:
            raise ConfigError("open_bench(mode='replay'): give the log to replay (log=PATH)")
        cfg = replay_config(cfg)
        return Rig(cfg, backend=ReplayBackend(log, cfg, rate=rate))
    return open_rig(cfg)


def add_rig_arguments(p: argparse.ArgumentParser) -> None:
    """--config FILE | --sim (with --sim-config, --seed, --fixture)."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--config", metavar="FILE", help="bench config TOML (see drivers/bench.example.toml)")
    g.add_argument("--sim", action="store_true",
                   help=f"use the simulated bench (drivers/{SIM_CONFIG_PATH.name}; --sim-config FILE for "
                        "other simulated devices)")
    p.add_argument("--sim-config", metavar="FILE",
                   help=f"with --sim: the bench config whose devices are simulated (default "
                        f"drivers/{SIM_CONFIG_PATH.name})")
    p.add_argument("--seed", type=int, default=1, help="random seed of the simulated bench (default 1)")
    p.add_argument("--fixture", help="simulated bench: mount this fixture (gccr, notched, friction, "
                                     "cylinder, spring); default: none")


def open_rig_from_args(args: argparse.Namespace) -> Rig:
    """Open the rig the arguments name: hardware (--config) or the simulated bench (--sim)."""
    if args.sim_config and not args.sim:
        raise ConfigError("--sim-config only applies to the simulated bench (add --sim)")
    if args.sim:
        cfg = load_config(args.sim_config or SIM_CONFIG_PATH)
        if args.fixture is None:  # device commands need no plant: mount nothing
            cfg = dataclasses.replace(cfg, sim={k: v for k, v in cfg.sim.items() if k != "fixture"})
        rig = open_bench(cfg, mode="sim", options=SimOptions(seed=args.seed, fixture=args.fixture))
        for note in rig.sim.notes:
            print(f"note: {note}", file=sys.stderr)
        return rig
    if not args.config:
        raise ConfigError("no bench given: use --config FILE for hardware or --sim for the simulated bench")
    if args.fixture is not None:
        raise ConfigError("--fixture only applies to the simulated bench (--sim)")
    return open_bench(load_config(args.config), mode="hardware")
