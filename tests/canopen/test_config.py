"""CANopen keys of the bench config (drivers/canopen/config.py) and the shipped configs."""

from __future__ import annotations

import pytest
from canopen_testlib import config

from common.errors import ConfigError
from drivers.canopen.config import GENERIC_DRIVE_EDS, CanopenForceConfig, Cia402ActuatorConfig
from drivers.config import ActuatorConfig, load_config


def test_cia402_and_amplifier_tables():
    cfg = config()
    x, f = cfg.actuators["x"], cfg.loadcells["f"]
    assert isinstance(x, Cia402ActuatorConfig) and isinstance(x, ActuatorConfig)
    assert x.node == 5 and x.counts_per_mm == 4096 / 2.0 and x.eds == GENERIC_DRIVE_EDS
    assert x.homing_method == 17 and x.counts(1.0) == 2048 and x.mm(-2048) == -1.0
    assert isinstance(f, CanopenForceConfig) and f.gain_n_per_count == 1e-5 and f.pv_index == 0x9130
    neg = config(**{"force_per_count_n = 1.0e-5": "force_per_count_n = 1.0e-5\nsign = -1"})
    assert neg.loadcells["f"].gain_n_per_count == -1e-5
    bench = config(
        **{
            'protocol = "cia402"': 'protocol = "bench"\nsteps_per_mm = 1.0',
            "node_id = 5": "node = 5",
            "encoder_counts_per_rev = 4096": "",
        }
    )
    assert type(bench.actuators["x"]) is ActuatorConfig


@pytest.mark.parametrize(
    "old,new,match",
    [
        (
            'protocol = "cia402"',
            'protocol = "ethercat"',
            r"\[actuators.x\] protocol: must be one of 'bench', 'cia402'",
        ),
        ("encoder_counts_per_rev = 4096", "", r"counts_per_mm: missing"),
        ("lead_mm = 2.0", "", r"encoder_counts_per_rev: needs lead_mm"),
        (
            'home = "low"',
            'home = "low"\nhoming_method = 18',
            r"homes on the high limit switch but home = 'low'",
        ),
        ('home = "low"', 'home = "low"\nhoming_method = 99', r"homing_method: 99 not supported"),
        ('home = "low"', 'home = "low"\neds = "missing.eds"', r"eds: EDS file .*missing.eds' not found"),
        ('home = "low"', 'home = "low"\nsign = 2', r"sign: must be one of 1, -1, got 2"),
        ('home = "low"', 'home = "low"\nheartbeat_ms = 400', r"heartbeat_ms: 400 ms is more than half"),
        ('home = "low"', 'home = "low"\nnode = 6', r"node and node_id differ"),
        ('home = "low"', 'home = "low"\nbogus = 1',
         r"\[actuators.x\] unknown key 'bogus' .*; valid keys: .*counts_per_mm.*max_speed_mm_s"),
        ("rate_hz = 500.0", "rate_hz = 2000.0", r"rate_hz: 2000 Hz exceeds 1000 Hz"),
        ("node_id = 17", "node_id = 5", r"node 5 on bus 'can0' is already used by 'x'"),
    ],
)
def test_bad_keys_are_clear_errors(old, new, match):
    with pytest.raises(ConfigError, match=match):
        config(**{old: new})


@pytest.mark.parametrize("name", ["bench.cia402.sim.toml", "bench.cia402.example.toml"])
def test_shipped_configs(name):
    from drivers.config import DRIVERS_DIR

    cfg = load_config(DRIVERS_DIR / name)
    assert len(cfg.actuators) == 8 and len(cfg.force_sensors) == 4
    assert all(a.protocol == "cia402" for a in cfg.actuators.values())
    assert all(f.protocol == "canopen-ai" for f in cfg.force_sensors.values())
    sim = load_config(DRIVERS_DIR / "bench.sim.toml")
    for n, a in cfg.actuators.items():  # the same mechanics as the bench-protocol sim bench
        b = sim.actuators[n]
        assert (a.node, a.travel_mm, a.max_speed_mm_s, a.max_accel_mm_s2) == (
            b.node,
            b.travel_mm,
            b.max_speed_mm_s,
            b.max_accel_mm_s2,
        )
        assert a.counts_per_mm == b.steps_per_mm
    for n, f in cfg.force_sensors.items():
        assert f.gain_n_per_count == sim.force_sensors[n].gain_n_per_count
