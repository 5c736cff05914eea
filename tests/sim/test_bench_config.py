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
    ({"tick_hzz": 5}, "unknown key(s) tick_hzz"),
    ({"actuators": {"a1": {"backlash": 0.1}}}, "sim.actuators.a1] unknown key(s) backlash"),
    ({"actuators": {"a1": {"start_mm": 500.0}}}, "start_mm 500.0 outside the travel"),
    ({"seed": -1}, "seed must be an integer"),
    ({"fixture": "trampoline"}, "unknown fixture 'trampoline'"),
    ({"devices": "some"}, "devices must be"),
    ({"faults": [{"device": "a1"}]}, "has no 'kind'"),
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
