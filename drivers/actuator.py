"""Lead-screw actuator over CAN (ACT_CMD 0x200+node, ACT_STATUS 0x280+node, HEARTBEAT 0x700+node).

Commands are checked on the host BEFORE they leave (`LimitError` with the
limit, the value and the config key): soft travel limits, speed limit, homed and
enabled. The motion commands (enable, home, move_to, jog) are refused while the
safety layer is tripped; stop and disable always go out. Status frames
(≥ 100 Hz) decode to `ActuatorState`; a non-zero fault code trips the safety
layer ("device"). Once homed, a jog never leaves the soft travel limits: STOP is
sent when the position plus the stopping distance (one status period of travel
plus the braking distance v²/2a of the configured ramp) reaches a limit.

Every command carries ``act_seq``: 0 for the first command after the driver opened (a new host
session), then 1…255 and round again (0 skipped). The firmware ignores a command issued before one it
has already executed (docs/firmware.md "Command sequence"), so a late MOVE never restarts a drive that
got the STOP sent after it. After a trip the safety layer confirms the stop from ACT_STATUS and
escalates (STOP again, the ESTOP broadcast, the host HEARTBEAT off: drivers/stop_confirm.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

from common.errors import LimitError, SafetyFault
from drivers.can_link import CanLink
from drivers.config import ActuatorConfig
from drivers.node import CanNode
from drivers.stop_confirm import Drive, Stage

#: what a fault code means for the operator, where the name alone does not say it
FAULT_HINTS = {
    "COMMAND_TIMEOUT": "the drive stopped itself because the host's HEARTBEAT (0x700 + [bench] host_node) "
                       "was missing longer than its watchdog timeout (bus link cut, or the host stalled); "
                       "check the link, then reset the fault (reset_fault(), or `bench devices --config "
                       "FILE --reset-faults`) before moving again",
    "ESTOP": "latched by an ESTOP frame (the e-stop, or the host's stop escalation after a drive it could "
             "not see stop: docs/faults.md); release the e-stop, then reset the drives' faults "
             "(`bench devices --config FILE --reset-faults`)",
    "FOLLOWING_ERROR": "the motor lost steps: a stall (the axial load exceeded the drive's force capacity, "
                       "[actuators.NAME] max_force_n) or a jammed screw; remove the load, then "
                       "reset_fault() and home again",
}


class ActuatorState(NamedTuple):
    """One ACT_STATUS sample, stamped with the bench clock (s)."""

    t_s: float
    position_mm: float
    velocity_mm_s: float
    current_a: float
    enabled: bool
    homed: bool
    moving: bool
    limit_low: bool
    limit_high: bool
    fault: int

    def as_dict(self) -> dict[str, Any]:
        return self._asdict()


class Actuator(CanNode):
    kind = "actuator"

    def __init__(self, config: ActuatorConfig, link: CanLink, rig: Any):
        super().__init__(config.name, config, link, rig)
        self._init_motion(config)
        self._seq = -1   # the first command carries 0: a new host session (docs/firmware.md)
        self._cmd_codes = {v: k for k, v in self.codec.choices("ACT_CMD", "act_command").items()}
        self.fault_names = self.codec.choices("ACT_STATUS", "act_fault")
        link.register(self.codec.frame_id("ACT_STATUS", self.node), "ACT_STATUS", self._on_status, self.stats)
        rig.safety.watch(self.name, self.describe_short(), config.data_timeout_s,
                         lambda: None if self.state is None else self.state.t_s,
                         hint="its position is unknown; check the bus load and the node",
                         kind="device", lost="status lost (no ACT_STATUS)")
        self._track_drive((Stage("restop", self._restop), Stage("estop", self.broadcast_estop),
                           Stage("heartbeat_off", self._heartbeat_off)))

    def _init_motion(self, config: ActuatorConfig) -> None:
        """Limits, topic, the latest status and command, the jog (any wire protocol)."""
        lo, hi = config.travel_mm
        self.limits_mm: tuple[float, float] = (float(lo), float(hi))
        self.max_speed_mm_s: float = config.max_speed_mm_s
        self.max_accel_mm_s2: float = config.max_accel_mm_s2
        self.role = config.role
        self.topic = f"/actuators/{self.name}/state"
        #: latest status (None until the first status arrives)
        self.state: ActuatorState | None = None
        self.status_count = 0
        self.first_status_t: float | None = None
        self.target_mm: float | None = None
        self.last_command: str | None = None
        self.last_command_t: float = -math.inf
        self._jog_velocity = 0.0
        self._settle_s = 2.0 / config.status_rate_hz
        #: bench time of the latest motion command (ENABLE, HOME, MOVE, JOG; None: none yet)
        self.last_motion_t: float | None = None

    def _track_drive(self, stages: tuple[Stage, ...]) -> None:
        """Register with the safety layer's stop confirmation (every protocol; the last stage: the
        host's heartbeat off, which the drive's own watchdog of ``host_timeout_s`` acts on)."""
        c = self.config
        #: what the stop confirmation knows of this drive (its watchdog_s is 0 when it has none)
        self.stop_drive = Drive(
            self.name, self.bus, self._motion, self.braking_time_s, self._restop, stages,
            max_speed_mm_s=c.max_speed_mm_s, watchdog_s=c.host_timeout_s,
            last_motion_t=lambda: self.last_motion_t)
        self.rig.safety.track_drive(self.stop_drive)

    def _restop(self, reason: str) -> None:
        self.stop(reason=reason)

    def _heartbeat_off(self, reason: str) -> None:
        """The last escalation stage: the host stops its HEARTBEAT on every bus (until the rig reopens)."""
        self.rig.host_heartbeat.stop()

    # ------------------------------------------------------------------ commands
    def enable(self) -> None:
        """Power the stage (ENABLE)."""
        self._refuse_if_faulted("ENABLE")
        self._send("ENABLE", motion=True)

    def disable(self) -> None:
        """Power down the stage (DISABLE); always allowed."""
        self._send("DISABLE", motion=False)

    def home(self) -> None:
        """Travel to the home limit switch ([actuators.X] home = low|high) at home_speed_mm_s."""
        self._refuse_if_faulted("HOME")
        self._require_enabled("home")
        sign = -1.0 if self.config.home == "low" else 1.0
        self._send("HOME", 0.0, sign * self.config.home_speed_mm_s, motion=True)

    def move_to(self, position_mm: float, speed_mm_s: float) -> None:
        """Move to `position_mm` (from the home switch) at `speed_mm_s` (> 0, ≤ max_speed_mm_s).

        Raises LimitError before anything is sent when the target is outside the soft
        travel limits, the speed is out of range, or the actuator is not homed/enabled.
        """
        self._refuse_if_faulted("MOVE")
        self.check_move(position_mm, speed_mm_s)
        self._require_enabled("move_to")
        if self.config.require_homed and not (self.state is not None and self.state.homed):
            raise LimitError(
                f"actuator {self.name!r}: not homed; call home() first "
                f"([actuators.{self.name}] require_homed = true)"
            )
        self._send("MOVE", float(position_mm), abs(float(speed_mm_s)), motion=True)
        self.target_mm = float(position_mm)

    def check_move(self, position_mm: float, speed_mm_s: float) -> None:
        """The static checks of move_to (soft travel limits, speed limit), without sending: for dry runs."""
        lo, hi = self.limits_mm
        if not (isinstance(position_mm, int | float) and math.isfinite(position_mm)):
            raise LimitError(
                f"actuator {self.name!r}: target position {position_mm!r} mm is not a finite number"
            )
        if not lo <= position_mm <= hi:
            raise LimitError(
                f"actuator {self.name!r}: target {position_mm:.3f} mm is outside the soft travel limits "
                f"[{lo:g}, {hi:g}] mm ([actuators.{self.name}] travel_mm)"
            )
        self._check_speed(speed_mm_s, "move speed", positive=True)

    def jog(self, velocity_mm_s: float) -> None:
        """Move at a signed velocity until stop(); once homed the jog stops inside the soft travel limits.

        Refused (LimitError) when homed and the stopping distance at this velocity would
        already reach the limit in the direction of the jog.
        """
        self._check_jog(velocity_mm_s, lambda st: st.homed)
        self._send("JOG", 0.0, float(velocity_mm_s), motion=True)
        self._jog_velocity = float(velocity_mm_s)
        self.target_mm = None

    def _check_jog(self, velocity_mm_s: float, homed: Callable[[ActuatorState], bool]) -> None:
        """The checks of jog before anything is sent: safety layer, speed, enabled, and once homed
        (``homed(state)``) the room to stop inside the soft travel limits."""
        self._refuse_if_faulted("JOG")
        self._check_speed(velocity_mm_s, "jog velocity", positive=False)
        self._require_enabled("jog")
        st = self.state
        lo, hi = self.limits_mm
        if st is not None and homed(st) and velocity_mm_s:
            ahead = math.copysign(self.stopping_distance_mm(velocity_mm_s), velocity_mm_s)
            end = st.position_mm + ahead
            if velocity_mm_s > 0 and end >= hi or velocity_mm_s < 0 and end <= lo:
                raise LimitError(
                    f"actuator {self.name!r}: at {st.position_mm:.3f} mm, a jog at {velocity_mm_s:g} mm/s "
                    f"would leave the soft travel limits [{lo:g}, {hi:g}] mm (stopping distance "
                    f"{abs(ahead):.3f} mm; [actuators.{self.name}] travel_mm)"
                )

    def _stop_jog_at_soft_limit(self, st: ActuatorState, homed: bool) -> None:
        """On a new status while jogging (and homed): STOP when the stopping distance reaches a limit."""
        jv = self._jog_velocity
        if jv and homed:
            lo, hi = self.limits_mm
            ahead = math.copysign(self.stopping_distance_mm(max(abs(jv), abs(st.velocity_mm_s))), jv)
            if jv > 0 and st.position_mm + ahead >= hi or jv < 0 and st.position_mm + ahead <= lo:
                self.stop(reason=f"soft travel limit [{lo:g}, {hi:g}] mm reached while jogging")

    def stopping_distance_mm(self, velocity_mm_s: float) -> float:
        """Travel after a STOP decided on the latest status: one status period at |v| plus v²/2a.

        The period is the longer of the configured and the measured ACT_STATUS period.
        """
        v = abs(float(velocity_mm_s))
        return v * self.status_period_s + v * v / (2.0 * self.max_accel_mm_s2)

    @property
    def status_period_s(self) -> float:
        """The longer of the configured and the measured status period (s)."""
        period = 1.0 / self.config.status_rate_hz
        measured = self.status_rate_hz
        return max(period, 1.0 / measured) if measured else period

    def stop(self, reason: str | None = None) -> None:
        """STOP (ramp down to rest); always allowed, also while the safety layer is tripped."""
        self._jog_velocity = 0.0
        self._send("STOP", motion=False, reason=reason)

    def broadcast_estop(self, reason: str | None = None) -> None:
        """ESTOP (estop_active = 1, source = the host node) on this actuator's bus: every drive on
        the bus stops and latches fault ESTOP. Sent by the safety layer when a STOP went unheeded."""
        msg = self.codec.encode("ESTOP", None, {"estop_active": 1,
                                                "estop_source": self.rig.config.host_node})
        t = self.clock.now()
        if self.hub.subscribers:
            self.hub.emit("command", "/commands", t, {"t_s": t, "device": f"bus:{self.bus}",
                                                      "command": "ESTOP", "setpoints": {},
                                                      "reason": reason or "estop"})
        self.link.send(msg)

    def braking_time_s(self, velocity_mm_s: float) -> float:
        """Time to come to rest from `velocity_mm_s` at the configured ramp, plus two status periods
        (the status that shows it at rest; the measured period when the drive reports slower)."""
        return abs(float(velocity_mm_s)) / self.max_accel_mm_s2 + 2.0 * self.status_period_s

    def _motion(self) -> tuple[float, bool, float] | None:
        st = self.state
        return None if st is None else (st.t_s, st.moving, st.velocity_mm_s)

    def reset_fault(self) -> None:
        """RESET_FAULT: clear the firmware's fault code."""
        self._send("RESET_FAULT", motion=False)

    def on_clear_faults(self) -> None:
        """Called by `Rig.clear_faults()` after the safety layer is cleared: nothing to send for a
        bench-protocol drive (its fault code clears with `reset_fault()`)."""

    # ------------------------------------------------------------------ queries
    @property
    def jogging(self) -> bool:
        """A jog is in progress (False again after stop() or the soft-limit stop)."""
        return self._jog_velocity != 0.0

    def idle(self) -> bool:
        """True when a status newer than the last command (+ two status periods) reports not moving."""
        st = self.state
        return st is not None and not st.moving and st.t_s >= self.last_command_t + self._settle_s

    def at_target(self, tolerance_mm: float | None = None) -> bool:
        """Idle and within tolerance of the last move_to target."""
        st = self.state
        if self.target_mm is None or st is None or not self.idle():
            return False
        tol = self.config.position_tolerance_mm if tolerance_mm is None else tolerance_mm
        return abs(st.position_mm - self.target_mm) <= tol

    def wait_idle(self, timeout_s: float) -> bool:
        """Let time pass (rig.wait_until) until idle(); False on timeout."""
        return self.rig.wait_until(self.idle, timeout_s)

    def estimate_move_s(self, position_mm: float, speed_mm_s: float) -> float:
        """Duration of a trapezoidal move from the current (or lower-limit) position."""
        start = self.state.position_mm if self.state is not None else self.limits_mm[0]
        d = abs(position_mm - start)
        v = min(abs(speed_mm_s), self.max_speed_mm_s)
        a = self.max_accel_mm_s2
        if v <= 0:
            return math.inf
        if d < v * v / a:
            return 2.0 * math.sqrt(d / a)
        return d / v + v / a

    @property
    def status_rate_hz(self) -> float | None:
        """Measured ACT_STATUS rate since the first status (None with fewer than two)."""
        st, t0 = self.state, self.first_status_t
        if self.status_count < 2 or st is None or t0 is None or st.t_s <= t0:
            return None
        return (self.status_count - 1) / (st.t_s - t0)

    @property
    def fault_name(self) -> str:
        return "-" if self.state is None else self.fault_names.get(self.state.fault, str(self.state.fault))

    # ------------------------------------------------------------------ internals
    def _check_speed(self, v: float, what: str, *, positive: bool) -> None:
        if not (isinstance(v, int | float) and math.isfinite(v)):
            raise LimitError(f"actuator {self.name!r}: {what} {v!r} mm/s is not a finite number")
        if positive and not v > 0:
            raise LimitError(f"actuator {self.name!r}: {what} must be > 0 mm/s, got {v:g}")
        if abs(v) > self.max_speed_mm_s:
            raise LimitError(
                f"actuator {self.name!r}: {what} {v:g} mm/s exceeds max_speed_mm_s = {self.max_speed_mm_s:g} "
                f"([actuators.{self.name}] max_speed_mm_s)"
            )

    def _require_enabled(self, what: str) -> None:
        if self.state is None:
            raise LimitError(
                f"actuator {self.name!r}: no status received yet; cannot {what} "
                f"(is node {self.node} on bus {self.bus!r} powered?)"
            )
        if not self.state.enabled:
            raise LimitError(f"actuator {self.name!r}: not enabled; call enable() before {what}")

    def _refuse_if_faulted(self, command: str) -> None:
        first = self.rig.safety.first
        if first is not None:
            raise SafetyFault(
                first.kind,
                f"{command} to actuator {self.name!r} refused: the safety layer tripped: {first}",
                device=first.device, t_s=first.t_s,
            )

    def _send(self, command: str, target_mm: float = 0.0, speed_mm_s: float = 0.0, *,
              motion: bool, reason: str | None = None) -> None:
        if motion:
            self._refuse_if_faulted(command)
        self._seq = self._seq % 255 + 1 if self._seq >= 0 else 0   # 0 once, then 1..255
        msg = self.codec.encode("ACT_CMD", self.node, {
            "act_command": self._cmd_codes[command],
            "act_seq": self._seq,
            "act_target_position": target_mm,
            "act_speed": speed_mm_s,
        })
        t = self.clock.now()
        if self.hub.subscribers:
            setpoints = {"position_mm": target_mm, "speed_mm_s": speed_mm_s}
            payload = {"t_s": t, "device": self.name, "command": command, "setpoints": setpoints}
            if reason:
                payload["reason"] = reason
            self.hub.emit("command", "/commands", t, payload)
        try:
            self.link.send(msg)
        except Exception as exc:
            raise SafetyFault(
                "bus", f"{command} to actuator {self.name!r} could not be sent on bus {self.bus!r}: {exc}",
                device=self.name, t_s=t,
            ) from exc
        self.last_command = command
        self.last_command_t = t
        if motion:
            self.last_motion_t = t

    def _on_status(self, v: dict, t: float) -> None:
        st = ActuatorState(
            t, v["act_position"], v["act_velocity"], v["act_current"],
            v["act_enabled"] == 1, v["act_homed"] == 1, v["act_moving"] == 1,
            v["act_limit_low"] == 1, v["act_limit_high"] == 1, v["act_fault"],
        )
        self.state = st
        self.status_count += 1
        if self.first_status_t is None:
            self.first_status_t = t
        if st.fault:
            name = self.fault_names.get(st.fault, "?")
            hint = FAULT_HINTS.get(name)
            self.rig.safety.device_fault(
                self.name, self.describe_short(),
                f"reports fault {name} ({st.fault}) at {st.position_mm:.3f} mm"
                + (f": {hint}" if hint else ""),
            )
        self._stop_jog_at_soft_limit(st, st.homed)
        if self.hub.subscribers:
            self.hub.emit("state", self.topic, t, st._asdict())
