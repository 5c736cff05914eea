"""SimBench set-up from the config: clear errors for bad [sim] tables, unique channels,
command latency, plant mounting and the operator hook."""

from __future__ import annotations

import re

import can
import pytest

from common.errors import ConfigError
from drivers.sim import firmware as fw
from drivers.sim.bench import SimBench, SimOptions, open_sim_rig


def _config(sim):
    from drivers.config import parse_config

    return parse_config({
        "buses": {"can0": {"interface": "virtual", "channel": "cfgtest"}},
        "actuators": {"a1": {"node": 3, "travel_mm": [0.0, 100.0], "max_speed_mm_s": 20.0,
                             "max_accel_mm_s2": 100.0}},
        "sim": sim,
    }, source="<test>")


@pytest.mark.parametrize("sim,words", [
    ({"tick_hzz": 5}, "[sim] unknown key 'tick_hzz' (did you mean 'tick_hz'?); valid keys: actuators,"),
    ({"actuators": {"a1": {"backlash": 0.1}}},
     "[sim.actuators.a1] unknown key 'backlash' (did you mean 'backlash_mm'?)"),
    ({"actuators": {"a9": {"backlash_mm": 0.1}}}, "[sim.actuators] no actuator 'a9'; the actuators: a1"),
    ({"actuators": {"a1": {"start_mm": 500.0}}}, "[sim.actuators.a1] start_mm: 500.0 outside the travel"),
    ({"seed": -1}, "[sim] seed: must be >= 0, got -1"),
    ({"seed": "one"}, "[sim] seed: expected an integer, got 'one'"),
    ({"fixture": float("-inf")}, "[sim] fixture: expected a string, got -inf"),
    ({"tick_hz": 0}, "[sim] tick_hz: must be in (0, 20000] Hz, got 0"),
    ({"tick_hz": -5.0}, "[sim] tick_hz: must be in (0, 20000] Hz, got -5.0"),
    ({"fixture": "trampoline"}, "unknown fixture 'trampoline'"),
    ({"devices": "some"}, "[sim] devices: expected one of 'all', 'mounted' or a list, got 'some'"),
    ({"devices": ["a1", "a2"]}, "[sim] devices] no device 'a2'"),
    ({"faults": [{"device": "a1"}]}, "[[sim.faults]] entry 1: kind: missing (required: one of silent,"),
    ({"faults": [{"kind": "estop", "source": "x"}]},
     "[[sim.faults]] entry 1 (estop): source: expected an integer, got 'x'"),
    ({"faults": [{"kind": "estop", "source": 300}]}, "(estop): source: must be in [0, 127], got 300"),
    ({"faults": [{"kind": "jam", "device": "lc"}]}, "(jam): device: unknown device 'lc'; the devices: a1"),
    ({"faults": [{"kind": "stuck", "device": "a1"}]},
     "(stuck): device: 'a1' is an actuator, not a force sensor"),
    ({"faults": [{"kind": "host_drop", "message": "ACT_CMDD"}]},
     "(host_drop): message: unknown DBC message 'ACT_CMDD' (did you mean 'ACT_CMD'?)"),
    ({"faults": [{"kind": "imu_link_lost"}]}, "(imu_link_lost): needs an IMU: the bench config has no [imu]"),
    ({"faults": [{"kind": "emcy", "device": "a1", "code": 1}]}, "(emcy): device: 'a1' is not a CANopen node"),
    ({"faults": [{"kind": "drop", "device": "a1", "probability": 2}]},
     "(drop): probability: must be in (0, 1], got 2"),
    ({"plants": {"gccr": {"ei_nm2": -1}}}, "[sim.plants.gccr] ei_nm2: must be > 0, got -1"),
    ({"plants": {"gccrr": {}}}, "[sim.plants] unknown key 'gccrr' (did you mean 'gccr'?)"),
    ({"imu": {"raw_hz": 0}}, "[sim.imu] raw_hz: must be in (0, 1000] Hz, got 0"),
    ({"camera": {"fxx": 1}}, "[sim.camera] unknown key 'fxx' (did you mean 'fx'?)"),
    ({"canopen": {"a1": {}}}, "[sim.canopen] no CANopen node 'a1'"),
])
def test_bad_sim_tables_are_clear_config_errors(sim, words):
    with pytest.raises(ConfigError, match=re.escape(words)):
        rig = open_sim_rig(_config(sim))
        rig.close()


def test_instances_get_unique_channels_and_do_not_cross_talk():
    a = SimBench(_config({}), options=SimOptions(seed=1))
    b = SimBench(_config({}), options=SimOptions(seed=1))
    try:
        assert a.channels["can0"] != b.channels["can0"]
        host = can.Bus(interface="virtual", channel=a.channels["can0"], preserve_timestamps=True)
        got = []
        a._pump = b._pump = lambda: got.extend(iter(lambda: host.recv(0), None))
        a.start()
        b.start()
        a.clock.sleep(0.1)
        b.clock.sleep(0.5)
        assert got and all(m.timestamp <= a.clock.now() for m in got)   # only a's frames
        host.shutdown()
    finally:
        a.close()
        b.close()


def test_commands_take_effect_after_the_firmware_latency():
    bench = SimBench(_config({"actuators": {"a1": {"latency_s": 0.01}}}), options=SimOptions(seed=1))
    host = can.Bus(interface="virtual", channel=bench.channels["can0"], preserve_timestamps=True)
    try:
        frames = []
        bench._pump = lambda: frames.extend(iter(lambda: host.recv(0), None))
        bench.start()
        bench.clock.sleep(0.1)
        db = bench.codec.db
        m = db.get_message_by_name("ACT_CMD")
        t_cmd = bench.clock.now()
        host.send(can.Message(arbitration_id=0x203, is_extended_id=False, data=m.encode(
            {"act_command": fw.CMD_ENABLE, "act_seq": 1, "act_target_position": 0, "act_speed": 0})))
        bench.clock.sleep(0.1)
        st = db.get_message_by_name("ACT_STATUS")
        enabled = [f.timestamp for f in frames if f.arbitration_id == 0x283 and
                   st.decode(f.data, decode_choices=False)["act_enabled"]]
        assert enabled and enabled[0] - t_cmd >= 0.01 - 1e-9
        assert enabled[0] - t_cmd <= 0.01 + 0.01 + 1e-9         # + one status period
    finally:
        host.shutdown()
        bench.close()


def test_operator_and_mount_errors_are_clear(sim_rig):
    rig = sim_rig(plant=False)
    with pytest.raises(ConfigError, match="no fixture mounted"):
        rig.sim.operator("hang_load", load_n=0.5)
    with pytest.raises(ConfigError, match="unknown fixture"):
        rig.sim.mount("trampoline")
    assert rig.sim.fixture is None and rig.sim.truth()["fixture"] is None
