"""The backend seam (drivers/backend.py): the Rig asks its backend for buses, hooks and the
scheduling, calls attach/close once, and never looks at the clock's type."""

from __future__ import annotations

import can
import pytest

from common.errors import ConfigError
from drivers.backend import Backend, Scheduling
from drivers.clock import Clock, LogClock, VirtualClock, WallClock
from drivers.config import parse_config
from drivers.rig import Rig


def _cfg(channel: str):
    return parse_config({"buses": {"can0": {"interface": "virtual", "channel": channel},
                                   "can1": {"interface": "virtual", "channel": channel + "-1"}},
                         "actuators": {"a1": {"node": 3, "bus": "can0", "travel_mm": [0.0, 50.0],
                                              "max_speed_mm_s": 10.0, "max_accel_mm_s2": 50.0}}},
                        source="<test_backend>")


class ManualClock(Clock):
    """A real-time clock of the test's own (advances "wall" by inheritance)."""

    def __init__(self):
        self.t = 100.0

    def now(self):
        return self.t

    def sleep(self, d):
        self.t += d


@pytest.mark.parametrize("clock, threaded, expected", [
    (WallClock(), None, Scheduling.THREADS),
    (WallClock(), False, Scheduling.POLL),
    (ManualClock(), False, Scheduling.POLL),
    (VirtualClock(), None, Scheduling.VIRTUAL),
    (LogClock(), None, Scheduling.LOG),
    (LogClock(), True, Scheduling.THREADS),
])
def test_scheduling_follows_how_the_clock_advances(clock, threaded, expected):
    assert Scheduling.for_clock(clock, threaded=threaded) is expected


class Recording(Backend):
    """A backend that records what the Rig asks of it, with a bus of its own per config entry."""

    name = "recording"

    def __init__(self, channel):
        super().__init__(VirtualClock(), supervise=False)
        self.channel = channel
        self.calls: list[tuple] = []
        self.opened: list[can.BusABC] = []

    def bus(self, name, config):
        bus = can.Bus(interface="virtual", channel=f"{self.channel}-{name}")
        self.opened.append(bus)
        self.calls.append(("bus", name))
        return bus, False

    def wrap_host_bus(self, name, bus):
        self.calls.append(("wrap", name))
        return bus

    def attach(self, rig):
        self.calls.append(("attach", rig.links["can0"].name))

    def close(self):
        self.calls.append(("close",))
        for b in self.opened:
            b.shutdown()


def test_the_rig_uses_its_backend_hooks_once_each():
    be = Recording("seam")
    rig = Rig(_cfg("unused"), backend=be, set_rates=False)
    assert rig.clock is be.clock and rig.scheduling is Scheduling.VIRTUAL and not rig.threaded
    assert rig.safety.enabled is False                     # the backend's choice
    assert rig.host_heartbeat.running                      # beats from the virtual clock
    rig.wait(0.05)                                         # the rig pumps itself (backend.pumps_rig False)
    rig.close()
    rig.close()
    assert be.calls == [("bus", "can0"), ("wrap", "can0"), ("bus", "can1"), ("wrap", "can1"),
                        ("attach", "can0"), ("close",)]


def test_a_failing_attach_closes_the_backend():
    class Broken(Recording):
        def attach(self, rig):
            raise ConfigError("emulator missing")

    be = Broken("broken")
    with pytest.raises(ConfigError, match="emulator missing"):
        Rig(_cfg("y"), backend=be, set_rates=False)
    assert be.calls[-1] == ("close",)
