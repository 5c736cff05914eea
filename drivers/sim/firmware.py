"""Firmware emulators of the bench's CAN devices, speaking `drivers/bench.dbc`.

* `ActuatorFirmware` — a lead-screw stepper drive: trapezoidal motion profile
  (speed and acceleration limits), backlash between motor and nut, limit switches
  at both ends of the travel (the low one is the home switch), a homing sequence,
  enable/disable/STOP/JOG, faults (following error, overcurrent from the plant's
  axial load, limit hit, driver fault, e-stop, not homed, command timeout), ACT_STATUS
  and HEARTBEAT, and a watchdog on the host's HEARTBEAT (`host_timeout_s`, see
  `ActuatorFirmware.on_host_heartbeat`).
* `ForceSensorFirmware` — a bridge amplifier (load cell or cable-tension sensor):
  FORCE_DATA with the plant's true force + seeded noise, ADC quantisation
  (counts = round((F - offset) / gain)), overload flag, TARE / RESET / SET_RATE.

Every frame is encoded and decoded with cantools (`FrameCodec`, with precompiled
per-message encoders built from cantools' own conversions and bitstruct formats);
emulators never sleep or start threads: the simulated bench (`drivers/sim/bench.py`)
calls `service(t)` from the VirtualClock and every frame carries `timestamp = t`.
`SimCanBus` is the devices' side of one python-can virtual channel, `SimHostBus`
the host's (a VirtualBus with a direct non-blocking recv).
"""

from __future__ import annotations

import copy
import math
import zlib
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import can
import cantools
import numpy as np
from can.interfaces.virtual import VirtualBus

DBC_PATH = Path(__file__).resolve().parent.parent / "bench.dbc"

# Template base ids (docs/contracts.md "CAN protocol").
ESTOP_ID = 0x001
ACT_CMD = 0x200
ACT_STATUS = 0x280
FORCE_DATA = 0x300
FORCE_CMD = 0x400
HEARTBEAT = 0x700

# ACT_CMD act_command values (VAL_ 512)
CMD_NOP, CMD_ENABLE, CMD_DISABLE, CMD_HOME, CMD_MOVE, CMD_JOG, CMD_STOP, CMD_RESET_FAULT = range(8)
# ACT_STATUS act_fault values (VAL_ 640)
FAULT_NONE = 0
FAULT_OVERCURRENT = 1
FAULT_FOLLOWING_ERROR = 2
FAULT_LIMIT_HIT = 3
FAULT_DRIVER = 4
FAULT_COMMAND_TIMEOUT = 5
FAULT_ESTOP = 6
FAULT_NOT_HOMED = 7
# FORCE_CMD force_command values (VAL_ 1024)
FCMD_NOP, FCMD_TARE, FCMD_RESET, FCMD_SET_RATE = range(4)
# HEARTBEAT hb_state (VAL_ 1792, CANopen NMT)
NMT_BOOT, NMT_STOPPED, NMT_OPERATIONAL, NMT_PRE_OPERATIONAL = 0, 4, 5, 127


# --------------------------------------------------------------------------- codec


class _MessageCodec:
    """One DBC message with its signals' ranges, for fast clipped encoding."""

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
    """A precompiled cantools encoder of one (non-multiplexed) message.

    It runs cantools' own pieces without the per-call checks of `Message.encode`: each
    signal's `conversion.numeric_scaled_to_raw`, then the message's compiled bitstruct
    formats (`_codecs["formats"]`, what `encode_data` packs with). Messages whose signals
    are all raw integers (scale 1, offset 0) skip the conversion (it is the identity).
    Anything unexpected falls back to `Message.encode(strict=False)`.
    """
    codecs = getattr(message, "_codecs", None)

    def slow(values: dict) -> bytes:
        return message.encode(values, strict=False)

    if not codecs or codecs.get("multiplexers") or message.is_container or not codecs.get("signals"):
        return slow
    formats, length = codecs["formats"], message.length
    big, little = formats.big_endian.pack, formats.little_endian.pack
    from_bytes = int.from_bytes
    raw_only = all(s.scale == 1 and s.offset == 0 and not s.is_float for s in message.signals)
    convs = [(s.name, s.conversion.numeric_scaled_to_raw) for s in codecs["signals"]]

    if raw_only:
        def encode(values: dict) -> bytes:
            try:
                return (from_bytes(big(values), "big") | from_bytes(little(values), "little")).to_bytes(
                    length, "big")
            except (TypeError, ValueError, KeyError):   # e.g. a float where bitstruct wants an int
                return slow(values)
    else:
        def encode(values: dict) -> bytes:
            raw = {n: c(values[n]) for n, c in convs}
            return (from_bytes(big(raw), "big") | from_bytes(little(raw), "little")).to_bytes(length, "big")

    return encode


class FrameCodec:
    """The bench DBC loaded once; encode/decode by message name through cantools."""

    def __init__(self, dbc_path: str | Path | None = None):
        self.db = cantools.database.load_file(str(dbc_path or DBC_PATH))
        self._by_name = {m.name: _MessageCodec(m) for m in self.db.messages}
        self._by_base = {m.frame_id: self._by_name[m.name] for m in self.db.messages}

    def __getitem__(self, name: str) -> _MessageCodec:
        return self._by_name[name]

    def frame(self, name: str, node: int, values: dict, t_s: float, *, cache: bool = False,
              in_range: bool = True, clip: bool = True) -> can.Message:
        mc = self._by_name[name]
        data = mc.encode(values, cache=cache, in_range=in_range, clip=clip)
        return can.Message(arbitration_id=mc.frame_id + node, data=data, is_extended_id=False,
                           timestamp=t_s, dlc=len(data))

    def decode(self, msg: can.Message) -> tuple[str, int, dict] | None:
        """(message name, node id, signals) or None for ids not in the DBC / bad frames."""
        fid = msg.arbitration_id
        base = ESTOP_ID if fid == ESTOP_ID else fid & 0x780
        mc = self._by_base.get(base)
        if mc is None or msg.is_extended_id or msg.is_error_frame or len(msg.data) != mc.length:
            return None
        try:
            values = mc.message.decode(bytes(msg.data), decode_choices=False)
        except Exception:  # noqa: BLE001 - a malformed frame is dropped like real firmware does
            return None
        return mc.name, (0 if base == ESTOP_ID else fid & 0x7F), values


# --------------------------------------------------------------------------- bus


class SimCanBus(VirtualBus):
    """The simulated devices' end of a python-can virtual channel.

    Same delivery as `VirtualBus` (every other bus on the channel gets the frame,
    timestamps preserved), but without `deepcopy` per receiver: the emulators build
    a fresh `can.Message` for every frame, so only the extra receivers get copies.
    """

    def __init__(self, channel: str):
        super().__init__(channel=channel, receive_own_messages=False, preserve_timestamps=True)
        self.sent = 0
        self._n_members = -1
        self._others: list = []

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if not self._open:
            self._check_if_open()
        channel = self.channel
        if len(channel) != self._n_members:  # a bus joined or left the channel
            self._others = [q for q in channel if q is not self.queue]
            self._n_members = len(channel)
        others = self._others
        msg.channel = self.channel_id
        msg.is_rx = True
        for q in others[:-1]:
            m = copy.copy(msg)
            m.data = bytearray(msg.data)
            self._put(q, m)
        if others:
            self._put(others[-1], msg)
        self.sent += 1

    @staticmethod
    def _put(q, msg: can.Message) -> None:
        # unbounded receiver queue, no thread blocked on it in the simulation: append to its
        # deque (what Queue.put does, minus the lock round trip); bounded ones: the real put
        if q.maxsize <= 0:
            q.queue.append(msg)
            if q.not_empty._waiters:
                with q.not_empty:
                    q.not_empty.notify()
        else:
            q.put_nowait(msg)

    def drain(self) -> list[can.Message]:
        """Every frame received so far (non-blocking)."""
        q = self.queue
        if not q.qsize():
            return []
        out = []
        while True:
            try:
                out.append(q.get_nowait())
            except Exception:  # queue.Empty
                return out


class SimHostBus(VirtualBus):
    """The host's end of a simulated channel: a python-can `VirtualBus` whose non-blocking
    `recv(0)` takes the next frame straight from its queue (no timeout loop, no per-frame
    debug logging) when no software filters are set; everything else is VirtualBus."""

    def __init__(self, channel: str):
        super().__init__(channel=channel, receive_own_messages=False, preserve_timestamps=True)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        if timeout == 0 and self._filters is None and self._open:
            dq = self.queue.queue
            if not dq:
                return None
            try:
                return dq.popleft()
            except IndexError:
                return None
        return super().recv(timeout)


# --------------------------------------------------------------------------- base

#: period of the status / data frames of a "quiet" node (10 Hz, like its heartbeat)
QUIET_PERIOD_S = 0.1


def device_rng(seed: int, name: str) -> np.random.Generator:
    """Independent, reproducible noise stream per device: SeedSequence(seed, crc32(name))."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), zlib.crc32(name.encode())]))


class _Noise:
    """Standard-normal samples drawn in blocks from a seeded Generator (fast, reproducible)."""

    def __init__(self, rng: np.random.Generator, block: int = 4096):
        self._rng = rng
        self._block = block
        self._buf: list[float] = []
        self._i = 0

    def __call__(self) -> float:
        if self._i >= len(self._buf):
            self._buf = self._rng.standard_normal(self._block).tolist()
            self._i = 0
        v = self._buf[self._i]
        self._i += 1
        return v


Sender = Callable[["Firmware", can.Message], None]


class Firmware:
    """Common part of a CAN node: node id, heartbeat, periodic service, tx through a sender.

    The sender is the simulated bench's tx path (fault injection, then the bus).
    `silent` makes the node stop sending and ignore frames (power loss / cut cable);
    `quiet` slows its status/data to 10 Hz (a powered device whose fixture is not mounted).
    """

    kind = "node"

    def __init__(self, name: str, node_id: int, codec: FrameCodec, send: Sender, *,
                 heartbeat_hz: float = 10.0):
        if not 1 <= int(node_id) <= 127:
            raise ValueError(f"device {name!r}: node id {node_id} outside 1..127")
        self.name = name
        self.node_id = int(node_id)
        self.codec = codec
        self._send = send
        #: the transmit path of this node's frames: tx(msg); the bench points it straight at
        #: the bus while no frame fault is armed for the node
        self.tx: Callable[[can.Message], None] = lambda msg: send(self, msg)
        self.heartbeat_period_s = 1.0 / heartbeat_hz
        self._next_hb_s: float | None = None
        self._hb_counter = 0
        self._hb_booted = False
        self.silent = False
        #: status / data only at QUIET_PERIOD_S (devices of fixtures not mounted, with
        #: `[sim] devices = "mounted"`): alive for the host's watches, at a fraction of the traffic
        self.quiet = False
        self.frames_sent = 0
        self.commands_received = 0

    # -- helpers
    def emit(self, name: str, values: dict, t_s: float, *, cache: bool = False, clip: bool = True) -> None:
        msg = self.codec.frame(name, self.node_id, values, t_s, cache=cache, clip=clip)
        self.frames_sent += 1
        self.tx(msg)

    def nmt_state(self) -> int:
        return NMT_OPERATIONAL

    def _service_heartbeat(self, t_s: float, tol_s: float) -> None:
        if self._next_hb_s is None or self._next_hb_s == -math.inf:
            self._next_hb_s = t_s
        if t_s + tol_s >= self._next_hb_s:
            state = self.nmt_state() if self._hb_booted else NMT_BOOT
            self._hb_booted = True
            self.emit("HEARTBEAT", {"hb_state": state, "hb_counter": self._hb_counter}, t_s, cache=True,
                      clip=False)
            self._hb_counter = (self._hb_counter + 1) & 0xFF
            self._next_hb_s += self.heartbeat_period_s
            if self._next_hb_s <= t_s + tol_s:  # a long pause (silent): don't burst
                self._next_hb_s = t_s + self.heartbeat_period_s

    # -- interface used by the bench
    def on_frame(self, name: str, values: dict, t_s: float) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def service(self, t_s: float, dt_s: float) -> None:  # pragma: no cover - interface
        raise NotImplementedError


# --------------------------------------------------------------------------- actuator


@dataclass
class ActuatorParams:
    """A lead-screw actuator's drive and mechanics (mm, s, A, N)."""

    node_id: int
    travel_mm: float = 200.0            # position of the high limit switch
    low_switch_mm: float = 0.0          # position of the low limit switch
    home: str = "low"                   # which switch homing seeks ("low" | "high")
    max_speed_mm_s: float = 20.0
    max_accel_mm_s2: float = 200.0
    backlash_mm: float = 0.05           # total lost motion between motor and nut
    home_speed_mm_s: float = 5.0
    home_backoff_mm: float = 1.0
    start_mm: float = 50.0              # true power-on position of the nut from the home switch
    hard_stop_mm: float = 2.0           # mechanical stops this far beyond each switch
    latency_s: float = 0.002            # command reception → effect
    status_hz: float = 100.0
    heartbeat_hz: float = 10.0
    amps_per_newton: float = 0.01       # motor current per newton of axial load
    moving_current_a: float = 0.15      # friction/viscous current while moving
    idle_current_a: float = 0.02
    overcurrent_a: float = 4.5
    overcurrent_time_s: float = 0.01
    stall_force_n: float = 400.0        # the motor stalls (loses steps) above this load
    following_error_mm: float = 0.5
    current_noise_a: float = 0.005
    #: watchdog on the host's HEARTBEAT (0x700 + host node; armed by the first one seen): missing
    #: this long while the drive moves (or when a motion command arrives) → ramp down to rest,
    #: fault COMMAND_TIMEOUT until RESET_FAULT. 0 turns it off.
    host_timeout_s: float = 0.5

    def __post_init__(self):
        for key in ("travel_mm", "max_speed_mm_s", "max_accel_mm_s2", "home_speed_mm_s", "status_hz"):
            if not getattr(self, key) > 0:
                raise ValueError(f"actuator node {self.node_id}: {key} must be > 0, got {getattr(self, key)}")
        if self.backlash_mm < 0:
            raise ValueError(f"actuator node {self.node_id}: backlash_mm must be >= 0")
        if not self.low_switch_mm < self.travel_mm:
            raise ValueError(f"actuator node {self.node_id}: low_switch_mm must be < travel_mm")
        if not self.low_switch_mm <= self.start_mm <= self.travel_mm:
            raise ValueError(f"actuator node {self.node_id}: start_mm {self.start_mm} outside the "
                             f"travel {self.low_switch_mm}..{self.travel_mm} mm")
        if not (math.isfinite(self.host_timeout_s) and self.host_timeout_s >= 0):
            raise ValueError(f"actuator node {self.node_id}: host_timeout_s must be finite and >= 0 "
                             f"(0 = watchdog off), got {self.host_timeout_s!r}")
        if self.home not in ("low", "high"):
            raise ValueError(f"actuator node {self.node_id}: home must be 'low' or 'high', got {self.home!r}")


class ActuatorFirmware(Firmware):
    """Lead-screw stepper drive on ACT_CMD/ACT_STATUS (0x200/0x280 + node).

    Coordinates: `motor_mm` is where the motor has driven the screw (the encoder,
    reported as act_position once homed); `nut_mm` is the nut/output (what the plant
    sees), lagging the motor by up to `backlash_mm` after a reversal (dead band).
    Both are absolute from the home switch; before homing act_position is relative
    to the power-on position.
    """

    kind = "actuator"

    def __init__(self, name: str, params: ActuatorParams, codec: FrameCodec, send: Sender,
                 rng: np.random.Generator):
        super().__init__(name, params.node_id, codec, send, heartbeat_hz=params.heartbeat_hz)
        self.p = params
        self.cmd_mm = float(params.start_mm)     # commanded profile position
        self.motor_mm = float(params.start_mm)
        self.nut_mm = float(params.start_mm)
        self.v_mm_s = 0.0
        self.origin_mm = float(params.start_mm)  # act_position = motor_mm - origin_mm
        self.enabled = False
        self.homed = False
        self.mode = "idle"                       # idle | move | jog | home
        self.target_mm = self.cmd_mm
        self.speed_mm_s = 0.0
        self.jog_v_mm_s = 0.0
        self.home_phase = 0
        self._home_target = 0.0
        self._home_side = params.home
        self._home_speed = params.home_speed_mm_s
        self._home_value = 0.0
        self.fault = FAULT_NONE
        self.load_n = 0.0
        self.extra_load_n = 0.0                  # fault injection: overcurrent
        self.jammed = False                      # fault injection: mechanical jam
        self.current_a = 0.0
        self._oc_time_s = 0.0
        self._pending: list[tuple[float, int, dict]] = []
        self._status_period_s = 1.0 / params.status_hz
        self._next_status_s: float | None = None
        self._noise = _Noise(rng)
        self.rejected_commands = 0
        self.last_seq = -1
        #: bench time of the last host HEARTBEAT seen (None: watchdog not armed yet)
        self.host_seen_s: float | None = None
        self.host_timeouts = 0
        #: the bench's scheduling: time of the last service() and when the next frame is due
        self.last_service_s: float | None = None
        self.next_due_s = -math.inf

    # -- switches
    @property
    def limit_low(self) -> bool:
        return self.motor_mm <= self.p.low_switch_mm

    @property
    def limit_high(self) -> bool:
        return self.motor_mm >= self.p.travel_mm

    @property
    def position_mm(self) -> float:
        return self.motor_mm - self.origin_mm

    @property
    def plant_position_mm(self) -> float:
        """The nut's true position in the coordinate the drive reports once homed at its
        configured home switch (0 there): what the plant is driven with."""
        return self.nut_mm - (self.p.low_switch_mm if self.p.home == "low" else self.p.travel_mm)

    @property
    def moving(self) -> bool:
        return self.mode != "idle" or abs(self.v_mm_s) > 1e-9

    # -- host watchdog
    def on_host_heartbeat(self, values: dict, t_s: float) -> None:
        """The host's HEARTBEAT arrived (the bench routes 0x700 + host node here): the watchdog
        is armed from the first one on; a node without power or cable (`silent`) sees none."""
        if self.silent:
            return
        self.host_seen_s = t_s

    def host_lost(self, t_s: float) -> bool:
        """The watchdog is armed and the host's heartbeat has been missing for > host_timeout_s."""
        seen = self.host_seen_s
        return seen is not None and self.p.host_timeout_s > 0 and t_s - seen > self.p.host_timeout_s

    def _host_timeout(self) -> None:
        """COMMAND_TIMEOUT: latch the fault and ramp down to rest at max_accel (the power stage stays
        on, holding the screw where it stops); motion is refused until RESET_FAULT."""
        self.fault = FAULT_COMMAND_TIMEOUT
        self.host_timeouts += 1
        if self.moving:
            self.mode = "stop"
        self._pending = [c for c in self._pending if c[1] not in (CMD_HOME, CMD_MOVE, CMD_JOG)]

    # -- commands
    def on_frame(self, name: str, values: dict, t_s: float) -> None:
        if self.silent:
            return
        if name == "ESTOP":
            if values["estop_active"]:
                self.trip(FAULT_ESTOP)
            return
        if name != "ACT_CMD":
            return
        self.commands_received += 1
        self._pending.append((t_s + self.p.latency_s, int(values["act_command"]), values))

    def reboot(self) -> None:
        """Power cycle: the drive forgets its homing, enable and fault; the position counter
        restarts at 0 where the screw is; the next heartbeat is BOOT."""
        self.enabled = False
        self.homed = False
        self.mode = "idle"
        self.v_mm_s = 0.0
        self.cmd_mm = self.motor_mm
        self.origin_mm = self.motor_mm
        self.fault = FAULT_NONE
        self.host_seen_s = None          # the watchdog re-arms on the next host heartbeat
        self._pending.clear()
        self._hb_booted = False
        self._next_hb_s = None
        self.next_due_s = -math.inf

    def trip(self, code: int) -> None:
        """Latch a fault: stop dead, disable the drive (holding brake)."""
        self.fault = code
        self.enabled = False
        self.mode = "idle"
        self.v_mm_s = 0.0
        self.cmd_mm = self.motor_mm

    def _apply(self, cmd: int, values: dict) -> None:
        self.last_seq = int(values["act_seq"])
        if cmd == CMD_NOP:
            return
        if cmd == CMD_RESET_FAULT:
            self.fault = FAULT_NONE
            return
        if cmd == CMD_DISABLE:
            self.enabled = False
            self.mode = "idle"
            self.v_mm_s = 0.0
            self.cmd_mm = self.motor_mm
            return
        if cmd == CMD_STOP:
            if self.mode != "idle":
                self.mode = "stop"
            return
        if self.fault:
            self.rejected_commands += 1
            return
        if cmd in (CMD_HOME, CMD_MOVE, CMD_JOG) and self.last_service_s is not None \
                and self.host_lost(self.last_service_s):
            self.rejected_commands += 1
            self._host_timeout()
            return
        if cmd == CMD_ENABLE:
            self.enabled = True
            self.cmd_mm = self.motor_mm
            return
        if not self.enabled:
            self.rejected_commands += 1
            return
        speed = abs(float(values["act_speed"]))
        if cmd == CMD_HOME:
            # toward the home switch at |act_speed| (sign: - low, + high; 0: the configured side),
            # the position there becomes act_target_position
            v = float(values["act_speed"])
            self._home_side = self.p.home if v == 0 else ("low" if v < 0 else "high")
            self._home_speed = min(abs(v), self.p.max_speed_mm_s) if v != 0 else self.p.home_speed_mm_s
            self._home_value = float(values["act_target_position"])
            self.homed = False
            self.mode = "home"
            self.home_phase = 0
        elif cmd == CMD_MOVE:
            if not self.homed:
                self.trip(FAULT_NOT_HOMED)
                return
            self.mode = "move"
            self.target_mm = float(values["act_target_position"]) + self.origin_mm
            self.speed_mm_s = min(speed if speed > 0 else self.p.max_speed_mm_s, self.p.max_speed_mm_s)
        elif cmd == CMD_JOG:
            v = float(values["act_speed"])
            self.mode = "jog"
            self.jog_v_mm_s = math.copysign(min(abs(v), self.p.max_speed_mm_s), v)

    # -- motion
    def _profile_step(self, dt: float) -> None:
        """Advance the commanded position one tick along a trapezoidal profile."""
        a = self.p.max_accel_mm_s2
        dv = a * dt
        v = self.v_mm_s
        if self.mode == "move" or (self.mode == "home" and self.home_phase == 1):
            target = self.target_mm if self.mode == "move" else self._home_target
            vmax = self.speed_mm_s if self.mode == "move" else self._home_speed
            e = target - self.cmd_mm
            if abs(e) <= 1e-9 and abs(v) <= dv:
                self.cmd_mm, self.v_mm_s = target, 0.0
                self._arrived()
                return
            # fastest v_new from which we can still stop at the target: this tick's travel
            # (v + v_new) dt / 2 plus the braking distance v_new^2 / 2a must fit in |e|
            sv = v if e > 0 else -v
            h = 0.5 * a * dt
            rem = abs(e) - 0.5 * sv * dt
            v_stop = -h + math.sqrt(h * h + 2.0 * a * rem) if rem > 0 else 0.0
            v_des = math.copysign(min(vmax, v_stop), e)
            v_new = min(max(v_des, v - dv), v + dv)
            step = 0.5 * (v + v_new) * dt
            if (e > 0 and step >= e) or (e < 0 and step <= e) or (abs(e) < 1e-6 and abs(v_new) <= dv):
                self.cmd_mm, self.v_mm_s = target, 0.0
                self._arrived()
                return
            self.cmd_mm += step
            self.v_mm_s = v_new
            return
        if self.mode in ("jog", "home"):
            v_des = self.jog_v_mm_s if self.mode == "jog" else self._home_velocity()
        else:  # stop / idle: decelerate to rest
            v_des = 0.0
        v_new = min(max(v_des, v - dv), v + dv)
        self.cmd_mm += 0.5 * (v + v_new) * dt
        self.v_mm_s = v_new
        if self.mode == "stop" and v_new == 0.0:
            self.mode = "idle"

    def _home_velocity(self) -> float:
        # phase 0: seek the home switch; phase 2: slow re-approach (phase 1 = back off, a move)
        v = self._home_speed if self.home_phase == 0 else self._home_speed / 4.0
        return -v if self._home_side == "low" else v

    def _arrived(self) -> None:
        if self.mode == "home" and self.home_phase == 1:
            self.home_phase = 2
        else:
            self.mode = "idle"

    def _check_switches(self) -> None:
        if self.mode == "home":
            low = self._home_side == "low"
            if self.home_phase in (0, 2) and (self.limit_low if low else self.limit_high):
                self.v_mm_s = 0.0
                switch = self.p.low_switch_mm if low else self.p.travel_mm
                self.motor_mm = self.cmd_mm = switch
                if self.home_phase == 0:
                    self.home_phase = 1
                    self._home_target = switch + (self.p.home_backoff_mm if low else -self.p.home_backoff_mm)
                else:
                    self.origin_mm = switch - self._home_value
                    self.homed = True
                    self.mode = "idle"
            return
        going_low = self.v_mm_s < 0 or self.mode == "jog" and self.jog_v_mm_s < 0
        going_high = self.v_mm_s > 0 or self.mode == "jog" and self.jog_v_mm_s > 0
        if (self.limit_low and going_low) or (self.limit_high and going_high):
            self.trip(FAULT_LIMIT_HIT)

    def service(self, t_s: float, dt_s: float) -> None:
        """Apply due commands, integrate the motion over `dt_s`, emit frames due at `t_s`.

        The bench calls this every tick while moving (or with commands pending), else only
        when `next_due_s` has come (the next status / heartbeat): dt_s is the time since
        the previous call."""
        self.last_service_s = t_s
        if self._pending:
            due = [c for c in self._pending if c[0] <= t_s + 1e-12]
            if due:
                self._pending = [c for c in self._pending if c[0] > t_s + 1e-12]
                for _, cmd, values in due:
                    self._apply(cmd, values)
        p = self.p
        if not self.enabled:
            # power stage off: nothing moves, no current; only the periodic frames
            self.current_a = 0.0
            self._oc_time_s = 0.0
            self._periodic(t_s, dt_s)
            return
        if self.fault != FAULT_COMMAND_TIMEOUT and self.host_seen_s is not None and self.moving \
                and self.host_lost(t_s):
            self._host_timeout()
        if self.mode != "idle":
            self._profile_step(dt_s)
            lo, hi = p.low_switch_mm - p.hard_stop_mm, p.travel_mm + p.hard_stop_mm
            self.cmd_mm = min(max(self.cmd_mm, lo), hi)
            load = self.load_n + self.extra_load_n
            if self.jammed or abs(load) > p.stall_force_n:
                pass  # the motor stalls: the profile runs on, the screw does not
            else:
                self.motor_mm = self.cmd_mm
            if abs(self.cmd_mm - self.motor_mm) > p.following_error_mm:
                self.trip(FAULT_FOLLOWING_ERROR)
            else:
                self._check_switches()
        # backlash dead band between motor and nut
        half = 0.5 * p.backlash_mm
        if self.motor_mm - self.nut_mm > half:
            self.nut_mm = self.motor_mm - half
        elif self.nut_mm - self.motor_mm > half:
            self.nut_mm = self.motor_mm + half
        # motor current: load (holding torque even at rest while enabled) + friction when moving
        v = self.v_mm_s
        i = p.amps_per_newton * (self.load_n + self.extra_load_n) + p.idle_current_a
        if v > 1e-9:
            i += p.moving_current_a
        elif v < -1e-9:
            i -= p.moving_current_a
        self.current_a = i
        if i > p.overcurrent_a or i < -p.overcurrent_a:
            self._oc_time_s += dt_s
            if self._oc_time_s >= p.overcurrent_time_s - 1e-12:
                self.trip(FAULT_OVERCURRENT)
        else:
            self._oc_time_s = 0.0
        self._periodic(t_s, dt_s)

    def _periodic(self, t_s: float, dt_s: float) -> None:
        if self.silent:
            self.next_due_s = t_s + self._status_period_s
            return
        if self._next_status_s is None:
            self._next_status_s = t_s
        if t_s + 0.5 * dt_s >= self._next_status_s:
            period = QUIET_PERIOD_S if self.quiet else self._status_period_s
            self._next_status_s += period
            if self._next_status_s <= t_s + 0.5 * dt_s:
                self._next_status_s = t_s + period
            self.emit_status(t_s)
        self._service_heartbeat(t_s, 0.5 * dt_s)
        self.next_due_s = min(self._next_status_s, self._next_hb_s)

    def status_values(self) -> dict:
        pos = min(max(round(self.motor_mm - self.origin_mm, 3), -1000.0), 1000.0)
        return {
            "act_position": pos,
            "act_velocity": min(max(round(self.v_mm_s, 2), -300.0), 300.0),
            "act_current": self._current_reading(),
            "act_enabled": int(self.enabled),
            "act_homed": int(self.homed),
            "act_moving": int(self.moving),
            "act_limit_low": int(self.limit_low),
            "act_limit_high": int(self.limit_high),
            "act_fault": self.fault,
        }

    def _current_reading(self) -> float:
        """The drive's current sense: true current + noise, in 0.04 A steps, clipped to the DBC."""
        i = self.current_a
        if self.enabled:
            i += self.p.current_noise_a * self._noise()
        return min(max(round(i / 0.04), -128), 127) * 0.04

    def emit_status(self, t_s: float) -> None:
        # every value is within the DBC range by construction (the config bounds travel and speed)
        self.emit("ACT_STATUS", self.status_values(), t_s, cache=not self.moving, clip=False)


# --------------------------------------------------------------------------- force sensor


@dataclass
class ForceParams:
    """A bridge amplifier on a load cell or the cable-tension sensor."""

    node_id: int
    gain_n_per_count: float = 1e-4      # newtons = gain * counts + offset (the config's calibration)
    offset_n: float = 0.0
    noise_n: float = 0.002              # RMS noise of the reading (keep >= ~1 count: frozen counts
    #                                     are what the drivers' stuck-sensor check trips on)
    overload_n: float = 50.0            # |F| above this sets force_overload
    rate_hz: float = 500.0
    heartbeat_hz: float = 10.0
    latency_s: float = 0.001
    tare_samples: int = 16

    def __post_init__(self):
        if self.gain_n_per_count == 0 or not math.isfinite(self.gain_n_per_count):
            raise ValueError(f"force node {self.node_id}: gain_n_per_count must be finite and non-zero")
        if not self.rate_hz > 0:
            raise ValueError(f"force node {self.node_id}: rate_hz must be > 0")
        if not (math.isfinite(self.noise_n) and self.noise_n >= 0):
            raise ValueError(f"force node {self.node_id}: noise_n must be finite and >= 0, "
                             f"got {self.noise_n!r}")


COUNTS_MIN, COUNTS_MAX = -(1 << 23), (1 << 23) - 1


class ForceSensorFirmware(Firmware):
    """FORCE_DATA (0x300 + node) at `rate_hz`; FORCE_CMD (0x400 + node) TARE/RESET/SET_RATE."""

    kind = "force"

    def __init__(self, name: str, params: ForceParams, codec: FrameCodec, send: Sender,
                 rng: np.random.Generator):
        super().__init__(name, params.node_id, codec, send, heartbeat_hz=params.heartbeat_hz)
        self.p = params
        self.true_force_n = 0.0
        self.extra_force_n = 0.0     # fault injection: overload spike
        self.stuck_counts: int | None = None
        self.tare_counts = 0
        self.tared = False
        self.seq = 0
        self.counts = 0
        self.overload = False
        self.adc_error = False
        self._recent: deque[int] = deque(maxlen=params.tare_samples)
        self._pending: list[tuple[float, dict]] = []
        self._period_s = 1.0 / params.rate_hz
        self._next_s: float | None = None
        self._next_hb_s = -math.inf
        self.next_due_s = -math.inf
        self._noise = _Noise(rng)
        # hot path: the cantools encoder of FORCE_DATA and a reused signal dict
        mc = codec["FORCE_DATA"]
        self._encode = mc.fast_encode
        self._data_id = mc.frame_id + self.node_id
        self._data_len = mc.length
        self._values: dict[str, int] = {}

    def on_frame(self, name: str, values: dict, t_s: float) -> None:
        if self.silent or name != "FORCE_CMD":
            return
        self.commands_received += 1
        self._pending.append((t_s + self.p.latency_s, values))

    def _apply(self, values: dict) -> None:
        cmd = int(values["force_command"])
        if cmd == FCMD_TARE:
            if self._recent:
                self.tare_counts = int(round(sum(self._recent) / len(self._recent)))
            self.tared = True
        elif cmd == FCMD_RESET:
            self.tare_counts = 0
            self.tared = False
            self.seq = 0
            self.stuck_counts = None
        elif cmd == FCMD_SET_RATE:
            rate = float(values["force_rate"])
            if rate > 0:
                self._period_s = 1.0 / rate

    def reboot(self) -> None:
        """Power cycle: tare and rate back to defaults, seq from 0, the next heartbeat is BOOT."""
        self.tare_counts = 0
        self.tared = False
        self.seq = 0
        self._period_s = 1.0 / self.p.rate_hz
        self._pending.clear()
        self._hb_booted = False
        self._next_hb_s = -math.inf
        self.next_due_s = -math.inf

    def raw_counts(self) -> int:
        """One ADC conversion: counts = round((F_true + noise - offset) / gain), saturating."""
        p = self.p
        f = self.true_force_n + self.extra_force_n + p.noise_n * self._noise()
        if not -1e300 < f < 1e300:  # NaN / inf from the plant: a broken bridge → ADC error
            self.overload = False
            self.adc_error = True
            return 0
        c = round((f - p.offset_n) / p.gain_n_per_count)
        self.overload = f > p.overload_n or f < -p.overload_n
        if COUNTS_MIN <= c <= COUNTS_MAX:
            self.adc_error = False
            return c
        self.adc_error = True
        return COUNTS_MAX if c > 0 else COUNTS_MIN

    def service(self, t_s: float, dt_s: float) -> None:
        if self._pending:
            due = [c for c in self._pending if c[0] <= t_s + 1e-12]
            if due:
                self._pending = [c for c in self._pending if c[0] > t_s + 1e-12]
                for _, values in due:
                    self._apply(values)
        if self.silent:
            self.next_due_s = t_s + self._period_s
            return
        half = 0.5 * dt_s
        nxt = self._next_s
        if nxt is None:
            nxt = t_s
        if t_s + half >= nxt:
            period = QUIET_PERIOD_S if self.quiet else self._period_s
            nxt += period
            if nxt <= t_s + half:
                nxt = t_s + period
            raw = self.raw_counts()
            if self.stuck_counts is not None:
                raw = self.stuck_counts
            self._recent.append(raw)
            c = raw - self.tare_counts
            c = COUNTS_MAX if c > COUNTS_MAX else COUNTS_MIN if c < COUNTS_MIN else c
            self.counts = c
            v = self._values
            v["force_counts"] = c
            v["force_seq"] = self.seq
            v["force_overload"] = 1 if self.overload else 0
            v["force_adc_error"] = 1 if self.adc_error else 0
            v["force_tared"] = 1 if self.tared else 0
            self.frames_sent += 1
            self.tx(can.Message(arbitration_id=self._data_id, data=self._encode(v),
                                         is_extended_id=False, timestamp=t_s, dlc=self._data_len))
            self.seq = (self.seq + 1) & 0xFF
        self._next_s = nxt
        if t_s + half >= self._next_hb_s:
            self._service_heartbeat(t_s, half)
        self.next_due_s = min(nxt, self._next_hb_s)


@dataclass
class FirmwareSet:
    """All emulated CAN nodes of one bench, by device name."""

    actuators: dict[str, ActuatorFirmware] = field(default_factory=dict)
    forces: dict[str, ForceSensorFirmware] = field(default_factory=dict)

    def all(self) -> Iterable[Firmware]:
        yield from self.actuators.values()
        yield from self.forces.values()
