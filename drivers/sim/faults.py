"""Fault injection for the simulated bench, from the config (`[[sim.faults]]`) or tests.

`FaultInjector.inject(kind, **kw)` arms one fault; frame faults act on the
devices' transmit path (`on_tx`), device faults change the firmware's state, bus
faults act on the host's bus through `FaultyBus`. Every fault may end after
`duration_s` (virtual time) or after `count` frames; `at_s` delays its start.

Every kind is a registered `FaultKind` subclass (`@register_fault`) naming its
target, its options and what it does; `FAULTS` maps kind → class. The table of
docs/faults.md is generated from this registry:
``python -m drivers.sim.faults --markdown``. Common options of every kind:
``at_s`` (start, virtual s after the bench started), ``duration_s``, ``count``.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Any, ClassVar, cast

import can
import numpy as np

from common.errors import ConfigError
from drivers.sim.canopen.faults import CANOPEN_ALLOWED, arm_canopen

_COMMON = {"kind", "device", "at_s", "duration_s", "count"}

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


def _probability(f: Fault) -> None:
    p = f.params.get("probability")
    if p is not None and not (isinstance(p, int | float) and 0 < float(p) <= 1):
        raise ConfigError(f"sim fault {f.kind!r}: probability must be in (0, 1], got {p!r}")


def _delay(f: Fault) -> None:
    d = f.params.get("delay_s", 0.0)
    if not (isinstance(d, int | float) and math.isfinite(d) and d > 0):
        raise ConfigError(f"sim fault {f.kind!r}: delay_s must be a finite number > 0, got {d!r}")


def _finite(f: Fault, key: str, default: float) -> float:
    v = f.params.get(key, default)
    if not (isinstance(v, int | float) and math.isfinite(v)):
        raise ConfigError(f"sim fault {f.kind!r}: {key} must be a finite number, got {v!r}")
    return float(v)


# --------------------------------------------------------------------------- the fault registry
class FaultKind:
    """One kind of fault: `name`, its `target` (what `device`/`bus` names), its `options`
    (name → meaning; the common ``at_s``, ``duration_s``, ``count`` come on top) and `summary`.
    `arm(injector, fault)` applies it (validating its options) and registers what undoes it
    in ``fault._on_clear``."""

    name: ClassVar[str] = ""
    target: ClassVar[str] = "-"
    options: ClassVar[dict[str, str]] = {}
    summary: ClassVar[str] = ""

    def arm(self, inj: FaultInjector, f: Fault) -> None:
        raise NotImplementedError


#: kind name → its `FaultKind` class, in registration order (the order of docs/faults.md)
FAULTS: dict[str, type[FaultKind]] = {}


def register_fault(cls: type[FaultKind]) -> type[FaultKind]:
    """Class decorator: make `cls` injectable as ``kind = cls.name``."""
    if not cls.name or cls.name in FAULTS:
        raise ValueError(f"fault kind {cls.name!r}: empty or registered twice")
    FAULTS[cls.name] = cls
    return cls


_MESSAGE = "a DBC message name (e.g. \"FORCE_DATA\"): hit only those frames"


class _FrameFault(FaultKind):
    """A fault on a device's transmit path (applied frame by frame in `FaultInjector.on_tx`)."""

    target: ClassVar[str] = "device"
    #: option checks (`_probability`, `_delay`) run when the fault is armed
    checks: ClassVar[tuple[Callable[[Fault], None], ...]] = ()

    def arm(self, inj: FaultInjector, f: Fault) -> None:
        device = inj._device(f.kind, f.device).name
        if "message" in f.params:
            inj._frame_base(f.kind, f.params["message"])
        for check in self.checks:
            check(f)
        self.validate(inj, f)
        inj.tx_faults.setdefault(device, []).append(f)
        inj._route(device)

    def validate(self, inj: FaultInjector, f: Fault) -> None:
        pass


class _DeviceState(FaultKind):
    """Sets one attribute of the device's firmware (`attr`, to `value(fw)`) while the fault is
    active; clearing it sets `attr` back to `cleared`. `want`: the device kind it needs (None: any)."""

    target: ClassVar[str] = "device"
    want: ClassVar[str | None] = None
    attr: ClassVar[str] = ""
    cleared: ClassVar[Any] = False

    def value(self, fw: Any) -> Any:
        return True

    def arm(self, inj: FaultInjector, f: Fault) -> None:
        fw = inj._device(f.kind, f.device, self.want)
        setattr(fw, self.attr, self.value(fw))
        f._on_clear.append(lambda: setattr(fw, self.attr, self.cleared))


class _ExtraLoad(FaultKind):
    """Adds a force (option `option`, default `default(fw)`) to the firmware's `attr` while the
    fault is active; clearing it takes that force off again."""

    want: ClassVar[str] = ""
    attr: ClassVar[str] = ""
    option: ClassVar[str] = ""

    def default(self, fw: Any) -> float:
        raise NotImplementedError

    def arm(self, inj: FaultInjector, f: Fault) -> None:
        fw = inj._device(f.kind, f.device, self.want)
        extra = _finite(f, self.option, self.default(fw))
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
    options = {"probability": "chance (0, 1] that a frame is lost (default: every frame)",
               "message": _MESSAGE}
    summary = "the device's frames are lost"
    checks = (_probability,)


@register_fault
class Duplicate(_FrameFault):
    name = "duplicate"
    options = {"message": _MESSAGE}
    summary = "each frame is sent twice"


@register_fault
class Delay(_FrameFault):
    name = "delay"
    options = {"delay_s": "how late the frames arrive (s, > 0)", "message": _MESSAGE}
    summary = "frames arrive late (and out of order)"
    checks = (_delay,)


@register_fault
class Malformed(_FrameFault):
    name = "malformed"
    options = {"mode": '"dlc" (one byte short, default) or "range" (every signal beyond its DBC range)',
               "message": _MESSAGE}
    summary = "wrong length or out-of-range values"

    def validate(self, inj: FaultInjector, f: Fault) -> None:
        mode = f.params.get("mode", "dlc")
        if mode not in ("dlc", "range"):
            raise ConfigError(f"sim fault 'malformed': mode must be 'dlc' or 'range', got {mode!r}")
        if mode == "range" and inj._bench.firmware(f.device).kind == "force":
            raise ConfigError(f"sim fault 'malformed': mode 'range' needs a signal with an out-of-range "
                              f"encoding; FORCE_DATA of {f.device!r} has none (use mode 'dlc')")


@register_fault
class Stuck(_DeviceState):
    name = "stuck"
    target = "device (force sensor)"
    want, attr, cleared = "force", "stuck_counts", None
    summary = "the ADC reading freezes at its current value"

    def value(self, fw: Any) -> Any:
        return fw.counts + fw.tare_counts


@register_fault
class Overload(_ExtraLoad):
    name = "overload"
    target = "device (force sensor)"
    want, attr, option = "force", "extra_force_n", "force_n"
    options = {"force_n": "the extra force (N; default twice the sensor's overload_n)"}
    summary = "a force spike on the sensor"

    def default(self, fw: Any) -> float:
        return 2.0 * fw.p.overload_n if np.isfinite(fw.p.overload_n) else 1e3


@register_fault
class Jam(_DeviceState):
    name = "jam"
    target = "device (actuator)"
    want, attr = "actuator", "jammed"
    summary = "the screw jams: following error"


@register_fault
class Overcurrent(_ExtraLoad):
    name = "overcurrent"
    target = "device (actuator)"
    want, attr, option = "actuator", "extra_load_n", "load_n"
    options = {"load_n": "the extra axial load (N; default twice the overcurrent threshold's load)"}
    summary = "extra axial load: overcurrent"

    def default(self, fw: Any) -> float:
        return 2.0 * fw.p.overcurrent_a / fw.p.amps_per_newton


@register_fault
class DriverFault(FaultKind):
    name = "driver_fault"
    target = "device (actuator)"
    summary = "the drive reports DRIVER_FAULT"

    def arm(self, inj: FaultInjector, f: Fault) -> None:
        from drivers.sim.firmware import FAULT_DRIVER

        inj._device(f.kind, f.device, "actuator").trip(FAULT_DRIVER)


@register_fault
class Reboot(FaultKind):
    name = "reboot"
    target = "device"
    summary = "a power cycle (homing and tare lost, heartbeat BOOT again)"

    def arm(self, inj: FaultInjector, f: Fault) -> None:
        inj._device(f.kind, f.device).reboot()
        f.active = False


@register_fault
class BusError(FaultKind):
    name = "bus_error"
    target = "bus (default: every bus)"
    options = {"bus": "the bus name",
               "op": '"send" (default) or "recv": which call of the host\'s bus raises'}
    summary = "the host's bus raises can.CanOperationError"

    def arm(self, inj: FaultInjector, f: Fault) -> None:
        op = f.params.get("op", "send")
        if op not in ("send", "recv"):
            raise ConfigError(f"sim fault 'bus_error': op must be 'send' or 'recv', got {op!r}")
        inj._bus_name(f.kind, f.params.get("bus"))
        inj.bus_errors.arm(f)


class _HostFault(FaultKind):
    """A fault on the host's frames on their way to the devices (applied in `FaultyBus.send`)."""

    target: ClassVar[str] = "bus (default: every bus)"
    #: option checks (`_probability`, `_delay`) run when the fault is armed
    checks: ClassVar[tuple[Callable[[Fault], None], ...]] = ()

    def arm(self, inj: FaultInjector, f: Fault) -> None:
        inj._bus_name(f.kind, f.params.get("bus"))
        if "message" in f.params:
            f.params["_frame_base"] = inj._frame_base(f.kind, f.params["message"])
        for check in self.checks:
            check(f)
        inj.bus_errors.arm(f)


_HOST_MESSAGE = 'a DBC message name (e.g. "ACT_CMD", "HEARTBEAT"): hit only the host\'s frames of it'


@register_fault
class HostDrop(_HostFault):
    name = "host_drop"
    options = {"bus": "the bus name", "message": _HOST_MESSAGE,
               "probability": "chance (0, 1] that a frame is lost (default: every frame)"}
    summary = ("the host's frames are lost on the way to the devices (the link cut, host side): "
               "its send succeeds, nothing arrives")
    checks = (_probability,)


@register_fault
class HostDelay(_HostFault):
    name = "host_delay"
    options = {"bus": "the bus name", "message": _HOST_MESSAGE,
               "delay_s": "how late the frames arrive (virtual s, > 0)"}
    summary = "the host's frames reach the devices late (and possibly out of order)"
    checks = (_delay,)


@register_fault
class HostDuplicate(_HostFault):
    name = "host_duplicate"
    options = {"bus": "the bus name", "message": _HOST_MESSAGE}
    summary = "each of the host's frames reaches the devices twice"


@register_fault
class ImuLinkLost(FaultKind):
    name = "imu_link_lost"
    summary = "the MAVLink emulator stops sending"

    def arm(self, inj: FaultInjector, f: Fault) -> None:
        imu = inj._bench.imu_emulator
        if imu is None:
            raise ConfigError("sim fault 'imu_link_lost': the bench config has no [imu]")
        imu.link_up = False
        f._on_clear.append(lambda: setattr(imu, "link_up", True))


@register_fault
class Estop(FaultKind):
    name = "estop"
    options = {"source": "the node id the ESTOP frame names (default 0)"}
    summary = "an ESTOP frame (estop_active = 1) on every bus"

    def arm(self, inj: FaultInjector, f: Fault) -> None:
        inj._bench.send_estop(int(f.params.get("source", 0)))
        f.active = False


class _CanopenFault(FaultKind):
    """A fault of an emulated CANopen node (drivers/sim/canopen/faults.py applies it); the build-time
    ones act during the host's start-up and are folded into the node's options when it is built."""

    target: ClassVar[str] = "device"

    def arm(self, inj: FaultInjector, f: Fault) -> None:
        assert set(self.options) == CANOPEN_ALLOWED[self.name], self.name  # one list of options
        arm_canopen(inj, f, f.kind, {**f.params, "device": f.device})


def _register_canopen(name: str, summary: str, **options: str) -> type[FaultKind]:
    """Register the CANopen fault kind `name` (a `_CanopenFault` with these options)."""
    cls_name = "".join(w.capitalize() for w in name.split("_"))
    return register_fault(type(cls_name, (_CanopenFault,), {
        "name": name, "summary": summary, "options": options, "__module__": __name__}))


HeartbeatLoss = _register_canopen(
    "heartbeat_loss", "a CANopen node stops its heartbeat (until cleared or duration_s)")
Emcy = _register_canopen(
    "emcy", "a CANopen node sends one EMCY message",
    code="the EMCY error code (e.g. 0x5000, device hardware)",
    register="the error register byte (0x1001; default 0x01, generic)")
NmtState = _register_canopen(
    "nmt_state", "a CANopen node leaves OPERATIONAL by itself",
    state="the NMT state the node falls to: 4 STOPPED or 127 PRE-OPERATIONAL (default)")
SdoAbort = _register_canopen(
    "sdo_abort", "SDO writes of an object abort during the start-up configuration (build time)",
    index="the object index whose SDO writes abort", subindex="its sub-index (-1: any)",
    code="the SDO abort code (e.g. 0x06090030, value range exceeded)")
WrongIdentity = _register_canopen(
    "wrong_identity", "a CANopen node reports another identity (0x1018) than the config's (build time)",
    vendor_id="the vendor id 0x1018:1 reports", product_code="the product code 0x1018:2 reports")
StuckPreop = _register_canopen(
    "stuck_preop", "a CANopen node ignores NMT START and stays PRE-OPERATIONAL (build time)")


FAULT_KINDS = tuple(FAULTS)
_HOST_KINDS = frozenset(k for k, c in FAULTS.items() if issubclass(c, _HostFault))


def allowed_options(kind: str) -> set[str]:
    """Every option `inject(kind, ...)` accepts."""
    return (_COMMON - {"kind"}) | set(FAULTS[kind].options)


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

    # -- arming
    def inject(self, kind: str, **kw) -> Fault:
        if kind not in FAULTS:
            raise ConfigError(f"sim fault: unknown kind {kind!r}; known: {', '.join(FAULTS)}")
        unknown = set(kw) - _COMMON - set(FAULTS[kind].options)
        if unknown:
            raise ConfigError(f"sim fault {kind!r}: unknown option(s) {', '.join(sorted(unknown))}; "
                              f"allowed: {', '.join(sorted(allowed_options(kind)))}")
        at_s = kw.pop("at_s", None)
        if at_s is not None and not (isinstance(at_s, int | float) and not isinstance(at_s, bool)
                                     and math.isfinite(at_s) and at_s >= 0):
            raise ConfigError(f"sim fault {kind!r}: at_s must be a finite number >= 0 (virtual s after "
                              f"the bench started), got {at_s!r}")
        clock = self._bench.clock
        if at_s is not None and float(at_s) > clock.now() - self._bench.t0_s + 1e-12:
            # relative to the bench's start (virtual time)
            holder = Fault(kind, kw.get("device"), dict(kw))
            clock.call_at(self._bench.t0_s + float(at_s), lambda: self._arm_into(holder, kind, kw))
            self.history.append(holder)
            return holder
        f = self._arm(kind, dict(kw))
        self.history.append(f)
        return f

    def _arm_into(self, holder: Fault, kind: str, kw: dict) -> None:
        if not holder.active:  # cleared before its start time
            return
        f = self._arm(kind, dict(kw))
        # the holder mirrors the real fault (tests may hold the returned object)
        holder.count, holder.until_s = f.count, f.until_s
        holder._on_clear.append(f.clear)
        f._on_clear.append(lambda: setattr(holder, "active", False))

    def _device(self, kind: str, name: str | None, want: str | None = None):
        if name is None:
            known = ", ".join(self._bench.devices())
            raise ConfigError(f"sim fault {kind!r}: 'device' is required (one of {known})")
        fw = self._bench.firmware(name, want)
        if fw is None:
            raise ConfigError(f"sim fault {kind!r}: unknown device {name!r}; "
                              f"known: {', '.join(self._bench.devices())}")
        if want is not None and fw.kind != want:
            raise ConfigError(f"sim fault {kind!r}: device {name!r} is a {fw.kind} device, not a {want} one")
        return fw

    def _arm(self, kind: str, kw: dict) -> Fault:
        device = kw.pop("device", None)
        duration = kw.pop("duration_s", None)
        count = kw.pop("count", None)
        if count is not None and (isinstance(count, bool) or not isinstance(count, int) or count < 1):
            raise ConfigError(f"sim fault {kind!r}: count must be a positive integer, got {count!r}")
        if duration is not None and not (isinstance(duration, int | float) and math.isfinite(duration)
                                         and duration > 0):
            raise ConfigError(f"sim fault {kind!r}: duration_s must be a finite number > 0, got {duration!r}")
        clock = self._bench.clock
        f = Fault(kind, device, kw, count=count)
        FAULTS[kind]().arm(self, f)
        if duration is not None and f.active:
            f.until_s = clock.now() + float(duration)
            clock.call_at(f.until_s, f.clear)
        return f

    def _bus_name(self, kind: str, bus: str | None) -> None:
        if bus is not None and bus not in self._bench.bus_names():
            raise ConfigError(f"sim fault {kind!r}: unknown bus {bus!r}; "
                              f"known: {', '.join(self._bench.bus_names())}")

    def _frame_base(self, kind: str, message: str) -> int:
        try:
            return int(self._bench.codec[message].frame_id)
        except KeyError:
            raise ConfigError(f"sim fault {kind!r}: unknown DBC message {message!r}") from None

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
