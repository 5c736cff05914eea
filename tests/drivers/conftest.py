"""Small deterministic fake firmware for the driver tests (independent of drivers/sim).

The fakes speak drivers/bench.dbc through cantools directly on a python-can
`virtual` bus and run on a VirtualClock: an actuator that moves at the commanded
speed (no ramp), a force sensor streaming counts of a settable force. The Rig
under test pumps itself from the same clock, so every test is deterministic and
never sleeps.
"""

from __future__ import annotations

import os
import types
import uuid
from dataclasses import dataclass, field

import can
import cantools
import pytest

from drivers.backend import HardwareBackend
from drivers.clock import VirtualClock
from drivers.config import DBC_PATH, parse_config
from drivers.rig import Rig

DB = cantools.database.load_file(str(DBC_PATH))
MSG = {m.name: m for m in DB.messages}
CMD = {str(v): k for k, v in MSG["ACT_CMD"].get_signal_by_name("act_command").choices.items()}
CMD_NAME = {v: k for k, v in CMD.items()}


def bus_spec() -> tuple[str, str | None]:
    """BENCH_TEST_BUS="interface:channel" (default: a fresh virtual channel)."""
    spec = os.environ.get("BENCH_TEST_BUS", "virtual")
    iface, _, channel = spec.partition(":")
    return iface, channel or None


def unique_channel(prefix="drv") -> str:
    return f"{prefix}-{uuid.uuid4().hex[:12]}"


def frame(name: str, node: int | None, **signals) -> can.Message:
    m = MSG[name]
    fid = m.frame_id if node is None else m.frame_id + node
    return can.Message(arbitration_id=fid, data=m.encode(signals), is_extended_id=False)


class FakeNode:
    def __init__(self, env: FakeBench, node: int):
        self.env = env
        self.node = node
        self.silent = False
        self.hb_counter = 0
        self.hb_state = 5
        self.commands: list[dict] = []

    def send(self, msg: can.Message) -> None:
        if not self.silent:
            self.env.dev_bus.send(msg)

    def heartbeat(self) -> None:
        self.send(frame("HEARTBEAT", self.node, hb_state=self.hb_state, hb_counter=self.hb_counter))
        self.hb_counter = (self.hb_counter + 1) & 0xFF


class FakeActuator(FakeNode):
    """Moves at the commanded speed toward the target (MOVE), at a velocity (JOG); homes instantly."""

    def __init__(self, env, node, position_mm=10.0):
        super().__init__(env, node)
        self.position_mm = position_mm
        self.velocity = 0.0
        self.target = None
        self.enabled = False
        self.homed = False
        self.fault = 0
        self.mode = "idle"
        self.status_silent = False  # status frames stop, heartbeats go on

    def on_command(self, v: dict) -> None:
        self.commands.append(v)
        cmd = CMD_NAME[v["act_command"]]
        if cmd == "ENABLE":
            self.enabled = True
        elif cmd == "DISABLE":
            self.enabled = False
            self.mode = "idle"
        elif cmd == "HOME" and self.enabled:
            self.position_mm = v["act_target_position"]
            self.homed = True
            self.mode = "idle"
        elif cmd == "MOVE" and self.enabled:
            self.target = v["act_target_position"]
            self.velocity = abs(v["act_speed"])
            self.mode = "move"
        elif cmd == "JOG" and self.enabled:
            self.velocity = v["act_speed"]
            self.mode = "jog"
        elif cmd == "STOP":
            self.mode = "idle"
        elif cmd == "RESET_FAULT":
            self.fault = 0

    def step(self, dt: float) -> None:
        if self.mode == "move":
            d = self.target - self.position_mm
            s = self.velocity * dt
            if abs(d) <= s:
                self.position_mm = self.target
                self.mode = "idle"
            else:
                self.position_mm += s if d > 0 else -s
        elif self.mode == "jog":
            self.position_mm += self.velocity * dt

    def status(self) -> None:
        if self.status_silent:
            return
        self.send(frame(
            "ACT_STATUS", self.node, act_position=round(self.position_mm, 3),
            act_velocity=0.0 if self.mode == "idle" else round(self.velocity, 2), act_current=0.2,
            act_enabled=int(self.enabled), act_homed=int(self.homed), act_moving=int(self.mode != "idle"),
            act_limit_low=0, act_limit_high=0, act_fault=self.fault,
        ))


class FakeForce(FakeNode):
    def __init__(self, env, node, gain, offset):
        super().__init__(env, node)
        self.gain = gain
        self.offset = offset
        self.force_n = 0.0
        self.seq = 0
        self.overload_flag = 0
        self.adc_error = 0
        self.tare_counts = 0
        self.tared = 0
        self.rate_hz = None
        self.data_silent = False  # samples stop, heartbeats go on

    def counts(self) -> int:
        return int(round((self.force_n - self.offset) / self.gain)) - self.tare_counts

    def on_command(self, v: dict) -> None:
        self.commands.append(v)
        if v["force_command"] == 1:  # TARE
            self.tare_counts += self.counts()
            self.tared = 1
        elif v["force_command"] == 2:
            self.tare_counts, self.tared = 0, 0
        elif v["force_command"] == 3:
            self.rate_hz = v["force_rate"]

    def sample(self) -> None:
        if self.data_silent:
            return
        self.send(frame("FORCE_DATA", self.node, force_counts=self.counts(), force_seq=self.seq,
                        force_overload=self.overload_flag, force_adc_error=self.adc_error,
                        force_tared=self.tared))
        self.seq = (self.seq + 1) & 0xFF


BASE_TOML = {
    "safety": {"heartbeat_timeout_s": 0.3},
    "actuators": {
        "a1": {"node": 1, "travel_mm": [0.0, 100.0], "max_speed_mm_s": 20.0, "max_accel_mm_s2": 100.0},
        "a2": {"node": 2, "travel_mm": [-50.0, 50.0], "max_speed_mm_s": 10.0, "max_accel_mm_s2": 100.0},
    },
    # the fake sensors have no noise (exact counts): the stuck-reading check is off here and
    # switched on by the tests of it (test_safety.py), with a noisy fake where it must not trip
    "loadcells": {
        "tip": {"node": 17, "gain_n_per_count": 1e-4, "offset_n": 0.25, "overload_n": 5.0,
                "stuck_timeout_s": 0.0},
    },
    "tension": {"node": 20, "gain_n_per_count": 1e-3, "offset_n": -1.0, "overload_n": 50.0,
                "stuck_timeout_s": 0.0},
}


@dataclass
class FakeBench:
    clock: VirtualClock
    channel: str
    dev_bus: can.BusABC
    rig: Rig | None = None
    actuators: dict[str, FakeActuator] = field(default_factory=dict)
    forces: dict[str, FakeForce] = field(default_factory=dict)
    events: list = field(default_factory=list)
    host_bus: can.BusABC | None = None

    def tick_devices(self) -> None:
        while True:
            msg = self.dev_bus.recv(0.0)
            if msg is None:
                break
            fid = msg.arbitration_id
            if fid == 1:
                continue
            base, node = fid & 0x780, fid & 0x7F
            for dev in list(self.actuators.values()) + list(self.forces.values()):
                if dev.node != node or dev.silent:
                    continue
                if base == 0x200 and isinstance(dev, FakeActuator):
                    dev.on_command(MSG["ACT_CMD"].decode(msg.data, decode_choices=False))
                elif base == 0x400 and isinstance(dev, FakeForce):
                    dev.on_command(MSG["FORCE_CMD"].decode(msg.data, decode_choices=False))
        for a in self.actuators.values():
            a.step(0.01)
            a.status()

    def commands(self, name: str) -> list[str]:
        dev = self.actuators.get(name) or self.forces.get(name)
        key = "act_command" if name in self.actuators else "force_command"
        if key == "act_command":
            return [CMD_NAME[c[key]] for c in dev.commands]
        return [c[key] for c in dev.commands]

    def close(self) -> None:
        if self.rig is not None:
            self.rig.close(stop=False)
        if self.host_bus is not None:
            self.host_bus.shutdown()
        self.dev_bus.shutdown()


def make_bench(toml: dict | None = None, *, start=True, rig_kwargs=None, wrap_bus=None) -> FakeBench:
    """A Rig on a fresh virtual channel with fake firmware for every configured CAN device."""
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in (toml or BASE_TOML).items()}
    channel = unique_channel()
    data["buses"] = {"can0": {"interface": "virtual", "channel": channel}}
    cfg = parse_config(data, source="<test config>")
    clock = VirtualClock()
    dev_bus = can.Bus(interface="virtual", channel=channel)
    env = FakeBench(clock=clock, channel=channel, dev_bus=dev_bus)
    for name, ac in cfg.actuators.items():
        env.actuators[name] = FakeActuator(env, ac.node)
    for name, fc in cfg.force_sensors.items():
        env.forces[name] = FakeForce(env, fc.node, fc.gain_n_per_count, fc.offset_n)
    buses = None
    if wrap_bus is not None:
        host = can.Bus(interface="virtual", channel=channel)
        buses = {"can0": wrap_bus(host)}
        env.host_bus = buses["can0"]
    # devices: commands + status at 100 Hz, forces at 500 Hz, heartbeats at 10 Hz
    clock.call_every(0.01, env.tick_devices, phase_s=0.0005)
    for f in env.forces.values():
        clock.call_every(0.002, f.sample, phase_s=0.0007)
    for d in list(env.actuators.values()) + list(env.forces.values()):
        clock.call_every(0.1, d.heartbeat, phase_s=0.0003)
    env.rig = Rig(cfg, backend=HardwareBackend(clock, buses=buses), **(rig_kwargs or {}))
    env.rig.subscribe(env.events.append)
    if start:
        env.rig.wait(0.2)
    return env


@pytest.fixture
def bench():
    envs: list[FakeBench] = []

    def factory(toml=None, **kw) -> FakeBench:
        env = make_bench(toml, **kw)
        envs.append(env)
        return env

    yield factory
    for env in envs:
        env.close()


def ready(env: FakeBench, *names: str) -> None:
    """Enable and home the named actuators."""
    rig = env.rig
    for n in names:
        rig.actuators[n].enable()
    rig.wait(0.05)
    for n in names:
        rig.actuators[n].home()
    assert rig.wait_until(lambda: all(rig.actuators[n].state.homed for n in names), 1.0)


@pytest.fixture
def fw():
    """The helpers of this conftest (importlib mode: tests cannot import conftest)."""
    return types.SimpleNamespace(frame=frame, ready=ready, MSG=MSG, DB=DB, CMD=CMD, CMD_NAME=CMD_NAME,
                                 make_bench=make_bench, unique_channel=unique_channel, bus_spec=bus_spec,
                                 BASE_TOML=BASE_TOML)
