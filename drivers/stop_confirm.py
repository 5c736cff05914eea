"""Confirming a stop: after a trip (or an abort) every drive is seen at rest, or escalated on.

Every actuator driver, whatever its wire protocol, registers a `Drive` with the safety supervisor
(`SafetySupervisor.track_drive`): how to read its latest status, its braking time, and its escalation
`stages` — what the protocol has after the first stop, in order:

* bench protocol: ``restop`` (STOP again), ``estop`` (the ESTOP broadcast on its bus),
  ``heartbeat_off`` (the host stops its HEARTBEAT: the drive's own watchdog stops it);
* CiA 402: ``restop`` (QUICK STOP again), ``disable`` (DISABLE VOLTAGE), ``heartbeat_off`` (the drive's
  heartbeat consumer 0x1016 trips its fault reaction), ``nmt_stop`` (NMT STOP: the node leaves
  OPERATIONAL and its communication error reaction 0x6007 stops it). NMT STOP comes last because it also
  ends the TPDOs the host confirms the stop from: it is the last resort for a drive whose heartbeat
  consumer did not act (or is not configured), sent once the watchdog time has passed.

A `StopRound` starts at the STOP (time ``t``). Each drive is **confirmed** by a status newer than the
STOP that says it is at rest. A drive not confirmed when its braking time has passed (|v|/a + two
status periods + `CONFIRM_MARGIN_S`; at its top speed when its speed is unknown) takes its next stage,
one braking time apart; after ``heartbeat_off`` the drive's watchdog time is added (its ``watchdog_s`` +
one host heartbeat period). **Silence counts as not confirmed**: a drive that reports nothing since the
STOP goes through every stage. After the last stage the round waits one more braking time for it to be
seen at rest; then it gives up on that drive (``unconfirmed``: the host cannot see it at rest, someone
must look). Every stage taken is recorded by the supervisor as a fault of kind ``stop`` (device
``stop:<stage>``) and listed in `escalations`.

The round goes on supervising after the confirmation: a drive seen at rest that reports motion again
although the host has sent it no motion command since the STOP (a delayed command, a drive that
restarts by itself) **re-opens** its escalation (``reopened``: STOP at once, then its next stages). A
drive the host commands to move after the STOP (the park move after an abort) is the host's again:
the round lets it go. A drive that never reported and was never commanded by this host cannot be
moving on the host's command; it is not waited for.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

#: added to every drive's braking time before its stop is judged (bus latency, scheduling)
CONFIRM_MARGIN_S = 0.1
#: what the record of each stage says was done
STAGE_TEXT = {
    "restop": "STOP sent again",
    "estop": "ESTOP broadcast on bus {bus}",
    "disable": "DISABLE VOLTAGE sent (power stage off)",
    "nmt_stop": "NMT STOP sent (the node leaves OPERATIONAL: its communication error reaction stops it)",
    "heartbeat_off": "host HEARTBEAT stopped: the drives' own watchdogs stop them",
}


@dataclass(frozen=True)
class Stage:
    """One escalation stage of a drive: `name` (a `STAGE_TEXT` key) and `act(reason)`; the host's
    heartbeat off is judged after the drive's watchdog time on top of its braking time."""

    name: str
    act: Callable[[str], None]

    @property
    def waits_for_watchdog(self) -> bool:
        return self.name == "heartbeat_off"


@dataclass
class Drive:
    """What the stop confirmation knows of one drive (registered by its actuator driver).

    status() -> (t_s, moving, velocity_mm_s) of the latest status, or None before the first;
    braking_s(v) -> the time the drive needs to come to rest from v (two status periods included);
    stop(reason): the protocol's STOP; stages: the escalation after the first STOP, the last one the
    host's heartbeat off; watchdog_s: the drive's own watchdog on the host heartbeat (0: none);
    last_motion_t() -> bench time of the host's latest motion command to it (None: none since it
    opened)."""

    name: str
    bus: str
    status: Callable[[], tuple[float, bool, float] | None]
    braking_s: Callable[[float], float]
    stop: Callable[[str], None]
    stages: tuple[Stage, ...]
    max_speed_mm_s: float
    watchdog_s: float = 0.0
    last_motion_t: Callable[[], float | None] = field(default=lambda: None)


@dataclass
class _DriveStop:
    drive: Drive
    #: statuses newer than this count (the STOP, or the re-opening STOP)
    t_ref: float
    deadline: float
    stage: int = 0
    #: time of the status that showed the drive at rest (None: not confirmed)
    confirmed_t: float | None = None
    given_up: bool = False
    #: the host commanded it to move after the STOP: no longer this round's
    released: bool = False


#: record(stage, message, t): the supervisor's fault record of a stage (kind "stop", device "stop:<stage>")
Record = Callable[[str, str, float], None]


class StopRound:
    """The confirmation of one STOP to every tracked drive (see the module docstring)."""

    def __init__(self, drives: list[Drive], t: float, heartbeat_period_s: float, record: Record,
                 quiet: Callable[..., None]):
        self.t_stop = t
        self.heartbeat_period_s = heartbeat_period_s
        self._on_stage = record
        self._quiet = quiet
        self.stops: list[_DriveStop] = []
        for d in drives:
            s = _DriveStop(d, t, t + d.braking_s(self._speed(d, t)) + CONFIRM_MARGIN_S)
            if d.status() is None and d.last_motion_t() is None:
                s.confirmed_t = t   # never heard of, never commanded: not moving on our command
            self.stops.append(s)

    # -- state
    @property
    def watching(self) -> bool:
        """Some drive is still this round's (confirmed ones included: motion re-opens them)."""
        return any(not s.released for s in self.stops)

    @property
    def pending(self) -> bool:
        """Some drive is neither confirmed at rest nor given up on."""
        return any(s.confirmed_t is None and not (s.given_up or s.released) for s in self.stops)

    @property
    def confirmed(self) -> bool:
        """Every drive was seen at rest after the STOP (or was commanded to move again by the host)."""
        return all(s.confirmed_t is not None or s.released for s in self.stops)

    @property
    def unconfirmed(self) -> list[str]:
        """The drives not (yet) seen at rest after the STOP."""
        return [s.drive.name for s in self.stops if s.confirmed_t is None and not s.released]

    def rest_t(self) -> float | None:
        """When the last drive was seen at rest (None while one is not confirmed)."""
        if not self.confirmed:
            return None
        return max((s.confirmed_t for s in self.stops if s.confirmed_t is not None), default=self.t_stop)

    def remaining_s(self, check_period_s: float) -> float:
        """An upper bound of the time this round may still need (every drive through every stage)."""
        worst = 0.0
        for s in self.stops:
            d = s.drive
            step = d.braking_s(d.max_speed_mm_s) + CONFIRM_MARGIN_S + check_period_s
            watchdog = d.watchdog_s + self.heartbeat_period_s if any(
                g.waits_for_watchdog for g in d.stages[s.stage:]) else 0.0
            worst = max(worst, (len(d.stages) - s.stage + 1) * step + watchdog)
        return worst

    # -- the check (every check period, under the supervisor's lock)
    def check(self, t: float) -> None:
        """Confirm, escalate, give up; re-open a drive that moves again on no command of the host."""
        due: dict[str, list[tuple[_DriveStop, str]]] = {}
        for s in self.stops:
            if s.released:
                continue
            d = s.drive
            lm = d.last_motion_t()
            if lm is not None and lm > self.t_stop:
                s.released = True   # the host moves it again (motion is refused while tripped)
                continue
            st = d.status()
            fresh = st is not None and st[0] > s.t_ref
            if s.confirmed_t is not None:
                if st is not None and fresh and st[1] and st[0] > s.confirmed_t:
                    self._reopen(s, st, t)
                continue
            if st is not None and fresh and not st[1]:
                s.confirmed_t = st[0]
                continue
            if s.given_up or t < s.deadline:
                continue
            seen = _describe(d, st, fresh, t)
            if s.stage < len(d.stages):
                stage = d.stages[s.stage]
                s.stage += 1
                due.setdefault(stage.name, []).append((s, seen))
                self._quiet(stage.act, f"safety: stop not confirmed ({stage.name})")
                s.deadline = self._next_deadline(d, t, stage)
            else:
                s.given_up = True
                due.setdefault("unconfirmed", []).append((s, seen))
        for name, items in due.items():
            names = ", ".join(f"{s.drive.name} ({seen})" for s, seen in items)
            after = t - min(s.t_ref for s, _ in items)
            if name == "unconfirmed":
                msg = (f"drive(s) {names} not seen at rest {after:.2f} s after the STOP, after every "
                       "escalation stage and the drive's own watchdog time: the host cannot confirm the "
                       "stop; check the drive(s) before going near the bench")
            else:
                what = "; ".join(sorted({STAGE_TEXT[name].format(bus=s.drive.bus) for s, _ in items}))
                msg = (f"drive(s) {names} not at rest {after:.2f} s after the STOP (braking time "
                       f"exceeded): {what}")
            self._on_stage(name, msg, t)

    def _reopen(self, s: _DriveStop, st: tuple[float, bool, float], t: float) -> None:
        d = s.drive
        self._quiet(d.stop, "safety: moving again after its stop was confirmed")
        since = t - (s.confirmed_t if s.confirmed_t is not None else t)
        msg = (f"drive {d.name} moves again ({st[2]:+.2f} mm/s) {since:.2f} s after it was seen at rest, "
               "with no motion command from the host since the STOP: STOP sent, its escalation goes on")
        s.confirmed_t, s.given_up, s.t_ref = None, False, t
        s.deadline = t + d.braking_s(abs(st[2])) + CONFIRM_MARGIN_S
        self._on_stage("reopened", msg, t)

    def _next_deadline(self, d: Drive, t: float, stage: Stage) -> float:
        """When the stage just taken is judged: a braking time, plus the watchdog time after the
        heartbeat off."""
        wait = d.braking_s(self._speed(d, t)) + CONFIRM_MARGIN_S
        if stage.waits_for_watchdog:
            wait += d.watchdog_s + self.heartbeat_period_s
        return t + wait

    @staticmethod
    def _speed(d: Drive, t: float) -> float:
        """The drive's speed for its braking time: its latest status if recent, else its top speed."""
        st = d.status()
        if st is not None and t - st[0] <= d.braking_s(0.0):
            return abs(st[2])
        return d.max_speed_mm_s


def _describe(d: Drive, st: tuple[float, bool, float] | None, fresh: bool, t: float) -> str:
    if st is None:
        return "silent: no status ever"
    if not fresh or t - st[0] > d.braking_s(0.0):
        return f"silent for {t - st[0]:.2f} s, last seen at {st[2]:+.2f} mm/s"
    return f"still moving at {st[2]:+.2f} mm/s"
