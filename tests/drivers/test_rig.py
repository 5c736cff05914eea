"""The Rig facade: hardware-style receive threads, replay on a log clock, subscriptions, errors."""

from __future__ import annotations

import threading

import can
import pytest

from common.errors import ConfigError, SafetyFault
from drivers.backend import HardwareBackend
from drivers.clock import LogClock, VirtualClock, WallClock
from drivers.config import parse_config
from drivers.rig import Rig, open_rig


def _cfg(channel, **extra):
    data = {
        "buses": {"can0": {"interface": "virtual", "channel": channel}},
        "safety": {"heartbeat_timeout_s": 5.0},
        "actuators": {"a1": {"node": 1, "travel_mm": [0, 100], "max_speed_mm_s": 20, "max_accel_mm_s2": 100}},
        "loadcells": {"tip": {"node": 17, "gain_n_per_count": 1e-3, "overload_n": 5.0}},
    }
    data.update(extra)
    return parse_config(data, source="<rig test>")


def test_threaded_receive_on_wall_clock(fw):
    ch = fw.unique_channel()
    dev = can.Bus(interface="virtual", channel=ch)
    rig = Rig(_cfg(ch), backend=HardwareBackend(WallClock()))
    try:
        assert rig.threaded and len(rig._threads) == 2
        got = threading.Event()
        rig.subscribe(lambda ev: got.set() if ev.topic == "/loadcells/tip" else None)
        dev.send(fw.frame("FORCE_DATA", 17, force_counts=1234, force_seq=1, force_overload=0,
                          force_adc_error=0, force_tared=0))
        assert got.wait(5.0)
        assert rig.loadcells["tip"].force_n == pytest.approx(1.234)
        # the host's SET_RATE went out on the bus
        msg = dev.recv(5.0)
        assert msg is not None and msg.arbitration_id == 0x411
        # an overload seen by the receive thread wakes rig.wait at once
        dev.send(fw.frame("FORCE_DATA", 17, force_counts=9000, force_seq=2, force_overload=0,
                          force_adc_error=0, force_tared=0))
        with pytest.raises(SafetyFault, match="overload"):
            rig.wait(10.0)
        assert rig.faults[0].kind == "overload"
    finally:
        rig.close()
        dev.shutdown()
    assert not any(th.is_alive() for th in rig._threads)


class FlakyBus(can.BusABC):
    """recv raises after the first call: an adapter unplugged mid-run."""

    def __init__(self):
        self.calls = 0
        self.sent = []
        super().__init__(channel="flaky")

    def send(self, msg, timeout=None):
        self.sent.append(msg)

    def _recv_internal(self, timeout):
        self.calls += 1
        if self.calls > 1:
            raise can.CanOperationError("USB adapter gone")
        return None, False


def test_receive_thread_exception_becomes_a_fault(fw):
    bus = FlakyBus()
    rig = Rig(_cfg("unused"), backend=HardwareBackend(WallClock(), buses={"can0": bus}))
    try:
        assert rig.safety.tripped.wait(5.0)
        f = rig.faults[0]
        assert f.kind == "bus" and f.device == "can0" and "USB adapter gone" in str(f)
        with pytest.raises(SafetyFault):
            rig.wait(0.01)
        # STOP went out to the actuator
        stops = [m for m in bus.sent if m.arbitration_id == 0x201]
        assert stops and fw.MSG["ACT_CMD"].decode(stops[0].data)["act_command"] == "STOP"
    finally:
        rig.close(stop=False)
        bus.shutdown()


class ListBus(can.BusABC):
    """Serves recorded frames in order (a stand-in for bench.record's ReplayBus)."""

    def __init__(self, frames):
        self.frames = list(frames)
        super().__init__(channel="list")

    def send(self, msg, timeout=None):
        pass

    def _recv_internal(self, timeout):
        return (self.frames.pop(0) if self.frames else None), False


def test_replay_on_a_log_clock_reproduces_states(bench, fw):
    env = bench()
    fw.ready(env, "a1")
    env.rig.actuators["a1"].move_to(30.0, 20.0)
    env.forces["tip"].force_n = 0.3
    env.rig.wait(1.0)
    rx = [e.payload for e in env.events if e.topic == "/can/can0/rx"]
    live = [(e.topic, e.payload) for e in env.events if e.kind == "state"]
    frames = []
    for m in rx:
        c = can.Message(arbitration_id=m.arbitration_id, data=bytes(m.data), timestamp=m.timestamp,
                        is_extended_id=m.is_extended_id)
        frames.append(c)
    clock = LogClock(frames[0].timestamp - 1.0)
    cfg = _cfg("unused", safety={"heartbeat_timeout_s": 0.3},
               loadcells=fw.BASE_TOML["loadcells"], tension=fw.BASE_TOML["tension"],
               actuators=fw.BASE_TOML["actuators"])
    replay = Rig(cfg, backend=HardwareBackend(clock, buses={"can0": ListBus(frames)}))
    got = []
    replay.subscribe(lambda e: got.append((e.topic, e.payload)) if e.kind == "state" else None)
    assert not replay.threaded
    # a wait consumes the log only up to its end time
    t_first = frames[0].timestamp
    replay.wait(t_first - clock.now() + 0.25)
    assert clock.now() == pytest.approx(t_first + 0.25, abs=0.002)
    assert all(p["t_s"] <= clock.now() for _, p in got)
    replay.wait(frames[-1].timestamp - clock.now() + 5.0)  # beyond the log: no heartbeat fault in replay
    assert not replay.faults
    assert got == live  # bit for bit, timestamps included
    assert replay.actuators["a1"].state == env.rig.actuators["a1"].state
    replay.close()


def test_subscribe_unsubscribe_and_close(bench):
    env = bench()
    seen = []
    unsub = env.rig.subscribe(seen.append)
    env.rig.wait(0.05)
    n = len(seen)
    assert n > 0 and {e.kind for e in seen} >= {"can", "state"}
    unsub()
    env.rig.wait(0.05)
    assert len(seen) == n
    with pytest.raises(TypeError):
        env.rig.subscribe("not callable")
    env.rig.close()
    env.rig.close()  # idempotent


def test_wait_argument_checks(bench):
    env = bench()
    for bad in (-1.0, float("nan"), "1"):
        with pytest.raises(ValueError, match="rig.wait"):
            env.rig.wait(bad)
    assert env.rig.wait_until(lambda: True, 0.0)
    t0 = env.rig.clock.now()
    assert not env.rig.wait_until(lambda: False, 0.05)
    assert env.rig.clock.now() - t0 == pytest.approx(0.05, abs=1e-6)


def test_open_rig_errors(tmp_path):
    with pytest.raises(ConfigError, match="no bench config"):
        open_rig(None)
    with pytest.raises(ConfigError, match=r"buses \['nope'\] are not in the config"):
        open_rig(_cfg("x"), backend=HardwareBackend(VirtualClock(), buses={"nope": None}))
    with pytest.raises(ConfigError, match=r"\[buses.can0\] interface: 'no-such-interface' is not a "
                                          r"python-can interface"):
        _cfg("x", buses={"can0": {"interface": "no-such-interface"}})


def test_unsubscribe_inside_a_callback_skips_nobody(bench):
    env = bench()
    seen_a, seen_b = [], []
    holder = {}

    def a(ev):
        seen_a.append(ev)
        holder["unsub"]()

    holder["unsub"] = env.rig.subscribe(a)
    env.rig.subscribe(seen_b.append)
    env.rig.wait(0.02)
    assert len(seen_a) == 1
    assert seen_b and seen_b[0] is seen_a[0]


class DeadBus(can.BusABC):
    def __init__(self):
        super().__init__(channel="dead")

    def send(self, msg, timeout=None):
        raise can.CanOperationError("bus-off")

    def _recv_internal(self, timeout):
        return None, False


def test_bus_dead_at_open_is_a_clear_fault():
    bus = DeadBus()
    try:
        msg = r"SET_RATE to loadcell 'tip' \(node 17 on bus 'can0'\) could not"
        with pytest.raises(SafetyFault, match=msg):
            Rig(_cfg("x"), backend=HardwareBackend(VirtualClock(), buses={"can0": bus}))
    finally:
        bus.shutdown()
