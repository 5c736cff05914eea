"""An emulated CiA 402 drive: the bench's lead-screw mechanics (`ActuatorFirmware`) behind CANopen.

The motion, backlash, limit switches, homing sequence, current and faults are `ActuatorFirmware`'s
(so the plants see exactly what the bench-protocol firmware gives them); this class replaces its wire
protocol: the object dictionary of the EDS (`CanopenSlave`), the CiA 402 power state machine driven by
the controlword, profile position (new set-point / change immediately / set-point acknowledge), profile
velocity, homing (methods 1, 2, 17, 18, 35, 37), quick stop (option code 5/6: stay in QUICK STOP ACTIVE),
software position limits 0x607D, following error, EMCY on every fault, heartbeat producer 0x1017, and
a heartbeat consumer of the host (0x1016, the firmware's host watchdog).

Cyclic synchronous position (modes of operation 8): at every SYNC the drive first runs its servo up to the
SYNC's time, then latches the last target position 0x607A received (clamped to 0x607D once homed) and
interpolates linearly from where its demand is to it over the interpolation time period 0x60C2 (the SYNC
interval when the EDS has none); the TPDOs of transmission type 1..240 due on that SYNC follow. The servo:
a first-order position loop with the demand's velocity fed forward (the error to the demand decays with
the time constant `CSP_SERVO_TAU_S`), within `CSP_SPEED_RESERVE` × the top speed and `CSP_ACCEL_RESERVE` ×
the acceleration limit (the motor's reserve over the configured profile; at least `CSP_MIN_ACCEL_MM_S2`); a
stalled or jammed screw does not move. Following error 0x60F4 = demand − actual; beyond the
following error window 0x6065 for longer than the time out 0x6066 (ms) → FAULT (EMCY 0x8611).

Fault injection (`[sim.canopen.NAME]` at build time; methods at run time): ``sdo_abort = [index,
subindex, code]``, ``vendor_id`` / ``product_code`` (wrong identity), ``stuck_preop``;
`inject_emcy(code)`, `drive_fault(code)`, `heartbeat_loss(on)`, `leave_operational(state)`.
"""

from __future__ import annotations

import math

from drivers.canopen.mapping import variable
from drivers.sim.canopen.slave import NMT_OPERATIONAL, CanopenEmulator
from drivers.sim.firmware import (
    CMD_DISABLE,
    CMD_ENABLE,
    CMD_HOME,
    CMD_JOG,
    CMD_MOVE,
    CMD_RESET_FAULT,
    CMD_STOP,
    FAULT_COMMAND_TIMEOUT,
    FAULT_DRIVER,
    FAULT_ESTOP,
    FAULT_FOLLOWING_ERROR,
    FAULT_LIMIT_HIT,
    FAULT_NOT_HOMED,
    FAULT_OVERCURRENT,
    QUIET_PERIOD_S,
    ActuatorFirmware,
)

CMD_402 = 100
PP, PV, HM, CSP = 1, 3, 6, 8
#: CSP servo (module doc): position loop time constant; speed / acceleration reserve over the profile's limits
CSP_SERVO_TAU_S = 0.005
CSP_SPEED_RESERVE = 1.25
CSP_ACCEL_RESERVE = 4.0
#: ... and at least this acceleration: the streamed targets are whole counts, so the demand steps by a count
#: per cycle at the end of a move (1 count / T^2: ~1,600 mm/s^2 for 1.6 µm counts at 1 kHz)
CSP_MIN_ACCEL_MM_S2 = 2000.0
#: closer than this to a demand at rest the drive is at rest there (far below one count of any encoder)
CSP_AT_DEMAND_MM = 1e-6
SOD, RTSO, SO, OE, QSA, FAULT = (
    "SWITCH ON DISABLED",
    "READY TO SWITCH ON",
    "SWITCHED ON",
    "OPERATION ENABLED",
    "QUICK STOP ACTIVE",
    "FAULT",
)
STATE_BITS = {SOD: 0x0040, RTSO: 0x0031, SO: 0x0033, OE: 0x0037, QSA: 0x0017, FAULT: 0x0008}
#: bench firmware fault → CiA 402 EMCY error code
EMCY_OF_FAULT = {
    FAULT_OVERCURRENT: 0x2310,
    FAULT_FOLLOWING_ERROR: 0x8611,
    FAULT_LIMIT_HIT: 0x8612,
    FAULT_DRIVER: 0x5000,
    FAULT_COMMAND_TIMEOUT: 0x8130,
    FAULT_ESTOP: 0x9000,
    FAULT_NOT_HOMED: 0x6320,
}
#: error register bits per EMCY class (CiA 301 0x1001)
REGISTER_OF = {0x2: 0x03, 0x5: 0x01, 0x6: 0x01, 0x8: 0x21, 0x9: 0x01}


def _cmd(values: dict, target_mm: float = 0.0, speed: float = 0.0) -> dict:
    return {"act_seq": 0, "act_target_position": target_mm, "act_speed": speed}


class Cia402DriveEmulator(CanopenEmulator, ActuatorFirmware):
    kind = "actuator"

    def __init__(self, name, params, codec, send, rng, *, config, options: dict | None = None):
        super().__init__(name, params, codec, send, rng)
        self._init_slave(name, params.node_id, config, options)
        self.slave.on_operational = self._on_operational
        self.slave.on_reset = self._on_comm_reset
        self.slave.on_left_operational = self._on_left_operational
        self.ds402 = SOD
        self.op_mode = 0
        self.cw = 0
        self.ack = False
        self.error_code = 0
        self.error_register = 0
        self.internal_limit = False
        self.hb_lost = False
        self._next_hb_s = math.inf
        self.p.host_timeout_s = 0.0  # armed by 0x1016
        self.emcy_sent: list[int] = []
        self._code_override: int | None = None
        self._rated_a = 1.0
        # CSP: the last target received (counts), the interpolation (from, to, SYNC time, period), the
        # demand's velocity, the following error and since when it is beyond the window
        self._csp_rx: int | None = None
        self._csp_from_mm = self._csp_to_mm = 0.0
        self._csp_t_s = 0.0
        self._csp_period_s = 0.0
        self._last_sync_s: float | None = None
        self.following_error_mm = 0.0
        self._fe_since_s: float | None = None

    # -- frames from the host
    def on_frame(self, name: str, values: dict, t_s: float) -> None:
        if name == "ESTOP":
            super().on_frame(name, values, t_s)

    def _on_rpdo(self, m) -> None:
        if self.slave.nmt_state != NMT_OPERATIONAL:  # PDOs only in OPERATIONAL
            return
        values = {v.index: v.raw for v in m.map}
        self.commands_received += 1
        if 0x607A in values:  # a synchronous target: latched at the next SYNC (CSP)
            self._csp_rx = int(values[0x607A])
        self._pending.append((m.timestamp + self.p.latency_s, CMD_402, values))

    def _on_operational(self) -> None:
        od = self.slave.local.object_dictionary
        self._rated_a = self.slave.value(0x6075) / 1000.0 if 0x6075 in od else 1.0
        rpdo, tpdo = self.slave.local.rpdo.map, self.slave.local.tpdo.map
        assert rpdo is not None and tpdo is not None  # RPDO and TPDO build their maps in __init__
        for m in rpdo.values():
            m.callbacks[:] = [self._on_rpdo]
        t1 = tpdo.get(1)
        if t1 is not None and t1.event_timer:
            self._status_period_s = t1.event_timer / 1000.0
        self.next_due_s = -math.inf

    def _on_left_operational(self) -> None:
        """Communication error reaction (0x6007 "quick stop"): a moving drive ramps to rest."""
        if self.ds402 == OE:
            super()._apply(CMD_STOP, _cmd({}))
            self._enter(QSA)

    def _on_comm_reset(self) -> None:
        self.p.host_timeout_s = 0.0
        self.host_seen_s = None
        self._next_hb_s = math.inf

    # -- object dictionary
    def object_value(self, index: int, sub: int):
        if index == 0x6041:
            return self.statusword()
        if index == 0x6064:
            return self.cfg.counts(self.motor_mm - self.origin_mm)
        if index == 0x606C:
            return self.cfg.velocity_units(self.v_mm_s)
        if index == 0x6078:
            rated = self._rated_a
            return max(-32768, min(32767, int(round(self._current_reading() / rated * 1000.0))))
        if index == 0x60FD:
            neg, pos = (
                (self.limit_low, self.limit_high) if self.cfg.sign > 0 else (self.limit_high, self.limit_low)
            )
            home = self.limit_low if self.p.home == "low" else self.limit_high
            return int(neg) | int(pos) << 1 | int(home) << 2
        if index == 0x6061:
            return self.op_mode
        if index == 0x603F:
            return self.error_code
        if index == 0x60F4:
            return self.cfg.counts(self.following_error_mm)
        if index == 0x6062:
            return self.cfg.counts(self._csp_demand(self.slave.now)[0] if self.mode == "csp"
                                   else self.cmd_mm - self.origin_mm)
        if index == 0x1001:
            return self.error_register
        return None

    def on_object_write(self, index: int, sub: int, value) -> None:
        if index == 0x1017:
            self.slave.heartbeat_ms = int(value)
            self._next_hb_s = -math.inf if value else math.inf
        elif index == 0x1016 and sub == 1:
            node, ms = (int(value) >> 16) & 0x7F, int(value) & 0xFFFF
            self.p.host_timeout_s = ms / 1000.0 if node else 0.0
        elif index == 0x6060:  # modes of operation over SDO (an EDS where it is not PDO-mappable)
            self.op_mode = int(value)
        elif index == 0x6040:  # the controlword over SDO: acts like its RPDO, after the latency
            self._pending.append((self.slave.now + self.p.latency_s, CMD_402, {0x6040: int(value)}))

    # -- 402 state machine
    def statusword(self) -> int:
        sw = STATE_BITS.get(self.ds402, 0) | 0x0200  # remote
        if self.ds402 == OE or self.ds402 == QSA:
            mode = self.op_mode
            if mode == PP:
                sw |= 0x0400 if self.mode == "idle" else 0
                sw |= 0x1000 if self.ack else 0
            elif mode == PV:
                tv = self.cfg.mm_s(self.slave.value(0x60FF))
                sw |= 0x0400 if abs(self.v_mm_s - (tv if self.mode == "jog" else 0.0)) < 1e-6 else 0
                sw |= 0x1000 if abs(self.v_mm_s) < 1e-6 else 0
            elif mode == HM:
                sw |= 0x0400 if self.mode != "home" else 0
                sw |= 0x1000 if self.homed and self.mode != "home" else 0
            elif mode == CSP:
                sw |= 0x1000 if self.mode == "csp" else 0  # bit 12: the drive follows the target
            else:
                sw |= 0x0400 if not self.moving else 0
        if self.internal_limit:
            sw |= 0x0800
        if self.fault == FAULT_FOLLOWING_ERROR:
            sw |= 0x2000
        return sw

    def _apply(self, cmd: int, values: dict) -> None:
        if cmd != CMD_402:
            super()._apply(cmd, values)
            return
        store = self.slave.local
        for index, v in values.items():
            obj = store._find_object(index, 0)
            store.data_store.setdefault(index, {})[0] = obj.encode_raw(v)
        if 0x6060 in values:
            self.op_mode = int(values[0x6060])
        if 0x6040 in values:
            self._controlword(int(values[0x6040]))
        elif 0x60FF in values and self.ds402 == OE and self.op_mode == PV:
            self._velocity_mode()

    def _enter(self, state: str) -> None:
        self.ds402 = state

    def _controlword(self, cw: int) -> None:
        prev, self.cw = self.cw, cw
        state = self.ds402
        if state == FAULT:
            if cw & 0x80 and not prev & 0x80:
                super()._apply(CMD_RESET_FAULT, _cmd({}))
                super()._apply(CMD_DISABLE, _cmd({}))
                self.error_code, self.error_register = 0, 0
                self._emcy(0x0000)
                self._enter(SOD)
            return
        if cw & 0x02 == 0:  # disable voltage
            if self.enabled:
                super()._apply(CMD_DISABLE, _cmd({}))
            self._enter(SOD)
            return
        if cw & 0x04 == 0:  # quick stop
            if state == OE:
                super()._apply(CMD_STOP, _cmd({}))
                self._enter(QSA)
            elif state in (RTSO, SO):
                self._enter(SOD)
            return
        low = cw & 0x0F
        if low in (0x06, 0x0E):  # shutdown
            if state in (SOD, SO, OE, QSA):
                if self.enabled:
                    super()._apply(CMD_DISABLE, _cmd({}))
                self._enter(RTSO)
            return
        if low == 0x07:  # switch on
            if state in (RTSO, OE):
                if self.enabled:
                    super()._apply(CMD_DISABLE, _cmd({}))
                self._enter(SO)
            return
        if low != 0x0F:
            return
        if state in (SO, RTSO, QSA):  # enable operation (3+4, 4, 16)
            if not self.enabled:
                super()._apply(CMD_ENABLE, _cmd({}))
            self._enter(OE)
        if self.ds402 != OE:
            return
        if cw & 0x100:  # halt
            super()._apply(CMD_STOP, _cmd({}))
            return
        rising = cw & 0x10 and not prev & 0x10
        mode = self.op_mode
        if mode == PP:
            if rising:
                target = self.cfg.mm(self.slave.value(0x607A))
                if self.homed:
                    lo, hi = self._soft_limits()
                    target = min(max(target, lo), hi)
                speed = abs(self.cfg.mm_s(self.slave.value(0x6081)))
                super()._apply(CMD_MOVE, _cmd({}, target, speed))
                self.ack = True
            elif not cw & 0x10:
                self.ack = False
        elif mode == PV:
            self._velocity_mode()
        elif mode == CSP:
            if self.mode != "csp":
                self._csp_enter()
        elif mode == HM:
            if rising:
                # an EDS without these objects: the drive's commissioned homing (the config's)
                method = self.slave.value(0x6098, 0, self.cfg.homing_method)
                commissioned = self.cfg.velocity_units(self.p.home_speed_mm_s)
                speed = abs(self.cfg.mm_s(self.slave.value(0x6099, 1, commissioned)))
                offset = self.cfg.mm(self.slave.value(0x607C, 0, 0))
                if method in (35, 37):
                    self.origin_mm = self.motor_mm - offset
                    self.homed = True
                    return
                side = -1.0 if method in (1, 17) else 1.0
                super()._apply(CMD_HOME, _cmd({}, offset, side * speed))
            elif not cw & 0x10 and prev & 0x10 and self.mode == "home":
                super()._apply(CMD_STOP, _cmd({}))  # homing interrupted

    # -- cyclic synchronous position
    def _csp_enter(self) -> None:
        """Into CSP: the demand starts where the drive is (it holds there until a new target is latched;
        a drive still moving is braked by its servo)."""
        pos = self.motor_mm - self.origin_mm
        self._csp_from_mm = self._csp_to_mm = pos
        self._csp_t_s = self.slave.now
        self._csp_period_s = 0.0
        self.following_error_mm = 0.0
        self._fe_since_s = None
        self.mode = "csp"

    def _interpolation_period_s(self) -> float | None:
        """0x60C2 (value · 10^index s), None when the EDS has none."""
        od = self.slave.local.object_dictionary
        if variable(od, 0x60C2, 1) is None or variable(od, 0x60C2, 2) is None:
            return None
        value, index = self.slave.value(0x60C2, 1), self.slave.value(0x60C2, 2)
        return value * 10.0 ** index if value else None

    def _csp_demand(self, t_s: float) -> tuple[float, float]:
        """(position mm, velocity mm/s) of the interpolated demand at `t_s` (drive coordinates)."""
        a, b, T = self._csp_from_mm, self._csp_to_mm, self._csp_period_s
        if T <= 0 or t_s >= self._csp_t_s + T:
            return b, 0.0
        f = max(0.0, (t_s - self._csp_t_s) / T)
        return a + (b - a) * f, (b - a) / T

    def _csp_latch(self, t_s: float) -> None:
        """At a SYNC: the demand goes from where it is to the last target received."""
        last, self._last_sync_s = self._last_sync_s, t_s
        if self.mode != "csp" or self._csp_rx is None:
            return
        target = self.cfg.mm(self._csp_rx)
        if self.homed:
            lo, hi = self._soft_limits()
            target = min(max(target, lo), hi)
        period = self._interpolation_period_s()
        if period is None:
            period = t_s - last if last is not None and t_s > last else 0.0
        self._csp_from_mm = self._csp_demand(t_s)[0]
        self._csp_to_mm = target
        self._csp_t_s = t_s
        self._csp_period_s = period

    def _profile_step(self, dt: float) -> None:
        if self.mode != "csp":
            super()._profile_step(dt)
            return
        if dt <= 0:
            return
        t = self.last_service_s if self.last_service_s is not None else self.slave.now
        # over [t - dt, t] the error to the demand decays by exp(-dt / tau) (exact for a first-order loop
        # with the demand's velocity fed forward), within the motor's speed and acceleration
        d0 = self._csp_demand(t - dt)[0] + self.origin_mm
        d1 = self._csp_demand(t)[0] + self.origin_mm
        x1 = d1 - (d0 - self.motor_mm) * math.exp(-dt / CSP_SERVO_TAU_S)
        p = self.p
        vmax = CSP_SPEED_RESERVE * p.max_speed_mm_s
        dv = max(CSP_ACCEL_RESERVE * p.max_accel_mm_s2, CSP_MIN_ACCEL_MM_S2) * dt
        v = min(max((x1 - self.motor_mm) / dt, self.v_mm_s - dv, -vmax), self.v_mm_s + dv, vmax)
        if d0 == d1 and abs(d1 - self.motor_mm) < CSP_AT_DEMAND_MM and abs(v) < 1e-3:
            self.cmd_mm, self.v_mm_s = d1, 0.0  # at rest at its demand (not creeping toward it forever)
        else:
            self.cmd_mm = self.motor_mm + v * dt
            self.v_mm_s = v
        self.following_error_mm = d1 - self.cmd_mm  # the motor reaches cmd_mm unless it stalls

    def _check_switches(self) -> None:
        """In CSP a limit switch trips when the demand drives into it (or lies beyond it): a drive parked on
        its switch by a target there is not driving into it while its servo settles."""
        if self.mode != "csp":
            super()._check_switches()
            return
        t = self.last_service_s if self.last_service_s is not None else self.slave.now
        d, vd = self._csp_demand(t)
        d += self.origin_mm
        p = self.p
        if (self.limit_low and (vd < 0 or d < p.low_switch_mm)) or (
                self.limit_high and (vd > 0 or d > p.travel_mm)):
            self.trip(FAULT_LIMIT_HIT)

    def _csp_following(self, t_s: float) -> None:
        """0x60F4 = demand − actual; beyond the window 0x6065 for longer than 0x6066 → FAULT."""
        d = self._csp_demand(t_s)[0] + self.origin_mm
        fe = self.following_error_mm = d - self.motor_mm
        window = abs(self.cfg.mm(self.slave.value(0x6065, 0, self.cfg.counts(self.p.following_error_mm))))
        if abs(fe) <= window:
            self._fe_since_s = None
            return
        if self._fe_since_s is None:
            self._fe_since_s = t_s
        timeout_s = self.slave.value(0x6066, 0, 0) / 1000.0
        if t_s - self._fe_since_s >= timeout_s:
            self.trip(FAULT_FOLLOWING_ERROR)

    def on_sync(self, t_s: float, due: list) -> None:
        """A SYNC (OPERATIONAL): the servo up to now, the CSP latch, then the TPDOs due on it."""
        last = self.last_service_s
        self.service(t_s, 0.0 if last is None else max(0.0, t_s - last))
        self._csp_latch(t_s)
        if self.silent or not due:
            return
        for cob, data in reversed(self.slave.pdo_frames(due)):  # TPDO 1 last, as in `emit_status`
            self.slave.transmit(cob, data)
            self.frames_sent += 1

    def _soft_limits(self) -> tuple[float, float]:
        """0x607D in mm (no such object in the EDS: no drive-side limits)."""
        if 0x607D not in self.slave.local.object_dictionary:
            return (-math.inf, math.inf)
        a, b = self.cfg.mm(self.slave.value(0x607D, 1)), self.cfg.mm(self.slave.value(0x607D, 2))
        return (min(a, b), max(a, b))

    def _velocity_mode(self) -> None:
        v = self.cfg.mm_s(self.slave.value(0x60FF))
        if v == 0:
            super()._apply(CMD_STOP, _cmd({}))
        else:
            super()._apply(CMD_JOG, _cmd({}, 0.0, v))

    def _emcy(self, code: int) -> None:
        reg = REGISTER_OF.get(code >> 12, 0x01) if code else 0
        self.error_register = reg
        self.emcy_sent.append(code)
        if not self.silent:
            self.slave.local.emcy.send(code, reg)

    # -- per tick
    def _sync_faults(self) -> None:
        if self.mode == "csp" and self.enabled and not self.fault:
            self._csp_following(self.slave.now)
        if self.fault and self.ds402 != FAULT:
            code = self._code_override or EMCY_OF_FAULT.get(self.fault, 0x1000)
            self._code_override = None
            self.error_code = code
            self._emcy(code)
            self._enter(FAULT)
            self.ack = False
        if self.ds402 == OE and self.homed and self.mode in ("jog", "move"):
            lo, hi = self._soft_limits()
            pos = self.motor_mm - self.origin_mm
            going = self.v_mm_s if self.mode == "move" else self.jog_v_mm_s
            hit = pos >= hi and going > 0 or pos <= lo and going < 0
            if hit and self.mode == "jog":
                super()._apply(CMD_STOP, _cmd({}))
            self.internal_limit = hit
        elif not self.moving:
            self.internal_limit = False

    def _periodic(self, t_s: float, dt_s: float) -> None:
        self.slave.now = t_s
        self._sync_faults()
        if self.silent:
            self.next_due_s = t_s + self._status_period_s
            return
        tol = 0.5 * dt_s
        if self._next_status_s is None:
            self._next_status_s = t_s
        if t_s + tol >= self._next_status_s:
            period = QUIET_PERIOD_S if self.quiet else self._status_period_s
            self._next_status_s += period
            if self._next_status_s <= t_s + tol:
                self._next_status_s = t_s + period
            if self.slave.nmt_state == NMT_OPERATIONAL:
                self.emit_status(t_s)
        self._service_heartbeat(t_s, tol)
        self.next_due_s = min(self._next_status_s, self._next_hb_s)

    def emit_status(self, t_s: float) -> None:
        frames = self.slave.pdo_frames(self.slave.event_tpdos())
        for cob, data in reversed(frames):  # TPDO 2 before TPDO 1: the host's state is complete on TPDO 1
            self.slave.transmit(cob, data)
            self.frames_sent += 1

    def _service_heartbeat(self, t_s: float, tol_s: float) -> None:
        ms = self.slave.heartbeat_ms
        if not ms or self.hb_lost:
            self._next_hb_s = math.inf if not ms else t_s + ms / 1000.0
            return
        if self._next_hb_s == -math.inf or self._next_hb_s == math.inf:
            self._next_hb_s = t_s
        if t_s + tol_s >= self._next_hb_s:
            self.slave.transmit(0x700 + self.node_id, bytes([self.slave.nmt_state]))
            self.frames_sent += 1
            self._next_hb_s += ms / 1000.0
            if self._next_hb_s <= t_s + tol_s:
                self._next_hb_s = t_s + ms / 1000.0

    def reboot(self) -> None:
        super().reboot()
        self.ds402 = SOD
        self.op_mode = 0
        self.cw = 0
        self.ack = False
        self._csp_rx = None
        self.p.host_timeout_s = 0.0
        self.slave.now = self.last_service_s or self.slave.now
        self.slave.boot()
        self._next_hb_s = math.inf

    # -- fault injection at run time
    def inject_emcy(self, code: int, register: int | None = None) -> None:
        """Send an EMCY (the drive stays where it is: a warning-class error)."""
        self.slave.now = self.last_service_s or self.slave.now
        if register is None:
            self._emcy(code)
        else:
            self.emcy_sent.append(code)
            self.slave.local.emcy.send(code, register)

    def drive_fault(self, fault: int = FAULT_DRIVER, code: int | None = None) -> None:
        """The drive falls into FAULT (EMCY with the matching code, or `code`, on the next tick)."""
        self._code_override = code
        self.trip(fault)
