"""Helpers of the simulated-bench tests: a SimBench driven by a bare host bus + cantools."""

from __future__ import annotations

import can
import cantools
import pytest

from drivers.config import DBC_PATH, parse_config
from drivers.sim.bench import SimBench, SimOptions
from drivers.sim.plant import Plant


class LinearSpringPlant(Plant):
    """Test plant: a spring of stiffness k between actuator 'a1' and load cell 'lc'
    (F = k * max(x - x0, 0)); the actuator feels the same force."""

    fixture = "test"

    def __init__(self, k_n_per_mm=0.5, x0_mm=10.0):
        self.k, self.x0 = k_n_per_mm, x0_mm
        self.f = 0.0
        self.steps = 0

    def step(self, t_s, dt_s, positions_mm):
        self.steps += 1
        self.f = self.k * max(positions_mm.get("a1", 0.0) - self.x0, 0.0)

    def forces_n(self):
        return {"lc": self.f}

    def actuator_loads_n(self):
        return {"a1": self.f}

    def tip_rpy_rad(self):
        return (0.1, -0.2, 0.3)

    def markers_robot_m(self):
        import numpy as np

        x = np.linspace(0.02, 0.25, 6)
        return np.stack([x, -0.2 * x - 0.0001 * self.f, np.full_like(x, 0.005)], axis=1)

    def truth(self):
        return {"k_n_per_mm": self.k, "x0_mm": self.x0}


def small_config(sim: dict | None = None, *, imu: bool = False, camera: bool = False, **act):
    a1 = {"node": 3, "travel_mm": [0.0, 100.0], "max_speed_mm_s": 20.0, "max_accel_mm_s2": 100.0,
          "home_speed_mm_s": 5.0, **act}
    data = {
        "buses": {"can0": {"interface": "virtual", "channel": "test"}},
        "actuators": {"a1": a1},
        "loadcells": {"lc": {"node": 17, "gain_n_per_count": 1e-4, "overload_n": 40.0, "rate_hz": 500.0}},
        "sim": sim or {},
    }
    if camera:
        data["camera"] = {"source": "sim", "width": 480, "height": 360, "base_mm": [20.0, 100.0],
                          "up_plane": [0.0, -1.0]}
        optics = {"fx": 520.0, "distance_mm": 500.0, "target_mm": [150.0, 130.0], "marker_radius_mm": 3.0}
        data["sim"] = {**data["sim"], "camera": {**optics, **data["sim"].get("camera", {})}}
    if imu:
        data["imu"] = {"connection": "udpin:127.0.0.1:0", "system_id": 1, "heartbeat_timeout_s": 2.0}
    return parse_config(data, source="<test>")


class Host:
    """The host side of a SimBench without the Rig: a virtual bus + cantools."""

    def __init__(self, bench: SimBench):
        self.bench = bench
        self.db = cantools.database.load_file(str(DBC_PATH))
        self.bus = can.Bus(interface="virtual", channel=bench.channels["can0"], preserve_timestamps=True)
        self.frames: list[can.Message] = []
        bench._pump = self.pump

    def pump(self):
        while True:
            m = self.bus.recv(0)
            if m is None:
                return
            self.frames.append(m)

    def send(self, name, node, **signals):
        m = self.db.get_message_by_name(name)
        msg = can.Message(arbitration_id=m.frame_id + node, data=m.encode(signals), is_extended_id=False,
                          timestamp=self.bench.clock.now())
        self.bus.send(msg)

    def act(self, cmd, pos=0.0, speed=0.0, node=3, seq=0):
        """An ACT_CMD; act_seq 0 (a new host session: never refused as stale) unless given."""
        self.send("ACT_CMD", node, act_command=cmd, act_seq=seq, act_target_position=pos, act_speed=speed)

    def decoded(self, base, node=None):
        out = []
        for f in self.frames:
            if f.arbitration_id & 0x780 == base and (node is None or f.arbitration_id & 0x7F == node):
                m = self.db.get_message_by_frame_id(base)
                out.append((f.timestamp, m.decode(f.data, decode_choices=False)))
        return out

    def run(self, duration_s):
        self.bench.clock.sleep(duration_s)

    def close(self):
        self.bus.shutdown()
        self.bench.close()


@pytest.fixture
def host():
    made = []

    def make(sim=None, plant=True, seed=0, **act):
        bench = SimBench(small_config(sim, **act), options=SimOptions(seed=seed))
        if plant:
            bench.plant = LinearSpringPlant()
            bench.fixture = "test"
        h = Host(bench)
        bench.start()
        made.append(h)
        return h

    yield make
    for h in made:
        h.close()


@pytest.fixture
def sim_rig():
    """open_sim_rig on the small config with the test spring plant mounted; closed after the test."""
    from drivers.sim.bench import open_sim_rig

    made = []

    def make(sim=None, *, imu=False, camera=False, seed=0, plant=True, **act):
        rig = open_sim_rig(small_config(sim, imu=imu, camera=camera, **act), seed=seed)
        if plant:
            rig.sim.mount(LinearSpringPlant())
        made.append(rig)
        return rig

    yield make
    for rig in made:
        rig.close()

