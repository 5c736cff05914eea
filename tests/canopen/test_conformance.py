"""Conformance of the host drivers (drivers/canopen) against the emulated CiA 402 / CiA 404 nodes."""

from __future__ import annotations

import pytest
from canopen_testlib import enabled_and_homed, open_bench

from common.errors import ConfigError, LimitError, SafetyFault
from drivers.canopen.actuator import CW_FAULT_RESET, state_of


def _walk(rig, a, cw: int, expect: str) -> None:
    a._controlword(cw)
    assert rig.wait_until(lambda: a.ds402 == expect and a.state.t_s > a.clock.now() - 0.005, 0.2), (
        f"controlword 0x{cw:04X}: {a.ds402}, expected {expect}"
    )


def test_every_power_state_transition(rig):
    """CiA 402 transitions 2-12, 15 and 16 driven by the controlword, fault 13/14 by the drive."""
    a = rig.actuators["x"]
    rig.wait(0.05)
    assert a.ds402 == "SWITCH ON DISABLED"
    steps = [
        (0x06, "READY TO SWITCH ON"),  # 2
        (0x07, "SWITCHED ON"),  # 3
        (0x0F, "OPERATION ENABLED"),  # 4
        (0x07, "SWITCHED ON"),  # 5
        (0x06, "READY TO SWITCH ON"),  # 6
        (0x00, "SWITCH ON DISABLED"),  # 7
        (0x06, "READY TO SWITCH ON"),
        (0x07, "SWITCHED ON"),
        (0x0F, "OPERATION ENABLED"),
        (0x06, "READY TO SWITCH ON"),  # 8
        (0x0F, "OPERATION ENABLED"),  # 3 + 4
        (0x00, "SWITCH ON DISABLED"),  # 9
        (0x06, "READY TO SWITCH ON"),
        (0x07, "SWITCHED ON"),
        (0x00, "SWITCH ON DISABLED"),  # 10
        (0x06, "READY TO SWITCH ON"),
        (0x0F, "OPERATION ENABLED"),
        (0x02, "QUICK STOP ACTIVE"),  # 11
        (0x0F, "OPERATION ENABLED"),  # 16
        (0x02, "QUICK STOP ACTIVE"),
        (0x00, "SWITCH ON DISABLED"),  # 12
    ]
    for cw, state in steps:
        _walk(rig, a, cw, state)
    assert a.state.enabled is False
    _walk(rig, a, 0x0F, "SWITCH ON DISABLED")  # no direct SOD -> OE
    fw = rig.sim.bench.firmware("x")
    fw.drive_fault()  # 13, 14
    with pytest.raises(SafetyFault, match="EMCY 0x5000 device hardware"):
        rig.wait(0.05)
    assert a.ds402 == "FAULT" and a.state.fault == 0x5000
    rig.safety.clear()
    _walk(rig, a, 0x00, "FAULT")
    _walk(rig, a, CW_FAULT_RESET, "SWITCH ON DISABLED")  # 15
    assert fw.emcy_sent == [0x5000, 0x0000]


def test_enable_home_move_jog_stop(rig):
    a = enabled_and_homed(rig)
    assert a.state.position_mm == pytest.approx(0.0, abs=1e-3) and a.state.limit_low
    a.move_to(40.0, 10.0)
    assert rig.wait_until(a.at_target, a.estimate_move_s(40.0, 10.0) + 1.0)
    assert a.state.position_mm == pytest.approx(40.0, abs=1e-3)
    assert a.ds402 == "OPERATION ENABLED" and a._cw & 0x10 == 0  # set-point acknowledged and cleared
    a.jog(-5.0)
    rig.wait(0.5)
    assert a.state.moving and a.state.velocity_mm_s == pytest.approx(-5.0, abs=0.01)
    a.stop(reason="test")
    assert rig.wait_until(a.idle, 1.0)
    assert a.ds402 == "QUICK STOP ACTIVE" and a.state.enabled
    a.move_to(10.0, 10.0)  # QUICK STOP ACTIVE -> OPERATION ENABLED (16)
    assert rig.wait_until(a.at_target, 5.0)
    with pytest.raises(LimitError, match="soft travel limits"):
        a.move_to(120.0, 5.0)
    a.jog(10.0)  # stops itself before the soft limit at 100 mm
    assert rig.wait_until(lambda: not a.jogging and a.idle(), 15.0)
    assert 95.0 < a.state.position_mm <= 100.0
    assert not rig.faults


def test_pdo_mapping_read_back_and_objects(rig):
    a = rig.actuators["x"]
    rig.wait(0.05)
    assert a.pdo_mapping == {
        "TPDO1": [(0x6041, 0), (0x6064, 0), (0x6078, 0)],
        "TPDO2": [(0x606C, 0), (0x60FD, 0)],
        "RPDO1": [(0x6040, 0), (0x607A, 0), (0x6060, 0)],
        "RPDO2": [(0x60FF, 0), (0x6081, 0)],
    }
    sdo = a.co.sdo
    assert sdo[0x1A00][1].raw == 0x60410010 and sdo[0x1A00][0].raw == 3
    assert sdo[0x1800][5].raw == 10  # event timer = 1 / status_rate_hz
    cpm = 4096 / 2.0
    assert sdo[0x607D][2].raw == round(100.0 * cpm)  # software limit from travel_mm
    assert sdo[0x607F].raw == round(10.0 * cpm)  # max profile velocity from max_speed_mm_s
    assert sdo[0x6098].raw == 17 and sdo[0x605A].raw == 6
    assert sdo[0x1017].raw == 100
    assert sdo[0x1016][1].raw == (127 << 16) | 500  # the drive supervises the host's heartbeat
    f = rig.loadcells["f"]
    assert f.pdo_mapping == {"TPDO1": [(0x9130, 1), (0x6150, 1)]}
    assert f.co.sdo[0x1800][5].raw == 2  # 500 Hz
    assert state_of(a.statusword) == a.ds402


def test_nmt_states_and_leaving_operational(rig):
    a = rig.actuators["x"]
    rig.wait(0.3)
    assert a.hb_state_name == "OPERATIONAL"
    assert rig.devices()[0]["nmt_state"] == "OPERATIONAL"
    a.co.nmt.send_command(0x80)  # host: PRE-OPERATIONAL
    with pytest.raises(SafetyFault, match="left OPERATIONAL: now PRE-OPERATIONAL"):
        rig.wait(0.3)
    assert rig.sim.bench.firmware("x").slave.nmt_state == 127
    rig.safety.clear()
    with pytest.raises(SafetyFault, match="not OPERATIONAL"):
        a.enable()
    a.co.nmt.send_command(0x01)
    rig.wait(0.3)
    assert a.hb_state_name == "OPERATIONAL" and not rig.faults
    a.co.nmt.send_command(0x02)  # STOPPED: no PDOs, heartbeat only
    with pytest.raises(SafetyFault, match="STOPPED"):
        rig.wait(0.3)


def test_heartbeat_timing_and_loss(rig):
    frames = []
    rig.subscribe(
        lambda e: (
            frames.append(e.t_s)
            if e.kind == "can" and e.payload.arbitration_id == 0x705 and e.topic.endswith("rx")
            else None
        )
    )
    rig.wait(1.0)
    gaps = [b - a for a, b in zip(frames, frames[1:])]
    assert len(gaps) >= 8 and all(abs(g - 0.1) < 0.003 for g in gaps)  # 0x1017 = 100 ms
    rig.sim.bench.firmware("x").heartbeat_loss()
    last = frames[-1]
    with pytest.raises(SafetyFault, match="heartbeat lost") as exc:
        rig.wait(1.0)
    assert 0.5 < exc.value.t_s - last <= 0.5 + 0.02 + 0.1  # timeout + check period + one beat


def _moving(rig):
    a = enabled_and_homed(rig)
    commands = []
    rig.subscribe(lambda e: commands.append(e.payload) if e.kind == "command" else None)
    a.move_to(80.0, 10.0)
    rig.wait(0.3)
    assert a.state.moving
    return a, commands


FAULTS = {
    "emcy": "EMCY 0x4210",
    "drive_fault": "EMCY 0x5000",
    "jam": "EMCY 0x8611 following error",
    "heartbeat": "actuator 'x'.*heartbeat lost",
    "leave_operational": "left OPERATIONAL: now PRE-OPERATIONAL",
    "silent_amp": "loadcell 'f'.*heartbeat lost",
    "host_drop": "EMCY 0x8130 life guard or heartbeat error",
    "reboot": "rebooted",
}


@pytest.mark.parametrize("fault", list(FAULTS))
def test_every_canopen_fault_safe_stop(rig, fault):
    """Each CANopen fault: a recorded fault, QUICK STOP to every drive, the drive at rest, motion refused
    until cleared."""
    a, commands = _moving(rig)
    fw = rig.sim.bench.firmware("x")
    inject = {
        "emcy": lambda: fw.inject_emcy(0x4210),
        "drive_fault": fw.drive_fault,
        "jam": lambda: rig.sim.inject("jam", device="x"),
        "heartbeat": fw.heartbeat_loss,
        "leave_operational": lambda: fw.leave_operational(127),
        "silent_amp": lambda: rig.sim.inject("silent", device="f"),
        "host_drop": lambda: rig.sim.inject("host_drop"),
        "reboot": lambda: rig.sim.inject("reboot", device="x"),
    }
    inject[fault]()
    with pytest.raises(SafetyFault, match=FAULTS[fault]):
        rig.wait(1.5)
    assert rig.faults[0].kind in ("device", "heartbeat")
    assert any(
        c["command"] == "STOP" and c["device"] == "x" and c["reason"].startswith("safety") for c in commands
    )
    rig.clock.sleep(1.5)  # time passes (no raise): the drive comes to rest
    assert not fw.moving and abs(fw.v_mm_s) < 1e-9
    with pytest.raises(SafetyFault, match="refused"):
        a.move_to(10.0, 5.0)
    if fault == "emcy":  # a warning-class EMCY: cleared, the drive moves again
        rig.clear_faults()
        assert a.ds402 == "QUICK STOP ACTIVE"
        a.move_to(10.0, 5.0)
        assert rig.wait_until(a.at_target, 20.0)


def test_clear_faults_resets_the_drive(rig):
    a, _ = _moving(rig)
    rig.sim.bench.firmware("x").drive_fault()
    with pytest.raises(SafetyFault):
        rig.wait(0.2)
    rig.clear_faults()  # FAULT RESET
    rig.wait(0.1)
    assert a.ds402 == "SWITCH ON DISABLED" and not rig.faults
    a.enable()
    assert rig.wait_until(lambda: a.state.enabled, 1.0)


@pytest.mark.parametrize(
    "extra,match",
    [
        (
            "[sim.canopen.x]\nsdo_abort = [0x607D, 2, 0x06090030]\n",
            r"SDO write 0x607D:2 \(Software position limit\).*travel_mm.*"
            r"0x06090030 \(Value range of parameter exceeded",
        ),
        (
            "[sim.canopen.f]\nsdo_abort = [0x1A00, 1, 0x06040041]\n",
            r"PDO mapping failed: SDO abort 0x06040041",
        ),
        ("[sim.canopen.x]\nvendor_id = 0x1234\n", None),
    ],
)
def test_configuration_errors(extra, match):
    if match is None:  # wrong identity: only a config that states the vendor checks it
        with pytest.raises(
            ConfigError,
            match=r"identity 0x1018 vendor_id is 0x00001234, the config expects "
            r"0x00000CB0",
        ):
            open_bench(extra, **{"node_id = 5\n": "node_id = 5\nvendor_id = 0x0CB0\n"})
        open_bench(extra).close()
        return
    with pytest.raises(ConfigError, match=match):
        open_bench(extra)


def test_stuck_in_pre_operational():
    rig = open_bench("[sim.canopen.x]\nstuck_preop = true\n")
    try:
        with pytest.raises(SafetyFault, match="PRE-OPERATIONAL after NMT START"):
            rig.wait(0.5)
        with pytest.raises(SafetyFault):
            rig.actuators["x"].enable()
    finally:
        rig.close()


def test_amplifier_tare_and_overload(rig):
    f = rig.loadcells["f"]
    rig.sim.bench.firmware("f").extra_force_n = 2.0
    rig.wait(0.1)
    assert f.force_n == pytest.approx(2.0, abs=0.05)
    f.tare(50, device=True)
    assert f.state.tared and abs(f.force_n) < 0.05
    assert rig.sim.bench.firmware("f").tare_counts == pytest.approx(2.0 / 1e-5, abs=5000)
    assert f.sample_rate_hz == pytest.approx(500.0, rel=0.01)
    rig.sim.inject("overload", device="f", force_n=80.0)
    with pytest.raises(SafetyFault, match="overload"):
        rig.wait(0.1)


def test_raw_traffic_recorded_and_deterministic():
    def run():
        rig = open_bench()
        frames = []
        rig.subscribe(
            lambda e: (
                frames.append((e.topic, round(e.t_s, 6), e.payload.arbitration_id, bytes(e.payload.data)))
                if e.kind == "can"
                else None
            )
        )
        try:
            enabled_and_homed(rig)
            rig.actuators["x"].move_to(5.0, 5.0)
            rig.wait(0.5)
        finally:
            rig.close()
        return frames

    a, b = run(), run()
    assert a == b
    ids = {f[2] & 0x780 for f in a if f[0].endswith("/tx")}
    assert {0x200, 0x300} <= ids  # RPDOs from the host
    assert {0x180, 0x280, 0x700, 0x080 & 0} <= {f[2] & 0x780 for f in a if f[0].endswith("/rx")} | {0}


def test_canopen_fault_kinds_of_the_sim_injector():
    """The CANopen kinds through `rig.sim.inject` / ``[[sim.faults]]`` (build-time ones at start-up)."""
    from canopen_testlib import config

    from drivers.sim.bench import SimOptions, open_sim_rig

    with pytest.raises(ConfigError, match=r"0x607D:1 .*0x06090030"):
        open_sim_rig(
            config(),
            options=SimOptions(
                fixture="none",
                faults=[
                    {"kind": "sdo_abort", "device": "x", "index": 0x607D, "subindex": 1, "code": 0x06090030}
                ],
            ),
        )
    for fault, match in (
        ({"kind": "stuck_preop", "device": "f"}, "PRE-OPERATIONAL after NMT START"),
        ({"kind": "emcy", "device": "f", "code": 0x5030, "at_s": 0.2}, "EMCY 0x5030"),
        ({"kind": "heartbeat_loss", "device": "x", "at_s": 0.2}, "heartbeat lost"),
        ({"kind": "nmt_state", "device": "x", "state": 4, "at_s": 0.2}, "now STOPPED"),
    ):
        rig = open_sim_rig(config(), options=SimOptions(fixture="none", faults=[fault]))
        try:
            with pytest.raises(SafetyFault, match=match):
                rig.wait(1.0)
        finally:
            rig.close()
    rig = open_sim_rig(config(), options=SimOptions(fixture="none"))
    try:
        with pytest.raises(ConfigError, match="not a CANopen node|unknown device"):
            rig.sim.inject("emcy", device="nope", code=1)
    finally:
        rig.close()


def test_recorded_canopen_run_replays_through_the_drivers(tmp_path):
    """Raw CANopen frames of the log (ReplayBus, LogClock) decode to the live positions and the EMCY
    fault again; the host sends no start-up and no heartbeat in replay. (`homed` is the host's own
    knowledge, from the homing it commanded: not in the received frames.)"""
    from bench.record import Recorder, open_log
    from bench.record.replay_bus import ReplayBus
    from drivers.backend import HardwareBackend
    from drivers.clock import LogClock
    from drivers.rig import Rig

    path = tmp_path / "co.mcap"
    rig = open_bench()
    live = []
    rig.subscribe(live.append)
    rec = Recorder(path, metadata={"test": "canopen replay"}, flush_thread=False)
    rig.subscribe(rec.on_event)
    a = enabled_and_homed(rig)
    a.move_to(20.0, 10.0)
    rig.wait(1.0)
    rig.sim.inject("emcy", device="x", code=0x4210)
    with pytest.raises(SafetyFault):
        rig.wait(0.2)
    cfg = rig.config
    rig.close(stop=False)
    rec.close()
    log = open_log(path)
    bus = ReplayBus(str(path), bus="can0")
    replay = Rig(cfg, backend=HardwareBackend(LogClock(log.start_s), buses={"can0": bus}))
    again = []
    replay.subscribe(again.append)
    try:
        while not bus.finished:
            replay.pump()
        pos = [
            (e.t_s, e.payload["position_mm"])
            for e in live
            if e.kind == "state" and "position_mm" in e.payload
        ]
        pos2 = [
            (e.t_s, e.payload["position_mm"])
            for e in again
            if e.kind == "state" and "position_mm" in e.payload
        ]
        assert pos2 == pos and len(pos) > 100
        assert replay.faults and "EMCY 0x4210" in str(replay.faults[0])
        assert replay.links["can0"].stats.tx == 1  # only the QUICK STOP of the replayed trip: no NMT, no SDO
    finally:
        replay.close(stop=False)
        bus.shutdown()


def test_bench_devices_lists_canopen_states(rig):
    from bench.commands.devices import render_table

    a = rig.actuators["x"]
    rig.wait(0.05)
    a.enable()
    rig.wait(0.2)
    text = render_table(rig.devices(), rig.bus_stats(), [])
    assert "x: cia402 NMT OPERATIONAL, 402 OPERATION ENABLED (statusword 0x" in text
    assert "vendor_id 0x00000CB0 product_code 0x00000402" in text and "generic-cia402.eds" in text
    assert "f: canopen-ai NMT OPERATIONAL" in text and "generic-cia404-ai.eds" in text


def test_both_protocols_on_one_bus():
    """A bench-protocol actuator beside the CANopen nodes: each driver sees only its frames."""
    rig = open_bench("""
[actuators.y]
node = 6
travel_mm = [0.0, 50.0]
max_speed_mm_s = 10.0
max_accel_mm_s2 = 100.0
""")
    try:
        a, y = enabled_and_homed(rig, "x"), enabled_and_homed(rig, "y")
        a.move_to(20.0, 10.0)
        y.move_to(10.0, 10.0)
        assert rig.wait_until(lambda: a.at_target() and y.at_target(), 5.0)
        st = rig.links["can0"].stats
        assert st.protocol_errors == 0 and st.unknown == 0 and not rig.faults
        assert type(y).__name__ == "Actuator" and y.hb_state_name == "OPERATIONAL"
    finally:
        rig.close()


def test_homing_twice_and_homing_method_on_the_drive(rig):
    """A second home() waits for the new homing run (not the previous 'attained' status)."""
    a = enabled_and_homed(rig)
    a.move_to(30.0, 10.0)
    assert rig.wait_until(a.at_target, 6.0)
    a.home()
    rig.wait(0.05)
    assert not a.state.homed and a.state.moving
    assert rig.wait_until(lambda: a.state.homed and a.idle(), 30.0)
    assert a.state.position_mm == pytest.approx(0.0, abs=1e-3) and a.state.limit_low
    assert rig.sim.bench.firmware("x").slave.value(0x6098) == 17
