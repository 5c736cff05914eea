"""Fault injection for the simulated bench, from the config (`[[sim.faults]]`) or tests.

`FaultInjector.inject(kind, **kw)` arms one fault; frame faults act on the
devices' transmit path (`on_tx`), device faults change the firmware's state, bus
faults act on the host's bus through `FaultyBus`. Every fault may end after
`duration_s` (virtual time) or after `count` frames; `at_s` delays its start.

Every kind is a registered `FaultKind` subclass (`@register_fault`) naming its
target, its options (an `Options` dataclass read by the one converter, `models.schema`)
and what it does; `FAULTS` maps kind → class. `parse_fault` checks a fault completely —
options, ranges and what it names (`FaultTargets`: devices, buses, DBC messages) — for
the config's ``[[sim.faults]]`` before the bench is built (a dry run too) and for `inject`.
The table of docs/faults.md is generated from this registry:
``python -m drivers.sim.faults --markdown``. Common options of every kind:
``at_s`` (start, virtual s after the bench started), ``duration_s``, ``count``.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import partial
from typing import Annotated, Any, ClassVar, Literal, cast

import can
import numpy as np

from common.errors import ConfigError
from drivers import limits as L
from drivers.sim.canopen.faults import BUILD_TIME, RUNTIME, arm_canopen
from models.schema import NAME, Range, Text, did_you_mean, field_names, from_dict


@dataclass
class Fault:
    """One armed fault; `active` until its count or duration runs out or `clear()`."""

    kind: str
    device: str | None
    params: dict[str, Any]
    count: int | None = None
    until_s: float | None = None
    active: bool = True
    hits: int = 0
    _on_clear: list[Callable[[], None]] = field(default_factory=list, repr=False)

    def clear(self) -> None:
        if self.active:
            self.active = False
            for fn in self._on_clear:
                fn()

    def use(self) -> None:
        """Count one application; clears the fault when its count is used up."""
        self.hits += 1
        if self.count is not None and self.hits >= self.count:
            self.clear()


class BusErrorState:
    """Shared switch of every `FaultyBus` of one bench: armed send/recv errors and host-frame drops."""

    def __init__(self, rng: np.random.Generator | None = None):
        self.faults: list[Fault] = []
        self.wrappers: list[FaultyBus] = []
        self.rng = rng if rng is not None else np.random.default_rng(0)
        #: host frames lost / duplicated / delayed by ``host_drop`` / ``host_duplicate`` / ``host_delay``
        self.dropped = 0
        self.duplicated = 0
        self.delayed = 0
        #: the bench clock (set by the injector): delayed host frames are sent from its tasks
        self.clock: Any = None

    def arm(self, fault: Fault) -> None:
        self.faults.append(fault)
        fault._on_clear.append(self.refresh)
        self.refresh()

    def refresh(self) -> None:
        """Point every wrapper's send/recv at the wrapped bus unless a fault is armed for it."""
        self.faults = [f for f in self.faults if f.active]
        for w in self.wrappers:
            w._set_fast_paths(
                send=not any((f.kind in _HOST_KINDS or f.params.get("op", "send") == "send")
                             and f.params.get("bus") in (None, w.name) for f in self.faults),
                recv=not any(f.params.get("op", "send") == "recv" and f.params.get("bus") in (None, w.name)
                             for f in self.faults))

    def check(self, bus: str, op: str) -> None:
        for f in self.faults:
            if f.active and f.kind == "bus_error" and f.params.get("op", "send") == op \
                    and f.params.get("bus") in (None, bus):
                f.use()
                raise can.CanOperationError(f"simulated bus error on {bus!r} ({op}): injected fault")

    def host_frames(self, bus: str, msg: can.Message) -> list[tuple[float, can.Message]]:
        """What reaches the devices for one host frame: (delay s, frame) pairs; [] when a
        ``host_drop`` loses it, two for ``host_duplicate``, a delay for ``host_delay``."""
        out = [(0.0, msg)]
        for f in self.faults:
            if not (f.active and f.kind in _HOST_KINDS and f.params.get("bus") in (None, bus)):
                continue
            base = f.params.get("_frame_base")   # a template (base + node) or a fixed id (ESTOP)
            if base is not None and (msg.arbitration_id & 0x780) != base and msg.arbitration_id != base:
                continue
            if f.kind == "host_drop":
                p = f.params.get("probability")
                if p is None or self.rng.random() < float(p):
                    f.use()
                    self.dropped += 1
                    return []
            elif f.kind == "host_duplicate":
                f.use()
                self.duplicated += 1
                out = out + [(d, _clone(m)) for d, m in out]
            elif f.kind == "host_delay":
                f.use()
                self.delayed += 1
                out = [(d + float(f.params["delay_s"]), m) for d, m in out]
        return out


class FaultyBus(can.BusABC):
    """A python-can bus wrapper whose send()/recv() raise `can.CanOperationError`
    while a ``bus_error`` fault is armed; otherwise it forwards to the wrapped bus."""

    def __init__(self, bus: can.BusABC, name: str, state: BusErrorState):
        self._bus = bus
        self.name = name
        self._state = state
        self.channel_info = f"fault-injecting wrapper of {getattr(bus, 'channel_info', bus)!r}"
        # None where the wrapped bus has no channel (python-can types it without None; BusABC ignores it)
        super().__init__(channel=cast(can.typechecking.Channel, getattr(bus, "channel", None)))
        state.wrappers.append(self)
        self._set_fast_paths(send=True, recv=True)

    def _set_fast_paths(self, *, send: bool, recv: bool) -> None:
        """No fault armed: the wrapped bus's own bound methods (no overhead on the hot path)."""
        for name, fast in (("send", send), ("recv", recv)):
            if fast:
                self.__dict__[name] = getattr(self._bus, name)
            else:
                self.__dict__.pop(name, None)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._state.check(self.name, "send")
        for delay, m in self._state.host_frames(self.name, msg):  # none: lost, the host cannot tell
            if delay <= 0:
                self._bus.send(m, timeout)
            else:  # a copy now: the sender may reuse its buffer (canopen's PDO maps do) before it arrives
                clock = self._state.clock
                t = clock.now() + delay
                clock.call_at(t, partial(self._send_late, _clone(m), t))

    def _send_late(self, msg: can.Message, t_s: float) -> None:
        """A delayed host frame arrives (stamped with its arrival time); lost if the bus closed."""
        late = _clone(msg)
        late.timestamp = t_s
        try:
            self._bus.send(late)
        except (can.CanError, OSError, ValueError):
            pass

    def _recv_internal(self, timeout: float | None):
        self._state.check(self.name, "recv")
        return self._bus._recv_internal(timeout)

    def recv(self, timeout: float | None = None):
        self._state.check(self.name, "recv")
        return self._bus.recv(timeout)

    def shutdown(self) -> None:
        self._bus.shutdown()
        super().shutdown()

    def __getattr__(self, item):  # channel_id, queue, ... of the wrapped bus
        return getattr(self._bus, item)



# --------------------------------------------------------------------------- the options of a fault
def _opt(doc: str, default: Any = dataclasses.MISSING) -> Any:
    """A fault option: its default and what it means (the docs/faults.md table)."""
    return field(default=default, metadata={"doc": doc})


Message = Annotated[str, Text(max_len=64, empty=False)]
Probability = Annotated[float, L.PROBABILITY]
DelayS = Annotated[float, L.POSITIVE_DURATION_S]
U16 = Annotated[int, L.U16]
U32 = Annotated[int, L.U32]


@dataclass(frozen=True, kw_only=True)
class FaultOptions:
    """The options every kind takes; a kind with options of its own has a subclass
    (`FaultKind.Options`), read by the one converter (`models.schema.from_dict`)."""

    kind: str
    device: Annotated[str, NAME] | None = None
    #: start, virtual s after the bench started (None: at once)
    at_s: Annotated[float, L.DURATION_S] | None = None
    duration_s: Annotated[float, L.POSITIVE_DURATION_S] | None = None
    count: Annotated[int, Range(1, 1_000_000_000)] | None = None

    def params(self) -> dict[str, Any]:
        """The kind's own options that are given (not None)."""
        return {k: v for k in field_names(type(self)) if k not in _COMMON
                and (v := getattr(self, k)) is not None}


_COMMON = frozenset(field_names(FaultOptions))
_MESSAGE = "a DBC message name (e.g. \"FORCE_DATA\"): hit only those frames"
_HOST_MESSAGE = 'a DBC message name (e.g. "ACT_CMD", "HEARTBEAT"): hit only the host\'s frames of it'
_PROBABILITY = "chance (0, 1] that a frame is lost (default: every frame)"
_BUS = "the bus name"


@dataclass(frozen=True, kw_only=True)
class DropOptions(FaultOptions):
    probability: Probability | None = _opt(_PROBABILITY, None)
    message: Message | None = _opt(_MESSAGE, None)


@dataclass(frozen=True, kw_only=True)
class MessageOptions(FaultOptions):
    message: Message | None = _opt(_MESSAGE, None)


@dataclass(frozen=True, kw_only=True)
class DelayOptions(FaultOptions):
    delay_s: DelayS = _opt("how late the frames arrive (s, > 0)")
    message: Message | None = _opt(_MESSAGE, None)


@dataclass(frozen=True, kw_only=True)
class MalformedOptions(FaultOptions):
    mode: Literal["dlc", "range"] = _opt(
        '"dlc" (one byte short, default) or "range" (every signal beyond its DBC range)', "dlc")
    message: Message | None = _opt(_MESSAGE, None)


@dataclass(frozen=True, kw_only=True)
class OverloadOptions(FaultOptions):
    force_n: Annotated[float, L.FORCE_N] | None = _opt(
        "the extra force (N; default twice the sensor's overload_n)", None)


@dataclass(frozen=True, kw_only=True)
class OvercurrentOptions(FaultOptions):
    load_n: Annotated[float, L.FORCE_N] | None = _opt(
        "the extra axial load (N; default twice the overcurrent threshold's load)", None)


@dataclass(frozen=True, kw_only=True)
class BusErrorOptions(FaultOptions):
    bus: Annotated[str, NAME] | None = _opt(_BUS, None)
    op: Literal["send", "recv"] = _opt('"send" (default) or "recv": which call of the host\'s bus raises',
                                       "send")


@dataclass(frozen=True, kw_only=True)
class HostOptions(FaultOptions):
    bus: Annotated[str, NAME] | None = _opt(_BUS, None)
    message: Message | None = _opt(_HOST_MESSAGE, None)


@dataclass(frozen=True, kw_only=True)
class HostDropOptions(HostOptions):
    probability: Probability | None = _opt(_PROBABILITY, None)


@dataclass(frozen=True, kw_only=True)
class HostDelayOptions(HostOptions):
    delay_s: DelayS = _opt("how late the frames arrive (virtual s, > 0)")


@dataclass(frozen=True, kw_only=True)
class EstopOptions(FaultOptions):
    source: Annotated[int, L.SOURCE_NODE] = _opt("the node id the ESTOP frame names (default 0)", 0)


@dataclass(frozen=True, kw_only=True)
class EmcyOptions(FaultOptions):
    code: U16 = _opt("the EMCY error code (e.g. 0x5000, device hardware)")
    register: Annotated[int, L.U8] | None = _opt(
        "the error register byte (0x1001; default 0x01, generic)", None)


@dataclass(frozen=True, kw_only=True)
class NmtStateOptions(FaultOptions):
    state: Literal[4, 127] = _opt(
        "the NMT state the node falls to: 4 STOPPED or 127 PRE-OPERATIONAL (default)", 127)


@dataclass(frozen=True, kw_only=True)
class SdoAbortOptions(FaultOptions):
    index: Annotated[int, L.OD_INDEX] = _opt("the object index whose SDO writes abort")
    subindex: Annotated[int, L.OD_SUBINDEX_OR_ANY] = _opt("its sub-index (-1: any)", -1)
    code: U32 = _opt("the SDO abort code (e.g. 0x06090030, value range exceeded)", 0x08000000)


@dataclass(frozen=True, kw_only=True)
class WrongIdentityOptions(FaultOptions):
    vendor_id: U32 = _opt("the vendor id 0x1018:1 reports", 0xDEAD)
    product_code: U32 | None = _opt("the product code 0x1018:2 reports", None)


# --------------------------------------------------------------------------- what a fault may name
@dataclass(frozen=True)
class FaultTargets:
    """What the faults of one bench may name: its devices (name → "actuator" | "force"), the
    CANopen ones among them, its buses, the DBC's messages (name → frame id) and whether it has
    an IMU. Built from the bench config (`from_config`), so the config's faults are checked
    before anything runs, the same way as the faults a test injects into a running bench."""

    devices: Mapping[str, str]
    canopen: frozenset[str]
    buses: tuple[str, ...]
    messages: Mapping[str, int]
    imu: bool

    @classmethod
    def from_config(cls, config: Any, codec: Any) -> FaultTargets:
        devices = {n: "actuator" for n in config.actuators}
        devices.update({n: "force" for n in config.force_sensors})
        canopen = frozenset(n for n, d in {**config.actuators, **config.force_sensors}.items()
                            if getattr(d, "protocol", "bench") != "bench")
        messages = {m.name: int(m.frame_id) for m in codec.db.messages}
        return cls(devices, canopen, tuple(config.buses), messages, config.imu is not None)


_KIND_WORDS = {"actuator": "an actuator", "force": "a force sensor"}


def _fault_error(where: str, key: str, message: str) -> ConfigError:
    return ConfigError(f"{where}: {key}: {message}" if key else f"{where}: {message}")


def parse_fault(entry: Any, targets: FaultTargets, where: str, source: str = "") -> FaultOptions:
    """One fault (a ``[[sim.faults]]`` table or `inject`'s keywords) checked completely: its kind,
    every option's type and range, and what it names (device and its kind, bus, DBC message,
    IMU). `where` names the fault in the messages (e.g. ``[[sim.faults]] entry 2``)."""
    label = f"{source}: {where}" if source else where
    if not isinstance(entry, dict):
        raise ConfigError(f"{label}: must be a table, got {entry!r}")
    kind = entry.get("kind")
    if kind is None:
        raise _fault_error(label, "kind", f"missing (required: one of {', '.join(FAULTS)})")
    if not isinstance(kind, str) or kind not in FAULTS:
        raise _fault_error(label, "kind", f"unknown kind {kind!r}{did_you_mean(kind, list(FAULTS))}; the "
                                          f"kinds: {', '.join(FAULTS)}")
    label = f"{label} ({kind})"
    spec = _convert_fault(kind, entry, label)
    FAULTS[kind]().check(spec, targets, label)
    return spec


def _convert_fault(kind: str, entry: dict, label: str) -> FaultOptions:
    try:
        return from_dict(FAULTS[kind].Options, entry)
    except ConfigError as exc:  # the converter's "key: ..." without a table: name the fault
        raise ConfigError(f"{label}: {exc}") from None


class FaultKind:
    """One kind of fault: `name`, its `target` (what `device`/`bus` names), its `Options` (the
    dataclass of its options; the common ``at_s``, ``duration_s``, ``count`` come on top) and
    `summary`. `check(options, targets, where)` refuses what cannot be armed on this bench;
    `arm(injector, fault)` applies it and registers what undoes it in ``fault._on_clear``."""

    name: ClassVar[str] = ""
    target: ClassVar[str] = "-"
    Options: ClassVar[type[FaultOptions]] = FaultOptions
    #: option → meaning (from `Options`; the docs/faults.md table)
    options: ClassVar[dict[str, str]] = {}
    summary: ClassVar[str] = ""
    #: the device kind the fault needs ("actuator", "force"; "any": a device of either kind;
    #: "canopen": a CANopen node; None: no device)
    device_kind: ClassVar[str | None] = None

    def check(self, o: FaultOptions, t: FaultTargets, where: str) -> None:
        if self.device_kind is not None:
            if o.device is None:
                raise _fault_error(where, "device", f"missing (required: one of {', '.join(t.devices)})")
            if o.device not in t.devices:
                raise _fault_error(where, "device", f"unknown device {o.device!r}"
                                   f"{did_you_mean(o.device, list(t.devices))}; the devices: "
                                   f"{', '.join(t.devices) or '(none)'}")
            have = t.devices[o.device]
            if self.device_kind == "canopen" and o.device not in t.canopen:
                raise _fault_error(where, "device", f"{o.device!r} is not a CANopen node "
                                                    '(protocol = "cia402" / "canopen-ai")')
            if self.device_kind in ("actuator", "force") and have != self.device_kind:
                raise _fault_error(where, "device", f"{o.device!r} is {_KIND_WORDS[have]}, not "
                                                    f"{_KIND_WORDS[self.device_kind]}")
        bus = getattr(o, "bus", None)
        if bus is not None and bus not in t.buses:
            raise _fault_error(where, "bus", f"unknown bus {bus!r}; the buses: {', '.join(t.buses)}")
        message = getattr(o, "message", None)
        if message is not None and message not in t.messages:
            raise _fault_error(where, "message", f"unknown DBC message {message!r}"
                                                 f"{did_you_mean(message, list(t.messages))}; the messages: "
                                                 f"{', '.join(t.messages)}")

    def arm(self, inj: FaultInjector, f: Fault) -> None:
        raise NotImplementedError


#: kind name → its `FaultKind` class, in registration order (the order of docs/faults.md)
FAULTS: dict[str, type[FaultKind]] = {}


def register_fault(cls: type[FaultKind]) -> type[FaultKind]:
    """Class decorator: make `cls` injectable as ``kind = cls.name``."""
    if not cls.name or cls.name in FAULTS:
        raise ValueError(f"fault kind {cls.name!r}: empty or registered twice")
    cls.options = {f.name: f.metadata["doc"] for f in dataclasses.fields(cls.Options)
                   if f.name not in _COMMON}
    FAULTS[cls.name] = cls
    return cls


class _FrameFault(FaultKind):
    """A fault on a device's transmit path (applied frame by frame in `FaultInjector.on_tx`)."""

    target: ClassVar[str] = "device"
    device_kind: ClassVar[str | None] = "any"

    def arm(self, inj: FaultInjector, f: Fault) -> None:
        assert f.device is not None  # checked by parse_fault
        inj.tx_faults.setdefault(f.device, []).append(f)
        inj._route(f.device)


class _DeviceState(FaultKind):
    """Sets one attribute of the device's firmware (`attr`, to `value(fw)`) while the fault is
    active; clearing it sets `attr` back to `cleared`."""

    target: ClassVar[str] = "device"
    device_kind: ClassVar[str | None] = "any"
    attr: ClassVar[str] = ""
    cleared: ClassVar[Any] = False

    def value(self, fw: Any) -> Any:
        return True

    def arm(self, inj: FaultInjector, f: Fault) -> None:
        fw = inj.firmware(f)
        setattr(fw, self.attr, self.value(fw))
        f._on_clear.append(lambda: setattr(fw, self.attr, self.cleared))


class _ExtraLoad(FaultKind):
    """Adds a force (option `option`, default `default(fw)`) to the firmware's `attr` while the
    fault is active; clearing it takes that force off again."""

    attr: ClassVar[str] = ""
    option: ClassVar[str] = ""

    def default(self, fw: Any) -> float:
        raise NotImplementedError

    def arm(self, inj: FaultInjector, f: Fault) -> None:
        fw = inj.firmware(f)
        extra = float(f.params.get(self.option, self.default(fw)))
        setattr(fw, self.attr, getattr(fw, self.attr) + extra)
        f._on_clear.append(lambda: setattr(fw, self.attr, getattr(fw, self.attr) - extra))


@register_fault
class Silent(_DeviceState):
    name = "silent"
    attr = "silent"
    summary = "the node stops sending and ignores frames (power or cable lost)"


@register_fault
class Drop(_FrameFault):
    name = "drop"
    Options = DropOptions
    summary = "the device's frames are lost"


@register_fault
class Duplicate(_FrameFault):
    name = "duplicate"
    Options = MessageOptions
    summary = "each frame is sent twice"


@register_fault
class Delay(_FrameFault):
    name = "delay"
    Options = DelayOptions
    summary = "frames arrive late (and out of order)"


@register_fault
class Malformed(_FrameFault):
    name = "malformed"
    Options = MalformedOptions
    summary = "wrong length or out-of-range values"

    def check(self, o: FaultOptions, t: FaultTargets, where: str) -> None:
        super().check(o, t, where)
        assert isinstance(o, MalformedOptions) and o.device is not None
        if o.mode == "range" and t.devices[o.device] == "force":
            raise _fault_error(where, "mode", f"'range' needs a signal with an out-of-range encoding; "
                                              f"FORCE_DATA of {o.device!r} has none (use mode 'dlc')")


@register_fault
class Stuck(_DeviceState):
    name = "stuck"
    target = "device (force sensor)"
    device_kind = "force"
    attr, cleared = "stuck_counts", None
    summary = "the ADC reading freezes at its current value"

    def value(self, fw: Any) -> Any:
        return fw.counts + fw.tare_counts


@register_fault
class Overload(_ExtraLoad):
    name = "overload"
    target = "device (force sensor)"
    device_kind = "force"
    Options = OverloadOptions
    attr, option = "extra_force_n", "force_n"
    summary = "a force spike on the sensor"

    def default(self, fw: Any) -> float:
        return 2.0 * fw.p.overload_n if np.isfinite(fw.p.overload_n) else 1e3


@register_fault
class Jam(_DeviceState):
    name = "jam"
    target = "device (actuator)"
    device_kind = "actuator"
    attr = "jammed"
    summary = "the screw jams: following error"


@register_fault
class Overcurrent(_ExtraLoad):
    name = "overcurrent"
    target = "device (actuator)"
    device_kind = "actuator"
    Options = OvercurrentOptions
    attr, option = "extra_load_n", "load_n"
    summary = "extra axial load: overcurrent"

    def default(self, fw: Any) -> float:
        return 2.0 * fw.p.overcurrent_a / fw.p.amps_per_newton


@register_fault
class DriverFault(FaultKind):
    name = "driver_fault"
    target = "device (actuator)"
    device_kind = "actuator"
    summary = "the drive reports DRIVER_FAULT"

    def arm(self, inj: FaultInjector, f: Fault) -> None:
        from drivers.sim.firmware import FAULT_DRIVER

        inj.firmware(f).trip(FAULT_DRIVER)


@register_fault
class Reboot(FaultKind):
    name = "reboot"
    target = "device"
    device_kind = "any"
    summary = "a power cycle (homing and tare lost, heartbeat BOOT again)"

    def arm(self, inj: FaultInjector, f: Fault) -> None:
        inj.firmware(f).reboot()
        f.active = False


@register_fault
class BusError(FaultKind):
    name = "bus_error"
    target = "bus (default: every bus)"
    Options = BusErrorOptions
    summary = "the host's bus raises can.CanOperationError"

    def arm(self, inj: FaultInjector, f: Fault) -> None:
        inj.bus_errors.arm(f)


class _HostFault(FaultKind):
    """A fault on the host's frames on their way to the devices (applied in `FaultyBus.send`)."""

    target: ClassVar[str] = "bus (default: every bus)"

    def arm(self, inj: FaultInjector, f: Fault) -> None:
        if "message" in f.params:
            f.params["_frame_base"] = inj.targets.messages[f.params["message"]]
        inj.bus_errors.arm(f)


@register_fault
class HostDrop(_HostFault):
    name = "host_drop"
    Options = HostDropOptions
    summary = ("the host's frames are lost on the way to the devices (the link cut, host side): "
               "its send succeeds, nothing arrives")


@register_fault
class HostDelay(_HostFault):
    name = "host_delay"
    Options = HostDelayOptions
    summary = "the host's frames reach the devices late (and possibly out of order)"


@register_fault
class HostDuplicate(_HostFault):
    name = "host_duplicate"
    Options = HostOptions
    summary = "each of the host's frames reaches the devices twice"


@register_fault
class ImuLinkLost(FaultKind):
    name = "imu_link_lost"
    summary = "the MAVLink emulator stops sending"

    def check(self, o: FaultOptions, t: FaultTargets, where: str) -> None:
        super().check(o, t, where)
        if not t.imu:
            raise _fault_error(where, "", "needs an IMU: the bench config has no [imu]")

    def arm(self, inj: FaultInjector, f: Fault) -> None:
        imu = inj._bench.imu_emulator
        if imu is None:
            raise ConfigError("sim fault 'imu_link_lost': the bench config has no [imu]")
        imu.link_up = False
        f._on_clear.append(lambda: setattr(imu, "link_up", True))


@register_fault
class Estop(FaultKind):
    name = "estop"
    Options = EstopOptions
    summary = "an ESTOP frame (estop_active = 1) on every bus"

    def arm(self, inj: FaultInjector, f: Fault) -> None:
        inj._bench.send_estop(int(f.params.get("source", 0)))
        f.active = False


class _CanopenFault(FaultKind):
    """A fault of an emulated CANopen node (drivers/sim/canopen/faults.py applies it); the build-time
    ones act during the host's start-up and are folded into the node's options when it is built."""

    target: ClassVar[str] = "device"
    device_kind: ClassVar[str | None] = "canopen"

    def arm(self, inj: FaultInjector, f: Fault) -> None:
        arm_canopen(inj, f, f.kind, {**f.params, "device": f.device})


def _register_canopen(name: str, summary: str, options: type[FaultOptions] = FaultOptions) -> type[FaultKind]:
    """Register the CANopen fault kind `name` (a `_CanopenFault` with these options)."""
    cls_name = "".join(w.capitalize() for w in name.split("_"))
    return register_fault(type(cls_name, (_CanopenFault,), {
        "name": name, "summary": summary, "Options": options, "__module__": __name__}))


HeartbeatLoss = _register_canopen(
    "heartbeat_loss", "a CANopen node stops its heartbeat (until cleared or duration_s)")
Emcy = _register_canopen("emcy", "a CANopen node sends one EMCY message", EmcyOptions)
NmtState = _register_canopen("nmt_state", "a CANopen node leaves OPERATIONAL by itself", NmtStateOptions)
SdoAbort = _register_canopen(
    "sdo_abort", "SDO writes of an object abort during the start-up configuration (build time)",
    SdoAbortOptions)
WrongIdentity = _register_canopen(
    "wrong_identity", "a CANopen node reports another identity (0x1018) than the config's (build time)",
    WrongIdentityOptions)
StuckPreop = _register_canopen(
    "stuck_preop", "a CANopen node ignores NMT START and stays PRE-OPERATIONAL (build time)")
assert set(RUNTIME) | set(BUILD_TIME) == {k for k, c in FAULTS.items() if issubclass(c, _CanopenFault)}


FAULT_KINDS = tuple(FAULTS)
_HOST_KINDS = frozenset(k for k, c in FAULTS.items() if issubclass(c, _HostFault))


def allowed_options(kind: str) -> set[str]:
    """Every option `inject(kind, ...)` accepts."""
    return set(field_names(FAULTS[kind].Options)) - {"kind"}


def markdown_table() -> str:
    """The fault table of docs/faults.md, generated from the registry."""
    rows = ["| kind | target | options | what happens |", "|---|---|---|---|"]
    for name, cls in FAULTS.items():
        opts = "<br>".join(f"`{k}`: {v}" for k, v in cls.options.items()) or "-"
        rows.append(f"| `{name}` | {cls.target} | {opts} | {cls.summary} |")
    return "\n".join(rows) + "\n"


class FaultInjector:
    """Arms faults against the emulators of one simulated bench.

    `bench` is the `SimBench` (firmware by name, the IMU emulator, the clock,
    the ESTOP sender); the injector stays free of any bench logic.
    """

    def __init__(self, bench, rng: np.random.Generator):
        self._bench = bench
        self._rng = rng
        self.tx_faults: dict[str, list[Fault]] = {}
        self.bus_errors = BusErrorState(rng)
        self.bus_errors.clock = bench.clock
        self.history: list[Fault] = []
        self._targets: FaultTargets | None = None

    @property
    def targets(self) -> FaultTargets:
        """What this bench's faults may name (from its config and its DBC)."""
        if self._targets is None:
            self._targets = FaultTargets.from_config(self._bench.config, self._bench.codec)
        return self._targets

    # -- arming
    def inject(self, kind: str, **kw) -> Fault:
        """Arm a fault of `kind` (options as keywords, checked as a ``[[sim.faults]]`` table)."""
        return self.inject_checked(parse_fault({"kind": kind, **kw}, self.targets, "sim fault"))

    def inject_checked(self, spec: FaultOptions) -> Fault:
        """Arm a fault already checked by `parse_fault` (the config's, at build time)."""
        clock = self._bench.clock
        if spec.at_s is not None and spec.at_s > clock.now() - self._bench.t0_s + 1e-12:
            # relative to the bench's start (virtual time)
            holder = Fault(spec.kind, spec.device, spec.params())
            clock.call_at(self._bench.t0_s + spec.at_s, lambda: self._arm_into(holder, spec))
            self.history.append(holder)
            return holder
        f = self._arm(spec)
        self.history.append(f)
        return f

    def _arm_into(self, holder: Fault, spec: FaultOptions) -> None:
        if not holder.active:  # cleared before its start time
            return
        f = self._arm(spec)
        # the holder mirrors the real fault (tests may hold the returned object)
        holder.count, holder.until_s = f.count, f.until_s
        holder._on_clear.append(f.clear)
        f._on_clear.append(lambda: setattr(holder, "active", False))

    def firmware(self, f: Fault):
        """The firmware a device fault acts on (its device was checked by `parse_fault`)."""
        fw = self._bench.firmware(f.device)
        if fw is None:  # pragma: no cover - the bench's devices are its config's
            raise ConfigError(f"sim fault {f.kind!r}: unknown device {f.device!r}")
        return fw

    def _arm(self, spec: FaultOptions) -> Fault:
        clock = self._bench.clock
        f = Fault(spec.kind, spec.device, spec.params(), count=spec.count)
        FAULTS[spec.kind]().arm(self, f)
        if spec.duration_s is not None and f.active:
            f.until_s = clock.now() + spec.duration_s
            clock.call_at(f.until_s, f.clear)
        return f

    def clear_all(self) -> None:
        for f in self.history:
            f.clear()
        for lst in self.tx_faults.values():
            for f in lst:
                f.clear()

    # -- transmit path
    def on_tx(self, device: str, msg: can.Message, t_s: float, codec) -> list[tuple[float, can.Message]]:
        """The frames (delivery time, frame) that reach the bus for one emitted frame."""
        faults = self.tx_faults.get(device)
        if not faults:
            self.tx_faults.pop(device, None)
            self._route(device)
            return [(t_s, msg)]
        out = [(t_s, msg)]
        base = msg.arbitration_id & 0x780
        for f in faults:
            if not f.active:
                continue
            only = f.params.get("message")
            if only is not None and codec[only].frame_id != base:
                continue
            if f.kind == "drop":
                p = f.params.get("probability")
                if p is None or self._rng.random() < float(p):
                    f.use()
                    return []
            elif f.kind == "duplicate":
                f.use()
                out = out + [(t, _clone(m)) for t, m in out]
            elif f.kind == "delay":
                f.use()
                d = float(f.params["delay_s"])
                out = [(t + d, m) for t, m in out]
            elif f.kind == "malformed":
                f.use()
                out = [(t, _malform(m, f.params.get("mode", "dlc"), codec)) for t, m in out]
        left = [f for f in faults if f.active]
        if left:
            self.tx_faults[device] = left
        else:
            del self.tx_faults[device]     # back to the bench's fast path
            self._route(device)
        return out

    def _route(self, device: str) -> None:
        route = getattr(self._bench, "route", None)
        if route is not None:
            route(device)


def _clone(msg: can.Message) -> can.Message:
    return can.Message(arbitration_id=msg.arbitration_id, data=bytes(msg.data), is_extended_id=False,
                       timestamp=msg.timestamp, dlc=msg.dlc)


def _malform(msg: can.Message, mode: str, codec) -> can.Message:
    """A wrong-length copy (one byte short), or one with every signal beyond its DBC range
    (encoded with cantools at the limit of what the signal's bits hold)."""
    if mode == "dlc":
        data = bytes(msg.data)[:-1]
        return can.Message(arbitration_id=msg.arbitration_id, data=data, is_extended_id=False,
                           timestamp=msg.timestamp, dlc=len(data))
    decoded = codec.decode(msg)
    if decoded is None:
        return msg
    name, node, values = decoded
    mc = codec[name]
    bad = dict(values)
    for sig in mc.message.signals:
        lo, hi = mc.phys_range[sig.name]
        rlo, rhi = mc.raw_range[sig.name]
        if rhi > hi:
            bad[sig.name] = rhi
        elif rlo < lo:
            bad[sig.name] = rlo
    return codec.frame(name, node, bad, msg.timestamp, in_range=False)


def main(argv: list[str] | None = None) -> int:
    """``python -m drivers.sim.faults --markdown``: print the fault table of docs/faults.md."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m drivers.sim.faults",
                                 description="The simulated bench's fault kinds (the registry).")
    ap.add_argument("--markdown", action="store_true", help="print the table of docs/faults.md")
    args = ap.parse_args(argv)
    if args.markdown:
        sys.stdout.write(markdown_table())
    else:
        for name, cls in FAULTS.items():
            print(f"{name:15s} {cls.summary}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
