"""A trip always stops the motion: the host confirms the stop and escalates (STOP again, the
ESTOP broadcast, its HEARTBEAT off) when a drive still moves after its braking time — a fault
campaign with lost, delayed and duplicated host→drive frames, in virtual time."""

from __future__ import annotations

import pytest

from common.errors import SafetyFault
from drivers.sim import firmware as fw


def _ready_moving(rig, target=90.0, speed=10.0):
    a = rig.actuators["a1"]
    rig.wait(0.05)
    a.enable()
    rig.wait(0.05)
    a.home()
    assert a.wait_idle(30.0) and a.state.homed
    a.move_to(target, speed)
    rig.wait(1.0)
    assert a.state.moving
    return a


def _trip_with(rig, fault: dict | None):
    """Overload trip of the load cell while a1 moves to 90 mm; `fault` armed on the host's frames
    just before. Returns the drive's firmware position at the trip."""
    a = _ready_moving(rig)
    if fault is not None:
        rig.sim.inject(**fault)
    rig.sim.inject("overload", device="lc", force_n=80.0)
    with pytest.raises(SafetyFault):
        rig.wait(0.1)
    assert rig.faults[0].kind == "overload"
    return a, rig.sim.bench.fw.actuators["a1"].motor_mm


def _let_pass(rig, seconds):
    rig.sim.bench.clock.sleep(seconds)   # time passes regardless of the tripped rig


def _escalation_faults(rig):
    return [f for f in rig.faults if f.kind == "stop"]


def test_a_lost_stop_is_sent_again(sim_rig):
    """The issue's case: one dropped ACT_CMD (the STOP of the trip); the drive went on 78 mm."""
    rig = sim_rig()
    events = []
    rig.subscribe(lambda ev: events.append(ev.payload) if ev.kind == "fault" else None)
    a, x_trip = _trip_with(rig, {"fault": "host_drop", "message": "ACT_CMD", "count": 1})
    _let_pass(rig, 3.0)
    drive = rig.sim.bench.fw.actuators["a1"]
    assert drive.v_mm_s == 0.0 and drive.mode == "idle"
    assert drive.motor_mm - x_trip < 5.0                      # not the 78 mm of a finished move
    assert rig.safety.escalations == ["restop"] and rig.safety.stop_confirmed
    (esc,) = _escalation_faults(rig)
    assert esc.device == "stop:restop" and "still moving" in str(esc) and "STOP sent again" in str(esc)
    assert any(e["kind"] == "stop" for e in events)        # recorded on /faults
    assert rig.sim.bench.faults.bus_errors.dropped == 1


def test_stop_lost_twice_escalates_to_the_estop_broadcast(sim_rig):
    rig = sim_rig()
    a, x_trip = _trip_with(rig, {"fault": "host_drop", "message": "ACT_CMD", "count": 2})
    _let_pass(rig, 3.0)
    drive = rig.sim.bench.fw.actuators["a1"]
    assert drive.v_mm_s == 0.0 and drive.fault == fw.FAULT_ESTOP
    assert drive.motor_mm - x_trip < 6.0
    assert rig.safety.escalations == ["restop", "estop"]
    assert [f.device for f in _escalation_faults(rig)] == ["stop:restop", "stop:estop"]


def test_stop_and_estop_lost_end_with_the_heartbeat_off_and_the_watchdog(sim_rig):
    """STOP, STOP again and ESTOP all lost (the heartbeat still arrives, keeping the drive's
    watchdog satisfied): the host stops its HEARTBEAT, the drive's watchdog ramps it down."""
    rig = sim_rig()
    rig.sim.inject("host_drop", message="ESTOP")
    a, x_trip = _trip_with(rig, {"fault": "host_drop", "message": "ACT_CMD"})
    _let_pass(rig, 3.0)
    drive = rig.sim.bench.fw.actuators["a1"]
    assert drive.v_mm_s == 0.0 and drive.fault == fw.FAULT_COMMAND_TIMEOUT
    assert drive.motor_mm - x_trip < 15.0         # ~1.2 s at 10 mm/s, not the 80 mm left
    assert rig.safety.escalations == ["restop", "estop", "heartbeat_off"]
    assert not rig.host_heartbeat.running
    assert "watchdogs" in str(_escalation_faults(rig)[-1])


def test_a_cut_host_link_is_stopped_by_the_drive_watchdog(sim_rig):
    """Every host frame lost: the escalation's frames are lost too; the missing heartbeat lets the
    drive's own watchdog stop it, and the host records what it tried."""
    rig = sim_rig()
    a, x_trip = _trip_with(rig, {"fault": "host_drop"})
    _let_pass(rig, 3.0)
    drive = rig.sim.bench.fw.actuators["a1"]
    assert drive.v_mm_s == 0.0 and drive.fault == fw.FAULT_COMMAND_TIMEOUT
    assert drive.motor_mm - x_trip < 8.0
    assert rig.safety.escalations[:1] == ["restop"] and rig.safety.stop_confirmed


def test_a_delayed_stop_is_confirmed_or_repeated(sim_rig):
    rig = sim_rig()
    a, x_trip = _trip_with(rig, {"fault": "host_delay", "message": "ACT_CMD", "delay_s": 0.5, "count": 1})
    _let_pass(rig, 3.0)
    drive = rig.sim.bench.fw.actuators["a1"]
    assert drive.v_mm_s == 0.0 and drive.motor_mm - x_trip < 5.0
    assert rig.safety.escalations == ["restop"] and rig.safety.stop_confirmed


@pytest.mark.parametrize("fault", [None, {"fault": "host_duplicate", "message": "ACT_CMD"},
                                   {"fault": "host_delay", "message": "ACT_CMD", "delay_s": 0.02}])
def test_a_stop_that_arrives_is_confirmed_without_escalation(sim_rig, fault):
    rig = sim_rig()
    a, x_trip = _trip_with(rig, fault)
    _let_pass(rig, 2.0)
    drive = rig.sim.bench.fw.actuators["a1"]
    assert drive.v_mm_s == 0.0 and drive.motor_mm - x_trip < 2.0
    assert rig.safety.stop_confirmed and rig.safety.escalations == []
    assert not _escalation_faults(rig) and rig.host_heartbeat.running


def test_the_engine_waits_for_the_confirmed_stop_and_records_the_escalation():
    """A run that trips with its STOPs lost (the trip's and the engine's own) ends only once the drive
    is at rest, and says so."""
    from bench.running.engine import Engine
    from bench.running.plan import Home, Move
    from drivers.sim.bench import open_sim_rig
    from tests.sim.conftest import LinearSpringPlant, small_config

    faults = [{"kind": "host_drop", "message": "ACT_CMD", "count": 2, "at_s": 6.0},
              {"kind": "overload", "device": "lc", "force_n": 80.0, "at_s": 6.05}]
    rig = open_sim_rig(small_config({"faults": faults}), seed=0)
    try:
        rig.sim.mount(LinearSpringPlant())
        eng = Engine(rig, progress=False, interactive=False)

        def plan():
            yield Home(("a1",))
            yield Move("a1", 90.0, 10.0)

        with pytest.raises(SafetyFault, match="overload"):
            eng.run(plan(), name="t")
        drive = rig.sim.bench.fw.actuators["a1"]
        assert drive.v_mm_s == 0.0 and drive.motor_mm < 80.0
        assert rig.safety.escalations == ["restop"]
        (ev,) = [e for e in eng.events if e["kind"] == "stop_escalated"]
        assert ev["escalations"] == ["restop"] and ev["confirmed"] is True
    finally:
        rig.close()
