"""Firmware emulators over a python-can virtual bus, host side = bare cantools (no Rig)."""

from __future__ import annotations

import can
import numpy as np
import pytest

from drivers.sim import firmware as fw

ENABLE, HOME, MOVE, JOG, STOP, RESET = (fw.CMD_ENABLE, fw.CMD_HOME, fw.CMD_MOVE, fw.CMD_JOG, fw.CMD_STOP,
                                        fw.CMD_RESET_FAULT)


def status(h):
    return h.decoded(fw.ACT_STATUS, 3)


def home(h):
    h.act(ENABLE)
    h.run(0.01)
    h.act(HOME, 0.0, -10.0)
    h.run(10.0)
    assert status(h)[-1][1]["act_homed"] == 1


def test_rates_and_timestamps(host):
    h = host()
    h.run(1.0)
    st = status(h)
    hb = h.decoded(fw.HEARTBEAT, 3)
    fd = h.decoded(fw.FORCE_DATA, 17)
    assert len(st) == pytest.approx(100, abs=1)
    assert len(hb) == pytest.approx(10, abs=1)
    assert len(fd) == pytest.approx(500, abs=1)
    t = np.array([s[0] for s in fd])
    assert np.allclose(np.diff(t), 0.002, atol=1e-6)           # virtual-clock timestamps
    assert t[0] >= h.bench.t0_s
    assert [s[1]["force_seq"] for s in fd[:300]] == [i % 256 for i in range(300)]
    assert hb[0][1]["hb_state"] == fw.NMT_BOOT and hb[1][1]["hb_state"] == fw.NMT_OPERATIONAL
    assert [s[1]["hb_counter"] for s in hb] == list(range(len(hb)))


def test_homing_sequence_seeks_backs_off_and_reapproaches(host):
    h = host(sim={"actuators": {"a1": {"start_mm": 25.0}}})
    h.act(ENABLE)
    h.run(0.01)
    start = h.bench.fw.actuators["a1"].motor_mm
    assert start == pytest.approx(25.0)      # [sim.actuators.a1] start_mm
    h.act(HOME, 0.0, -10.0)
    h.run(10.0)
    st = status(h)
    pos = np.array([s[1]["act_position"] for s in st])
    # before homing the position is relative to power-on; it falls by the distance to the switch
    assert pos.min() == pytest.approx(-25.0, abs=0.05)
    vel = np.array([s[1]["act_velocity"] for s in st])
    assert vel.min() == pytest.approx(-10.0, abs=0.01)          # seek at |act_speed|
    assert vel.max() > 0                                          # back-off
    assert np.any((vel < -2.0) & (vel > -3.0))                    # slow re-approach (speed / 4)
    last = st[-1][1]
    assert last["act_homed"] == 1 and last["act_position"] == pytest.approx(0.0, abs=1e-3)
    assert last["act_limit_low"] == 1 and last["act_fault"] == 0
    assert h.bench.fw.actuators["a1"].motor_mm == pytest.approx(0.0)


def test_move_is_trapezoidal_within_limits(host):
    h = host(plant=False)
    home(h)
    n0 = len(h.frames)
    t0 = h.bench.clock.now()
    h.act(MOVE, 60.0, 15.0)
    h.run(6.0)
    st = [s for s in status(h) if s[0] > t0]
    assert len(h.frames) > n0
    t = np.array([s[0] for s in st])
    x = np.array([s[1]["act_position"] for s in st])
    v = np.array([s[1]["act_velocity"] for s in st])
    assert x[-1] == pytest.approx(60.0, abs=1e-3)
    assert v.max() == pytest.approx(15.0, abs=0.01)
    a = np.diff(v) / np.diff(t)
    assert np.abs(a).max() <= 100.0 + 1.0                          # acceleration limit (100 mm/s²)
    # duration of a trapezoid: d/v + v/a  (+ the command latency and one status period)
    t_arrive = t[np.argmax(x >= 60.0 - 1e-6)] - t0
    assert t_arrive == pytest.approx(60 / 15 + 15 / 100, abs=0.03)
    # speed capped at the drive's max speed
    h.act(MOVE, 10.0, 250.0)
    h.run(5.0)
    v = np.array([s[1]["act_velocity"] for s in status(h)])
    assert v.min() == pytest.approx(-20.0, abs=0.01)


def test_backlash_nut_lags_motor_after_reversal(host):
    h = host(sim={"actuators": {"a1": {"backlash_mm": 0.2}}}, plant=False)
    home(h)
    a = h.bench.fw.actuators["a1"]
    h.act(MOVE, 30.0, 10.0)
    h.run(4.0)
    assert a.motor_mm - a.nut_mm == pytest.approx(0.1)      # pushing: nut trails by b/2
    h.act(MOVE, 29.95, 10.0)                                  # reverse by less than the backlash
    h.run(1.0)
    assert a.nut_mm == pytest.approx(29.9)                    # the nut has not moved
    h.act(MOVE, 20.0, 10.0)
    h.run(2.0)
    assert a.nut_mm - a.motor_mm == pytest.approx(0.1)


def test_limits_jog_stop_and_reset(host):
    h = host(plant=False)
    home(h)
    h.act(JOG, 0.0, 20.0)
    h.run(7.0)                                               # 100 mm + margin at 20 mm/s
    last = status(h)[-1][1]
    assert last["act_limit_high"] == 1 and last["act_fault"] == fw.FAULT_LIMIT_HIT
    assert last["act_enabled"] == 0 and last["act_moving"] == 0
    h.act(MOVE, 50.0, 10.0)                                  # rejected while faulted
    h.run(0.1)
    assert status(h)[-1][1]["act_position"] == last["act_position"]
    h.act(RESET)
    h.act(ENABLE)
    h.act(MOVE, 50.0, 10.0)
    h.run(0.5)
    h.act(STOP)
    h.run(0.5)
    last = status(h)[-1][1]
    assert last["act_fault"] == 0 and last["act_moving"] == 0 and 50.0 < last["act_position"] < 100.0


def test_move_before_homing_faults_not_homed(host):
    h = host(plant=False)
    h.act(ENABLE)
    h.act(MOVE, 30.0, 10.0)
    h.run(0.1)
    assert status(h)[-1][1]["act_fault"] == fw.FAULT_NOT_HOMED


def test_overcurrent_from_plant_load(host):
    # the spring plant: F = 0.5 N/mm * (x - 10); 4.5 A at 0.01 A/N = 450 N → x ≈ 910 mm: never;
    # with amps_per_newton = 0.2 A/N (+ 0.15 A moving + 0.02 A idle) the limit is 21.65 N at 53.3 mm
    h = host(sim={"actuators": {"a1": {"amps_per_newton": 0.2}}})
    home(h)
    h.act(MOVE, 90.0, 20.0)
    h.run(6.0)
    st = status(h)
    last = st[-1][1]
    assert last["act_fault"] == fw.FAULT_OVERCURRENT
    assert 52.8 < last["act_position"] < 54.0
    cur = np.array([s[1]["act_current"] for s in st])
    assert cur.max() > 4.4


def test_following_error_when_jammed(host):
    h = host(plant=False)
    home(h)
    h.bench.faults.inject("jam", device="a1")
    h.act(MOVE, 50.0, 10.0)
    h.run(1.0)
    last = status(h)[-1][1]
    assert last["act_fault"] == fw.FAULT_FOLLOWING_ERROR
    assert last["act_position"] == pytest.approx(0.0, abs=1e-3)


def test_estop_frame_stops_every_actuator(host):
    h = host(plant=False)
    home(h)
    h.act(MOVE, 80.0, 20.0)
    h.run(1.0)
    m = h.db.get_message_by_name("ESTOP")
    h.bus.send(can.Message(arbitration_id=1, data=m.encode({"estop_active": 1, "estop_source": 5}),
                           is_extended_id=False))
    h.run(0.05)
    last = status(h)[-1][1]
    assert last["act_fault"] == fw.FAULT_ESTOP and last["act_moving"] == 0 and last["act_enabled"] == 0


def test_force_quantisation_noise_and_tare(host):
    h = host(seed=7)
    home(h)
    h.act(MOVE, 30.0, 20.0)        # spring: 0.5 N/mm * (30 - 10) = 10 N
    h.run(3.0)
    n0 = len(h.frames)
    h.run(1.0)
    samples = [s[1] for s in h.decoded(fw.FORCE_DATA, 17) if True][-500:]
    assert len(h.frames) > n0
    counts = np.array([s["force_counts"] for s in samples])
    assert all(float(c).is_integer() for c in counts)                 # ADC counts
    f = counts * 1e-4
    nut = h.bench.fw.actuators["a1"].nut_mm
    assert nut == pytest.approx(30.0 - 0.025)                          # default backlash 0.05 mm
    assert f.mean() == pytest.approx(0.5 * (nut - 10.0), abs=0.002)   # true force, gain from config
    # default noise: 2e-4 of the overload force (40 N) = 8 mN RMS
    assert f.std() == pytest.approx(0.008, rel=0.15)
    # TARE: later counts relative to the current reading
    h.send("FORCE_CMD", 17, force_command=fw.FCMD_TARE, force_rate=0)
    h.run(0.5)
    after = [s[1] for s in h.decoded(fw.FORCE_DATA, 17)][-200:]
    assert all(s["force_tared"] == 1 for s in after)
    assert np.mean([s["force_counts"] for s in after]) * 1e-4 == pytest.approx(0.0, abs=0.005)
    h.send("FORCE_CMD", 17, force_command=fw.FCMD_RESET, force_rate=0)
    h.run(0.2)
    last = h.decoded(fw.FORCE_DATA, 17)[-1][1]
    assert last["force_tared"] == 0 and last["force_counts"] * 1e-4 == pytest.approx(9.99, abs=0.05)


def test_force_overload_flag_and_set_rate(host):
    h = host()
    h.bench.faults.inject("overload", device="lc", force_n=50.0, duration_s=0.1)
    h.run(0.3)
    fd = h.decoded(fw.FORCE_DATA, 17)
    flags = [s[1]["force_overload"] for s in fd]
    assert 1 in flags and flags[-1] == 0
    assert sum(flags) == pytest.approx(50, abs=2)                     # 0.1 s at 500 Hz
    h.send("FORCE_CMD", 17, force_command=fw.FCMD_SET_RATE, force_rate=250)
    h.run(0.01)
    n0 = len(h.decoded(fw.FORCE_DATA, 17))
    h.run(1.0)
    assert len(h.decoded(fw.FORCE_DATA, 17)) - n0 == pytest.approx(250, abs=1)


def test_codec_clips_to_dbc_range():
    c = fw.FrameCodec()
    msg = c.frame("ACT_STATUS", 1, {"act_position": 5000.0, "act_velocity": -999.0, "act_current": 9.0,
                                    "act_enabled": 1, "act_homed": 0, "act_moving": 0, "act_limit_low": 0,
                                    "act_limit_high": 0, "act_fault": 0}, 0.0)
    name, node, v = c.decode(msg)
    assert (name, node) == ("ACT_STATUS", 1)
    assert v["act_position"] == 1000.0 and v["act_velocity"] == -300.0 and v["act_current"] == 5.08


def test_precompiled_encoder_matches_cantools_for_every_message():
    import random

    c = fw.FrameCodec()
    rnd = random.Random(4)
    for m in c.db.messages:
        mc = c[m.name]
        for _ in range(200):
            values = {}
            for s in m.signals:
                lo, hi = mc.phys_range[s.name]
                raw = rnd.randint(round((lo - s.offset) / s.scale), round((hi - s.offset) / s.scale))
                values[s.name] = raw * s.scale + s.offset
            assert mc.fast_encode(values) == m.encode(values), (m.name, values)


# --------------------------------------------------------------------------- per-node DBC (bench dbc)


def test_node_dbc_decodes_every_frame_of_a_sim_run_with_plain_cantools(sim_rig, tmp_path):
    """Third-party DBC tools see concrete ids: cantools' own decode_message reads every frame of a
    run through the per-node DBC, with the same values as the bench's template codec."""
    import cantools

    from bench.cli import main
    from drivers.can_link import Codec
    from tests.sim.conftest import small_config

    rig = sim_rig()
    frames = []
    rig.subscribe(lambda ev: frames.append(ev.payload) if ev.kind == "can" else None)
    a = rig.actuators["a1"]
    rig.wait(0.1)
    a.enable()
    rig.wait(0.05)
    a.home()
    assert a.wait_idle(30)
    a.move_to(30.0, 15.0)
    assert a.wait_idle(30)
    rig.loadcells["lc"].tare(20, device=True)  # FORCE_CMD TARE
    rig.wait(0.2)
    ids = {f.arbitration_id for f in frames}
    assert {0x203, 0x283, 0x311, 0x411, 0x703, 0x711, 0x77F} <= ids  # commands, status, data, heartbeats

    from drivers.protocol import node_dbc_text

    db = cantools.database.load_string(node_dbc_text(small_config()), database_format="dbc", strict=True)
    assert {m.frame_id for m in db.messages} >= ids  # no frame of the run is unknown
    codec = Codec()
    for f in frames:
        got = db.decode_message(f.arbitration_id, bytes(f.data), decode_choices=False)
        assert got == codec.decode(f)[2]
    assert db.get_message_by_frame_id(0x283).name == "ACT_STATUS_a1"
    assert db.get_message_by_frame_id(0x711).name == "HEARTBEAT_force_lc"
    assert db.get_message_by_frame_id(0x283).get_signal_by_name("act_fault").choices[5] == "COMMAND_TIMEOUT"

    out = tmp_path / "bench-nodes.dbc"
    assert main(["dbc", "--sim", "-o", str(out)]) == 0
    assert len(cantools.database.load_file(str(out), strict=True).messages) > 10
    assert main(["dbc", "--sim", "-o", str(out)]) == 2  # exists: refused without --force
    assert main(["dbc", "--sim", "-o", str(tmp_path / "x.txt")]) == 2
    assert main(["dbc", "--sim", "-o", str(out), "--bus", "nope"]) == 2


def test_node_dbc_refuses_shared_frame_ids_and_logs_attach_it(tmp_path):
    import pytest as _pytest

    from bench.record import Recorder
    from common.errors import ConfigError
    from drivers.config import parse_config
    from drivers.protocol import node_dbc_attachment, node_dbc_text

    data = {"buses": {"a": {"interface": "virtual"}, "b": {"interface": "virtual"}},
            "actuators": {"x": {"bus": "a", "node": 1, "travel_mm": [0, 10], "max_speed_mm_s": 1.0,
                                "max_accel_mm_s2": 1.0},
                          "y": {"bus": "b", "node": 1, "travel_mm": [0, 10], "max_speed_mm_s": 1.0,
                                "max_accel_mm_s2": 1.0}}}
    cfg = parse_config(data, source="<test>")
    with _pytest.raises(ConfigError, match="--bus"):
        node_dbc_text(cfg)
    assert "ACT_STATUS_y" in node_dbc_text(cfg, bus="b") and "ACT_STATUS_x" not in node_dbc_text(cfg, bus="b")
    assert node_dbc_attachment({"bench_config": data}) == {}  # no DBC for shared ids, no failure
    assert node_dbc_attachment({}) == {}

    from mcap.reader import make_reader

    single = {"buses": data["buses"], "actuators": {"x": data["actuators"]["x"]}}
    rec = Recorder(tmp_path / "r.mcap", metadata={"bench_config": single}, flush_thread=False)
    rec.close()
    with open(tmp_path / "r.mcap", "rb") as f:
        names = [a.name for a in make_reader(f).iter_attachments()]
    assert "bench-nodes.dbc" in names


# --------------------------------------------------------------------------- the command sequence
def _moving(h):
    return status(h)[-1][1]["act_moving"] == 1


def test_a_move_issued_before_an_executed_stop_never_restarts_the_drive(host):
    """docs/firmware.md "Command sequence": the MOVE the host sent before its STOP arrives late (reordered
    on the bus); the drive ignores it (seq older than the STOP it executed)."""
    h = host()
    home(h)
    h.act(MOVE, 80.0, 20.0, seq=5)
    h.run(0.5)
    assert _moving(h)
    h.act(STOP, seq=7)
    h.run(0.5)
    assert not _moving(h)
    drive = h.bench.fw.actuators["a1"]
    x = drive.motor_mm
    h.act(MOVE, 80.0, 20.0, seq=6)     # the late frame: issued between MOVE 5 and STOP 7
    h.act(MOVE, 80.0, 20.0, seq=5)     # and a duplicate of the first one
    h.run(0.5)
    assert not _moving(h) and drive.motor_mm == x
    assert drive.stale_commands == 2
    h.act(MOVE, 60.0, 20.0, seq=8)     # issued after the STOP: executed
    h.run(0.3)
    assert _moving(h)


def test_stop_always_acts_and_seq_wraps_and_zero_starts_a_session(host):
    h = host()
    home(h)
    drive = h.bench.fw.actuators["a1"]
    for seq in (100, 200, 254):        # steps of less than 128: each newer than the one before
        h.act(MOVE, 80.0, 20.0, seq=seq)
        h.run(0.1)
    assert drive.stale_commands == 0
    h.act(MOVE, 85.0, 20.0, seq=1)     # 254 → 255 → (0 skipped) → 1: newer across the wrap
    h.run(0.2)
    assert drive.target_mm - drive.origin_mm == pytest.approx(85.0)
    h.act(STOP, seq=200)               # an old STOP still stops (stopping is never refused)
    h.run(0.5)
    assert not _moving(h)
    h.act(MOVE, 80.0, 20.0, seq=201)   # older than 1 (serial arithmetic): ignored
    h.run(0.3)
    assert not _moving(h) and drive.stale_commands == 1
    h.act(MOVE, 80.0, 20.0, seq=0)     # a new host session (the host restarted): executed
    h.run(0.3)
    assert _moving(h)
