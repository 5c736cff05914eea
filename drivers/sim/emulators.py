"""The emulators of the simulated bench, registered by device-protocol name (`drivers.device_protocols`).

drivers/ never imports drivers/sim, so the emulator side of every protocol registers itself here, under
the protocol's name and kind: ``EMULATORS[(protocol, kind)] = "module:factory"``, imported on first use.
A factory builds the firmware of one configured device::

    factory(name, config, params, codec, send, rng, sim) -> Firmware

with the device config, its `ActuatorParams` / `ForceParams` (the mechanics and noise of
``[sim.actuators.NAME]`` ...), the emulators' codec, the transmit function, the device's seeded random
generator and the whole ``[sim]`` table (with the run's fault list): everything is plain data, so
a bench built in another process builds the same firmware from the same config and seed.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from common.errors import ConfigError
from drivers.device_protocols import resolve

#: (protocol, kind) -> "module:factory"
EMULATORS: dict[tuple[str, str], str] = {
    ("bench", "actuator"): "drivers.sim.emulators:bench_actuator",
    ("bench", "force"): "drivers.sim.emulators:bench_force_sensor",
    ("cia402", "actuator"): "drivers.sim.canopen:drive_emulator",
    ("canopen-ai", "force"): "drivers.sim.canopen:amplifier_emulator",
}



def bench_actuator(name: str, config: Any, params, codec, send, rng, sim: dict | None = None):
    """The bench-protocol lead-screw drive (`ActuatorFirmware`)."""
    from drivers.sim.firmware import ActuatorFirmware

    return ActuatorFirmware(name, params, codec, send, rng)


def bench_force_sensor(name: str, config: Any, params, codec, send, rng, sim: dict | None = None):
    """The bench-protocol bridge amplifier (`ForceSensorFirmware`)."""
    from drivers.sim.firmware import ForceSensorFirmware

    return ForceSensorFirmware(name, params, codec, send, rng)


def emulator(config: Any) -> Callable[..., Any]:
    """The firmware factory of a configured device (by its protocol and kind)."""
    key = (config.protocol, config.family)
    ref = EMULATORS.get(key)
    if ref is None:
        raise ConfigError(f"the simulated bench has no emulator for {config.family} protocol "
                          f"{config.protocol!r} (device {config.name!r})")
    return resolve(ref)
