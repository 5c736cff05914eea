"""The simulated backend mode: ``--sim`` (the devices of ``--config FILE``, or of the shipped
drivers/bench.sim.toml, emulated on a virtual clock with the physics of `drivers.sim`)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable, Mapping
from typing import Any

from bench.backends.modes import BackendMode, Flag, load_config_arg
from bench.backends.simcal import sim_calibration
from common.events import EventHub
from drivers.config import SIM_CONFIG_PATH, BenchConfig
from drivers.rig import Rig
from drivers.sim import bench as simbench
from drivers.sim.options import SimOptions, SimSpec, parse_sim

#: the seed of a simulated run when neither --seed nor the config's [sim] seed gives one
DEFAULT_SEED = 1


def sim_spec(config: BenchConfig, *, seed: int | None = None) -> SimSpec:
    """The simulated bench `config` describes, checked completely without building it (every
    ``[sim]`` key, device table, plant truth and fault, `drivers.sim.options.parse_sim`): what a dry
    run checks. The seed: `seed`, else ``[sim] seed``, else `DEFAULT_SEED`."""
    return parse_sim(config, seed=seed, default_seed=DEFAULT_SEED)


class SimMode(BackendMode):
    """`drivers.sim.backend.SimBackend`, its camera calibrated as an operator would
    (`bench.backends.simcal`)."""

    name = "sim"
    summary = "the simulated bench"
    selector = Flag("--sim", dict(action="store_true",
                                  help=f"the simulated bench: the devices of --config FILE (default "
                                       f"drivers/{SIM_CONFIG_PATH.name}) emulated in virtual time"))
    options = (
        Flag("--seed", dict(type=int, default=None, metavar="N",
                            help=f"--sim: random seed of the simulated bench (default: the config's "
                                 f"[sim] seed, else {DEFAULT_SEED}; a sweep's first seed)")),
        Flag("--fixture", dict(default=None, metavar="NAME",
                               help="--sim: mount this fixture (gccr, notched, friction, cylinder, spring); "
                                    "default: none")),
        Flag("--sim-preset", dict(default=None, metavar="NAME",
                                  help="--sim: a named plant truth (nominal = the papers' prototypes, the "
                                       "default; miscalibrated = GCCR true EI 0.30 vs nominal 0.4565)")),
    )

    @classmethod
    def config(cls, args: argparse.Namespace) -> BenchConfig:
        cfg = load_config_arg(args.config, default=SIM_CONFIG_PATH)
        preset = getattr(args, "sim_preset", None)
        if preset is not None:
            from drivers.sim.presets import apply_preset

            cfg = apply_preset(cfg, preset)
        return cfg

    @classmethod
    def open(cls, config: BenchConfig, args: argparse.Namespace | None = None, *,
             hub: EventHub | None = None, seed: int | None = None, fixture: str | None = None,
             faults: Iterable[Mapping[str, Any]] = (), options: SimOptions | None = None) -> Rig:
        """The simulated bench of `config`. From a command line (`args`, a device command): its
        --seed and --fixture, nothing mounted without --fixture, the substitutions said on stderr."""
        if args is not None:
            # the whole [sim] table is checked as a run checks it, also what this command does not use
            seed = sim_spec(config, seed=getattr(args, "seed", None)).seed  # --seed, [sim] seed, DEFAULT_SEED
            fixture = getattr(args, "fixture", None)
            options = SimOptions(seed=seed, fixture=fixture)
            seed = fixture = None
            if options.fixture is None:  # a device command needs no plant: mount nothing
                config = config.variant("no fixture mounted",
                                        lambda raw: raw.get("sim", {}).pop("fixture", None))
        rig = simbench.open_sim_rig(config, seed=seed, fixture=fixture, faults=faults, options=options,
                                    calibrator=sim_calibration, hub=hub)
        if args is not None:
            for note in rig.sim.notes:
                print(f"note: {note}", file=sys.stderr)
        return rig
