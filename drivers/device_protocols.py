"""Device protocols, registered by name like python-can's interfaces (`can.interfaces.BACKENDS`).

A CAN device of the bench config names its wire protocol (``protocol = "cia402"``; default
``"bench"``, `drivers.config.DeviceConfig.protocol`). Everything the host side needs of a protocol is
one `DeviceProtocol`, defined in the protocol's own package and named here by one line of `PROTOCOLS`:

* per kind of device it drives ("actuator", "force"): the config dataclass and the parser of its
  table (`DeviceKind.parse(name, kind, where, data, source, buses, safety)`), and the driver class
  (``"module:Class"``, imported when a device is opened: the `canopen` package is imported only when a
  CANopen device is configured);
* the log attachments of a configured device (the EDS of a CANopen node), its line under the
  ``bench devices`` table, and its messages in the DBC of `bench dbc` and of every log.

The emulators of the simulated bench register themselves from drivers/sim under the same names
(`drivers.sim.emulators.EMULATORS`; drivers/ never imports drivers/sim). Adding a protocol: one
package that defines its `DeviceProtocol`, one line here (and, for the simulated bench, one
emulator module and one line in `drivers.sim.emulators`).
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from common.errors import ConfigError

#: protocol name -> "module:attribute" of its `DeviceProtocol`
PROTOCOLS: dict[str, str] = {
    "bench": "drivers.protocol:BENCH_PROTOCOL",
    "cia402": "drivers.canopen.config:CIA402_PROTOCOL",
    "canopen-ai": "drivers.canopen.config:CANOPEN_AI_PROTOCOL",
}
DEFAULT_PROTOCOL = "bench"
KINDS = ("actuator", "force")


def resolve(ref: str) -> Any:
    """The object a ``"module:attribute"`` reference names (imported on first use)."""
    module, _, attr = ref.partition(":")
    return getattr(importlib.import_module(module), attr)


def _no_attachments(config: Any) -> dict[str, Path | bytes]:
    return {}


def _no_line(row: dict[str, Any]) -> str | None:
    return None


@dataclass(frozen=True)
class DeviceKind:
    """What a protocol offers for one kind of device ("actuator" or "force")."""

    #: the config dataclass of such a device (a subclass of ActuatorConfig / ForceSensorConfig)
    config: type
    #: parse(name, kind, where, data, source, buses, safety) -> config: the device's TOML table
    #: (without its ``protocol`` key); kind is "actuator", "loadcell" or "tension"
    parse: Callable[..., Any]
    #: "module:Class" of the driver, built as Class(config, link, rig)
    driver: str


@dataclass(frozen=True)
class DeviceProtocol:
    """One wire protocol of the bench's CAN devices (module doc)."""

    name: str
    summary: str
    kinds: Mapping[str, DeviceKind]
    #: the log attachments of one configured device: {attachment name: file path or bytes}
    attachments: Callable[[Any], dict[str, Path | bytes]] = _no_attachments
    #: the extra line of a device row under the ``bench devices`` table (None: none)
    describe: Callable[[dict[str, Any]], str | None] = _no_line
    #: dbc_messages(config, templates) -> the cantools messages describing one configured device
    dbc_messages: Callable[..., list] | None = None
    #: the host heartbeat its devices' watchdogs understand: "bench" (HEARTBEAT of bench.dbc, 2 bytes)
    #: or "cia301" (the CANopen one: 1 byte, the NMT state)
    host_heartbeat: str = "bench"


def get(name: str) -> DeviceProtocol:
    """The registered protocol `name` (ConfigError listing the known ones)."""
    ref = PROTOCOLS.get(name)
    if ref is None:
        raise ConfigError(f"unknown device protocol {name!r}; known: {', '.join(map(repr, PROTOCOLS))}")
    proto = resolve(ref)
    if not isinstance(proto, DeviceProtocol) or proto.name != name:
        raise ConfigError(f"device protocol {name!r}: {ref} is not its DeviceProtocol")
    return proto


def names_for(kind: str) -> list[str]:
    """The protocols that drive devices of `kind` ("actuator" | "force")."""
    return [n for n in PROTOCOLS if kind in get(n).kinds]


def kind_of(device_kind: str) -> str:
    """"actuator" | "force" for a config's device kind ("actuator", "loadcell", "tension")."""
    return "actuator" if device_kind == "actuator" else "force"


def parse_device(name: str, kind: str, where: str, data: Any, source: str, buses, safety) -> Any:
    """A device table through the parser of its ``protocol`` (default "bench")."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: [{where}] must be a table, got {type(data).__name__}")
    pname = data.get("protocol", DEFAULT_PROTOCOL)
    family = kind_of(kind)
    allowed = names_for(family)
    if pname not in allowed:
        raise ConfigError(
            f"{source}: [{where}] protocol: must be one of {', '.join(map(repr, allowed))} "
            f"(the {family} protocols), got {pname!r}"
        )
    body = {k: v for k, v in data.items() if k != "protocol"}
    cfg = get(pname).kinds[family].parse(name, kind, where, body, source, buses, safety)
    # the config names its protocol (a protocol may reuse another's config class)
    return cfg if cfg.protocol == pname else dataclasses.replace(cfg, protocol=pname)


def driver_class(config: Any) -> type:
    """The driver class of a configured device (its protocol's, for its kind)."""
    return resolve(get(config.protocol).kinds[config.family].driver)


def devices(config: Any) -> Iterator[tuple[str, Any]]:
    """(name, device config) of every CAN device of a BenchConfig: actuators, load cells, tension."""
    yield from config.actuators.items()
    yield from config.loadcells.items()
    if config.tension is not None:
        yield config.tension.name, config.tension


def table_of(device: Any) -> str:
    """The config table of a device ("actuators.NAME", "loadcells.NAME", "tension"): unique in a bench
    (a load cell may share its name with an actuator)."""
    if device.family == "actuator":
        return f"actuators.{device.name}"
    return "tension" if device.kind == "tension" else f"loadcells.{device.name}"


def log_attachments(config: Any) -> dict[str, Path | bytes]:
    """Every configured device's log attachments (e.g. ``canopen/<bus>-node<id>-<name>.eds``)."""
    out: dict[str, Path | bytes] = {}
    for _, dev in devices(config):
        out.update(get(dev.protocol).attachments(dev))
    return out


HEARTBEAT_FORMATS = ("bench", "cia301")


def host_heartbeat_formats(config: Any) -> dict[str, str]:
    """The host heartbeat of each bus: ``[safety] host_heartbeat_format``, or for "auto" the CiA 301
    heartbeat on a bus whose devices all expect it (only CANopen nodes), the bench's otherwise."""
    fmt = config.safety.host_heartbeat_format
    out = {}
    for bus in config.buses:
        wants = {get(d.protocol).host_heartbeat for _, d in devices(config) if d.bus == bus}
        out[bus] = fmt if fmt != "auto" else ("cia301" if wants == {"cia301"} else "bench")
    return out


def describe_row(row: dict[str, Any]) -> str | None:
    """The protocol's line of a `Rig.devices()` row (None for rows without one)."""
    name = row.get("protocol")
    return get(name).describe(row) if name in PROTOCOLS else None
