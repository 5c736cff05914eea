"""The stop confirmation of the safety layer (drivers/stop_confirm.py) on scripted drives: silence is
not a confirmation, every stage is taken and recorded, the watchdog time is waited for, motion after
the confirmation re-opens the escalation while tripped (and only then)."""

from __future__ import annotations

import pytest

from common.events import EventHub
from drivers.clock import VirtualClock
from drivers.config import SafetyConfig
from drivers.safety import SafetySupervisor
from drivers.stop_confirm import CONFIRM_MARGIN_S, Drive, Stage

BRAKE_S = 0.2 + 0.02          # 20 mm/s at 100 mm/s², two status periods at 100 Hz
WATCHDOG_S = 0.5


class Scripted:
    """A drive whose status the test sets; records what the supervisor asked of it."""

    def __init__(self, name="a1", stages=("restop", "estop", "heartbeat_off"), commanded=True):
        self.last_motion_t = -1.0 if commanded else None
        self.name = name
        self.state: tuple[float, bool, float] | None = None
        self.calls: list[tuple[str, float]] = []
        self.clock: VirtualClock | None = None
        self.drive = Drive(
            name, "can0", lambda: self.state, lambda v: abs(v) / 100.0 + 0.02,
            lambda reason: self._call("stop"),
            tuple(Stage(s, lambda reason, s=s: self._call(s)) for s in stages),
            max_speed_mm_s=20.0, watchdog_s=WATCHDOG_S, last_motion_t=lambda: self.last_motion_t)

    def _call(self, what):
        assert self.clock is not None
        self.calls.append((what, self.clock.now()))

    def report(self, moving, v=0.0):
        assert self.clock is not None
        self.state = (self.clock.now(), moving, v)


def supervisor(*drives):
    clock = VirtualClock()
    hub = EventHub()
    faults = []
    hub.subscribe(lambda ev: faults.append(ev.payload))
    sup = SafetySupervisor(SafetyConfig(host_heartbeat_hz=10.0), clock, hub, lambda reason, disable: [])
    for d in drives:
        d.clock = clock
        sup.track_drive(d.drive)
    return sup, clock, faults


def run(sup, clock, seconds, each=None):
    end = clock.now() + seconds
    while clock.now() < end - 1e-9:
        clock.advance_to(clock.now() + 0.01)
        if each is not None:
            each()
        sup.check()


def test_a_silent_drive_goes_through_every_stage_and_the_watchdog_time():
    d = Scripted()
    sup, clock, faults = supervisor(d)
    d.report(True, 20.0)                     # moving at 20 mm/s, then nothing more
    sup.trip("overload", "test trip", device="lc")
    t0 = clock.now()
    run(sup, clock, 3.0)
    assert [c for c, _ in d.calls] == ["restop", "estop", "heartbeat_off"]
    t = [t for _, t in d.calls]
    assert t[0] - t0 == pytest.approx(BRAKE_S + CONFIRM_MARGIN_S, abs=0.011)
    assert t[1] - t[0] == pytest.approx(BRAKE_S + CONFIRM_MARGIN_S, abs=0.011)
    stages = [f["device"] for f in faults if f["kind"] == "stop"]
    assert stages == ["stop:restop", "stop:estop", "stop:heartbeat_off", "stop:unconfirmed"]
    assert "silent" in faults[1]["message"]
    give_up = next(f for f in faults if f["device"] == "stop:unconfirmed")
    # after the heartbeat off: the drive's watchdog time + one heartbeat period + a braking time
    assert give_up["t_s"] - t[2] == pytest.approx(WATCHDOG_S + 0.1 + BRAKE_S + CONFIRM_MARGIN_S, abs=0.011)
    assert not sup.confirming and not sup.stop_confirmed
    assert sup.escalations == ["restop", "estop", "heartbeat_off", "unconfirmed"]


def test_a_drive_seen_at_rest_is_confirmed_without_escalation():
    d = Scripted()
    sup, clock, faults = supervisor(d)
    d.report(True, 10.0)
    sup.trip("overload", "test trip", device="lc")
    assert sup.confirming and not sup.stop_confirmed
    run(sup, clock, 0.05, each=lambda: d.report(False))
    assert sup.stop_confirmed and not sup.confirming and sup.escalations == []
    assert sup.rest_t is not None and sup.rest_t - sup.stop_t <= 0.011


def test_the_watchdog_time_is_waited_for_after_the_heartbeat_off():
    """A drive that its watchdog stops after the heartbeat went off is confirmed, not given up on."""
    d = Scripted()
    sup, clock, faults = supervisor(d)
    d.report(True, 20.0)
    sup.trip("overload", "test trip", device="lc")

    def drive():
        off = [t for c, t in d.calls if c == "heartbeat_off"]
        if off and clock.now() >= off[0] + WATCHDOG_S + 0.05:
            d.report(False)           # the watchdog acted
        else:
            d.report(True, 20.0)

    run(sup, clock, 3.0, each=drive)
    assert sup.escalations == ["restop", "estop", "heartbeat_off"] and sup.stop_confirmed


def test_motion_after_the_confirmation_reopens_the_escalation_while_tripped():
    d = Scripted()
    sup, clock, faults = supervisor(d)
    d.report(True, 10.0)
    sup.trip("overload", "test trip", device="lc")
    run(sup, clock, 0.05, each=lambda: d.report(False))
    assert sup.stop_confirmed
    run(sup, clock, 0.05, each=lambda: d.report(True, 3.0))   # a late command restarted it
    assert d.calls[0][0] == "stop" and sup.escalations == ["reopened"] and sup.confirming
    reopened = [f for f in faults if f.get("device") == "stop:reopened"]
    assert len(reopened) == 1 and "moves again" in reopened[0]["message"]
    run(sup, clock, 1.0, each=lambda: d.report(True, 3.0))     # and keeps moving: escalated on
    assert sup.escalations[:3] == ["reopened", "restop", "estop"]


def test_an_abort_is_confirmed_escalated_and_watched_until_the_host_moves_the_drive():
    d = Scripted()
    sup, clock, faults = supervisor(d)
    d.report(True, 10.0)
    sup.confirm_stop()                        # the engine's abort: STOP sent, no trip
    assert sup.confirming and not sup.faults
    run(sup, clock, 0.05, each=lambda: d.report(False))
    assert sup.stop_confirmed and not sup.faults
    run(sup, clock, 0.05, each=lambda: d.report(True, 2.0))      # a late command restarts it
    assert [c for c, _ in d.calls] == ["stop"] and sup.escalations == ["reopened"]
    run(sup, clock, 0.05, each=lambda: d.report(False))
    d.last_motion_t = clock.now()                                 # the park move after the abort
    run(sup, clock, 0.5, each=lambda: d.report(True, 5.0))
    assert [c for c, _ in d.calls] == ["stop"] and sup.stop_confirmed and not sup.confirming
    # an abort whose STOP is lost escalates like a trip
    sup.confirm_stop()
    run(sup, clock, 0.5, each=lambda: d.report(True, 10.0))
    assert sup.escalations[1:3] == ["restop", "estop"] and sup.faults[-1].kind == "stop"


def test_a_drive_never_heard_of_and_never_commanded_is_not_waited_for():
    quiet, moving = Scripted("spare", commanded=False), Scripted("a1")
    sup, clock, faults = supervisor(quiet, moving)
    moving.report(True, 10.0)
    sup.trip("overload", "test trip", device="lc")
    run(sup, clock, 0.05, each=lambda: moving.report(False))
    assert sup.stop_confirmed and quiet.calls == []


def test_a_drive_commanded_but_never_heard_of_is_escalated_on():
    lost = Scripted("a2", stages=("restop", "disable", "heartbeat_off", "nmt_stop"))
    sup, clock, faults = supervisor(lost)
    sup.trip("overload", "test trip", device="lc")
    run(sup, clock, 3.0)
    assert [c for c, _ in lost.calls] == ["restop", "disable", "heartbeat_off", "nmt_stop"]
    assert "no status ever" in faults[1]["message"]
    t = dict(lost.calls)
    # the NMT STOP waits for the drive's watchdog after the heartbeat off
    assert t["nmt_stop"] - t["heartbeat_off"] == pytest.approx(
        BRAKE_S + CONFIRM_MARGIN_S + WATCHDOG_S + 0.1, abs=0.011)


def test_clear_ends_the_round():
    d = Scripted()
    sup, clock, faults = supervisor(d)
    d.report(True, 10.0)
    sup.trip("overload", "test trip", device="lc")
    sup.clear()
    assert not sup.confirming and sup.stop_confirmed and sup.escalations == []
    run(sup, clock, 1.0)
    assert d.calls == []
