"""The host's own HEARTBEAT (drivers/host_heartbeat.py) on any python-can bus: frames, rate,
scheduling on a virtual clock and from `pump` on a non-virtual clock, send failures, replay."""

from __future__ import annotations

import can
import pytest

from drivers.backend import HardwareBackend, Scheduling
from drivers.clock import Clock, LogClock
from drivers.config import parse_config
from drivers.rig import Rig

HB_ID = 0x700 + 127


@pytest.fixture(autouse=True)
def _helpers(fw):
    """The conftest helpers as module globals (importlib mode: tests cannot import conftest)."""
    global BASE_TOML, MSG, make_bench, unique_channel
    BASE_TOML, MSG, make_bench, unique_channel = fw.BASE_TOML, fw.MSG, fw.make_bench, fw.unique_channel


def _host_beats(env):
    """(t, counter, state) of every host heartbeat the devices' bus saw (drained from env.events)."""
    return [(ev.t_s, ev.payload) for ev in env.events if ev.kind == "can" and ev.topic == "/can/can0/tx"
            and ev.payload.arbitration_id == HB_ID]


def test_rig_sends_host_heartbeat_at_10_hz_recorded_as_tx(bench):
    env = bench()
    spy = can.Bus(interface="virtual", channel=env.channel)   # what a device on the bus receives
    try:
        env.events.clear()
        env.rig.wait(3.0)
        seen = [m for m in iter(lambda: spy.recv(0.0), None) if m.arbitration_id == HB_ID]
    finally:
        spy.shutdown()
    beats = _host_beats(env)
    assert 30 <= len(beats) <= 31 and len(seen) == len(beats)
    assert [bytes(m.data) for m in seen] == [bytes(p.data) for _, p in beats]
    vals = [MSG["HEARTBEAT"].decode(m.data, decode_choices=False) for m in seen]
    assert {v["hb_state"] for v in vals} == {5}
    c = [v["hb_counter"] for v in vals]
    assert c == [(c[0] + i) & 0xFF for i in range(len(c))]
    ts = [t for t, _ in beats]
    assert all(abs((b - a) - 0.1) < 1e-6 for a, b in zip(ts, ts[1:], strict=False))
    assert not env.rig.faults


class ManualClock(Clock):
    """A non-virtual clock the test sets by hand (hardware scheduling without wall time)."""

    virtual = False

    def __init__(self, t: float = 100.0):
        self.t = t

    def now(self) -> float:
        return self.t

    def sleep(self, duration_s: float) -> None:  # pragma: no cover - not used
        self.t += duration_s


def _cfg(**safety):
    data = {"safety": {"heartbeat_timeout_s": 0.3, **safety},
            "buses": {"can0": {"interface": "virtual", "channel": unique_channel("hb")}},
            "actuators": dict(BASE_TOML["actuators"])}
    return parse_config(data, source="<test>")


def test_hardware_scheduling_from_pump_catches_up_by_one_beat_only():
    cfg = _cfg()
    dev = can.Bus(interface="virtual", channel=cfg.buses["can0"].channel)
    clock = ManualClock()
    rig = Rig(cfg, backend=HardwareBackend(clock, supervise=False, scheduling=Scheduling.POLL))
    try:
        def beats():
            out = []
            while (m := dev.recv(0.0)) is not None:
                if m.arbitration_id == HB_ID:
                    out.append(MSG["HEARTBEAT"].decode(m.data)["hb_counter"])
            return out

        rig.pump()
        assert beats() == [0]                       # the first beat on the first pump
        clock.t += 0.05
        rig.pump()
        assert beats() == []                        # not due yet
        clock.t += 0.05
        rig.pump()
        assert beats() == [1]
        for _ in range(10):                         # pumped every 10 ms: exactly 10 Hz
            clock.t += 0.01
            rig.pump()
        assert beats() == [2]
        clock.t += 1.0                              # a stall: one beat, not a burst of ten
        rig.pump()
        rig.pump()
        assert beats() == [3]
        clock.t += 0.1
        rig.pump()
        assert beats() == [4]
        rig.close()
        clock.t += 1.0
        assert rig.host_heartbeat.running is False
    finally:
        rig.close(stop=False)
        dev.shutdown()


def test_heartbeat_send_failure_is_a_bus_fault_and_beating_goes_on():
    class Broken(can.BusABC):
        def __init__(self, inner):
            self.inner = inner
            self.fail = False
            super().__init__(channel=None)

        def send(self, msg, timeout=None):
            if self.fail:
                raise can.CanOperationError("adapter unplugged")
            self.inner.send(msg, timeout)

        def _recv_internal(self, timeout):
            return self.inner._recv_internal(timeout)

        def shutdown(self):
            self.inner.shutdown()
            super().shutdown()

    cfg = _cfg()
    inner = can.Bus(interface="virtual", channel=cfg.buses["can0"].channel)
    bus = Broken(inner)
    clock = ManualClock()
    rig = Rig(cfg, backend=HardwareBackend(clock, buses={"can0": bus}, supervise=False,
                                           scheduling=Scheduling.POLL), set_rates=False)
    try:
        rig.pump()
        bus.fail = True
        clock.t += 0.1
        rig.pump()                                   # must not raise out of pump
        assert rig.host_heartbeat.failures == 1
        f = rig.faults[0]
        assert f.kind == "bus" and "adapter unplugged" in str(f) and "send" in str(f)
        bus.fail = False
        clock.t += 0.1
        rig.pump()
        assert rig.host_heartbeat.sent == 3 and rig.host_heartbeat.failures == 1
    finally:
        rig.close(stop=False)
        bus.shutdown()


def test_no_host_heartbeat_in_replay_or_when_off():
    cfg = _cfg()
    rig = Rig(cfg, backend=HardwareBackend(LogClock(0.0)), set_rates=False)
    try:
        assert rig.host_heartbeat.running is False
        rig.pump()
        assert rig.host_heartbeat.sent == 0
    finally:
        rig.close(stop=False)
    env = make_bench({**BASE_TOML, "safety": {"heartbeat_timeout_s": 0.3, "host_heartbeat_hz": 0}})
    try:
        env.rig.wait(1.0)
        assert not _host_beats(env) and env.rig.host_heartbeat.sent == 0
    finally:
        env.close()


def test_host_heartbeat_validation():
    from drivers.can_link import Codec
    from drivers.host_heartbeat import HostHeartbeat

    with pytest.raises(ValueError, match="host_node"):
        HostHeartbeat([], Codec(), ManualClock(), 0, 10.0)
    with pytest.raises(ValueError, match="host_heartbeat_hz"):
        HostHeartbeat([], Codec(), ManualClock(), 127, float("nan"))
