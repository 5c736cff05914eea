"""Cyclic synchronous position (CSP, CiA 402 modes of operation 8) on the host: one target per SYNC.

A `CspStream` belongs to one `Cia402Actuator` configured with ``mode = "csp"``. `move_to` (and `jog`) plan a
`drivers.canopen.trajectory.Trajectory` under the actuator's speed and acceleration limits; after every SYNC
of the bus the drive's RPDO carries the trajectory's position at the time the drive will reach it. The drive
takes the target received before a SYNC at that SYNC and interpolates linearly to it over the interpolation
period 0x60C2 (= the SYNC period), so the target sent after the SYNC at ``t`` is reached at ``t + 2T``:
that is the time at which the trajectory is sampled (`next_target`), so the drive's demand follows the
trajectory on time. A new move during a move starts from the trajectory where its last target was (position
and velocity: no jump, no step in speed). When the trajectory has ended its last target is sent
`TAIL_CYCLES` more times (a lost frame does not leave the drive short of it), then nothing until the next
command: the drive holds its target.

Safety: targets are clamped to ``travel_mm`` once homed (the plan never leaves them: every move ends inside
them, `check_move`); a trip sends QUICK STOP as in profile position (the drive ramps down with its quick stop
deceleration and ignores targets) and drops the trajectory (`reset`): after a QUICK STOP, a disable, homing or
a fault the drive starts again from its actual position.
"""

from __future__ import annotations

import math

from drivers.canopen.trajectory import Trajectory, plan_move

#: modes of operation (0x6060) value and the supported-drive-modes bit (0x6502) of CSP
CSP = 8
CSP_MODE_BIT = 1 << 7
#: 0x6502 bits → mode names (CiA 402)
DRIVE_MODE_BITS = {0: "pp", 1: "vl", 2: "pv", 3: "tq", 5: "hm", 6: "ip", 7: "csp", 8: "csv", 9: "cst"}
#: the final target is sent this many more cycles after the trajectory has ended
TAIL_CYCLES = 3


def drive_modes(bits: int) -> str:
    """'pp, pv, hm' of a supported-drive-modes value (0x6502)."""
    return ", ".join(n for b, n in DRIVE_MODE_BITS.items() if bits >> b & 1) or "none"


def interpolation_period(period_ms: float) -> tuple[int, int]:
    """0x60C2 (sub 1 value UNSIGNED8, sub 2 index INTEGER8: value · 10^index s) of a SYNC period: exact for
    every whole number of µs that fits, else the nearest the value's 8 bits give."""
    for index in (-3, -4, -5, -6):
        value = period_ms * 10.0 ** (-3 - index)
        if abs(value - round(value)) < 1e-6 and 1 <= round(value) <= 255:
            return int(round(value)), index
    index = -3 if period_ms > 25.5 else -4 if period_ms > 2.55 else -5
    return max(1, min(255, int(round(period_ms * 10.0 ** (-3 - index))))), index


class CspStream:
    """The trajectory of one CSP drive and the target of each cycle (module doc)."""

    def __init__(self, period_s: float, accel_mm_s2: float, limits_mm: tuple[float, float]):
        self.period_s = float(period_s)
        self.accel_mm_s2 = float(accel_mm_s2)
        self.limits_mm = limits_mm
        self.trajectory: Trajectory | None = None
        #: the last target sent (the drive's target), and the time the drive reaches it
        self.hold_mm: float | None = None
        self.hold_t_s: float | None = None
        self.tail = 0
        #: targets sent
        self.sent = 0

    @property
    def active(self) -> bool:
        """A trajectory is being streamed."""
        return self.trajectory is not None

    def _resume(self, now: float, actual_mm: float) -> tuple[float, float, float]:
        """(t, position, velocity) a new plan starts from: where the streamed trajectory's last target was,
        else at rest at the drive's target (or its actual position) two cycles from now."""
        traj = self.trajectory
        if traj is not None:
            t0 = traj.start_t_s if self.hold_t_s is None else max(self.hold_t_s, traj.start_t_s)
            p, v = traj.sample(t0)
            return t0, p, v
        return now + 2 * self.period_s, (actual_mm if self.hold_mm is None else self.hold_mm), 0.0

    def move(self, now: float, target_mm: float, speed_mm_s: float, actual_mm: float) -> Trajectory:
        """Plan the motion to rest at `target_mm`, at most `speed_mm_s` (and the acceleration limit)."""
        t0, p, v = self._resume(now, actual_mm)
        self.trajectory = plan_move(t0, p, v, target_mm, speed_mm_s, self.accel_mm_s2)
        self.tail = TAIL_CYCLES
        return self.trajectory

    def halt(self, now: float, actual_mm: float) -> None:
        """Brake to rest at the acceleration limit (a jog at 0 mm/s)."""
        if self.trajectory is None:
            return
        t0, p, v = self._resume(now, actual_mm)
        stop = p + math.copysign(v * v / (2 * self.accel_mm_s2), v)
        self.trajectory = plan_move(t0, p, v, stop, max(abs(v), 1e-6), self.accel_mm_s2)
        self.tail = TAIL_CYCLES

    def reset(self) -> None:
        """The drive re-initialises its demand (QUICK STOP, disable, homing, fault): nothing more to send."""
        self.trajectory = None
        self.hold_mm = self.hold_t_s = None
        self.tail = 0

    def next_target(self, t_s: float, clamp: bool) -> float | None:
        """The target to send after the SYNC at `t_s` (None: nothing to send); `clamp`: within the limits."""
        td = t_s + 2 * self.period_s
        traj = self.trajectory
        if traj is not None:
            p = traj.sample(td)[0]
            if td >= traj.end_t_s:
                self.trajectory = None
        elif self.tail > 0 and self.hold_mm is not None:
            self.tail -= 1
            p = self.hold_mm
        else:
            return None
        if clamp:
            lo, hi = self.limits_mm
            p = min(max(p, lo), hi)
        self.hold_mm, self.hold_t_s = p, td
        self.sent += 1
        return p
