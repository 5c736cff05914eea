"""The MAVLink IMU emulator over loopback UDP, read with real pymavlink."""

from __future__ import annotations

import math
import os
import select

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from drivers.clock import VirtualClock  # noqa: E402
from drivers.sim.mavlink_imu import MavlinkImuEmulator, _gravity_body_mg  # noqa: E402


@pytest.fixture
def link():
    rx = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255)
    port = rx.port.getsockname()[1]
    clock = VirtualClock()
    state = {"rpy": (0.3, -0.2, 1.0)}
    emu = MavlinkImuEmulator(("127.0.0.1", port), lambda: state["rpy"], np.random.default_rng(3),
                             t0_s=clock.now(), noise_rad=0.001)
    yield clock, emu, rx, state
    emu.close()
    rx.close()


def _run(clock, emu, rx, seconds, dt=0.002):
    got = []
    for _ in range(int(round(seconds / dt))):
        clock.sleep(dt)
        if emu.service(clock.now(), dt / 2):
            select.select([rx.port], [], [], 0.1)
        while True:
            m = rx.recv_msg()
            if m is None:
                break
            got.append((clock.now(), m))
    return got


def test_messages_rates_and_content(link):
    clock, emu, rx, state = link
    got = _run(clock, emu, rx, 2.0)
    types = [m.get_type() for _, m in got]
    assert types.count("ATTITUDE") == pytest.approx(100, abs=1)
    assert types.count("RAW_IMU") == pytest.approx(50, abs=1)
    assert types.count("HEARTBEAT") == pytest.approx(2, abs=1)
    att = [m for _, m in got if m.get_type() == "ATTITUDE"]
    imu_comp = mavutil.mavlink.MAV_COMP_ID_IMU
    assert all(m.get_srcSystem() == 1 and m.get_srcComponent() == imu_comp for m in att)
    # MAVLink 2 framing (0xFD magic)
    assert att[0].get_msgbuf()[0] == 0xFD
    roll = np.array([m.roll for m in att])
    assert roll.mean() == pytest.approx(0.3, abs=5e-4) and roll.std() == pytest.approx(0.001, rel=0.3)
    assert np.mean([m.yaw for m in att]) == pytest.approx(1.0, abs=5e-4)
    # time_boot_ms follows virtual time
    tb = np.array([m.time_boot_ms for m in att])
    assert np.all(np.diff(tb)[1:] == 20)
    raw = [m for _, m in got if m.get_type() == "RAW_IMU"]
    acc = np.array([[m.xacc, m.yacc, m.zacc] for m in raw]).mean(axis=0)
    assert np.linalg.norm(acc) == pytest.approx(1000.0, rel=0.01)        # 1 g in mG
    assert acc == pytest.approx(_gravity_body_mg(0.3, -0.2, 1.0), abs=3.0)
    # rates follow the orientation's change
    state["rpy"] = (0.3, -0.2, 1.0)
    for k in range(50):
        state["rpy"] = (0.3 + 0.5 * (k + 1) * 0.02, -0.2, 1.0)   # 0.5 rad/s roll
        got = _run(clock, emu, rx, 0.02)
    rs = [m.rollspeed for _, m in got if m.get_type() == "ATTITUDE"]
    assert rs and rs[-1] == pytest.approx(0.5, abs=0.03)


def test_gravity_model_is_rotation_consistent():
    assert _gravity_body_mg(0, 0, 0) == pytest.approx([0, 0, -1000])
    # pitched nose-up 90°: gravity along the body x axis
    assert _gravity_body_mg(0, math.pi / 2, 0) == pytest.approx([1000, 0, 0], abs=1e-9)
    assert _gravity_body_mg(math.pi / 2, 0, 0) == pytest.approx([0, -1000, 0], abs=1e-9)


def test_link_loss_and_recovery(link):
    clock, emu, rx, _ = link
    _run(clock, emu, rx, 0.5)
    emu.link_up = False
    assert _run(clock, emu, rx, 1.0) == []
    emu.link_up = True
    assert len(_run(clock, emu, rx, 0.5)) > 30


def test_same_seed_same_datagrams():
    def run():
        rx = mavutil.mavlink_connection("udpin:127.0.0.1:0")
        clock = VirtualClock()
        emu = MavlinkImuEmulator(("127.0.0.1", rx.port.getsockname()[1]), lambda: (0.1, 0.2, 0.3),
                                 np.random.default_rng(11), t0_s=clock.now())
        got = [bytes(m.get_msgbuf()) for _, m in _run(clock, emu, rx, 1.0)]
        emu.close()
        rx.close()
        return got

    a, b = run(), run()
    assert len(a) > 70 and a == b


def test_the_rig_reads_each_imu_message_in_the_tick_it_was_sent(sim_rig):
    rig = sim_rig(imu=True)
    stamps = []
    rig.subscribe(lambda ev: stamps.append(ev.t_s) if ev.topic == "/imu/attitude" else None)
    rig.wait(1.0)
    emu = rig.sim.bench.imu_emulator
    assert emu.counts["attitude"] == len(stamps) == pytest.approx(50, abs=1)
    # sent every 20 ms from t0: received at exactly those virtual times
    rel = np.round((np.array(stamps) - rig.sim.bench.t0_s) / 0.002).astype(int)
    assert rel[0] == 1 and np.all(rel[1:] % 10 == 0) and np.all(np.diff(rel)[1:] == 10)
    assert rig.imu.attitude[1:] == pytest.approx((0.1, -0.2, 0.3), abs=0.01)
