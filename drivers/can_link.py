"""CAN links: buses opened from the config, dispatch and counters.

The codec is `drivers.protocol.Codec` (the one cantools codec of `drivers/bench.dbc`, shared
with the emulators; re-exported here with `load_dbc` and `check_and_decode`). Template
messages sit at a base id and the frame id is ``base + node``, so the node is
``frame_id & 0x7F`` and the template ``frame_id & 0x780``; ESTOP is id 1.

`CanLink` owns one python-can bus: a dispatch table frame id → (cantools
Message, range checks, handler); `poll()` drains the bus without blocking (the
simulated bench calls `Rig.pump` from the virtual clock), `run_receive_thread`
is the hardware receive loop. Per-bus counters: frames rx/tx, unknown ids
(ignored, counted), frames of known messages not addressed to a configured
device (ignored), protocol errors (wrong length, out-of-range per the DBC's
signal min/max, NaN, undecodable: rejected, counted, never passed on), error
frames. An exception in receive or send never dies silently: it is handed to
`on_bus_error` (the Rig turns it into `SafetyFault("bus", ...)`).

Time of a received frame: on a wall clock, the interface's own receive timestamp when it is on
the bench clock's time base (SocketCAN and udp_multicast stamp in the kernel, seconds since the
epoch: the time the frame arrived, not when a busy or stalled process got to it); any other
timestamp (an adapter's time since power-up, a simulated or replayed frame) is replaced by the
bench clock at dispatch, as are all frames on a virtual clock.

python-can's ``udp_multicast`` interface (the served simulated bench, `bench sim serve`, across
processes) hands a bus its own frames back: multicast loopback delivers every datagram to
every socket of the group on the machine, the sender's included. A CAN controller never
receives its own frames, so `open_bus` wraps that interface in `EchoSuppressedBus`.

Device firmware contract (what the drivers expect; `drivers/sim` emulates it)
----------------------------------------------------------------------------
* Every node sends HEARTBEAT (0x700+node) at 10 Hz, ``hb_state`` OPERATIONAL (5),
  ``hb_counter`` +1 mod 256. Silence longer than the configured timeout, or BOOT
  (0) after OPERATIONAL (a reboot), trips the safety layer.
* Actuator: ACT_STATUS (0x280+node) at ≥ 100 Hz. ACT_CMD (0x200+node) commands:
  ENABLE / DISABLE the power stage; HOME: travel toward the home switch at
  ``|act_speed|`` (sign: − = low switch, + = high switch) and set the position
  to ``act_target_position`` (0 mm) there, ``act_homed`` = 1; MOVE: go to
  ``act_target_position`` at ``|act_speed|`` with the firmware's ramp; JOG: move
  at the signed ``act_speed`` until STOP / another command / a limit switch;
  STOP: ramp down to rest; RESET_FAULT clears ``act_fault``. An ESTOP frame with
  ``estop_active`` = 1 stops every actuator (fault ESTOP). ``act_seq`` counts
  commands (mod 256).
* Host watchdog: the host sends its own HEARTBEAT (0x700 + ``[bench] host_node``,
  default 127, at ``[safety] host_heartbeat_hz``, `drivers/host_heartbeat.py`); an
  actuator arms its watchdog on the first one and, when it has been missing for the
  drive's timeout (0.5 s in the emulator) while moving or when a HOME / MOVE / JOG
  arrives, ramps down to rest and latches fault COMMAND_TIMEOUT (5) until RESET_FAULT.
* Force sensor: FORCE_DATA (0x300+node) at the set rate with ``force_seq`` +1
  mod 256; FORCE_CMD TARE makes later counts relative to the current reading
  (``force_tared`` = 1), RESET clears the tare, SET_RATE sets ``force_rate`` Hz
  (the host sends SET_RATE with the configured ``rate_hz`` when the rig opens).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import can

from common.errors import ConfigError
from common.events import EventHub
from drivers.clock import Clock
from drivers.config import BusConfig
from drivers.protocol import ESTOP_ID, NODE_MASK, TEMPLATE_MASK, Codec, check_and_decode, load_dbc

__all__ = ["ESTOP_ID", "NODE_MASK", "TEMPLATE_MASK", "BusStats", "CanLink", "Codec", "DeviceStats",
           "EchoSuppressedBus", "check_and_decode", "load_dbc", "open_bus"]


@dataclass
class BusStats:
    """Counters of one bus (shown by `bench devices`)."""

    rx: int = 0
    tx: int = 0
    unknown: int = 0
    ignored: int = 0
    protocol_errors: int = 0
    error_frames: int = 0
    handler_errors: int = 0
    send_errors: int = 0
    recv_errors: int = 0
    last_problem: str | None = None

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass
class DeviceStats:
    """Counters of one device's frames."""

    frames: int = 0
    protocol_errors: int = 0
    last_problem: str | None = None
    extra: dict[str, int] = field(default_factory=dict)


Handler = Callable[[dict, float], None]


class CanLink:
    """One python-can bus of the rig: send, non-blocking poll, dispatch to device handlers."""

    def __init__(
        self,
        name: str,
        bus: can.BusABC,
        codec: Codec,
        clock: Clock,
        hub: EventHub,
        *,
        owns_bus: bool = True,
        on_bus_error: Callable[[CanLink, str, BaseException], None] | None = None,
        on_handler_error: Callable[[CanLink, can.Message, BaseException], None] | None = None,
    ):
        self.name = name
        self.bus = bus
        self.codec = codec
        self.clock = clock
        self.hub = hub
        self.owns_bus = owns_bus
        self.stats = BusStats()
        self.on_bus_error = on_bus_error
        self.on_handler_error = on_handler_error
        self.topic_rx = f"/can/{name}/rx"
        self.topic_tx = f"/can/{name}/tx"
        # replay: the log clock follows the recorded frame timestamps
        self._follow_frames = clock.advances == "log"
        # hardware on the wall clock: keep the interface's receive timestamp (`_receive_time`)
        self._interface_time = clock.advances == "wall"
        #: how long after its arrival the latest frame was handled, and when it arrived (interface
        #: timestamps only): a host too slow for its bus falls behind here (the Rig's supervisor trips)
        self.lag_s = 0.0
        self.last_arrival_t = -math.inf
        self._table: dict[int, tuple[Any, tuple, Handler, DeviceStats]] = {}
        self._known_templates = {m.frame_id for m in codec.db.messages}
        #: raw handlers (CANopen COB-IDs, drivers/canopen): frame id -> handler(msg, t)
        self._raw: dict[int, Callable[[can.Message, float], None]] = {}
        self.closed = False

    # -- set-up
    def register(self, frame_id: int, message_name: str, handler: Handler, stats: DeviceStats) -> None:
        if frame_id in self._table:
            raise ConfigError(f"bus {self.name!r}: frame id 0x{frame_id:03X} registered twice")
        m = self.codec.message(message_name)
        self._table[frame_id] = (m, self.codec.checks[m.name], handler, stats)

    def register_raw(self, frame_id: int, handler: Callable[[can.Message, float], None]) -> None:
        """Hand frames of an id outside the DBC (e.g. CANopen) undecoded to `handler(msg, t)`."""
        self._raw[frame_id] = handler

    # -- transmit
    def send(self, msg: can.Message) -> None:
        """Send a frame (stamped with the bench clock) and emit its "can" tx event.

        A failing `bus.send` is counted, reported through `on_bus_error` and re-raised.
        """
        t = self.clock.now()
        msg.timestamp = t
        msg.is_rx = False
        msg.channel = self.name
        try:
            self.bus.send(msg)
        except Exception as exc:
            self.stats.send_errors += 1
            self.stats.last_problem = f"send 0x{msg.arbitration_id:03X}: {exc}"
            if self.on_bus_error is not None:
                self.on_bus_error(self, "send", exc)
            raise
        self.stats.tx += 1
        if self.hub.subscribers:
            self.hub.emit("can", self.topic_tx, t, msg)

    # -- receive
    def poll(self, max_frames: int = 100_000, until_t: float | None = None) -> int:
        """Drain the bus without blocking, dispatching every frame; returns the number of frames.

        until_t (replay): stop once the bench clock has reached it.
        """
        if self.closed:
            return 0
        recv = self.bus.recv
        clock = self.clock
        n = 0
        while n < max_frames:
            try:
                msg = recv(0.0)
            except Exception as exc:
                self._recv_error(exc)
                return n
            if msg is None:
                break
            self.dispatch(msg)
            n += 1
            if until_t is not None and clock.now() >= until_t:
                break
        return n

    def _recv_error(self, exc: BaseException) -> None:
        self.stats.recv_errors += 1
        self.stats.last_problem = f"recv: {exc}"
        if self.on_bus_error is not None:
            self.on_bus_error(self, "recv", exc)

    def dispatch(self, msg: can.Message) -> None:
        """The per-frame hot path: stamp, emit the raw frame, decode + check, hand to the device."""
        st = self.stats
        st.rx += 1
        if self._follow_frames:
            t = msg.timestamp
            self.clock.set(t)  # type: ignore[attr-defined]  # following frames: a log clock (advances "log")
        elif self._interface_time:
            now = self.clock.now()
            t = _receive_time(msg.timestamp, now)
            self.lag_s, self.last_arrival_t = now - t, t
            msg.timestamp = t
        else:
            t = self.clock.now()
            msg.timestamp = t
        if self.hub.subscribers:
            self.hub.emit("can", self.topic_rx, t, msg)
        fid = msg.arbitration_id
        entry = self._table.get(fid)
        if entry is None or msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame:
            raw = self._raw.get(fid) if entry is None and not msg.is_error_frame else None
            if raw is None:
                self._unhandled(msg)
                return
            try:
                raw(msg, t)
            except Exception as exc:
                st.handler_errors += 1
                st.last_problem = f"handler of 0x{fid:03X}: {exc!r}"
                if self.on_handler_error is not None:
                    self.on_handler_error(self, msg, exc)
            return
        message, checks, handler, dstats = entry
        data = msg.data
        if len(data) != message.length:
            self._bad(dstats, f"0x{fid:03X} {message.name}: length {len(data)}, expected {message.length}")
            return
        try:
            values = message.decode_simple(data, decode_choices=False)
        except Exception as exc:
            self._bad(dstats, f"0x{fid:03X} {message.name}: undecodable: {exc}")
            return
        for name, lo, hi in checks:
            v = values[name]
            if not lo <= v <= hi:  # also catches NaN
                self._bad(dstats, f"0x{fid:03X} {message.name}: {name} = {v!r} outside [{lo:g}, {hi:g}]")
                return
        dstats.frames += 1
        try:
            handler(values, t)
        except Exception as exc:
            st.handler_errors += 1
            st.last_problem = f"handler of 0x{fid:03X}: {exc!r}"
            if self.on_handler_error is not None:
                self.on_handler_error(self, msg, exc)

    def _unhandled(self, msg: can.Message) -> None:
        st = self.stats
        if msg.is_error_frame:
            st.error_frames += 1
        elif not msg.is_extended_id and not msg.is_remote_frame and (
            (msg.arbitration_id & TEMPLATE_MASK) in self._known_templates or msg.arbitration_id == ESTOP_ID
        ):
            st.ignored += 1  # a known message for a node that is not configured (or our own echo)
        else:
            st.unknown += 1

    def _bad(self, dstats: DeviceStats, problem: str) -> None:
        self.stats.protocol_errors += 1
        self.stats.last_problem = problem
        dstats.protocol_errors += 1
        dstats.last_problem = problem

    # -- hardware receive thread
    def run_receive_thread(
        self, stop: threading.Event, lock: threading.RLock, timeout_s: float = 0.05
    ) -> None:
        """Body of the hardware receive thread: recv with a timeout, dispatch under the rig lock.

        A receive error is reported (→ SafetyFault "bus") and receiving is retried every 0.1 s;
        the loop ends only when `stop` is set.
        """
        recv = self.bus.recv
        while not stop.is_set():
            try:
                msg = recv(timeout_s)
            except Exception as exc:
                with lock:
                    self._recv_error(exc)
                stop.wait(0.1)
                continue
            if msg is not None:
                with lock:
                    try:
                        self.dispatch(msg)
                    except Exception as exc:  # a bug must not end the receive loop: report, go on
                        self.stats.handler_errors += 1
                        if self.on_handler_error is not None:
                            self.on_handler_error(self, msg, exc)

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self.owns_bus:
            try:
                self.bus.shutdown()
            except Exception:  # noqa: BLE001 - best effort on close
                pass


#: an interface timestamp is taken as the receive time when it lies this far before the bench clock
#: at most (a frame that waited in the socket while the process was stalled) or this far after it
_RECEIVE_TIME_WINDOW_S = (3600.0, 1.0)


def _receive_time(stamp: float, now: float) -> float:
    """The frame's receive time: the interface's timestamp when it is on the epoch time base of the
    wall clock (see the module docstring), else `now`."""
    before, after = _RECEIVE_TIME_WINDOW_S
    return stamp if now - before <= stamp <= now + after else now


class EchoSuppressedBus(can.BusABC):
    """A python-can bus that drops the echoes of its own frames (udp_multicast's multicast loopback).

    Every sent frame is remembered (identifier, flags and data) until its echo is received, which
    is then dropped; an echo that never comes (a datagram lost) is forgotten after `forget_s`.
    Frames of other senders pass unchanged, with the inner bus's receive timestamp. On a CAN bus
    two nodes never send the same identifier, so an own frame cannot be mistaken for another's."""

    def __init__(self, inner: can.BusABC, forget_s: float = 2.0):
        self.inner = inner
        self.forget_s = float(forget_s)
        self._sent: deque[tuple[float, tuple]] = deque()
        self._pending: dict[tuple, int] = {}
        self._lock = threading.Lock()
        #: own frames dropped, and own frames whose echo never came
        self.echoes = 0
        self.echoes_missing = 0
        super().__init__(channel=str(getattr(inner, "channel_info", "")))
        self.channel_info = f"{getattr(inner, 'channel_info', inner)} (own echoes dropped)"

    @staticmethod
    def _key(msg: can.Message) -> tuple:
        return (msg.arbitration_id, msg.is_extended_id, msg.is_remote_frame, msg.is_fd, bytes(msg.data))

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        key = self._key(msg)
        now = time.monotonic()
        with self._lock:
            self._expire(now)
            self._sent.append((now, key))
            self._pending[key] = self._pending.get(key, 0) + 1
        self.inner.send(msg, timeout)

    def _expire(self, now: float) -> None:
        sent, pending = self._sent, self._pending
        while sent and now - sent[0][0] > self.forget_s:
            _, key = sent.popleft()
            n = pending.get(key, 0)
            if n:
                self.echoes_missing += 1
                if n == 1:
                    del pending[key]
                else:
                    pending[key] = n - 1

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        end = None if timeout is None else time.monotonic() + timeout
        while True:
            left = None if end is None else max(0.0, end - time.monotonic())
            msg = self.inner.recv(left)
            if msg is None:
                return None, False
            key = self._key(msg)
            with self._lock:
                n = self._pending.get(key, 0)
                if n:
                    # an own frame: forget its oldest record (frames of a key echo in order)
                    for i, (_, k) in enumerate(self._sent):
                        if k == key:
                            del self._sent[i]
                            break
                    if n == 1:
                        del self._pending[key]
                    else:
                        self._pending[key] = n - 1
                    self.echoes += 1
                    continue
            return msg, False

    def fileno(self) -> int:
        return self.inner.fileno()

    def shutdown(self) -> None:
        super().shutdown()
        self.inner.shutdown()


#: interfaces that return a bus's own frames to it (see `EchoSuppressedBus`)
ECHOING_INTERFACES = ("udp_multicast",)
#: receive buffer asked for on a udp_multicast socket (the kernel caps it at net.core.rmem_max): the
#: default ~200 kB hold ~0.1 s of a busy bench's frames, so a host that stalls for a second would
#: lose the frames of the stall instead of reading them late, with their arrival times
UDP_RECEIVE_BUFFER_BYTES = 8 * 1024 * 1024


def _enlarge_receive_buffer(bus: can.BusABC) -> None:
    """python-can's udp_multicast does not expose its socket's SO_RCVBUF: set it on the socket."""
    import socket

    sock = getattr(getattr(bus, "_multicast", None), "_socket", None)
    if isinstance(sock, socket.socket):
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RECEIVE_BUFFER_BYTES)
        except OSError:
            pass


def open_bus(cfg: BusConfig) -> can.BusABC:
    """`can.Bus(interface=..., channel=..., bitrate=..., **extra)` from a [buses.NAME] table (own echoes
    of ``udp_multicast`` dropped, `EchoSuppressedBus`)."""
    try:
        bus = can.Bus(**cfg.bus_kwargs())
        if cfg.interface in ECHOING_INTERFACES:
            _enlarge_receive_buffer(bus)
            return EchoSuppressedBus(bus)
        return bus
    except Exception as exc:  # python-can raises CanInterfaceNotImplementedError, OSError, ...
        raise ConfigError(
            f"[buses.{cfg.name}]: cannot open CAN bus interface={cfg.interface!r} channel={cfg.channel!r}: "
            f"{exc}{_bus_hint(cfg, exc)}"
        ) from None


#: python-can's import-time notices of optional vendor libraries (not errors of this bench)
for _name in ("can.pcan", "can.kvaser"):
    logging.getLogger(_name).setLevel(logging.ERROR)


def _bus_hint(cfg: BusConfig, exc: BaseException) -> str:
    """What an OS error of a SocketCAN bus usually means, and what to do."""
    errno = getattr(exc, "errno", None)
    if cfg.interface == "socketcan" and errno == 97:  # EAFNOSUPPORT
        return (" — the kernel has no SocketCAN support loaded: `sudo modprobe can can_raw` (and "
                "`vcan` for a virtual bus); inside a container, the host must load it")
    if cfg.interface == "socketcan" and errno == 19:  # ENODEV
        return (f" — no network interface {cfg.channel!r}: check `ip link show`, bring it up with "
                f"`sudo ip link set {cfg.channel} up type can bitrate {cfg.bitrate or 1000000}`")
    return ""

