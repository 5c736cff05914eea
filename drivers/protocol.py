"""The bench's wire protocol: ONE codec of `drivers/bench.dbc` for the drivers and the emulators.

Nothing is encoded or decoded by hand: `Codec` wraps the cantools database (loaded strict).
Template messages sit at a base id and the frame id is ``base + node`` (CANopen style, see
the DBC comment), so the node is ``frame_id & 0x7F`` and the template ``frame_id & 0x780``;
ESTOP is id 1.

Two callers, one codec:

* the drivers (host side) send with `Codec.encode` (cantools, strict: a value outside the
  DBC range is an error) and check every received frame with `Codec.decode` /
  `check_and_decode` (length, NaN, DBC min/max → `ProtocolError`);
* the emulators (device side, `drivers/sim/firmware`) send with `Codec.frame`, which clips
  to the DBC range like firmware saturating a value, through a precompiled encoder per
  message (`MessageCodec.fast_encode`: cantools' own signal conversions and bitstruct
  formats from `cantools.database.utils.create_encode_decode_formats`, byte-identical to
  `Message.encode`, tested), and read host frames with `Codec.decode_or_none` (a malformed
  frame is dropped, as real firmware does).

Protocol constants are the DBC's value tables (`VAL_`): `Codec.codes(message, signal)` maps
names to codes (`codes("ACT_CMD", "act_command")["ENABLE"] == 1`), `Codec.choices` codes to
names, and `Codec.constants` bundles the four tables the bench uses.
"""

from __future__ import annotations

import copy
import math
import re
from collections import OrderedDict
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can
import cantools
from cantools.database.conversion import BaseConversion
from cantools.database.utils import create_encode_decode_formats

from common.errors import ConfigError, ProtocolError
from drivers import device_protocols
from drivers.config import DBC_PATH, ActuatorConfig, ForceSensorConfig, parse_actuator, parse_force

__all__ = ["ESTOP_ID", "NODE_MASK", "TEMPLATE_MASK", "Codec", "MessageCodec", "ProtocolConstants",
           "check_and_decode", "load_dbc", "node_database", "node_dbc_attachment", "node_dbc_text"]

TEMPLATE_MASK = 0x780
NODE_MASK = 0x7F
ESTOP_ID = 0x001

_DB_CACHE: dict[str, Any] = {}


def load_dbc(path: str | Path = DBC_PATH):
    """Load the DBC with cantools (strict: overlapping signals or bad ranges are errors). Cached."""
    key = str(Path(path).resolve())
    db = _DB_CACHE.get(key)
    if db is None:
        try:
            db = cantools.database.load_file(key, strict=True)
        except FileNotFoundError:
            raise ConfigError(f"DBC file {key!r} not found") from None
        except Exception as exc:  # cantools raises several parse error types
            raise ConfigError(f"DBC file {key!r} cannot be loaded: {exc}") from None
        _DB_CACHE[key] = db
    return db


@dataclass(frozen=True)
class ProtocolConstants:
    """The value tables of the DBC the bench relies on (name → code), and the template ids."""

    base_ids: dict[str, int]  # message name → base frame id
    act_command: dict[str, int]  # ACT_CMD act_command
    act_fault: dict[str, int]  # ACT_STATUS act_fault
    force_command: dict[str, int]  # FORCE_CMD force_command
    hb_state: dict[str, int]  # HEARTBEAT hb_state (CANopen NMT)


class MessageCodec:
    """One DBC message for the emulators: its signals' ranges and a fast, clipping encoder."""

    def __init__(self, message: cantools.database.can.Message):
        self.message = message
        self.name = message.name
        self.frame_id = message.frame_id
        self.length = message.length
        self.signal_names = [s.name for s in message.signals]
        self.phys_range: dict[str, tuple[float, float]] = {}
        self.raw_range: dict[str, tuple[float, float]] = {}
        for s in message.signals:
            if s.is_signed:
                lo_raw, hi_raw = -(1 << (s.length - 1)), (1 << (s.length - 1)) - 1
            else:
                lo_raw, hi_raw = 0, (1 << s.length) - 1
            lo = lo_raw * s.scale + s.offset
            hi = hi_raw * s.scale + s.offset
            self.raw_range[s.name] = (lo, hi)
            mn = s.minimum if s.minimum is not None else lo
            mx = s.maximum if s.maximum is not None else hi
            self.phys_range[s.name] = (max(mn, lo), min(mx, hi))
        self._cache: dict[tuple, bytes] = {}
        self.fast_encode = _compile_encoder(message)

    def encode(self, values: dict[str, float], *, in_range: bool = True, cache: bool = False,
               clip: bool = True) -> bytes:
        """Encode with cantools; values are clipped to the DBC range (or, with
        `in_range=False`, only to what the signal's bits can hold: used to make
        deliberately out-of-range frames). `clip=False`: the caller guarantees the
        values are in range (the hot path of the emulators)."""
        key = None
        if cache:
            key = tuple([values[n] for n in self.signal_names])
            hit = self._cache.get(key)
            if hit is not None:
                return hit
        if clip:
            rng = self.phys_range if in_range else self.raw_range
            clipped = {}
            for n in self.signal_names:
                v = values[n]
                lo, hi = rng[n]
                if v != v:  # NaN: nothing on the wire can carry it
                    v = 0.0
                clipped[n] = lo if v < lo else hi if v > hi else v
            values = clipped
        data = self.fast_encode(values)
        if key is not None:
            if len(self._cache) > 8192:
                self._cache.clear()
            self._cache[key] = data
        return data


def _compile_encoder(message) -> Callable[[dict], bytes]:
    """A precompiled encoder of one (non-multiplexed) message, equal to `Message.encode`.

    It runs cantools' own pieces without the per-call checks of `Message.encode`: each
    signal's `conversion.numeric_scaled_to_raw`, then bitstruct formats built by cantools'
    public `create_encode_decode_formats` (what `encode_data` packs with). Messages whose
    signals are all raw integers (scale 1, offset 0) skip the conversion (the identity).
    Anything unexpected falls back to `Message.encode(strict=False)`.
    """
    def slow(values: dict) -> bytes:
        return message.encode(values, strict=False)

    if message.is_multiplexed() or message.is_container or not message.signals:
        return slow
    formats, length = create_encode_decode_formats(message.signals, message.length), message.length
    big, little = formats.big_endian.pack, formats.little_endian.pack
    from_bytes = int.from_bytes
    raw_only = all(s.scale == 1 and s.offset == 0 and not s.is_float for s in message.signals)
    convs = [(s.name, s.conversion.numeric_scaled_to_raw) for s in message.signals]

    if raw_only:
        def encode(values: dict) -> bytes:
            try:
                return (from_bytes(big(values), "big") | from_bytes(little(values), "little")).to_bytes(
                    length, "big")
            except (TypeError, ValueError, KeyError):  # e.g. a float where bitstruct wants an int
                return slow(values)
    else:
        def encode(values: dict) -> bytes:
            raw = {n: c(values[n]) for n, c in convs}
            return (from_bytes(big(raw), "big") | from_bytes(little(raw), "little")).to_bytes(length, "big")

    return encode


class Codec:
    """The bench protocol through cantools, for drivers and emulators alike."""

    def __init__(self, dbc_path: str | Path = DBC_PATH):
        self.db = load_dbc(dbc_path)
        self.by_name = {m.name: m for m in self.db.messages}
        self._by_message = {m.name: MessageCodec(m) for m in self.db.messages}
        self._by_base = {m.frame_id: self._by_message[m.name] for m in self.db.messages}
        #: per message name: tuple of (signal, lo, hi) from the DBC min/max (± half a scale step).
        #: Integer signals whose bits cannot leave the DBC range need no check (e.g. a 1-bit
        #: flag [0|1], the full-range 24-bit force counts); float signals are always checked (NaN).
        self.checks: dict[str, tuple[tuple[str, float, float], ...]] = {}
        for m in self.db.messages:
            checks = []
            for s in m.signals:
                lo = float(s.minimum) if s.minimum is not None else -math.inf
                hi = float(s.maximum) if s.maximum is not None else math.inf
                tol = abs(s.scale) * 0.5
                if not s.is_float:
                    raw_lo, raw_hi = (-(1 << (s.length - 1)), (1 << (s.length - 1)) - 1) if s.is_signed \
                        else (0, (1 << s.length) - 1)
                    ends = (raw_lo * s.scale + s.offset, raw_hi * s.scale + s.offset)
                    if lo - tol <= min(ends) and max(ends) <= hi + tol:
                        continue  # every raw value is in range
                checks.append((s.name, lo - tol, hi + tol))
            self.checks[m.name] = tuple(checks)
        self._constants: ProtocolConstants | None = None

    # -- the DBC
    def message(self, name: str):
        try:
            return self.by_name[name]
        except KeyError:
            raise ConfigError(f"the DBC has no message {name!r} (have {', '.join(self.by_name)})") from None

    def __getitem__(self, name: str) -> MessageCodec:
        """The emulators' view of message `name` (ranges, fast encoder)."""
        return self._by_message[name]

    def frame_id(self, name: str, node: int | None = None) -> int:
        m = self.message(name)
        return m.frame_id if node is None else m.frame_id + node

    def choices(self, message: str, signal: str) -> dict[int, str]:
        """The value table of a signal: code → name."""
        sig = self.message(message).get_signal_by_name(signal)
        return {int(k): str(v) for k, v in (sig.choices or {}).items()}

    def codes(self, message: str, signal: str) -> dict[str, int]:
        """The value table of a signal: name → code. ConfigError when the DBC has none."""
        table = {v: k for k, v in self.choices(message, signal).items()}
        if not table:
            raise ConfigError(f"the DBC has no value table for {message}.{signal}")
        return table

    @property
    def constants(self) -> ProtocolConstants:
        if self._constants is None:
            self._constants = ProtocolConstants(
                base_ids={m.name: m.frame_id for m in self.db.messages},
                act_command=self.codes("ACT_CMD", "act_command"),
                act_fault=self.codes("ACT_STATUS", "act_fault"),
                force_command=self.codes("FORCE_CMD", "force_command"),
                hb_state=self.codes("HEARTBEAT", "hb_state"),
            )
        return self._constants

    # -- host side (drivers): strict
    def encode(self, name: str, node: int | None, signals: dict[str, Any]) -> can.Message:
        """A frame of message `name` for `node` (None: the message's own id, e.g. ESTOP)."""
        m = self.message(name)
        try:
            data = m.encode(signals, strict=True)
        except Exception as exc:  # cantools EncodeError / KeyError for a missing signal
            raise ProtocolError(f"cannot encode {name} for node {node}: {exc}") from None
        fid = m.frame_id if node is None else m.frame_id + node
        return can.Message(arbitration_id=fid, data=data, is_extended_id=False)

    def decode(self, msg: can.Message) -> tuple[str, int, dict[str, float]]:
        """(message name, node, signals) of a frame, with every check of the receive path.

        Raises ProtocolError for unknown ids, wrong length, undecodable or out-of-range data.
        """
        fid = msg.arbitration_id
        try:
            m = self.db.get_message_by_frame_id(ESTOP_ID if fid == ESTOP_ID else fid & TEMPLATE_MASK)
        except KeyError:
            raise ProtocolError(f"unknown frame id 0x{fid:03X}") from None
        values = check_and_decode(m, self.checks[m.name], msg.data, fid)
        node = 0 if fid == ESTOP_ID else fid & NODE_MASK
        return m.name, node, values

    # -- device side (emulators): clipping, forgiving
    def frame(self, name: str, node: int, values: dict, t_s: float, *, cache: bool = False,
              in_range: bool = True, clip: bool = True) -> can.Message:
        """A device's frame of `name` from `node` at `t_s`, values clipped to the DBC range."""
        mc = self._by_message[name]
        data = mc.encode(values, cache=cache, in_range=in_range, clip=clip)
        return can.Message(arbitration_id=mc.frame_id + node, data=data, is_extended_id=False,
                           timestamp=t_s, dlc=len(data))

    def decode_or_none(self, msg: can.Message) -> tuple[str, int, dict] | None:
        """(message name, node id, signals), or None for ids not in the DBC and bad frames."""
        fid = msg.arbitration_id
        base = ESTOP_ID if fid == ESTOP_ID else fid & TEMPLATE_MASK
        mc = self._by_base.get(base)
        if mc is None or msg.is_extended_id or msg.is_error_frame or len(msg.data) != mc.length:
            return None
        try:
            values = mc.message.decode_simple(bytes(msg.data), decode_choices=False)  # no containers
        except Exception:  # noqa: BLE001 - a malformed frame is dropped like real firmware does
            return None
        return mc.name, (0 if base == ESTOP_ID else fid & NODE_MASK), values


def check_and_decode(message, checks, data, fid: int) -> dict[str, float]:
    """Decode `data` with cantools; ProtocolError on wrong length, decode failure, NaN or out of range."""
    if len(data) != message.length:
        raise ProtocolError(
            f"0x{fid:03X} {message.name}: length {len(data)}, expected {message.length} bytes"
        )
    try:
        values = message.decode_simple(data, decode_choices=False)
    except Exception as exc:
        raise ProtocolError(f"0x{fid:03X} {message.name}: undecodable: {exc}") from None
    for name, lo, hi in checks:
        v = values[name]
        if not lo <= v <= hi:  # also False for NaN
            raise ProtocolError(f"0x{fid:03X} {message.name}: {name} = {v!r} outside the DBC range")
    return values


# --------------------------------------------------------------------------- per-node DBC

#: the template messages each kind of device speaks (besides ESTOP, which is a broadcast)
_DEVICE_MESSAGES = {"actuator": ("ACT_CMD", "ACT_STATUS", "HEARTBEAT"),
                    "force": ("FORCE_CMD", "FORCE_DATA", "HEARTBEAT")}


def _ident(name: str) -> str:
    """A DBC-safe identifier (C identifier) from a device name."""
    out = re.sub(r"[^A-Za-z0-9_]", "_", name)
    return out if out and not out[0].isdigit() else f"_{out}"


def template_copy(template, node: int, device: str, kind: str):
    """`template` (a bench.dbc message) at its concrete id for one node, named for the device."""
    m = copy.deepcopy(template)
    m.frame_id = template.frame_id + node
    tname = template.name
    # device names are unique per kind: the shared HEARTBEAT carries the kind too
    m.name = f"{tname}_{_ident(device)}" if tname != "HEARTBEAT" or kind == "host" \
        else f"{tname}_{kind}_{_ident(device)}"
    what = "the host" if kind == "host" else f"{kind} {device!r}"
    m.comment = f"{tname} of {what} (node {node}): template 0x{template.frame_id:03X} + {node}."
    return m


def bench_dbc_messages(device, templates: dict[str, Any], record: dict | None = None) -> list:
    """The bench protocol's messages of one configured device: its templates at its node id."""
    family = device.family
    return [template_copy(templates[t], device.node, device.name, family) for t in _DEVICE_MESSAGES[family]]


#: NMT states of a CiA 301 heartbeat
NMT_CHOICES: OrderedDict[int, Any] = OrderedDict(
    [(0, "BOOT"), (4, "STOPPED"), (5, "OPERATIONAL"), (127, "PRE_OPERATIONAL")])


def cia301_heartbeat(node: int, name: str, comment: str):
    """A CiA 301 heartbeat at 0x700 + node: one byte, the NMT state (a CANopen node's, or the host's on a
    bus of CANopen nodes only)."""
    nmt = cantools.database.can.Signal("nmt_state", 0, 8,
                                       conversion=BaseConversion.factory(choices=NMT_CHOICES))
    return cantools.database.can.Message(0x700 + node, name, 1, [nmt], comment=comment)


def node_database(config, *, bus: str | None = None, records: dict[str, dict] | None = None):
    """A cantools database with one message per configured node: no template ids.

    `drivers/bench.dbc` defines templates (ACT_STATUS at 0x280, the frame id is 0x280 + node),
    which third-party DBC tools cannot resolve. This database copies every template message
    once per device at its concrete id, named ``<MESSAGE>_<device>`` (ACT_STATUS_rod_1 at 0x281;
    heartbeats ``HEARTBEAT_<kind>_<device>``, HEARTBEAT_actuator_rod_1 at 0x701), plus ESTOP
    (0x001) and the host's HEARTBEAT_host (0x700 + ``[bench] host_node``); signals,
    ranges, units and value tables are the template's. A device of another protocol contributes
    its protocol's messages (`DeviceProtocol.dbc_messages`: a CANopen node its PDOs by their mapping,
    from `records` (a log's "devices" metadata: the mapping as read back) or as its driver would map
    them, never bench.dbc's template ids); on a bus of CANopen nodes only the host's heartbeat is the
    one-byte CiA 301 one. `config`: a `BenchConfig`, or its raw tables (a dict, as recorded in a
    log's metadata). `bus`: only the devices of that bus (two buses may reuse node ids: a DBC
    describes one bus). Raises ConfigError for devices sharing a frame id.
    """
    from drivers.config import BenchConfig, parse_config

    cfg = config if isinstance(config, BenchConfig) else parse_config(dict(config), source="<bench config>")
    if bus is not None and bus not in cfg.buses:
        raise ConfigError(f"no bus {bus!r} in the config (buses: {', '.join(cfg.buses) or 'none'})")
    db = load_dbc(cfg.dbc_path)
    templates = {m.name: m for m in db.messages}
    records = records or {}
    messages: list[cantools.database.can.Message] = [copy.deepcopy(templates["ESTOP"])]
    for _, dev in device_protocols.devices(cfg):
        if bus is None or dev.bus == bus:
            describe = device_protocols.get(dev.protocol).dbc_messages or bench_dbc_messages
            messages += describe(dev, templates, records.get(device_protocols.table_of(dev)))
    formats = device_protocols.host_heartbeat_formats(cfg)
    if {f for b, f in formats.items() if bus is None or b == bus} == {"cia301"}:
        messages.append(cia301_heartbeat(cfg.host_node, "HEARTBEAT_host",
                                         f"the host's CiA 301 heartbeat (node {cfg.host_node})"))
    else:
        messages.append(template_copy(templates["HEARTBEAT"], cfg.host_node, "host", "host"))
    owner: dict[int, str] = {}  # frame id: message name
    for m in messages:
        if m.frame_id in owner or m.name in owner.values():
            other = owner.get(m.frame_id, m.name)
            raise ConfigError(f"frame id 0x{m.frame_id:03X} of {m.name} is also {other}: devices "
                              "share a node id (on different buses? write one DBC per bus with --bus)")
        owner[m.frame_id] = m.name
    out = cantools.database.can.Database(messages=messages, nodes=db.nodes, version=db.version,
                                         dbc_specifics=db.dbc, strict=True)
    out.refresh()
    return out


def node_dbc_text(config, *, bus: str | None = None, records: dict[str, dict] | None = None) -> str:
    """`node_database` as DBC text (what `bench dbc` writes and every log attaches)."""
    text = node_database(config, bus=bus, records=records).as_dbc_string()
    cantools.database.load_string(text, database_format="dbc", strict=True)  # it must read back
    return text


def node_dbc_attachment(metadata: Mapping[str, Any]) -> dict[str, bytes]:
    """{"bench-nodes.dbc": …} for a log whose metadata holds the run's "bench_config" tables.

    Empty when there is no bench config, or when it has buses reusing node ids (one DBC cannot
    describe them; `bench dbc --bus` writes one per bus): an optional attachment never stops a
    recording.
    """
    raw = metadata.get("bench_config") if isinstance(metadata, dict) else None
    if not isinstance(raw, dict) or not raw:
        return {}
    try:
        return {"bench-nodes.dbc": node_dbc_text(raw, records=metadata.get("devices")).encode()}
    except (ConfigError, ValueError):
        return {}


#: the bench's own protocol (drivers/bench.dbc) in the device-protocol registry
BENCH_PROTOCOL = device_protocols.DeviceProtocol(
    name="bench",
    summary="the bench's own CAN protocol (drivers/bench.dbc)",
    kinds={
        "actuator": device_protocols.DeviceKind(config=ActuatorConfig, parse=parse_actuator,
                                                driver="drivers.actuator:Actuator"),
        "force": device_protocols.DeviceKind(config=ForceSensorConfig, parse=parse_force,
                                             driver="drivers.force:ForceSensor"),
    },
    dbc_messages=bench_dbc_messages,
)
