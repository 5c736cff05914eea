"""A CiA 402 drive on a lead screw, behind the same interface and state record as `drivers.actuator.Actuator`.

Objects (generic EDS `drivers/canopen/eds/generic-cia402.eds`, docs/canopen.md):

* RPDO 1: controlword 0x6040, target position 0x607A, modes of operation 0x6060;
  RPDO 2: target velocity 0x60FF, profile velocity 0x6081 (sent before RPDO 1, so the drive has them
  when the controlword acts);
* TPDO 2 then TPDO 1 every status period (event timer = 1000 / status_rate_hz ms): TPDO 1 statusword
  0x6041, position actual 0x6064, current actual 0x6078 (one `ActuatorState` per TPDO 1); TPDO 2
  velocity actual 0x606C, digital inputs 0x60FD (bit 0 negative, bit 1 positive limit switch);
* SDO at start-up: heartbeat 0x1017, the drive's watchdog on the host heartbeat 0x1016, software position
  limits 0x607D from ``travel_mm``, 0x607F/0x6083/0x6084/0x6085 from the speed and acceleration limits,
  quick-stop option 0x605A = 6 (stay in QUICK STOP ACTIVE), following error window 0x6065, homing
  0x6098/0x6099/0x609A/0x607C, rated current 0x6075.

Commands: `enable()` walks the power state machine to OPERATION ENABLED one transition per status
(canopen's `State402` tables), `disable()` DISABLE VOLTAGE; `home()` homing mode 6 (method 0x6098 from the
config), bit 4 held until attained; `move_to` profile position (new set-point bit 4 + change immediately
bit 5, cleared on the set-point acknowledge, statusword bit 12); `jog` profile velocity; `stop()` QUICK
STOP (ramp at the configured deceleration, the drive stays powered in QUICK STOP ACTIVE; the next motion
command re-enables, transition 16); `reset_fault()` FAULT RESET (bit 7 rising edge).
Cyclic synchronous position (``mode = "csp"``, docs/canopen.md): `move_to` / `jog` plan a trajectory under
the speed and acceleration limits (`drivers.canopen.csp.CspStream`) and every SYNC of the bus's producer
(`drivers.canopen.sync`) sends its next target in RPDO 1 (modes of operation 8); 0x60C2 = the SYNC period,
every TPDO on SYNC, the following error 0x60F4 watched. `stop()`, `disable()`, homing, a fault reset and a
reboot end the stream.
Trips: drive FAULT (with the last EMCY), homing error, plus `CanopenNode`'s heartbeat / NMT / EMCY ones.
After a trip the safety layer confirms the stop from TPDO 1 and escalates (drivers/stop_confirm.py): QUICK
STOP again, DISABLE VOLTAGE, the host's heartbeat off (the drive's consumer 0x1016 trips its fault
reaction after ``host_timeout_s``), then NMT STOP.
"""

from __future__ import annotations

import math
from typing import Any

import canopen
from canopen.profiles.p402 import State402

from common.errors import ConfigError, LimitError, SafetyFault
from drivers.actuator import Actuator, ActuatorState
from drivers.canopen.csp import CSP, CSP_MODE_BIT, CspStream, drive_modes, interpolation_period
from drivers.canopen.mapping import label, variable
from drivers.canopen.node import CanopenNode, emcy_text
from drivers.canopen.objects import CSP_TX_WANTS, REQUIRED, RX_WANTS, TX_WANTS
from drivers.stop_confirm import Stage

PP, PV, HM = 1, 3, 6
CW_ENABLE = State402.CW_OPERATION_ENABLED  # 0x000F
CW_NEW_SETPOINT = 0x0010
CW_CHANGE_IMMEDIATELY = 0x0020
CW_FAULT_RESET = 0x0080
SW_FAULT = 0x0008
SW_TARGET_REACHED = 0x0400
SW_BIT12 = 0x1000  # PP: set-point acknowledge; HM: homing attained
SW_BIT13 = 0x2000  # PP: following error; HM: homing error
ENABLED_STATES = ("OPERATION ENABLED", "QUICK STOP ACTIVE")
MOTION_COMMANDS = frozenset({"ENABLE", "HOME", "MOVE", "JOG"})


def state_of(statusword: int) -> str:
    """CiA 402 power state of a statusword (canopen's `State402.SW_MASK`)."""
    for state, (mask, bits) in State402.SW_MASK.items():
        if statusword & mask == bits:
            return state
    return "UNKNOWN"


class Cia402Actuator(CanopenNode, Actuator):
    kind = "actuator"
    node_class = canopen.BaseNode402

    def __init__(self, config, link, rig):
        self.where = f"actuators.{config.name}"
        self._init_canopen(config, link, rig)
        self._init_motion(config)
        self.fault_names: dict[int, str] = {}
        self.statusword = 0
        self.ds402 = "UNKNOWN"
        self.mode = 0
        self._cw = 0
        self._want: str | None = None
        self._homed = False
        self._homing = False
        self._velocity_mm_s = 0.0
        self._inputs = 0
        self.rated_current_a = config.rated_current_a or 1.0
        #: cyclic synchronous position (``mode = "csp"``): the trajectory streamed one target per SYNC
        self.csp: CspStream | None = None
        if config.mode == "csp":
            self.csp = CspStream(float(config.sync_period_ms) / 1000.0, config.max_accel_mm_s2,
                                 self.limits_mm)
        #: the drive's following error 0x60F4 (mm; None: not mapped / not received)
        self.following_error_mm: float | None = None
        #: safety objects the drive lacks: (what, config key allowing it, allowed)
        self._safety_gaps: list[tuple[str, str, bool]] = []
        rig.safety.watch(
            self.name,
            self.describe_short(),
            config.data_timeout_s,
            lambda: None if self.state is None else self.state.t_s,
            hint="its position is unknown; check the TPDO event timer and the bus load",
            kind="device",
            lost="status lost (no TPDO 1)",
        )
        self._track_drive((Stage("restop", self._restop), Stage("disable", self._disable_voltage),
                           Stage("heartbeat_off", self._heartbeat_off), Stage("nmt_stop", self._nmt_stop)))
        self.start_up()
        if self.csp is not None and self.net.sync_producer is not None:
            self.net.sync_producer.add(self._sync_cycle)

    # ------------------------------------------------------------------ start-up
    def configure(self) -> None:
        c = self.config
        w, opt = self.sdo_write, self.write_optional
        self.refuse_missing(REQUIRED)
        if c.rated_current_a is None and self.has_object(0x6075):
            ma = self.read_optional(0x6075, None, "motor rated current, mA", "current_a scaled by 1 A")
            if ma:
                self.rated_current_a = max(ma, 1) / 1000.0
        w(0x1017, None, c.heartbeat_ms, "producer heartbeat time, [actuators] heartbeat_ms")
        self._safety_gaps = []
        if c.host_timeout_s > 0:
            if not opt(0x1016, 1, (self.rig.config.host_node << 16) | int(round(c.host_timeout_s * 1000)),
                       "heartbeat consumer of the host, host_timeout_s",
                       "the drive cannot watch the host's heartbeat"):
                self._safety_gap("no heartbeat consumer (0x1016): the drive cannot stop itself when the host "
                                 "dies", "allow_no_host_watchdog", c.allow_no_host_watchdog)
                self.stop_drive.watchdog_s = 0.0   # nothing to wait for after the heartbeat off
        else:
            self.note("host watchdog off (host_timeout_s = 0): the drive does not watch the host's heartbeat")
        lo, hi = sorted((c.counts(c.travel_mm[0]), c.counts(c.travel_mm[1])))
        soft = "the host alone keeps the travel limits (travel_mm)"
        opt(0x607D, 1, lo, "software position limit, travel_mm", soft)
        opt(0x607D, 2, hi, "software position limit, travel_mm", soft)
        vmax = abs(c.velocity_units(c.max_speed_mm_s))
        amax = int(round(c.accel_units_per_mm_s2 * c.max_accel_mm_s2))
        opt(0x607F, None, vmax, "max profile velocity, max_speed_mm_s",
            "the host limits the speed (max_speed_mm_s)")
        for index, what in (
            (0x6083, "profile acceleration"),
            (0x6084, "profile deceleration"),
            (0x6085, "quick stop deceleration"),
        ):
            opt(index, None, amax, f"{what}, max_accel_mm_s2", "the drive's commissioned ramp applies")
        if not opt(0x605A, None, 6, "quick stop option code: stay in QUICK STOP ACTIVE",
                   "the drive's own quick stop reaction applies"):
            self._safety_gap("no quick stop option code (0x605A): how the drive stops on QUICK STOP is not "
                             "set", "allow_no_quick_stop_option", c.allow_no_quick_stop_option)
        opt(0x6065, None, max(1, abs(c.counts(c.following_error_mm))),
            "following error window, following_error_mm", "the drive's commissioned window applies")
        home = "the drive homes with its commissioned settings"
        opt(0x6098, None, c.homing_method, "homing method, homing_method", home)
        opt(0x6099, 1, abs(c.velocity_units(c.home_speed_mm_s)), "homing speed, home_speed_mm_s", home)
        opt(0x6099, 2, max(1, abs(c.velocity_units(c.home_speed_mm_s / 4))), "homing zero search speed", home)
        opt(0x609A, None, amax, "homing acceleration, max_accel_mm_s2", home)
        opt(0x607C, None, 0, "home offset: position 0 at the home switch", home)
        if c.mode == "csp":
            self._configure_csp()

    def _configure_csp(self) -> None:
        """CSP: the drive must support it (0x6502 bit 7, when the EDS has 0x6502) and take the interpolation
        period 0x60C2 (= the SYNC period); else a ConfigError naming what is missing."""
        c = self.config
        head = (f"[{self.where}] CANopen node {self.node} on bus {self.bus!r}: mode = \"csp\" (cyclic "
                "synchronous position)")
        od = self.co.object_dictionary
        lacks = [label(0x60C2, s) for s in (1, 2) if variable(od, 0x60C2, s) is None]
        if lacks:
            raise ConfigError(f"{head} needs the interpolation time period 0x60C2 ({', '.join(lacks)}), "
                              f"which the EDS {self.eds.name!r} lacks: the drive cannot interpolate between "
                              "SYNCs. Use mode = \"pp\" (profile position), or the vendor's EDS of a "
                              "firmware with CSP")
        if self.has_object(0x6502):
            modes = self.sdo_read(0x6502, None, "supported drive modes")
            if not modes & CSP_MODE_BIT:
                raise ConfigError(f"{head}: the drive does not support it: supported drive modes 0x6502 = "
                                  f"0x{modes:08X} ({drive_modes(modes)}) has no bit 7 (csp). Use "
                                  "mode = \"pp\" (profile position)")
        else:
            self.note(f"0x6502 (supported drive modes) not in the EDS {self.eds.name}: CSP is assumed "
                      "supported (the drive refuses modes of operation 8 otherwise)")
        value, index = interpolation_period(float(c.sync_period_ms))
        why = f"interpolation time period = the SYNC period, [buses.{self.bus}] sync_period_ms"
        self.sdo_write(0x60C2, 1, value, why)
        self.sdo_write(0x60C2, 2, index, f"{why} (10^index s)")
        exact = value * 10.0 ** (index + 3)
        if abs(exact - float(c.sync_period_ms)) > 1e-9:
            self.note(f"0x60C2 interpolation time period {exact:g} ms (value {value}, index {index}): the "
                      f"nearest to sync_period_ms = {c.sync_period_ms:g} ms")

    def _safety_gap(self, what: str, key: str, allowed: bool) -> None:
        """A safety object the drive lacks: motion is refused unless the config allows it (`key`)."""
        self._safety_gaps.append((what, key, allowed))
        verdict = (f"motion allowed by [{self.where}] {key} = true" if allowed else
                   f"motion refused (set [{self.where}] {key} = true to run it anyway)")
        self.note(f"{what}; {verdict}")

    def map_pdos(self) -> None:
        csp = self.config.mode == "csp"
        plan = self.plan_mapping(TX_WANTS + (CSP_TX_WANTS if csp else []), RX_WANTS)
        where = plan.where("target_position")
        if csp and not (where or "").startswith("RPDO"):
            raise ConfigError(
                f"[{self.where}] CANopen node {self.node} on bus {self.bus!r}: mode = \"csp\" sends the "
                f"target position every SYNC, but 0x607A is not in an RPDO of the EDS {self.eds.name!r} "
                f"({where}); "
                "use mode = \"pp\" (profile position)")
        self.apply_plan(self.config.status_rate_hz, all_on_sync=csp)
        self._index_rpdos()

    @property
    def needs_sync(self) -> bool:
        return self.csp is not None or super().needs_sync

    def verify_pdos(self) -> None:
        super().verify_pdos()
        self._index_rpdos()

    def _index_rpdos(self) -> None:
        """field -> (PDO map, its variable) of every mapped command object."""
        self._rx: dict[str, tuple[Any, Any]] = {}
        for num, m in self.co.rpdo.map.items():
            for e, var in zip(self.plan.rpdos.get(f"RPDO{num}", []), m.map):
                self._rx[e.field] = (m, var)
        self._dirty: list[Any] = []
        self._sdo_sent: dict[str, int] = {}

    # ------------------------------------------------------------------ commands
    def enable(self) -> None:
        """Walk the CiA 402 power state machine to OPERATION ENABLED (one transition per status)."""
        self._refuse_if_faulted("ENABLE")
        self.require_operational("ENABLE")
        if self.ds402 in ("FAULT", "FAULT REACTION ACTIVE"):
            raise LimitError(
                f"actuator {self.name!r}: the drive is in {self.ds402}; clear the faults "
                "(rig.clear_faults() sends FAULT RESET) before enabling"
            )
        refused = [(what, key) for what, key, allowed in self._safety_gaps if not allowed]
        if refused:
            what, key = refused[0]
            raise LimitError(
                f"actuator {self.name!r}: ENABLE refused: {what}. Set [{self.where}] {key} = true to run "
                "this drive anyway (docs/canopen.md \"Vendor EDS files\")"
            )
        self._want = "OPERATION ENABLED"
        self._event("ENABLE")
        self._advance()

    def disable(self) -> None:
        """DISABLE VOLTAGE (→ SWITCH ON DISABLED); always allowed."""
        self._disable_voltage(None)

    def _disable_voltage(self, reason: str | None) -> None:
        self._want = None
        self._jog_velocity = 0.0
        self._csp_reset()
        self._event("DISABLE", reason=reason)
        self._controlword(State402.CW_DISABLE_VOLTAGE)

    def _nmt_stop(self, reason: str) -> None:
        """NMT STOP to the node (an escalation stage): it leaves OPERATIONAL, stops its PDOs, and its
        communication error reaction (0x6007) stops the motor; only NMT and the heartbeat go on."""
        self._event("NMT_STOP", reason=reason)
        self.co.nmt.send_command(0x02)

    def home(self) -> None:
        """Homing mode (0x6098 = homing_method), started by controlword bit 4, held until attained."""
        self._refuse_if_faulted("HOME")
        self._require_enabled("home")
        self._homed = False
        self._homing = True
        self._csp_reset()
        self._event("HOME", 0.0, self.config.home_speed_mm_s * (-1 if self.config.home == "low" else 1))
        self._stage("mode", HM)
        self.mode = HM
        self._controlword(CW_ENABLE)
        self._controlword(CW_ENABLE | CW_NEW_SETPOINT)

    def move_to(self, position_mm: float, speed_mm_s: float) -> None:
        """Profile position to `position_mm` at `speed_mm_s` (checked like `Actuator.move_to`)."""
        self._refuse_if_faulted("MOVE")
        self.check_move(position_mm, speed_mm_s)
        self._require_enabled("move_to")
        if self.config.require_homed and not self._homed:
            raise LimitError(
                f"actuator {self.name!r}: not homed; call home() first "
                f"([actuators.{self.name}] require_homed = true)"
            )
        c = self.config
        self._event("MOVE", float(position_mm), abs(float(speed_mm_s)))
        if self.csp is not None:
            self._csp_move(float(position_mm), abs(float(speed_mm_s)))
            self.target_mm = float(position_mm)
            return
        if "target_velocity" in self._rx:
            self._stage("target_velocity", 0)
        self._stage("profile_velocity", max(1, abs(c.velocity_units(speed_mm_s))))
        self._stage("target_position", c.counts(position_mm))
        self._stage("mode", PP)
        self.mode = PP
        self._controlword(CW_ENABLE | CW_CHANGE_IMMEDIATELY)
        self._controlword(CW_ENABLE | CW_CHANGE_IMMEDIATELY | CW_NEW_SETPOINT)
        self.target_mm = float(position_mm)

    def jog(self, velocity_mm_s: float) -> None:
        """Profile velocity at a signed speed until stop(); stops inside the soft limits once homed. In CSP:
        a streamed move toward the soft limit (once homed: it ends there), or the travel's length away."""
        if self.csp is not None:
            self._check_jog(velocity_mm_s, lambda st: self._homed)
            self._event("JOG", 0.0, float(velocity_mm_s))
            v = float(velocity_mm_s)
            if v == 0.0:
                self.csp.halt(self.clock.now(), self._actual_mm())
            else:
                lo, hi = self.limits_mm
                far = (hi if v > 0 else lo) if self._homed else self._actual_mm() + math.copysign(hi - lo, v)
                self._csp_move(far, abs(v))
            self._jog_velocity = v
            self.target_mm = None
            return
        if self.plan.where("target_velocity") is None:
            raise LimitError(f"actuator {self.name!r}: jog refused: the drive's EDS {self.eds.name!r} has no "
                             "target velocity (0x60FF, profile velocity mode); use move_to")
        self._check_jog(velocity_mm_s, lambda st: self._homed)
        c = self.config
        self._event("JOG", 0.0, float(velocity_mm_s))
        self._stage("target_velocity", c.velocity_units(velocity_mm_s))
        self._stage("profile_velocity", max(1, abs(c.velocity_units(velocity_mm_s))))
        self._stage("mode", PV)
        self.mode = PV
        self._controlword(CW_ENABLE)
        self._jog_velocity = float(velocity_mm_s)
        self.target_mm = None

    def stop(self, reason: str | None = None) -> None:
        """QUICK STOP: ramp to rest; always allowed (also while the safety layer is tripped)."""
        self._jog_velocity = 0.0
        self._homing = False
        self._csp_reset()
        self._event("STOP", reason=reason)
        self._controlword(State402.CW_QUICK_STOP)

    def reset_fault(self) -> None:
        """FAULT RESET (controlword bit 7 rising edge): FAULT → SWITCH ON DISABLED."""
        self._event("RESET_FAULT")
        self._csp_reset()
        self._controlword(State402.CW_DISABLE_VOLTAGE)
        self._controlword(CW_FAULT_RESET)

    def on_clear_faults(self) -> None:
        """`rig.clear_faults()`: a drive in FAULT gets FAULT RESET."""
        if self.ds402 in ("FAULT", "FAULT REACTION ACTIVE"):
            self.reset_fault()

    @property
    def fault_name(self) -> str:
        if self.state is None:
            return "-"
        if not self.state.fault:
            return "NONE"
        return self.fault_names.get(self.state.fault, f"0x{self.state.fault:04X}")

    # ------------------------------------------------------------------ cyclic synchronous position
    def _actual_mm(self) -> float:
        st = self.state
        return 0.0 if st is None else st.position_mm

    def _csp_move(self, target_mm: float, speed_mm_s: float) -> None:
        """Plan the streamed motion (`CspStream.move`); the drive into CSP, powered (after a QUICK STOP)."""
        csp = self.csp
        assert csp is not None
        with self.rig._lock:  # the SYNC thread streams the same RPDO (hardware)
            if self.mode != CSP or csp.hold_mm is None:
                # into CSP, or powered again after a QUICK STOP: the drive starts from its actual position,
                # so its target is that position (not the last one streamed before)
                csp.reset()
                csp.hold_mm = start = self._actual_mm()
                self._stage("target_position", self.config.counts(start))
                if self.mode != CSP:
                    self._stage("mode", CSP)
                    self.mode = CSP
            csp.move(self.clock.now(), target_mm, speed_mm_s, self._actual_mm())
            self._controlword(CW_ENABLE)

    def _csp_reset(self) -> None:
        if self.csp is not None:
            self.csp.reset()

    def _sync_cycle(self, t: float) -> None:
        """After every SYNC of the bus: the trajectory's next target in the RPDO (`CspStream.next_target`)."""
        csp = self.csp
        if csp is None or self.mode != CSP:
            return
        p = csp.next_target(t, clamp=self._homed)
        if p is None:
            return
        if not csp.active and self._jog_velocity:
            self._jog_velocity = 0.0  # the jog reached its end (the soft limit)
        m, var = self._rx["target_position"]
        var.raw = self.config.counts(p)
        self._transmit(m)

    # ------------------------------------------------------------------ internals
    def _require_enabled(self, what: str) -> None:
        self.require_operational(what)
        Actuator._require_enabled(self, what)

    def _event(
        self, command: str, target_mm: float = 0.0, speed_mm_s: float = 0.0, *, reason: str | None = None
    ) -> None:
        t = self.clock.now()
        if command in MOTION_COMMANDS:
            self.last_motion_t = t
        if self.hub.subscribers:
            payload = {
                "t_s": t,
                "device": self.name,
                "command": command,
                "setpoints": {"position_mm": target_mm, "speed_mm_s": speed_mm_s},
            }
            if reason:
                payload["reason"] = reason
            self.hub.emit("command", "/commands", t, payload)
        self.last_command = command
        self.last_command_t = t

    def _stage(self, fld: str, value: int) -> None:
        """Set a command object: in its RPDO (sent by the next `_controlword`), else over SDO now."""
        slot = self._rx.get(fld)
        if slot is not None:
            m, var = slot
            var.raw = value
            if m not in self._dirty:
                self._dirty.append(m)
            return
        if fld not in self.plan.sdo:
            raise LimitError(f"actuator {self.name!r}: the drive's EDS {self.eds.name!r} has no {fld}")
        if self._sdo_sent.get(fld) == value:
            return  # the node has it
        index, sub = self.plan.sdo[fld]
        try:
            self.sdo_write(index, sub or None, value, f"{fld} (not PDO-mappable in the EDS)")
        except ConfigError as exc:
            raise SafetyFault("bus", f"{self.describe_short()}: {exc}", device=self.name,
                              t_s=self.clock.now()) from None
        self._sdo_sent[fld] = value

    def _controlword(self, value: int) -> None:
        """The controlword, after every other staged RPDO (the drive has the values when it acts)."""
        self._cw = value
        self._stage("controlword", value)
        cw_map = self._rx["controlword"][0] if "controlword" in self._rx else None
        dirty, self._dirty = self._dirty, []
        for m in dirty:
            if m is not cw_map:
                self._transmit(m)
        if cw_map is not None:
            self._transmit(cw_map)

    def _transmit(self, pdo_map) -> None:
        try:
            pdo_map.transmit()
        except Exception as exc:
            raise SafetyFault(
                "bus",
                f"{pdo_map.name} to {self.describe_short()} could not be sent: {exc}",
                device=self.name,
                t_s=self.clock.now(),
            ) from exc

    def _advance(self) -> None:
        """One step of the power state machine toward `_want` (canopen's transition table)."""
        want, cur = self._want, self.ds402
        if want is None or cur == want:
            self._want = None if cur == want else want
            return
        nxt = want if (cur, want) in State402.TRANSITIONTABLE else State402.next_state_indirect(cur)
        cw = State402.TRANSITIONTABLE.get((cur, nxt))
        if cw is not None and cur not in ("FAULT", "FAULT REACTION ACTIVE", "NOT READY TO SWITCH ON"):
            self._controlword(cw)

    state_field = "statusword"

    def on_sample(self, t: float) -> None:
        """The statusword's TPDO arrived: one `ActuatorState` from the latest value of every field."""
        latest = self.latest
        if "position_actual" not in latest:
            return  # the position's TPDO has not arrived yet
        sw, pos = latest["statusword"], latest["position_actual"]
        cur = latest.get("current_actual", 0)
        self._inputs = latest.get("digital_inputs", 0)
        c = self.config
        if "velocity_actual" in latest:
            self._velocity_mm_s = c.mm_s(latest["velocity_actual"])
        elif self.state is not None and t > self.state.t_s:  # no 0x606C: from the position's change
            self._velocity_mm_s = (c.mm(pos) - self.state.position_mm) / (t - self.state.t_s)
        self.stats.frames += 1
        prev = self.ds402
        self.statusword = sw
        self.ds402 = state = state_of(sw)
        enabled = state in ENABLED_STATES
        v = self._velocity_mm_s
        if self.mode == CSP:  # bit 10 is reserved in CSP: the host knows whether it streams a motion
            streaming = self.csp is not None and self.csp.active
            moving = (enabled and streaming) or abs(v) > 1e-6
        else:
            reached = bool(sw & SW_TARGET_REACHED)
            moving = (enabled and (not reached or abs(v) > 1e-6)) or abs(v) > 1e-6
        fresh = t >= self.last_command_t + self._settle_s  # not a status from before the command acted
        homing_done = sw & SW_TARGET_REACHED and sw & (SW_BIT12 | SW_BIT13)
        if self._homing and self.mode == HM and homing_done and fresh:
            self._homing = False
            if sw & SW_BIT13:
                self.rig.safety.device_fault(
                    self.name,
                    self.describe_short(),
                    f"homing error (method {c.homing_method}); statusword 0x{sw:04X}",
                )
            else:
                self._homed = True
            self._controlword(CW_ENABLE)  # bit 4 back to 0
        elif self.mode == PP and self._cw & CW_NEW_SETPOINT and sw & SW_BIT12:
            self._controlword(self._cw & ~CW_NEW_SETPOINT)  # set-point acknowledged
        if self.mode in (PP, PV, CSP) and enabled and sw & SW_BIT13:  # following error / max slippage
            self.rig.safety.device_fault(
                self.name,
                self.describe_short(),
                f"following error (statusword 0x{sw:04X} bit 13) at {c.mm(pos):.3f} mm",
            )
        fe = latest.get("following_error_actual")
        if fe is not None:
            self.following_error_mm = fe_mm = c.mm(fe)
            if self.mode == CSP and enabled and abs(fe_mm) > c.following_error_mm:
                self.rig.safety.device_fault(
                    self.name,
                    self.describe_short(),
                    f"following error {fe_mm:+.3f} mm (0x60F4) exceeds following_error_mm = "
                    f"{c.following_error_mm:g} mm at {c.mm(pos):.3f} mm",
                )
        low_bit, high_bit = (1, 2) if c.sign > 0 else (2, 1)
        fault = 0
        if state in ("FAULT", "FAULT REACTION ACTIVE"):
            em = self.last_emcy
            fault = em.code if em is not None else 0xFFFF
            self.fault_names.setdefault(fault, emcy_text(fault, em.register) if em is not None else "FAULT")
            if prev not in ("FAULT", "FAULT REACTION ACTIVE"):
                self._want = None
                self._jog_velocity = 0.0
                detail = emcy_text(em.code, em.register) if em is not None else "no EMCY received"
                self.rig.safety.device_fault(
                    self.name,
                    self.describe_short(),
                    f"the drive is in {state} ({detail}) at {c.mm(pos):.3f} mm",
                )
        st = ActuatorState(
            t,
            c.mm(pos),
            v,
            cur * ((self.rated_current_a or 1.0) / 1000.0),  # the DBC's factor: decodes alike
            enabled,
            self._homed,
            moving,
            bool(self._inputs & low_bit),
            bool(self._inputs & high_bit),
            fault,
        )
        self.state = st
        self.status_count += 1
        if self.first_status_t is None:
            self.first_status_t = t
        if self._want is not None:
            self._advance()
        if self.csp is None:  # a CSP jog is planned to end at the soft limit
            self._stop_jog_at_soft_limit(st, self._homed)
        if self.hub.subscribers:
            self.hub.emit("state", self.topic, t, st._asdict())

    def on_reboot(self) -> None:
        super().on_reboot()
        self._homed = False
        self._homing = False
        self._csp_reset()

    def device_info(self) -> dict[str, Any]:
        info = super().device_info()
        info["ds402_state"] = self.ds402
        info["statusword"] = f"0x{self.statusword:04X}"
        return info
