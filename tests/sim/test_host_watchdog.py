"""The devices supervise the host: the Rig's own HEARTBEAT (0x700 + host node) and the actuator
firmware's watchdog (COMMAND_TIMEOUT), in virtual time."""

from __future__ import annotations

import math

import pytest

from common.errors import ConfigError, SafetyFault
from drivers.sim import firmware as fw

HOST_HB_ID = 0x700 + 127


def _tx_frames(rig, frame_id=HOST_HB_ID):
    out = []
    rig.subscribe(lambda ev: out.append(ev.payload) if ev.kind == "can" and ev.topic.endswith("/tx")
                  and ev.payload.arbitration_id == frame_id else None)
    return out


def _homed(rig):
    """Actuator a1 enabled and homed (waits in virtual time)."""
    a = rig.actuators["a1"]
    rig.wait(0.05)
    a.enable()
    rig.wait(0.05)
    a.home()
    assert a.wait_idle(30.0) and a.state.homed
    return a


def _ready_moving(rig, target=90.0, speed=20.0):
    a = _homed(rig)
    a.move_to(target, speed)
    rig.wait(0.5)
    assert a.state.moving and abs(a.state.velocity_mm_s) == pytest.approx(speed, abs=0.05)
    return a


def test_host_heartbeat_frames_are_decodable_and_periodic(sim_rig):
    rig = sim_rig()
    frames = _tx_frames(rig)
    rig.wait(2.0)
    assert 20 <= len(frames) <= 21
    codec = rig.codec
    decoded = [codec.decode(m) for m in frames]
    assert {(name, node) for name, node, _ in decoded} == {("HEARTBEAT", 127)}
    assert all(v["hb_state"] == 5 for _, _, v in decoded)        # OPERATIONAL
    counters = [int(v["hb_counter"]) for _, _, v in decoded]
    assert counters == [(counters[0] + i) & 0xFF for i in range(len(counters))]
    gaps = [b.timestamp - a.timestamp for a, b in zip(frames, frames[1:], strict=False)]
    assert max(gaps) == pytest.approx(0.1, abs=1e-6) and min(gaps) == pytest.approx(0.1, abs=1e-6)
    # the firmware saw them: its watchdog is armed with a fresh time
    a1 = rig.sim.bench.fw.actuators["a1"]
    assert a1.host_seen_s is not None and rig.clock.now() - a1.host_seen_s <= 0.1 + 1e-6
    assert rig.links["can0"].stats.tx >= len(frames)


def test_heartbeat_rate_and_node_configurable():
    from drivers.config import parse_config
    from drivers.sim.bench import open_sim_rig

    data = {"bench": {"host_node": 100}, "safety": {"host_heartbeat_hz": 20.0},
            "buses": {"can0": {"interface": "virtual", "channel": "t"}},
            "actuators": {"a1": {"node": 3, "travel_mm": [0.0, 100.0], "max_speed_mm_s": 20.0,
                                 "max_accel_mm_s2": 100.0}}}
    cfg = parse_config(data, source="<test>")
    assert cfg.host_node == 100 and cfg.safety.host_heartbeat_hz == 20.0
    rig = open_sim_rig(cfg, seed=0, fixture="none")
    try:
        frames = _tx_frames(rig, 0x700 + 100)
        rig.wait(1.0)
        assert 20 <= len(frames) <= 21
        assert rig.sim.bench.fw.actuators["a1"].host_seen_s is not None
    finally:
        rig.close()


def test_heartbeat_off_leaves_the_watchdog_unarmed():
    from drivers.config import parse_config
    from drivers.sim.bench import open_sim_rig

    data = {"safety": {"host_heartbeat_hz": 0},
            "buses": {"can0": {"interface": "virtual", "channel": "t"}},
            "actuators": {"a1": {"node": 3, "travel_mm": [0.0, 100.0], "max_speed_mm_s": 20.0,
                                 "max_accel_mm_s2": 100.0, "home_speed_mm_s": 5.0}}}
    rig = open_sim_rig(parse_config(data, source="<test>"), seed=0, fixture="none")
    try:
        frames = _tx_frames(rig)
        a = _homed(rig)
        a.move_to(90.0, 20.0)
        assert a.wait_idle(10.0) and a.at_target()     # no heartbeat, no watchdog: a normal move
        assert frames == [] and rig.sim.bench.fw.actuators["a1"].host_seen_s is None
        assert not rig.faults
    finally:
        rig.close()


@pytest.mark.parametrize("host_node, where", [(3, "a1"), (17, "lc")])
def test_host_node_must_not_collide_with_a_device(host_node, where):
    from drivers.config import parse_config

    data = {"bench": {"host_node": host_node},
            "buses": {"can0": {"interface": "virtual", "channel": "t"}},
            "actuators": {"a1": {"node": 3, "travel_mm": [0.0, 100.0], "max_speed_mm_s": 20.0,
                                 "max_accel_mm_s2": 100.0}},
            "loadcells": {"lc": {"node": 17, "gain_n_per_count": 1e-4}}}
    with pytest.raises(ConfigError, match=rf"host_node {host_node} is also the node id of '{where}'"):
        parse_config(data, source="<test>")


@pytest.mark.parametrize("bad", [-1, 1e6, "fast"])
def test_bad_host_heartbeat_rate_is_a_config_error(bad):
    from drivers.config import parse_config

    with pytest.raises(ConfigError, match="host_heartbeat_hz"):
        parse_config({"safety": {"host_heartbeat_hz": bad}}, source="<test>")


def _stop_bound_s(fwa, timeout_s=0.5):
    """Latest time after the last heartbeat by which the drive must be at rest: the timeout, one
    watchdog check (a motion tick), the ramp v/a, the host's heartbeat period and slack of a tick."""
    return timeout_s + 0.1 + fwa.p.max_speed_mm_s / fwa.p.max_accel_mm_s2 + 0.01


def test_link_cut_mid_move_stops_the_drive_and_the_host_records_command_timeout(sim_rig):
    rig = sim_rig()
    a = _ready_moving(rig)
    fwa = rig.sim.bench.fw.actuators["a1"]
    start_mm = a.state.position_mm
    states = []
    rig.subscribe(lambda ev: states.append(ev.payload) if ev.topic == "/actuators/a1/state" else None)
    cut = rig.sim.inject("host_drop")          # every host frame is lost from now on
    t_cut = rig.clock.now()
    with pytest.raises(SafetyFault) as ei:
        rig.wait(2.0)
    f = rig.faults[0]
    assert (f.kind, f.device) == ("device", "a1")
    assert "COMMAND_TIMEOUT" in str(f) and "host's HEARTBEAT" in str(f) and "reset_fault()" in str(f)
    assert ei.value is f
    # the drive itself noticed after its timeout (not before), and was at rest within the bound
    last_hb = fwa.host_seen_s                 # the last heartbeat before the cut (none since)
    assert t_cut - 0.1 - 1e-6 <= last_hb <= t_cut
    assert 0.5 <= f.t_s - last_hb <= 0.5 + 0.02
    assert fwa.fault == fw.FAULT_COMMAND_TIMEOUT and fwa.host_timeouts == 1
    rig.sim.bench.clock.sleep(_stop_bound_s(fwa) - (rig.clock.now() - t_cut) + 0.05)
    assert fwa.mode == "idle" and fwa.v_mm_s == 0.0
    assert a.state.fault == fw.FAULT_COMMAND_TIMEOUT and not a.state.moving
    # it ramped down at the drive's acceleration (statuses at intermediate speeds, fault latched)
    ramp = [st for st in states if st["fault"] == fw.FAULT_COMMAND_TIMEOUT and st["moving"]]
    assert len(ramp) >= 5 and any(2.0 < st["velocity_mm_s"] < 18.0 for st in ramp)
    # mean deceleration over the ramp = the drive's acceleration limit (a dead stop would be a step)
    first, last = ramp[0], ramp[-1]
    decel = (first["velocity_mm_s"] - last["velocity_mm_s"]) / (last["t_s"] - first["t_s"])
    assert decel == pytest.approx(fwa.p.max_accel_mm_s2, rel=0.1)
    travelled = a.state.position_mm - start_mm
    assert 20.0 * 0.4 < travelled < 20.0 * (0.5 + 0.1) + 1.0
    assert a.state.position_mm < 90.0 - 1.0
    assert cut.hits > 0 and rig.sim.bench.faults.bus_errors.dropped == cut.hits


def test_fault_is_latched_until_reset_fault_then_motion_works_again(sim_rig):
    rig = sim_rig()
    a = _ready_moving(rig)
    fwa = rig.sim.bench.fw.actuators["a1"]
    cut = rig.sim.inject("host_drop", message="HEARTBEAT")   # only the heartbeat is lost
    with pytest.raises(SafetyFault):
        rig.wait(2.0)
    cut.clear()
    rig.sim.bench.clock.sleep(1.0)
    assert fwa.fault == fw.FAULT_COMMAND_TIMEOUT     # the heartbeat is back; the fault stays
    rig.clear_faults()
    a.reset_fault()
    rig.sim.bench.clock.sleep(0.05)     # (the statuses before the reset trip the host again)
    assert fwa.fault == fw.FAULT_NONE and a.state.fault == 0
    rig.clear_faults()
    a.move_to(20.0, 10.0)
    assert a.wait_idle(20.0) and a.at_target(0.1)
    assert not rig.faults


def test_firmware_refuses_motion_while_latched(host):
    h = host()
    fwa = h.bench.fw.actuators["a1"]
    h.act(fw.CMD_ENABLE)
    h.run(0.05)
    fwa.fault = fw.FAULT_COMMAND_TIMEOUT
    h.act(fw.CMD_JOG, speed=5.0)
    h.run(0.2)
    assert fwa.mode == "idle" and fwa.rejected_commands == 1


def test_host_process_hangs_mid_jog_the_drive_stops_itself(sim_rig):
    """The host stops beating (hung / died) but nothing else changes on the bus."""
    rig = sim_rig()
    a = _homed(rig)
    a.jog(15.0)
    rig.wait(0.3)
    fwa = rig.sim.bench.fw.actuators["a1"]
    assert fwa.mode == "jog"
    rig.host_heartbeat.stop()
    t_stop = rig.clock.now()
    last_hb = fwa.host_seen_s
    bench_clock = rig.sim.bench.clock
    # the host does nothing any more: time passes for the devices only
    bench_clock.sleep(0.5 - (t_stop - last_hb) - 0.02)
    assert fwa.mode == "jog" and fwa.fault == 0           # not before the timeout
    bench_clock.sleep(_stop_bound_s(fwa) - 0.5 + 0.02)
    assert fwa.fault == fw.FAULT_COMMAND_TIMEOUT and fwa.mode == "idle" and fwa.v_mm_s == 0.0
    assert rig.faults and "COMMAND_TIMEOUT" in str(rig.faults[0])   # the rig still pumps


def test_motion_command_after_the_host_heartbeat_stopped_is_refused(host):
    h = host()
    fwa = h.bench.fw.actuators["a1"]
    hb = h.db.get_message_by_name("HEARTBEAT")
    import can

    def beat(counter):
        data = hb.encode({"hb_state": 5, "hb_counter": counter})
        h.bus.send(can.Message(arbitration_id=HOST_HB_ID, data=data, is_extended_id=False))

    beat(0)
    h.act(fw.CMD_ENABLE)
    h.run(0.05)
    assert fwa.enabled and fwa.host_seen_s is not None
    h.run(0.6)                                  # idle, enabled: no timeout while at rest
    assert fwa.fault == fw.FAULT_NONE
    h.act(fw.CMD_JOG, speed=5.0)                 # ... but motion without a live host is refused
    h.run(0.05)
    assert fwa.fault == fw.FAULT_COMMAND_TIMEOUT and fwa.mode == "idle" and fwa.v_mm_s == 0.0
    status = h.decoded(fw.ACT_STATUS, 3)[-1][1]
    assert status["act_fault"] == fw.FAULT_COMMAND_TIMEOUT
    h.act(fw.CMD_RESET_FAULT)
    beat(1)
    h.run(0.05)
    h.act(fw.CMD_JOG, speed=5.0)
    h.run(0.1)
    assert fwa.fault == fw.FAULT_NONE and fwa.mode == "jog"


def test_long_run_with_the_heartbeat_never_trips(sim_rig):
    rig = sim_rig()
    a = _homed(rig)
    for i in range(12):                       # 12 back-and-forth moves, ~60 s of virtual time
        a.move_to(80.0 if i % 2 == 0 else 5.0, 20.0)
        assert a.wait_idle(10.0) and a.at_target(0.1)
    rig.wait(20.0)                            # and a long idle stretch
    fwa = rig.sim.bench.fw.actuators["a1"]
    assert not rig.faults and fwa.fault == 0 and fwa.host_timeouts == 0
    assert rig.host_heartbeat.sent >= 10 * (rig.clock.now() - rig.sim.bench.t0_s) - 1


def test_watchdog_off_by_sim_param(sim_rig):
    rig = sim_rig({"actuators": {"a1": {"host_timeout_s": 0}}})
    a = _ready_moving(rig, target=40.0)
    rig.sim.inject("host_drop", message="HEARTBEAT")
    assert a.wait_idle(10.0) and a.at_target(0.1)
    assert not rig.faults


def test_host_drop_options_are_checked(sim_rig):
    rig = sim_rig()
    with pytest.raises(ConfigError, match="unknown bus"):
        rig.sim.inject("host_drop", bus="nope")
    with pytest.raises(ConfigError, match="unknown DBC message"):
        rig.sim.inject("host_drop", message="NOPE")
    with pytest.raises(ConfigError, match="probability"):
        rig.sim.inject("host_drop", probability=2.0)
    with pytest.raises(ConfigError, match="host_timeout_s"):
        sim_rig({"actuators": {"a1": {"host_timeout_s": -1.0}}})
    assert math.isfinite(rig.clock.now())


def test_partial_host_drop_counts_and_a_stop_sent_during_the_cut_is_lost(sim_rig):
    rig = sim_rig()
    a = _ready_moving(rig)
    cut = rig.sim.inject("host_drop", count=3)
    a.stop()                                    # lost: the first of the 3
    rig.wait(0.2)
    assert not cut.active and cut.hits == 3
    assert rig.sim.bench.fw.actuators["a1"].mode == "move"   # STOP never arrived
    assert not rig.faults                        # two heartbeats lost < 0.5 s: no timeout


def test_same_seed_same_frames_with_the_host_heartbeat(sim_rig):
    def run():
        rig = sim_rig(seed=7)
        frames = []
        rig.subscribe(lambda ev: frames.append((ev.topic, ev.t_s, ev.payload.arbitration_id,
                                                bytes(ev.payload.data))) if ev.kind == "can" else None)
        a = _homed(rig)
        rig.sim.inject("host_drop", message="HEARTBEAT", at_s=rig.clock.now() - rig.sim.bench.t0_s + 0.3)
        a.move_to(80.0, 20.0)
        try:
            rig.wait(3.0)
        except SafetyFault:
            pass
        return frames, [str(f) for f in rig.faults]

    f1, faults1 = run()
    f2, faults2 = run()
    assert f1 == f2 and faults1 == faults2
    assert any(fid == HOST_HB_ID for _, _, fid, _ in f1) and "COMMAND_TIMEOUT" in faults1[0]


def test_recorded_sim_run_with_a_watchdog_trip_replays_bit_for_bit(sim_rig, tmp_path):
    """The host heartbeats are tx frames of the log; replaying it through the drivers (ReplayBus,
    LogClock) reproduces every decoded state, sends no heartbeat of its own, and shows the
    device's COMMAND_TIMEOUT again."""
    from bench.record import Recorder, open_log
    from bench.record.replay_bus import ReplayBus
    from drivers.backend import HardwareBackend
    from drivers.clock import LogClock
    from drivers.rig import Rig

    path = tmp_path / "cut.mcap"
    rig = sim_rig()
    live = []
    rig.subscribe(live.append)
    rec = Recorder(path, metadata={"test": "host watchdog"}, flush_thread=False)
    rig.subscribe(rec.on_event)
    a = _ready_moving(rig, target=60.0)
    rig.sim.inject("host_drop", message="HEARTBEAT")
    with pytest.raises(SafetyFault):
        rig.wait(2.0)
    assert "COMMAND_TIMEOUT" in str(rig.faults[0])
    cfg = rig.config
    rig.close(stop=False)
    rec.close()
    del a

    log = open_log(path)
    tx = [m for m in log.can_frames(directions=("tx",)) if m.arbitration_id == HOST_HB_ID]
    assert len(tx) == rig.host_heartbeat.sent >= 10
    live_states = [(e.topic, e.t_s, e.payload) for e in live if e.kind == "state"]
    bus = ReplayBus(str(path), bus="can0")
    replay = Rig(cfg, backend=HardwareBackend(LogClock(log.start_s), buses={"can0": bus}))
    again = []
    replay.subscribe(again.append)
    try:
        while not bus.finished:
            replay.pump()
        assert replay.host_heartbeat.sent == 0 and not replay.host_heartbeat.running
        assert [(e.topic, e.t_s, e.payload) for e in again if e.kind == "state"] == live_states
        assert replay.faults and "COMMAND_TIMEOUT" in str(replay.faults[0])
    finally:
        replay.close(stop=False)
        bus.shutdown()
