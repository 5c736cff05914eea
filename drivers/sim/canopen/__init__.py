"""Emulated CANopen nodes of the simulated bench: CiA 402 drives and CiA 301/404 amplifiers.

`drive_emulator` / `amplifier_emulator` are the factories registered in `drivers.sim.emulators`: the
emulator built with the device config and its ``[sim.canopen.NAME]`` options plus the build-time
faults of ``[[sim.faults]]`` (drivers/sim/canopen/faults.py).
"""

from __future__ import annotations

from typing import Any


def _options(name: str, sim: dict | None) -> dict:
    from drivers.sim.canopen.faults import build_options

    sim = sim or {}
    opts = build_options(name, sim.get("canopen", {}).get(name, {}), sim.get("faults"))
    return {**opts, "seed": int(sim.get("seed", 0))}


def drive_emulator(name: str, config: Any, params, codec, send, rng, sim: dict | None = None):
    """A `Cia402DriveEmulator` of the configured drive."""
    from drivers.sim.canopen.drive import Cia402DriveEmulator

    return Cia402DriveEmulator(name, params, codec, send, rng, config=config, options=_options(name, sim))


def amplifier_emulator(name: str, config: Any, params, codec, send, rng, sim: dict | None = None):
    """A `CanopenAmplifierEmulator` of the configured amplifier."""
    from drivers.sim.canopen.amplifier import CanopenAmplifierEmulator

    return CanopenAmplifierEmulator(name, params, codec, send, rng, config=config,
                                    options=_options(name, sim))
