"""Every safety fault path ends in STOP to all actuators, a recorded fault, a clear message,
in bounded virtual time (no sleeps)."""

from __future__ import annotations

import can
import pytest

from common.errors import SafetyFault


def _moving(env, fw):
    """Both actuators homed and moving (a long MOVE), so a STOP is observable."""
    fw.ready(env, "a1", "a2")
    env.rig.actuators["a1"].move_to(100.0, 5.0)
    env.rig.actuators["a2"].move_to(-50.0, 2.0)
    env.rig.wait(0.1)
    assert env.actuators["a1"].mode == "move" and env.actuators["a2"].mode == "move"


def _assert_stopped(env, fw, kind, device, text):
    rig = env.rig
    assert rig.faults, "no fault recorded"
    f = rig.faults[0]
    assert f.kind == kind and f.device == device
    assert text in str(f)
    assert f.t_s is not None
    # a STOP frame left for every actuator at the fault time ...
    stops = set()
    for e in env.events:
        if e.topic == "/can/can0/tx" and e.t_s == f.t_s and e.payload.arbitration_id & 0x780 == 0x200:
            v = fw.MSG["ACT_CMD"].decode(e.payload.data, decode_choices=False)
            if fw.CMD_NAME[v["act_command"]] == "STOP":
                stops.add(e.payload.arbitration_id & 0x7F)
    assert stops == {a.node for a in rig.actuators.values()}
    # ... and every powered firmware stopped
    rig.clock.sleep(0.05)  # let the fake firmware consume the frames (no rig.wait: it raises)
    for name, fake in env.actuators.items():
        if not fake.silent:
            assert "STOP" in env.commands(name), name
            assert fake.mode == "idle", name
    # the fault is an event (the recorder records it)
    faults = [e for e in env.events if e.kind == "fault"]
    assert faults and faults[0].topic == "/faults" and faults[0].payload == f.as_dict()
    # the run is faulted: wait raises, motion is refused, stop is allowed
    with pytest.raises(SafetyFault) as ei:
        rig.wait(0.1)
    assert ei.value is f
    with pytest.raises(SafetyFault, match="refused"):
        rig.actuators["a1"].move_to(10.0, 1.0)
    rig.actuators["a1"].stop()
    return f


def test_overload_on_a_load_cell(bench, fw):
    env = bench()
    _moving(env, fw)
    t0 = env.rig.clock.now()
    env.forces["tip"].force_n = 6.0  # threshold 5 N
    with pytest.raises(SafetyFault) as ei:
        env.rig.wait(1.0)
    assert ei.value.kind == "overload"
    assert env.rig.clock.now() - t0 < 0.03  # tripped at the next sample, wait returned early
    f = _assert_stopped(env, fw, "overload", "loadcell:tip", "exceeds the overload threshold 5 N")
    assert "loadcell 'tip' (node 17" in str(f)


def test_overload_flag_from_the_sensor(bench, fw):
    env = bench()
    env.forces["tension"].overload_flag = 1
    with pytest.raises(SafetyFault, match="the sensor reports overload"):
        env.rig.wait(0.1)
    _assert_stopped(env, fw, "overload", "tension:tension", "overload")


def test_overload_action_disable(bench, fw):
    toml = {**fw.BASE_TOML, "safety": {"overload_action": "disable"}}
    env = bench(toml)
    _moving(env, fw)
    env.forces["tip"].force_n = -7.0
    with pytest.raises(SafetyFault):
        env.rig.wait(0.5)
    env.rig.clock.sleep(0.05)
    for name, fake in env.actuators.items():
        assert env.commands(name)[-2:] == ["STOP", "DISABLE"]
        assert not fake.enabled


def test_sustained_overload_is_one_fault(bench, fw):
    env = bench()
    env.forces["tip"].force_n = 9.0
    with pytest.raises(SafetyFault):
        env.rig.wait(0.1)
    env.rig.clock.sleep(0.5)
    assert len(env.rig.faults) == 1
    assert len([e for e in env.events if e.kind == "fault"]) == 1


def test_heartbeat_loss(bench, fw):
    env = bench()
    _moving(env, fw)
    env.actuators["a2"].silent = True  # power loss of node 2: no status, no heartbeat
    t0 = env.rig.clock.now()
    with pytest.raises(SafetyFault) as ei:
        env.rig.wait(5.0)
    dt = env.rig.clock.now() - t0
    assert 0.2 <= dt <= 0.3 + 0.1 + 0.02  # timeout 0.3 s after the last heartbeat (10 Hz) + check period
    assert ei.value.kind == "heartbeat"
    _assert_stopped(env, fw, "heartbeat", "a2",
                    "actuator 'a2' (node 2 on bus 'can0'): heartbeat lost (silent for")


def test_status_lost_with_heartbeat_alive(bench, fw):
    env = bench()
    _moving(env, fw)
    env.actuators["a1"].status_silent = True
    with pytest.raises(SafetyFault):
        env.rig.wait(2.0)
    f = _assert_stopped(env, fw, "device", "a1", "status lost (no ACT_STATUS)")
    assert "timeout 0.3 s" in str(f)


def test_force_data_lost_with_heartbeat_alive(bench, fw):
    env = bench()
    _moving(env, fw)
    t0 = env.rig.clock.now()
    env.forces["tip"].data_silent = True
    with pytest.raises(SafetyFault):
        env.rig.wait(2.0)
    f = _assert_stopped(env, fw, "device", "loadcell:tip", "data lost (no FORCE_DATA)")
    assert "overload protection is blind" in str(f)
    assert 0.3 <= f.t_s - t0 <= 0.3 + 0.02


def test_heartbeat_never_seen(bench, fw):
    env = bench(start=False)
    env.forces["tension"].silent = True
    with pytest.raises(SafetyFault, match="never heard from") as ei:
        env.rig.wait(1.0)
    assert ei.value.device == "tension:tension"
    assert env.rig.clock.now() - ei.value.t_s < 0.05


def test_estop_frame(bench, fw):
    env = bench()
    _moving(env, fw)
    env.dev_bus.send(fw.frame("ESTOP", None, estop_active=1, estop_source=42))
    with pytest.raises(SafetyFault):
        env.rig.wait(0.1)
    _assert_stopped(env, fw, "estop", "estop:can0", "e-stop pressed (ESTOP frame from node 42 on bus 'can0')")


def test_estop_released_frame_is_not_a_fault(bench, fw):
    env = bench()
    env.dev_bus.send(fw.frame("ESTOP", None, estop_active=0, estop_source=42))
    env.rig.wait(0.1)
    assert not env.rig.faults


def test_device_fault_code(bench, fw):
    env = bench()
    _moving(env, fw)
    env.actuators["a1"].fault = 2
    with pytest.raises(SafetyFault):
        env.rig.wait(0.1)
    _assert_stopped(env, fw, "device", "a1", "reports fault FOLLOWING_ERROR (2)")


def test_node_reboot_is_a_device_fault(bench, fw):
    env = bench()
    env.actuators["a1"].hb_state = 0
    with pytest.raises(SafetyFault, match="rebooted"):
        env.rig.wait(0.2)


class RaisingBus(can.BusABC):
    """Wraps a bus; send/recv raise on demand (a bus-off controller, an unplugged adapter)."""

    def __init__(self, inner, **kw):
        self.inner = inner
        self.fail_send = False
        self.fail_recv = False
        super().__init__(channel=inner.channel_info, **kw)

    def send(self, msg, timeout=None):
        if self.fail_send:
            raise can.CanOperationError("send failed: bus-off")
        self.inner.send(msg, timeout)

    def _recv_internal(self, timeout):
        if self.fail_recv:
            raise can.CanOperationError("recv failed: adapter unplugged")
        return self.inner.recv(timeout), False

    def shutdown(self):
        self.inner.shutdown()
        super().shutdown()


def test_bus_error_in_send(bench, fw):
    holder = {}
    env = bench(wrap_bus=lambda b: holder.setdefault("bus", RaisingBus(b)))
    _moving(env, fw)
    holder["bus"].fail_send = True
    with pytest.raises(SafetyFault, match="could not be sent on bus 'can0'") as ei:
        env.rig.actuators["a1"].move_to(20.0, 5.0)
    assert ei.value.kind == "bus"
    rig = env.rig
    assert rig.faults[0].kind == "bus" and rig.faults[0].device == "can0"
    assert "send failed: CanOperationError: send failed: bus-off" in str(rig.faults[0])
    # STOP could not be delivered: each is reported too
    undelivered = {f.device for f in rig.faults[1:]}
    assert {"stop:a1", "stop:a2"} <= undelivered
    with pytest.raises(SafetyFault):
        rig.wait(0.1)
    assert [e.payload["kind"] for e in env.events if e.kind == "fault"][0] == "bus"
    # the bus recovers: STOP goes out, the firmware stops
    holder["bus"].fail_send = False
    rig.stop_all("operator")
    rig.clock.sleep(0.05)
    assert all(f.mode == "idle" for f in env.actuators.values())


def test_bus_error_in_recv(bench, fw):
    holder = {}
    env = bench(wrap_bus=lambda b: holder.setdefault("bus", RaisingBus(b)))
    _moving(env, fw)
    holder["bus"].fail_recv = True
    with pytest.raises(SafetyFault, match="recv failed") as ei:
        env.rig.wait(0.5)
    assert ei.value.kind == "bus" and ei.value.device == "can0"
    holder["bus"].fail_recv = False
    _assert_stopped(env, fw, "bus", "can0", "adapter unplugged")
    assert env.rig.links["can0"].stats.recv_errors >= 1


def test_raising_subscriber_stops_motion(bench, fw):
    env = bench()
    _moving(env, fw)

    def bad_recorder(ev):
        if ev.kind == "state":
            raise OSError("disk full")

    env.rig.subscribe(bad_recorder)
    with pytest.raises(SafetyFault, match="disk full"):
        env.rig.wait(0.1)
    _assert_stopped(env, fw, "recorder", "subscriber", "bad_recorder raised OSError: disk full")


def test_clear_faults_allows_motion_again(bench, fw):
    env = bench()
    fw.ready(env, "a1")
    env.forces["tip"].force_n = 6.0
    with pytest.raises(SafetyFault):
        env.rig.wait(0.1)
    env.forces["tip"].force_n = 0.0
    env.rig.clock.sleep(0.05)
    env.rig.clear_faults()
    env.rig.wait(0.1)
    env.rig.actuators["a1"].move_to(5.0, 5.0)
    assert env.rig.wait_until(env.rig.actuators["a1"].at_target, 5.0)
    assert len(env.rig.safety.history) == 1


def test_wait_until_raises_on_fault(bench, fw):
    env = bench()
    env.forces["tip"].force_n = 6.0
    with pytest.raises(SafetyFault):
        env.rig.wait_until(lambda: False, 10.0)
    assert env.rig.clock.now() - env.rig.faults[0].t_s < 0.01


def _stuck_toml(fw, timeout_s=0.2):
    toml = {k: (dict(v) if isinstance(v, dict) else v) for k, v in fw.BASE_TOML.items()}
    toml["loadcells"] = {"tip": {**toml["loadcells"]["tip"], "stuck_timeout_s": timeout_s}}
    return toml


def _noisy(env, name, sigma_counts=2.0, seed=0):
    """Give a fake sensor the few counts of noise of a live bridge amplifier."""
    import numpy as np

    fake = env.forces[name]
    rng = np.random.default_rng(seed)
    base = fake.force_n
    env.clock.call_every(0.002, lambda: setattr(fake, "force_n", base + fake.gain * sigma_counts
                                                * rng.standard_normal()), phase_s=0.0001)


def test_stuck_load_cell_trips_and_stops(bench, fw):
    env = bench(_stuck_toml(fw, 0.2), start=False)
    _noisy(env, "tip")
    env.rig.wait(0.2)
    _moving(env, fw)
    env.rig.wait(0.5)                                # live noise: no trip
    assert not env.rig.faults
    fake = env.forces["tip"]
    frozen = fake.counts()
    fake.counts = lambda: frozen                      # the ADC freezes at its present reading
    t0 = env.rig.clock.now()
    with pytest.raises(SafetyFault) as ei:
        env.rig.wait(1.0)
    assert ei.value.kind == "device"
    assert 0.2 < env.rig.clock.now() - t0 <= 0.2 + 0.01   # the window, + a sample and a pump
    f = _assert_stopped(env, fw, "device", "loadcell:tip", "reading stuck")
    assert "loadcell 'tip' (node 17" in str(f) and "stuck_timeout_s 0.2 s" in str(f)
    assert "tension" not in str(f)


def test_noisy_sensor_never_trips_stuck(bench, fw):
    env = bench(_stuck_toml(fw, 0.05), start=False)
    _noisy(env, "tip", sigma_counts=2.0, seed=4)
    env.rig.wait(5.0)
    assert not env.rig.faults


def test_stuck_needs_at_least_20_samples(bench, fw):
    # a window of 0.01 s is 5 samples at 500 Hz: the frozen fake trips only after 20 samples
    env = bench(_stuck_toml(fw, 0.01), start=False)
    t0 = env.rig.clock.now()
    with pytest.raises(SafetyFault, match="reading stuck"):
        env.rig.wait(1.0)
    f = env.rig.faults[0]
    assert "(20 samples" in str(f) or "(21 samples" in str(f), str(f)
    assert f.t_s - t0 <= 0.05


def test_stuck_check_off_with_zero(bench, fw):
    env = bench(_stuck_toml(fw, 0.0), start=False)   # the fake's counts never change
    env.rig.wait(2.0)
    assert not env.rig.faults


def test_stuck_timeout_must_not_be_negative(fw):
    from common.errors import ConfigError
    from drivers.config import parse_config

    toml = _stuck_toml(fw, -1.0)
    toml["buses"] = {"can0": {"interface": "virtual", "channel": "x"}}
    with pytest.raises(ConfigError, match="stuck_timeout_s"):
        parse_config(toml, source="<test config>")
