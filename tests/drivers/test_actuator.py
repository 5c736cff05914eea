"""Lead-screw actuator driver against the fake firmware (virtual bus, virtual time)."""

from __future__ import annotations

import pytest

from common.errors import LimitError


def test_status_decoded_and_published(bench):
    env = bench()
    a = env.rig.actuators["a1"]
    st = a.state
    assert st is not None and st.position_mm == pytest.approx(10.0)
    assert st.current_a == pytest.approx(0.2) and not st.enabled and not st.homed
    assert a.hb_state_name == "OPERATIONAL"
    states = [e for e in env.events if e.topic == "/actuators/a1/state"]
    # 100 Hz status for 0.2 s
    assert 18 <= len(states) <= 21
    assert states[-1].payload == st._asdict() and states[-1].kind == "state"
    assert set(states[-1].payload) == {"t_s", "position_mm", "velocity_mm_s", "current_a", "enabled", "homed",
                                       "moving", "limit_low", "limit_high", "fault"}


def test_enable_home_move_stop(bench, fw):
    env = bench()
    rig = env.rig
    a = rig.actuators["a1"]
    a.enable()
    rig.wait(0.05)
    assert a.state.enabled
    a.home()
    assert rig.wait_until(lambda: a.state.homed, 0.5)
    assert a.state.position_mm == 0.0
    a.move_to(50.0, 20.0)
    assert not a.idle()  # the status before the command does not count
    assert rig.wait_until(a.at_target, 5.0)
    # 50 mm at 20 mm/s = 2.5 s (+ status latency)
    assert 2.5 <= rig.clock.now() - a.last_command_t <= 2.6
    assert a.state.position_mm == pytest.approx(50.0)
    a.jog(-5.0)
    rig.wait(0.5)
    a.stop()
    rig.wait(0.05)
    assert a.idle()
    assert a.state.position_mm == pytest.approx(47.5, abs=0.06)
    assert env.commands("a1") == ["ENABLE", "HOME", "MOVE", "JOG", "STOP"]
    move = env.actuators["a1"].commands[2]
    assert move["act_target_position"] == pytest.approx(50.0) and move["act_speed"] == pytest.approx(20.0)
    assert env.actuators["a1"].commands[1]["act_speed"] == pytest.approx(-5.0)  # home low: toward -
    seqs = [c["act_seq"] for c in env.actuators["a1"].commands]
    assert seqs == [0, 1, 2, 3, 4]   # 0: the first command of a host session (docs/firmware.md)
    cmds = [e.payload for e in env.events if e.kind == "command" and e.payload["device"] == "a1"]
    assert [c["command"] for c in cmds] == ["ENABLE", "HOME", "MOVE", "JOG", "STOP"]
    assert cmds[2]["setpoints"] == {"position_mm": 50.0, "speed_mm_s": 20.0}
    tx = [e for e in env.events if e.topic == "/can/can0/tx" and e.payload.arbitration_id == 0x201]
    assert len(tx) == 5


@pytest.mark.parametrize("call, match", [
    (lambda a: a.move_to(101.0, 5.0), r"target 101.000 mm is outside the soft travel limits \[0, 100\] mm"),
    (lambda a: a.move_to(-0.1, 5.0), "outside the soft travel limits"),
    (lambda a: a.move_to(float("nan"), 5.0), "not a finite number"),
    (lambda a: a.move_to(50.0, 25.0), r"move speed 25 mm/s exceeds max_speed_mm_s = 20"),
    (lambda a: a.move_to(50.0, 0.0), "must be > 0"),
    (lambda a: a.move_to(50.0, float("inf")), "not a finite number"),
    (lambda a: a.jog(-30.0), "exceeds max_speed_mm_s"),
])
def test_limits_checked_before_anything_is_sent(bench, fw, call, match):
    env = bench()
    fw.ready(env, "a1")
    a = env.rig.actuators["a1"]
    def commands_sent():  # every tx frame but the host's own heartbeats (drivers/host_heartbeat.py)
        return env.rig.links["can0"].stats.tx - env.rig.host_heartbeat.sent

    tx_before = commands_sent()
    n_cmds = len(env.actuators["a1"].commands)
    with pytest.raises(LimitError, match=match) as ei:
        call(a)
    assert "'a1'" in str(ei.value)
    env.rig.wait(0.05)
    assert commands_sent() == tx_before
    assert len(env.actuators["a1"].commands) == n_cmds
    assert not env.rig.faults


def test_move_requires_enabled_and_homed(bench):
    env = bench()
    a = env.rig.actuators["a1"]
    with pytest.raises(LimitError, match="not enabled; call enable"):
        a.move_to(10.0, 5.0)
    a.enable()
    env.rig.wait(0.05)
    with pytest.raises(LimitError, match=r"not homed; call home\(\) first"):
        a.move_to(10.0, 5.0)
    assert env.commands("a1") == ["ENABLE"]


def test_no_status_yet_is_a_clear_error(bench):
    env = bench(start=False)
    with pytest.raises(LimitError, match="no status received yet"):
        env.rig.actuators["a2"].jog(1.0)


def test_jog_stops_at_the_soft_limit(bench, fw):
    env = bench()
    fw.ready(env, "a2")
    rig = env.rig
    a = rig.actuators["a2"]
    a.move_to(45.0, 10.0)
    assert rig.wait_until(a.at_target, 10.0)
    a.jog(10.0)
    rig.wait(1.0)
    assert a.idle()
    # STOP goes out when position + stopping distance (10 mm/s · 10 ms + v²/2a = 0.6 mm) reaches
    # the limit (50 mm): the (ramp-free) fake stops inside the limit, within one status period
    d = a.stopping_distance_mm(10.0)
    assert d == pytest.approx(10.0 * 0.01 + 100.0 / 200.0)
    assert 50.0 - d - 10.0 * 0.01 - 1e-9 <= a.state.position_mm <= 50.0
    assert env.commands("a2")[-2:] == ["JOG", "STOP"]
    stop = [e.payload for e in env.events if e.kind == "command" and e.payload["device"] == "a2"][-1]
    assert "soft travel limit" in stop["reason"]
    with pytest.raises(LimitError, match="would leave the soft travel limits"):
        a.jog(10.0)
    a.jog(1.0)  # a slow jog creeps closer (shorter stopping distance), still inside
    rig.wait(2.0)
    assert a.idle() and 50.0 - a.stopping_distance_mm(1.0) - 0.02 <= a.state.position_mm <= 50.0
    with pytest.raises(LimitError, match="would leave the soft travel limits"):
        a.jog(1.0)
    a.jog(-1.0)  # away from the limit is fine
    assert not rig.faults


def test_estimate_move_and_rows(bench, fw):
    env = bench()
    a = env.rig.actuators["a1"]
    # from 10 mm to 90 mm at 20 mm/s with 100 mm/s^2: 80/20 + 20/100
    assert a.estimate_move_s(90.0, 20.0) == pytest.approx(4.2)
    rows = {r["name"]: r for r in env.rig.devices()}
    assert rows["a1"]["kind"] == "actuator" and rows["a1"]["node"] == 1
    assert rows["a1"]["value"].startswith("10.000 mm")
    assert rows["tip"]["kind"] == "loadcell" and rows["tension"]["kind"] == "tension"
    assert rows["a1"]["rate_hz"] == pytest.approx(100.0, rel=1e-6)
    assert rows["tip"]["rate_hz"] == pytest.approx(500.0, rel=1e-6)
