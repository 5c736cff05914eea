"""Config of CANopen devices: ``protocol = "cia402"`` actuators and ``protocol = "canopen-ai"`` force sensors.

The standard keys of ``[actuators.NAME]`` / ``[loadcells.NAME]`` / ``[tension]`` keep their meaning and
checks (`drivers.config.parse_actuator` / `parse_force`); the CANopen keys are read here (docs/canopen.md
lists them). The result is a subclass of the bench-protocol config, so every reader of `ActuatorConfig` /
`ForceSensorConfig` (engine, plans, experiments, the simulated bench) sees the same fields.
`CIA402_PROTOCOL` and `CANOPEN_AI_PROTOCOL` are the two protocols' entries of the registry
`drivers.device_protocols`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, TypeVar

from common.errors import ConfigError
from drivers import device_protocols
from drivers import limits as L
from drivers.config import ActuatorConfig, ForceSensorConfig, NodeId
from drivers.config import parse_actuator as parse_standard_actuator
from drivers.config import parse_force as parse_standard_force
from models.schema import Range, Text, field_names, from_dict, unknown_keys_message

EDS_DIR = Path(__file__).resolve().parent / "eds"
GENERIC_DRIVE_EDS = EDS_DIR / "generic-cia402.eds"
GENERIC_AMPLIFIER_EDS = EDS_DIR / "generic-cia404-ai.eds"

#: homing methods the host accepts (CiA 402 0x6098): limit switch (with/without index pulse), current position
HOMING_METHODS = {1: "low", 2: "high", 17: "low", 18: "high", 35: None, 37: None}
I32_MAX = 2**31 - 1


@dataclass(frozen=True)
class CanopenIdentity:
    """Expected 0x1018 identity (None: not checked)."""

    vendor_id: int | None = None
    product_code: int | None = None
    revision: int | None = None


@dataclass(frozen=True)
class CanopenNodeConfig:
    """The keys every CANopen device of the rig has besides its ``protocol`` and ``eds``."""

    identity: CanopenIdentity = CanopenIdentity()
    #: producer heartbeat time written to 0x1017 (ms)
    heartbeat_ms: int = 100
    sdo_timeout_s: float = 0.3
    #: the SYNC period of the device's bus (``[buses.NAME] sync_period_ms``); None: the bus has no SYNC
    sync_period_ms: float | None = None

    def sync_every(self, rate_hz: float) -> int:
        """Transmission type of a TPDO sent on SYNC at about `rate_hz`: every n-th SYNC (1..240)."""
        assert self.sync_period_ms is not None
        return max(1, min(240, int(round(1000.0 / rate_hz / self.sync_period_ms))))


@dataclass(frozen=True)
class Cia402ActuatorConfig(CanopenNodeConfig, ActuatorConfig):
    """A CiA 402 drive on a lead screw: positions in drive counts = sign · counts_per_mm · mm."""

    protocol: str = field(default="cia402", kw_only=True)
    eds: Path = GENERIC_DRIVE_EDS
    counts_per_mm: float = 1.0
    #: drive velocity units (0x606C, 0x6081, 0x60FF) per mm/s, acceleration units (0x6083..85) per mm/s²
    velocity_units_per_mm_s: float = 1.0
    accel_units_per_mm_s2: float = 1.0
    sign: int = 1
    homing_method: int = 17
    #: drive-side watchdog on the host's heartbeat (0x1016), s; 0 = not configured
    host_timeout_s: float = 0.5
    following_error_mm: float = 0.5
    rated_current_a: float | None = None
    #: run a drive whose EDS has no heartbeat consumer (0x1016: it cannot stop when the host dies)
    allow_no_host_watchdog: bool = False
    #: run a drive whose EDS has no quick stop option code (0x605A: its QUICK STOP reaction is unknown)
    allow_no_quick_stop_option: bool = False
    #: "pp": profile position (the drive plans each move); "csp": cyclic synchronous position (the host
    #: streams a target every SYNC of the bus, docs/canopen.md "Cyclic synchronous position")
    mode: str = "pp"

    @property
    def mm_per_count(self) -> float:
        """The factor of a position in drive counts (the DBC's factor too: values decode alike)."""
        return self.sign / self.counts_per_mm

    @property
    def mm_s_per_unit(self) -> float:
        return self.sign / self.velocity_units_per_mm_s

    def counts(self, position_mm: float) -> int:
        return int(round(self.sign * self.counts_per_mm * position_mm))

    def mm(self, counts: int) -> float:
        return counts * self.mm_per_count

    def velocity_units(self, v_mm_s: float) -> int:
        return int(round(self.sign * self.velocity_units_per_mm_s * v_mm_s))

    def mm_s(self, units: int) -> float:
        return units * self.mm_s_per_unit


@dataclass(frozen=True)
class CanopenForceConfig(CanopenNodeConfig, ForceSensorConfig):
    """A CANopen (CiA 301/404) amplifier: newtons = gain_n_per_count · process value + offset_n, with
    gain_n_per_count = sign · force_per_count_n."""

    protocol: str = field(default="canopen-ai", kw_only=True)
    eds: Path = GENERIC_AMPLIFIER_EDS
    pv_index: int = 0x9130
    pv_subindex: int = 1
    #: AI status (bit 0 not valid, bit 1 positive overload, bit 2 negative overload); 0 = not mapped
    status_index: int = 0x6150
    status_subindex: int = 1
    offset_index: int = 0x6124


U32 = Annotated[int, L.U32]
Units = Annotated[float, Range(0.0, 1e9, lo_open=True, why="drive units per mm")]
Sign = Literal[1, -1]


@dataclass(frozen=True)
class _NodeKeys:
    """The CANopen keys of every CANopen device table (besides the standard keys of its kind and
    ``protocol``, which `drivers.device_protocols.parse_device` reads)."""

    #: the CANopen spelling of ``node`` (give one of them)
    node_id: NodeId | None = None
    eds: Annotated[str, Text(max_len=1000, empty=False)] | None = None
    vendor_id: U32 | None = None
    product_code: U32 | None = None
    revision: U32 | None = None
    heartbeat_ms: Annotated[int, Range(1, 65535, unit="ms", why="0x1017, 16 bit")] = 100
    sdo_timeout_s: Annotated[float, L.TIMEOUT_S] = 0.3


@dataclass(frozen=True)
class _DriveKeys(_NodeKeys):
    """The CANopen keys of a ``protocol = "cia402"`` actuator table."""

    counts_per_mm: Annotated[float, L.STEPS_PER_MM] | None = None
    encoder_counts_per_rev: Annotated[float, Range(0.0, 1e9, lo_open=True)] | None = None
    velocity_units_per_mm_s: Units | None = None
    accel_units_per_mm_s2: Units | None = None
    #: the direction of the drive's counts
    sign: Sign = 1
    homing_method: int | None = None
    following_error_mm: Annotated[float, Range(0.0, 2 * L.PROTOCOL_POSITION_MM, lo_open=True,
                                               unit="mm")] = 0.5
    rated_current_a: Annotated[float, Range(0.0, 1000.0, lo_open=True, unit="A")] | None = None
    #: run a drive whose EDS lacks 0x1016 / 0x605A (docs/canopen.md "Vendor EDS files")
    allow_no_host_watchdog: bool = False
    allow_no_quick_stop_option: bool = False
    #: "pp" profile position, "csp" cyclic synchronous position (needs the bus's sync_period_ms)
    mode: Literal["pp", "csp"] = "pp"


@dataclass(frozen=True)
class _AmplifierKeys(_NodeKeys):
    """The CANopen keys of a ``protocol = "canopen-ai"`` force sensor table."""

    force_per_count_n: Annotated[float, L.GAIN_N_PER_COUNT] | None = None
    sign: Sign = 1
    pv_index: Annotated[int, Range(0x1000, 0xFFFF)] = 0x9130
    pv_subindex: Annotated[int, Range(0, 255)] = 1
    status_index: Annotated[int, Range(0, 0xFFFF)] = 0x6150
    status_subindex: Annotated[int, Range(0, 255)] = 1
    offset_index: Annotated[int, Range(0, 0xFFFF)] = 0x6124


#: the CANopen keys of an actuator / a force sensor table
ACTUATOR_KEYS = set(field_names(_DriveKeys))
FORCE_KEYS = set(field_names(_AmplifierKeys))


K = TypeVar("K", bound=_NodeKeys)


def _split(cls: type[K], standard: type, data: Any, where: str, source: str,
           given: tuple[str, ...]) -> tuple[dict[str, Any], K]:
    """(standard keys, CANopen keys converted by `cls`); an unknown key names both key sets."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: [{where}] must be a table, got {type(data).__name__}")
    own_keys = set(field_names(cls))
    std_keys = set(field_names(standard)) - set(given)
    unknown = [k for k in data if k not in own_keys | std_keys]
    if unknown:
        raise ConfigError(f"{source}: [{where}] {unknown_keys_message(unknown, sorted(own_keys | std_keys))}")
    std = {k: v for k, v in data.items() if k not in own_keys}
    own = from_dict(cls, {k: v for k, v in data.items() if k in own_keys}, source, where)
    if own.node_id is not None:
        if "node" in std and std["node"] != own.node_id:
            raise ConfigError(
                f"{source}: [{where}] node and node_id differ ({std['node']} vs {own.node_id}); "
                "give one of them"
            )
        std["node"] = own.node_id
    return std, own


def _base_dir(source: str) -> Path | None:
    p = Path(source)
    return p.parent if p.suffix == ".toml" else None


def _err(source: str, where: str, key: str, msg: str) -> ConfigError:
    return ConfigError(f"{source}: [{where}] {key}: {msg}")


def _eds(own: _NodeKeys, default: Path, source: str, where: str) -> Path:
    if own.eds is None:
        return default
    p = Path(own.eds)
    if not p.is_absolute():
        base_dir = _base_dir(source)
        cands = [base_dir / p] if base_dir is not None else []
        cands += [EDS_DIR / p, Path.cwd() / p]
        p = next((c for c in cands if c.is_file()), cands[0])
    if not p.is_file():
        raise _err(source, where, "eds",
                   f"EDS file {str(p)!r} not found (relative to the config file; the shipped "
                   f"generic ones are {GENERIC_DRIVE_EDS.name} and {GENERIC_AMPLIFIER_EDS.name})")
    return p


def _heartbeat_ms(own: _NodeKeys, heartbeat_timeout_s: float, source: str, where: str) -> int:
    """``heartbeat_ms`` (1..65535), at most half the host's ``heartbeat_timeout_s``."""
    if own.heartbeat_ms / 1000.0 * 2 > heartbeat_timeout_s:
        raise _err(source, where, "heartbeat_ms",
                   f"{own.heartbeat_ms} ms is more than half of heartbeat_timeout_s = "
                   f"{heartbeat_timeout_s:g} s: one late heartbeat would trip")
    return own.heartbeat_ms


def _sync_period_ms(base, buses, source: str, where: str, rate_key: str, rate_hz: float,
                    csp: bool) -> float | None:
    """The SYNC period of the device's bus; a CSP drive needs one, and a status rate it can divide."""
    period = buses[base.bus].sync_period_ms
    if period is None:
        if csp:
            raise _err(source, where, "mode",
                       f"\"csp\" (cyclic synchronous position) needs the SYNC of its bus: set "
                       f"[buses.{base.bus}] sync_period_ms (1 … 100 ms; 1 = 1 kHz), or use mode = \"pp\" "
                       "(profile position)")
        return None
    if csp and rate_hz > 1000.0 / period * 1.0001:
        raise _err(source, where, rate_key,
                   f"{rate_hz:g} Hz exceeds the SYNC rate of bus {base.bus!r} ({1000.0 / period:g} Hz, "
                   "sync_period_ms): a CSP drive sends its TPDOs on SYNC")
    if csp and 1000.0 / rate_hz / period > 240.5:
        raise _err(source, where, rate_key,
                   f"{rate_hz:g} Hz is slower than every 240th SYNC of bus {base.bus!r} (transmission types "
                   "1 … 240): raise it or lengthen sync_period_ms")
    return period


def _identity(own: _NodeKeys) -> CanopenIdentity:
    return CanopenIdentity(own.vendor_id, own.product_code, own.revision)


def _standard_fields(base) -> dict[str, Any]:
    """The standard keys' values of a parsed bench-protocol config (all but its protocol)."""
    return {f.name: getattr(base, f.name) for f in dataclasses.fields(base) if f.name != "protocol"}


def parse_actuator(name: str, kind: str, where: str, data: Any, source: str, buses, safety) -> ActuatorConfig:
    """``[actuators.NAME]`` with ``protocol = "cia402"`` (standard keys: `drivers.config.parse_actuator`)."""
    std, own = _split(_DriveKeys, ActuatorConfig, data, where, source, ("name", "protocol"))
    base = parse_standard_actuator(name, kind, where, std, source, buses, safety)
    cpm = own.counts_per_mm
    if cpm is None:
        if own.encoder_counts_per_rev is not None:
            if base.lead_mm is None:
                raise _err(source, where, "encoder_counts_per_rev",
                           "needs lead_mm (the screw lead) to give counts per mm")
            cpm = own.encoder_counts_per_rev / base.lead_mm
        elif base.steps_per_mm is not None:
            cpm = base.steps_per_mm
        else:
            raise _err(source, where, "counts_per_mm",
                       "missing: give counts_per_mm, or encoder_counts_per_rev with lead_mm")
    lo, hi = base.travel_mm
    if max(abs(lo), abs(hi)) * cpm > I32_MAX:
        raise _err(source, where, "counts_per_mm",
                   f"{cpm:g} counts/mm puts the travel [{lo:g}, {hi:g}] mm outside the "
                   "drive's 32-bit position range")
    method = own.homing_method if own.homing_method is not None else (17 if base.home == "low" else 18)
    if method not in HOMING_METHODS:
        raise _err(source, where, "homing_method",
                   f"{method} not supported; use one of {', '.join(map(str, HOMING_METHODS))} "
                   "(CiA 402 0x6098)")
    side = HOMING_METHODS[method]
    if side is not None and side != base.home:
        raise _err(source, where, "homing_method",
                   f"method {method} homes on the {side} limit switch but home = {base.home!r}; "
                   "make them agree")
    hb_ms = _heartbeat_ms(own, base.heartbeat_timeout_s, source, where)
    rate = base.status_rate_hz
    sync_ms = _sync_period_ms(base, buses, source, where, "status_rate_hz", rate, own.mode == "csp")
    if rate > 1000:
        raise _err(source, where, "status_rate_hz",
                   f"{rate:g} Hz exceeds 1000 Hz (the TPDO event timer counts whole milliseconds)")
    vel = own.velocity_units_per_mm_s if own.velocity_units_per_mm_s is not None else cpm
    acc = own.accel_units_per_mm_s2 if own.accel_units_per_mm_s2 is not None else cpm
    if base.max_speed_mm_s * vel > I32_MAX or base.max_accel_mm_s2 * acc > I32_MAX:
        raise _err(source, where, "velocity_units_per_mm_s",
                   "the max speed / acceleration do not fit the drive's 32-bit units")
    return Cia402ActuatorConfig(
        **_standard_fields(base),
        protocol="cia402",
        eds=_eds(own, GENERIC_DRIVE_EDS, source, where),
        counts_per_mm=cpm,
        velocity_units_per_mm_s=vel,
        accel_units_per_mm_s2=acc,
        sign=own.sign,
        homing_method=method,
        identity=_identity(own),
        heartbeat_ms=hb_ms,
        following_error_mm=own.following_error_mm,
        rated_current_a=own.rated_current_a,
        allow_no_host_watchdog=own.allow_no_host_watchdog,
        allow_no_quick_stop_option=own.allow_no_quick_stop_option,
        mode=own.mode,
        sdo_timeout_s=own.sdo_timeout_s,
        sync_period_ms=sync_ms,
    )


def parse_force(name: str, kind: str, where: str, data: Any, source: str, buses, safety) -> ForceSensorConfig:
    """A force sensor table with ``protocol = "canopen-ai"``."""
    std, own = _split(_AmplifierKeys, ForceSensorConfig, data, where, source, ("name", "kind", "protocol"))
    if own.force_per_count_n is not None:
        if "gain_n_per_count" in std:
            raise _err(source, where, "force_per_count_n",
                       "give either force_per_count_n (with sign) or gain_n_per_count")
        std["gain_n_per_count"] = own.sign * own.force_per_count_n
    elif "sign" in data:
        raise _err(source, where, "sign", "needs force_per_count_n")
    base = parse_standard_force(name, kind, where, std, source, buses, safety)
    if base.rate_hz > 1000:
        raise _err(source, where, "rate_hz",
                   f"{base.rate_hz:g} Hz exceeds 1000 Hz (the TPDO event timer counts whole milliseconds)")
    hb_ms = _heartbeat_ms(own, base.heartbeat_timeout_s, source, where)
    return CanopenForceConfig(
        **_standard_fields(base),
        protocol="canopen-ai",
        eds=_eds(own, GENERIC_AMPLIFIER_EDS, source, where),
        pv_index=own.pv_index,
        pv_subindex=own.pv_subindex,
        status_index=own.status_index,
        status_subindex=own.status_subindex,
        offset_index=own.offset_index,
        identity=_identity(own),
        heartbeat_ms=hb_ms,
        sdo_timeout_s=own.sdo_timeout_s,
        sync_period_ms=_sync_period_ms(base, buses, source, where, "rate_hz", base.rate_hz, False),
    )


def _eds_attachment(device) -> dict[str, Path | bytes]:
    """``canopen/<bus>-node<id>-<name>.eds``: the EDS of a CANopen node, attached to every log."""
    return {f"canopen/{device.bus}-node{device.node}-{device.name}.eds": Path(device.eds)}


def _describe(row: dict[str, Any]) -> str:
    """The `bench devices` line of a CANopen node (a row of `Rig.devices()` with `device_info()`)."""
    text = f"  {row['name']}: {row['protocol']} NMT {row['nmt_state']}"
    if "ds402_state" in row:
        text += f", 402 {row['ds402_state']} (statusword {row['statusword']})"
    text += f", identity {row['identity']}, EDS {row['eds']}"
    return text + (f", last {row['emcy']}" if row.get("emcy") else "")


def _dbc_messages(device, templates, record=None) -> list:
    """Its PDOs by their mapping, heartbeat and EMCY (`drivers.canopen.dbc`; imports canopen)."""
    from drivers.canopen.dbc import dbc_messages

    return dbc_messages(device, templates, record)


def _canopen_protocol(name: str, summary: str, kind: str, config: type, parse, driver: str):
    """A CANopen protocol's registry entry: its EDS attached to logs, its `bench devices` line, its PDOs in
    the DBC, the CiA 301 host heartbeat."""
    return device_protocols.DeviceProtocol(
        name=name, summary=summary,
        kinds={kind: device_protocols.DeviceKind(config=config, parse=parse, driver=driver)},
        attachments=_eds_attachment, describe=_describe, dbc_messages=_dbc_messages, host_heartbeat="cia301",
    )


CIA402_PROTOCOL = _canopen_protocol("cia402", "CANopen CiA 402 drive (canopen package; docs/canopen.md)",
                                    "actuator", Cia402ActuatorConfig, parse_actuator,
                                    "drivers.canopen.actuator:Cia402Actuator")
CANOPEN_AI_PROTOCOL = _canopen_protocol(
    "canopen-ai", "CANopen CiA 301/404 amplifier: a process value in a TPDO (docs/canopen.md)",
    "force", CanopenForceConfig, parse_force, "drivers.canopen.force:CanopenForceSensor")
