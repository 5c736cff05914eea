"""The host's trajectory generator for cyclic synchronous position (CSP): where a drive should be, when.

In CSP the drive does not plan a move (profile position does): the host sends a target position every
SYNC and the drive follows it (CiA 402, modes of operation 8). `plan_move` gives the time-optimal motion
under the actuator's limits from any state (position, velocity) to rest at a target: piecewise constant
acceleration (a trapezoid, or a triangle on a short move; first a brake to rest when the drive moves away
from the target or too fast to stop before it), never faster than the speed asked for nor than
``max_speed_mm_s``, never accelerating harder than ``max_accel_mm_s2``. Pure: no bus, no clock.

Units: mm, s (the drivers' edge units).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

#: distances below this are the target itself (far below one count of any drive)
EPS_MM = 1e-9


@dataclass(frozen=True)
class Segment:
    """Constant acceleration `a_mm_s2` from `t_s` on, starting at `p_mm` with `v_mm_s`."""

    t_s: float
    p_mm: float
    v_mm_s: float
    a_mm_s2: float

    def at(self, t_s: float) -> tuple[float, float]:
        dt = t_s - self.t_s
        return self.p_mm + (self.v_mm_s + 0.5 * self.a_mm_s2 * dt) * dt, self.v_mm_s + self.a_mm_s2 * dt


@dataclass(frozen=True)
class Trajectory:
    """A planned motion: its segments, then at rest at `end_mm` from `end_t_s` on."""

    segments: tuple[Segment, ...]
    end_t_s: float
    end_mm: float
    start_t_s: float
    start_mm: float

    def sample(self, t_s: float) -> tuple[float, float]:
        """(position mm, velocity mm/s) at `t_s`: the start before it begins, the target after it ends."""
        if t_s >= self.end_t_s:
            return self.end_mm, 0.0
        if not self.segments or t_s <= self.start_t_s:
            return self.start_mm, self.segments[0].v_mm_s if self.segments else 0.0
        i = bisect.bisect_right([s.t_s for s in self.segments], t_s) - 1
        return self.segments[max(i, 0)].at(t_s)

    @property
    def duration_s(self) -> float:
        return self.end_t_s - self.start_t_s


def plan_move(t_s: float, p_mm: float, v_mm_s: float, target_mm: float, speed_mm_s: float,
              accel_mm_s2: float) -> Trajectory:
    """The fastest motion from (`p_mm`, `v_mm_s`) at `t_s` to rest at `target_mm`, at most `speed_mm_s`
    and `accel_mm_s2` (module doc). A velocity above `speed_mm_s` is first braked down to it."""
    if not (speed_mm_s > 0 and accel_mm_s2 > 0):
        raise ValueError(f"plan_move: speed {speed_mm_s!r} and acceleration {accel_mm_s2!r} must be > 0")
    a = float(accel_mm_s2)
    segs: list[Segment] = []
    t, p, v = float(t_s), float(p_mm), float(v_mm_s)
    d = target_mm - p
    if v != 0.0 and (d * v < 0 or v * v / (2 * a) > abs(d) + EPS_MM):
        # moving away, or too fast to stop before the target: brake to rest, then plan from there
        tb = abs(v) / a
        seg = Segment(t, p, v, -math.copysign(a, v))
        segs.append(seg)
        t += tb
        p, v = seg.at(t)[0], 0.0
        d = target_mm - p
    if abs(d) > EPS_MM:
        s = 1.0 if d > 0 else -1.0
        dist, u = abs(d), v * s  # speed toward the target (>= 0 here)
        if u > speed_mm_s:  # slow down to the speed asked for first
            td = (u - speed_mm_s) / a
            segs.append(Segment(t, p, v, -s * a))
            p, v = segs[-1].at(t + td)
            t += td
            u = speed_mm_s
            dist = abs(target_mm - p)
            peak = speed_mm_s
        else:
            peak = min(speed_mm_s, math.sqrt(a * dist + 0.5 * u * u))
        t_acc = (peak - u) / a
        cruise = max(0.0, dist - (peak * peak - u * u) / (2 * a) - peak * peak / (2 * a)) / peak
        if t_acc > 0:
            segs.append(Segment(t, p, s * u, s * a))
            p = segs[-1].at(t + t_acc)[0]
            t += t_acc
        if cruise > 0:
            segs.append(Segment(t, p, s * peak, 0.0))
            p += s * peak * cruise
            t += cruise
        segs.append(Segment(t, p, s * peak, -s * a))
        t += peak / a
    return Trajectory(tuple(segs), t, float(target_mm), float(t_s), float(p_mm))
