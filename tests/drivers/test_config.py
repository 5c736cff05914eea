"""Bench config parsing: shipped configs load, bad input names the key and the file."""

from __future__ import annotations

import copy
import math

import pytest

from common.errors import ConfigError
from drivers.config import EXAMPLE_CONFIG_PATH, SIM_CONFIG_PATH, load_config, parse_config

GOOD = {
    "buses": {"can0": {"interface": "virtual", "channel": "x", "bitrate": 500000,
                       "receive_own_messages": False}},
    "actuators": {"a1": {"node": 1, "travel_mm": [0, 100], "max_speed_mm_s": 20, "max_accel_mm_s2": 100}},
    "loadcells": {"tip": {"node": 17, "gain_n_per_count": 1e-4}},
    "tension": {"node": 20, "gain_n_per_count": 1e-3, "offset_n": -1.0, "overload_n": 50},
    "imu": {"connection": "udpin:127.0.0.1:0", "system_id": 1},
    "camera": {"source": 0, "base_mm": [1, 2], "base_axis_plane": [2, 0], "up_plane": [0, -3]},
    "sim": {"seed": 3, "anything": {"nested": [1, 2]}},
}


def test_sim_config_has_the_papers_devices():
    cfg = load_config(SIM_CONFIG_PATH)
    assert list(cfg.actuators) == ["rod_1", "rod_2", "rod_3", "load", "notched_drive", "friction",
                                   "cylinder", "spring"]
    assert list(cfg.loadcells) == ["tip", "cylinder_cell", "spring_cell"]
    assert cfg.tension.name == "tension" and cfg.tension.kind == "tension"
    assert cfg.buses["can0"].interface == "virtual"
    assert cfg.imu.connection.startswith("udpin:127.0.0.1")
    assert cfg.camera.source == "sim"
    assert cfg.sim["seed"] == 1
    # node ids unique on the bus (heartbeats share 0x700+node)
    nodes = [d.node for d in cfg.actuators.values()] + [d.node for d in cfg.force_sensors.values()]
    assert len(nodes) == len(set(nodes))


def test_example_config_is_valid_and_documented():
    cfg = load_config(EXAMPLE_CONFIG_PATH)
    assert cfg.buses["can0"].interface == "socketcan"
    kw = cfg.buses["can0"].bus_kwargs()
    assert kw == {"interface": "socketcan", "channel": "can0", "bitrate": 1_000_000}
    assert cfg.loadcells["tip"].offset_n == pytest.approx(-0.012)
    # relative calibration paths resolve next to the config file
    assert cfg.camera.calibration == EXAMPLE_CONFIG_PATH.parent / "camera-cal.example.json"
    assert cfg.camera.calibration.is_file()   # camera experiments dry-run on the example config
    text = EXAMPLE_CONFIG_PATH.read_text()
    for key in ("travel_mm", "max_speed_mm_s", "gain_n_per_count", "overload_n", "heartbeat_timeout_s",
                "connection", "base_axis_plane", "overload_action"):
        assert key in text


def test_parse_all_sections_and_passthrough():
    cfg = parse_config(copy.deepcopy(GOOD), source="t.toml")
    assert cfg.buses["can0"].bus_kwargs() == {
        "interface": "virtual", "channel": "x", "bitrate": 500000, "receive_own_messages": False}
    a = cfg.actuators["a1"]
    assert a.bus == "can0" and a.travel_mm == (0.0, 100.0) and a.home == "low"
    assert a.home_speed_mm_s == 5.0 and a.heartbeat_timeout_s == cfg.safety.heartbeat_timeout_s
    assert cfg.loadcells["tip"].overload_n == math.inf
    assert cfg.tension.offset_n == -1.0
    assert cfg.camera.base_axis_plane == (1.0, 0.0) and cfg.camera.up_plane == (0.0, -1.0)
    assert cfg.sim == {"seed": 3, "anything": {"nested": [1, 2]}}
    assert set(cfg.force_sensors) == {"tip", "tension"}
    assert cfg.to_dict()["loadcells"]["tip"]["node"] == 17


@pytest.mark.parametrize("path, value, expect", [
    (("actuators", "a1", "node"), 0, "[actuators.a1] node: must be in [1, 127]"),
    (("actuators", "a1", "node"), "one", "[actuators.a1] node: expected an integer"),
    (("actuators", "a1", "travel_mm"), [100, 0], "[actuators.a1] travel_mm: expected [low, high]"),
    (("actuators", "a1", "travel_mm"), [0, 2000], "[actuators.a1] travel_mm[1]: must be in [-1000, 1000] mm, "
                                                  "got 2000 (the protocol's act_position"),
    (("actuators", "a1", "max_speed_mm_s"), -1, "[actuators.a1] max_speed_mm_s: must be in (0, 300] mm/s, "
                                                "got -1"),
    (("actuators", "a1", "max_speed_mm_s"), 500, "max_speed_mm_s: must be in (0, 300] mm/s, got 500 (the "
                                                 "protocol's act_speed, bench.dbc)"),
    (("actuators", "a1", "home"), "left", "[actuators.a1] home: must be one of 'low', 'high'"),
    (("actuators", "a1", "bus"), "can9", "[actuators.a1] bus: unknown bus 'can9'"),
    (("actuators", "a1", "speeed"), 3, "[actuators.a1] unknown key 'speeed'; valid keys: bus, "
                                       "data_timeout_s"),
    (("loadcells", "tip", "gain_n_per_count"), 0, "[loadcells.tip] gain_n_per_count: must be of magnitude in "
                                                  "[1.19209e-11, 0.0119209] N/count, got 0"),
    (("loadcells", "tip", "gain_n_per_count"), float("nan"), "must be a finite number"),
    (("tension", "rate_hz"), 9000, "[tension] rate_hz"),
    (("tension", "rate_hz"), 0.5, "[tension] rate_hz: must be in [1, 5000] Hz, got 0.5 (the "
                                   "protocol's force_rate, bench.dbc)"),
    (("loadcells", "tip", "overload_n"), 900.0,
     "[loadcells.tip] overload_n: 900 N can never be reached: the sensor's range is -838.9 … +838.9 N"),
    (("loadcells", "tip", "data_timeout_s"), 0.003, "[loadcells.tip] data_timeout_s: 0.003 s is shorter"),
    (("actuators", "a1", "data_timeout_s"), 0.01, "[actuators.a1] data_timeout_s: 0.01 s is shorter"),
    (("imu", "connection"), "", "[imu] connection: must not be empty"),
    (("imu", "system_id"), 300, "[imu] system_id"),
    (("camera", "source"), True, "[camera] source"),
    (("camera", "up_plane"), [0, 0], "[camera] up_plane: must be a non-zero direction"),
    (("safety", "overload_action"), "ignore", "[safety] overload_action: must be one of"),
    (("buses", "can0", "interface"), 5, "[buses.can0] interface: expected a string"),
])
def test_bad_values_name_key_and_file(path, value, expect):
    data = copy.deepcopy(GOOD)
    node = data
    for k in path[:-1]:
        node = node.setdefault(k, {})
    node[path[-1]] = value
    with pytest.raises(ConfigError) as ei:
        parse_config(data, source="bench-x.toml")
    msg = str(ei.value)
    assert "bench-x.toml" in msg
    assert expect in msg


def test_missing_required_key():
    data = copy.deepcopy(GOOD)
    del data["actuators"]["a1"]["max_accel_mm_s2"]
    with pytest.raises(ConfigError, match=r"\[actuators.a1\] max_accel_mm_s2: missing \(required: a "
                                          r"number\)"):
        parse_config(data, source="b.toml")


def test_duplicate_node_on_a_bus():
    data = copy.deepcopy(GOOD)
    data["loadcells"]["tip"]["node"] = 1
    with pytest.raises(ConfigError, match="node 1 on bus 'can0' is already used by 'a1'"):
        parse_config(data, source="b.toml")


def test_unknown_table_and_devices_without_bus():
    with pytest.raises(ConfigError, match="unknown key"):
        parse_config({"actuatorz": {}}, source="b.toml")
    data = copy.deepcopy(GOOD)
    del data["buses"]
    with pytest.raises(ConfigError, match=r"\[buses\] missing"):
        parse_config(data, source="b.toml")


def test_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[actuators.a1\nnode = 1\n")
    with pytest.raises(ConfigError, match="bad.toml: not valid TOML"):
        load_config(bad)
    ok = tmp_path / "ok.toml"
    ok.write_text('[buses.can0]\ninterface = "virtual"\n[actuators.a]\nnode = 3\ntravel_mm = [0, 10]\n'
                  "max_speed_mm_s = 1\nmax_accel_mm_s2 = 10\n")
    cfg = load_config(ok)
    assert cfg.name == "ok" and cfg.path == ok and cfg.actuators["a"].node == 3


def test_dbc_path_from_config(tmp_path):
    from drivers.config import DBC_PATH

    (tmp_path / "proto.dbc").write_text(DBC_PATH.read_text())
    cfg_file = tmp_path / "b.toml"
    cfg_file.write_text('[bench]\ndbc = "proto.dbc"\n')
    assert load_config(cfg_file).dbc_path == tmp_path / "proto.dbc"
    assert parse_config({}, source="x").dbc_path == DBC_PATH
    cfg_file.write_text('[bench]\ndbc = "missing.dbc"\n')
    with pytest.raises(ConfigError, match=r"b.toml: \[bench\] dbc: file .*missing.dbc' not found"):
        load_config(cfg_file)
