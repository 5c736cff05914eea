"""Emulated lead-screw stepper drive (ACT_CMD / ACT_STATUS)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np

from drivers import limits as L
from drivers.sim.firmware.codec import (
    CMD_DISABLE,
    CMD_ENABLE,
    CMD_HOME,
    CMD_JOG,
    CMD_MOVE,
    CMD_NOP,
    CMD_RESET_FAULT,
    CMD_STOP,
    FAULT_COMMAND_TIMEOUT,
    FAULT_ESTOP,
    FAULT_FOLLOWING_ERROR,
    FAULT_LIMIT_HIT,
    FAULT_NONE,
    FAULT_NOT_HOMED,
    FAULT_OVERCURRENT,
    FrameCodec,
)
from drivers.sim.firmware.node import QUIET_PERIOD_S, Firmware, Sender, _Noise
from models.schema import Invalid

__all__ = ["ActuatorFirmware", "ActuatorParams"]


@dataclass
class ActuatorParams:
    """A lead-screw actuator's drive and mechanics (mm, s, A, N)."""

    node_id: int
    travel_mm: Annotated[float, L.Range(0.0, 2 * L.PROTOCOL_POSITION_MM, lo_open=True, unit="mm")] = 200.0
    low_switch_mm: Annotated[float, L.POSITION_MM] = 0.0   # position of the low limit switch
    home: Literal["low", "high"] = "low"                 # which switch homing seeks
    max_speed_mm_s: Annotated[float, L.SPEED_MM_S] = 20.0
    max_accel_mm_s2: Annotated[float, L.ACCEL_MM_S2] = 200.0
    backlash_mm: Annotated[float, L.Range(0.0, 10.0, unit="mm")] = 0.05   # lost motion motor ↔ nut
    home_speed_mm_s: Annotated[float, L.SPEED_MM_S] = 5.0
    home_backoff_mm: Annotated[float, L.Range(0.0, 100.0, unit="mm")] = 1.0
    start_mm: Annotated[float, L.POSITION_MM] = 50.0      # true power-on position of the nut from home
    hard_stop_mm: Annotated[float, L.Range(0.0, 100.0, unit="mm")] = 2.0   # stops this far beyond a switch
    latency_s: Annotated[float, L.LATENCY_S] = 0.002       # command reception → effect
    status_hz: Annotated[float, L.STATUS_RATE_HZ] = 100.0
    heartbeat_hz: Annotated[float, L.DEVICE_RATE_HZ] = 10.0
    amps_per_newton: Annotated[float, L.Range(0.0, 10.0)] = 0.01   # motor current per newton of load
    moving_current_a: Annotated[float, L.CURRENT_A] = 0.15   # friction current moving
    idle_current_a: Annotated[float, L.CURRENT_A] = 0.02
    overcurrent_a: Annotated[float, L.CURRENT_LIMIT_A] = 4.5
    overcurrent_time_s: Annotated[float, L.TIMEOUT_S] = 0.01
    stall_force_n: Annotated[float, L.FORCE_LIMIT_N] = 400.0   # the motor stalls (loses steps) above
    following_error_mm: Annotated[float, L.Range(0.0, 1000.0, lo_open=True, unit="mm")] = 0.5
    current_noise_a: Annotated[float, L.Range(0.0, 10.0, unit="A")] = 0.005
    #: watchdog on the host's HEARTBEAT (0x700 + host node; armed by the first one seen): missing
    #: this long while the drive moves (or when a motion command arrives) → ramp down to rest,
    #: fault COMMAND_TIMEOUT until RESET_FAULT. 0 turns it off.
    host_timeout_s: Annotated[float, L.TIMEOUT_OR_OFF_S] = 0.5

    def __post_init__(self):
        if not self.low_switch_mm < self.travel_mm:
            raise Invalid("low_switch_mm", f"must be < travel_mm = {self.travel_mm:g}, got "
                                           f"{self.low_switch_mm:g}")
        if not self.low_switch_mm <= self.start_mm <= self.travel_mm:
            raise Invalid("start_mm", f"{self.start_mm} outside the travel {self.low_switch_mm}.."
                                      f"{self.travel_mm} mm")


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
        #: act_seq of the newest command executed (None: none since power-on), and the commands
        #: ignored as older than it (docs/firmware.md "Command sequence")
        self.seq_ref: int | None = None
        self.stale_commands = 0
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
        self.seq_ref = None              # no command executed since power-on
        self._pending.clear()
        self._hb_booted = False
        self._next_hb_s = -math.inf
        self.next_due_s = -math.inf

    def trip(self, code: int) -> None:
        """Latch a fault: stop dead, disable the drive (holding brake)."""
        self.fault = code
        self.enabled = False
        self.mode = "idle"
        self.v_mm_s = 0.0
        self.cmd_mm = self.motor_mm

    def _in_sequence(self, cmd: int, seq: int) -> bool:
        """The command sequence (docs/firmware.md): act_seq 0 starts a host session; otherwise a
        command is newer than the newest one executed when (seq − ref) mod 256 is in 1…127. An older
        (or repeated) one was issued before a command already executed: STOP and DISABLE still act
        (stopping is never refused), any other is ignored."""
        ref = self.seq_ref
        if seq == 0 or ref is None or 0 < (seq - ref) % 256 < 128:
            self.seq_ref = seq
            return True
        if cmd in (CMD_STOP, CMD_DISABLE):
            return True
        self.stale_commands += 1
        return False

    def _apply(self, cmd: int, values: dict) -> None:
        seq = int(values["act_seq"])
        if not self._in_sequence(cmd, seq):
            return
        self.last_seq = seq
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
