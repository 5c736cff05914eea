"""Motion steps: `Move`, `MoveMany` (with the stall and timeout checks) and `Home`."""

from __future__ import annotations

import math
from collections.abc import Sequence

from bench.running.plan import Home, Move, MoveMany
from bench.running.steps.context import StepContext, register_step
from common.errors import SafetyFault, SafetyKind

#: a drive at rest this long after a move command, short of its target, has stalled
STALL_GRACE_S = 0.2
#: enabling / the first status of an actuator to home must come within this
ANSWER_S = 2.0
#: after HOME, how long a drive may take to show it took the command (several status periods of a
#: drive reporting at 10 Hz or more): until then an old "homed" status does not end the homing
HOME_TAKEN_S = 0.5


@register_step(Move)
def run_move(ctx: StepContext, step: Move) -> None:
    move(ctx, [step], step.wait)


@register_step(MoveMany)
def run_move_many(ctx: StepContext, step: MoveMany) -> None:
    move(ctx, list(step.moves), step.wait)


@register_step(Home)
def run_home(ctx: StepContext, step: Home) -> None:
    home(ctx, step.actuators)


def move(ctx: StepContext, moves: Sequence[Move], wait: bool) -> None:
    """Start every move; with `wait`, wait until all reached their targets (a drive at rest short of
    its target is a stall, a move past 1.5 × its expected time + 2 s a device fault)."""
    rig = ctx.rig
    spans = []
    for m in moves:
        act = rig.actuators[m.actuator]
        speed = act.max_speed_mm_s if m.speed_mm_s is None else m.speed_mm_s
        start = act.state.position_mm if act.state is not None else m.position_mm
        act.move_to(m.position_mm, speed)
        spans.append(abs(m.position_mm - start) / speed)
    if not wait:
        ctx.motion_in_flight = True
        return
    expected_s = max(spans, default=0.0)
    timeout = 1.5 * expected_s + 2.0
    t_cmd = ctx.now()

    def reached() -> bool:
        for m in moves:
            s = rig.actuators[m.actuator].state
            if s is None or s.moving or abs(s.position_mm - m.position_mm) > m.tolerance_mm:
                return False
        return True

    def stalled() -> list[Move]:
        """Drives at rest (for STALL_GRACE_S after the command) short of their target."""
        out = []
        for m in moves:
            s = rig.actuators[m.actuator].state
            if s is not None and not s.moving and s.t_s >= t_cmd + STALL_GRACE_S \
                    and abs(s.position_mm - m.position_mm) > m.tolerance_mm:
                out.append(m)
        return out

    done = ctx.wait_until(lambda: reached() or bool(stalled()), timeout, label="move", expected_s=expected_s)
    short = [] if reached() else stalled()
    if short:
        raise _stall(ctx, short[0])
    if not done:
        late = [f"{m.actuator} at {rig.actuators[m.actuator].state.position_mm:.3f} mm "
                f"(target {m.position_mm:.3f} mm)" for m in moves]
        raise SafetyFault(SafetyKind.DEVICE, f"move did not complete within {timeout:.1f} s: "
                          + ", ".join(late), device=moves[0].actuator, t_s=ctx.now())
    ctx.motion_in_flight = False


def _stall(ctx: StepContext, m: Move) -> SafetyFault:
    """A drive that came to rest short of its target: a stall, reported as one."""
    pos = ctx.rig.actuators[m.actuator].state.position_mm
    info = ctx.info.actuators.get(m.actuator) if ctx.info is not None else None
    cap = f" ({info.max_force_n:g} N, [actuators.{m.actuator}] max_force_n)" \
        if info is not None and math.isfinite(info.max_force_n) else ""
    return SafetyFault(SafetyKind.STALL, f"actuator {m.actuator} stalled at {pos:.3f} mm, "
                       f"{abs(m.position_mm - pos):.3f} mm short of its target {m.position_mm:.3f} mm: "
                       f"the axial load exceeds the drive's force capacity{cap}, or the screw is "
                       "jammed; motion stopped, reduce the load", device=m.actuator, t_s=ctx.now())


def home(ctx: StepContext, names: Sequence[str]) -> None:
    """Enable the actuators (each must report and enable within ANSWER_S), home them, wait until homed."""
    acts = {n: ctx.rig.actuators[n] for n in names}
    if not ctx.wait_until(lambda: all(a.state is not None for a in acts.values()), ANSWER_S):
        silent = [n for n, a in acts.items() if a.state is None]
        raise SafetyFault(SafetyKind.DEVICE, f"no status from actuator(s) {', '.join(silent)} within "
                          f"{ANSWER_S:g} s (powered? on the configured bus and node?)", device=silent[0],
                          t_s=ctx.now())
    for a in acts.values():
        a.enable()
    if not ctx.wait_until(lambda: all(a.state.enabled for a in acts.values()), ANSWER_S):
        bad = [n for n, a in acts.items() if not a.state.enabled]
        raise SafetyFault(SafetyKind.DEVICE, f"actuator(s) {', '.join(bad)} did not enable within "
                          f"{ANSWER_S:g} s", device=bad[0], t_s=ctx.now())
    t_home = ctx.now()
    for a in acts.values():
        a.home()
    timeout = 2.0 + max((abs(a.state.position_mm - a.limits_mm[0]) / a.max_speed_mm_s * 3.0
                         for a in acts.values()), default=0.0) + 30.0
    # a drive homed by an earlier run still reports homed until it takes the HOME (which clears
    # act_homed, docs/firmware.md): the wait ends on a homed status only once the drive was seen
    # homing, or after HOME_TAKEN_S in which it would have been (a drive already at its switch)
    grace = t_home + HOME_TAKEN_S
    taken = dict.fromkeys(acts, False)

    def homed() -> bool:
        now = ctx.now()
        for n, a in acts.items():
            st = a.state
            if st.t_s > t_home and (not st.homed or st.moving):
                taken[n] = True
        return all((taken[n] or now >= grace) and a.state.t_s > t_home and a.state.homed
                   and not a.state.moving for n, a in acts.items())

    ok = ctx.wait_until(homed, timeout)
    if not ok:
        bad = [n for n in names if not acts[n].state.homed]
        raise SafetyFault(SafetyKind.DEVICE, f"homing did not complete within {timeout:.0f} s: "
                          f"{', '.join(bad)}", device=bad[0] if bad else None, t_s=ctx.now())
