"""Real vendor EDS files (tests/canopen/eds/, README.md there says where each comes from) on the simulated
bench: what each needed, what the host skipped (one note per object) and what it refuses."""

from __future__ import annotations

import logging
import tomllib
from pathlib import Path

import pytest

from common.errors import ConfigError, LimitError
from drivers.config import parse_config
from drivers.sim.bench import open_sim_rig

EDS = Path(__file__).resolve().parent / "eds"
DRIVE = """
[buses.can0]
interface = "virtual"
[actuators.x]
protocol = "cia402"
eds = "{eds}"
node_id = 5
travel_mm = [0.0, 100.0]
max_speed_mm_s = 10.0
max_accel_mm_s2 = 100.0
lead_mm = 2.0
encoder_counts_per_rev = 4096
{extra}
[sim]
seed = {seed}
"""


def drive_config(eds: str, extra: str = "", seed: int = 3):
    return parse_config(tomllib.loads(DRIVE.format(eds=EDS / eds, extra=extra, seed=seed)), source="<vendor>")


def home_and_move(rig, a, target_mm: float = 40.0) -> None:
    assert rig.wait_until(lambda: a.state is not None, 0.5)
    a.enable()
    assert rig.wait_until(lambda: a.state.enabled, 1.0), a.ds402
    a.home()
    assert rig.wait_until(lambda: a.state.homed and a.idle(), 30.0)
    a.move_to(target_mm, 10.0)
    assert rig.wait_until(a.at_target, a.estimate_move_s(target_mm, 10.0) + 2.0)
    assert a.state.position_mm == pytest.approx(target_mm, abs=1e-3)


def noted(a, *objects: str) -> None:
    text = "\n".join(a.notes)
    for obj in objects:
        assert obj in text, f"{obj} not noted:\n{text}"


def test_schunk_runs_with_sdo_commands_and_no_homing_objects(caplog):
    """Schunk (Vector-scanned EDS): target position, mode and profile velocity are not PDO-mappable (SDO with
    each command), no homing objects, no 0x607F/0x6084/0x6085/0x605A/0x6078/0x60FD/0x60FF; TPDO 2-4 have
    no mapping entries. Runs with allow_no_quick_stop_option; jog refused."""
    with caplog.at_level(logging.WARNING, logger="drivers.canopen"):
        rig = open_sim_rig(drive_config("schunk.eds", "allow_no_quick_stop_option = true"), fixture="none")
    try:
        a = rig.actuators["x"]
        assert a.plan.sdo == {"target_position": (0x607A, 0), "mode": (0x6060, 0),
                              "profile_velocity": (0x6081, 0)}
        assert a.pdo_mapping == {"TPDO1": [(0x6041, 0), (0x6064, 0)], "RPDO1": [(0x6040, 0)]}
        noted(a, "0x607F", "0x6084", "0x6085", "0x6098", "0x6099:1", "0x609A", "0x6078", "0x60FD", "0x60FF",
              "0x606C (velocity_actual) no room left",
              "motion allowed by [actuators.x] allow_no_quick_stop_option")
        assert len(caplog.records) == len(a.notes)  # one console line per note
        assert rig.notes == a.notes
        home_and_move(rig, a)
        with pytest.raises(LimitError, match="0x60FF"):
            a.jog(2.0)
    finally:
        rig.close()


def test_technosoft_refuses_motion_without_the_host_watchdog_unless_allowed():
    """Technosoft IDM/ISCM (ISD860.eds): no 0x1016, no 0x605A; one mapping entry in TPDO 1 and RPDO 1."""
    cfg = drive_config("technosoft-isd860.eds", "allow_no_quick_stop_option = true")
    rig = open_sim_rig(cfg, fixture="none")
    try:
        a = rig.actuators["x"]
        noted(a, "no heartbeat consumer (0x1016)", "motion refused (set [actuators.x] allow_no_host_watchdog")
        assert rig.wait_until(lambda: a.state is not None, 0.5)
        with pytest.raises(LimitError, match=r"ENABLE refused: no heartbeat consumer \(0x1016\).*"
                                             r"allow_no_host_watchdog = true"):
            a.enable()
    finally:
        rig.close()
    rig = open_sim_rig(drive_config("technosoft-isd860.eds", "allow_no_quick_stop_option = true\n"
                                    "allow_no_host_watchdog = true"), fixture="none")
    try:
        a = rig.actuators["x"]
        assert a.pdo_mapping["TPDO1"] == [(0x6041, 0)]
        assert a.pdo_mapping["TPDO2"] == [(0x6064, 0), (0x606C, 0)]
        assert a.pdo_mapping["RPDO1"] == [(0x6040, 0)]
        noted(a, "0x607D:1", "0x607D:2", "0x607F", "0x6084", "0x6078", "0x60FD",
              "motion allowed by [actuators.x] allow_no_host_watchdog = true")
        home_and_move(rig, a)
        assert a.identity == {"vendor_id": 0x1A3}  # its 0x1018 has the vendor id only
    finally:
        rig.close()


def test_python_canopen_sample_is_refused_as_a_drive_naming_what_it_lacks():
    with pytest.raises(ConfigError, match=r"lacks what the bench cannot run this actuator without: "
                                          r"0x6041 .*0x6064 .*0x6040 .*0x607A .*0x6060 .*0x6081"):
        open_sim_rig(drive_config("python-canopen-sample.eds"), fixture="none")


AMPLIFIER = """
[buses.can0]
interface = "virtual"
[loadcells.f]
protocol = "canopen-ai"
eds = "{eds}"
node_id = 17
force_per_count_n = 1.0e-5
rate_hz = 100.0
pv_index = 0x2004
pv_subindex = 0
status_index = 0
offset_index = 0
[sim]
seed = 3
"""


def test_python_canopen_sample_as_an_amplifier_needs_sync():
    """Its TPDOs have no event timer (0x1800:5): they are only sent on SYNC, which the bus must produce."""
    cfg = parse_config(tomllib.loads(AMPLIFIER.format(eds=EDS / "python-canopen-sample.eds")), source="<amp>")
    with pytest.raises(ConfigError, match=r"TPDO1 .*no event timer \(0x1800:5\).*set \[buses.can0\] "
                                          r"sync_period_ms"):
        open_sim_rig(cfg, fixture="none")


def test_python_canopen_sample_as_an_amplifier_runs_on_the_bus_sync():
    """With ``[buses.can0] sync_period_ms`` its TPDO 1 is sent on every n-th SYNC (transmission type n for
    rate_hz) and the readings arrive at that rate."""
    text = AMPLIFIER.format(eds=EDS / "python-canopen-sample.eds").replace(
        'interface = "virtual"', 'interface = "virtual"\nsync_period_ms = 2.0')
    rig = open_sim_rig(parse_config(tomllib.loads(text), source="<amp>"), fixture="none")
    try:
        f = rig.loadcells["f"]
        fw = rig.sim.bench.fw.forces["f"]
        assert f.sync_tpdos == {"TPDO1"} and fw.slave.local.tpdo.map[1].trans_type == 5   # 100 Hz / 500 Hz
        noted(f, "TPDO1 sent on SYNC (transmission type 5")
        samples = []
        rig.subscribe(lambda ev: samples.append(ev.t_s) if ev.kind == "state" and ev.topic == f.topic
                      else None)
        rig.wait_until(lambda: False, 1.0)
        assert len(samples) == pytest.approx(100, abs=2) and f.state is not None
        assert not rig.safety.tripped.is_set()
    finally:
        rig.close()


def test_an_emulated_identity_comes_from_the_config_the_eds_or_the_seed():
    """Schunk's 0x1018 has no defaults: the emulated node answers from the config, else from the seed."""
    def ident(extra="", seed=3):
        rig = open_sim_rig(drive_config("schunk.eds", "allow_no_quick_stop_option = true\n" + extra, seed),
                           fixture="none")
        try:
            return dict(rig.actuators["x"].identity)
        finally:
            rig.close()

    a, b, c = ident(), ident(), ident(seed=4)
    assert a == b and a["serial"] != c["serial"]
    assert ident("vendor_id = 0x0000004B\nproduct_code = 0x1234")["product_code"] == 0x1234
