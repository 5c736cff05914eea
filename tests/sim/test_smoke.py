"""End to end on the shipped sim config: open_sim_rig, mount "spring", home and move the
actuator through the drivers, read the load cell: the force follows the plant."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.sim.bench import SimOptions, open_sim_rig


@pytest.fixture
def spring_rig():
    rig = open_sim_rig(seed=3, fixture="spring")
    yield rig
    rig.close()


def test_spring_smoke(spring_rig):
    rig = spring_rig
    assert rig.sim.fixture == "spring" and rig.sim.seed == 3
    truth = rig.sim.truth()["plant"]
    k, f0, slack = truth["spring_k_n_per_m"], truth["preload_n"], truth["slack_mm"]
    a, lc = rig.actuators["spring"], rig.loadcells["spring_cell"]
    rig.wait(0.1)
    a.enable()
    rig.wait(0.05)
    a.home()
    assert a.wait_idle(60) and a.state.homed and a.state.position_mm == pytest.approx(0.0, abs=1e-3)
    rig.wait(0.2)
    assert abs(lc.force_n) < 0.02                          # slack spring: no force
    xs, fs = [], []
    for x in (10.0, 20.0, 40.0, 60.0):
        a.move_to(x, 10.0)
        assert a.wait_idle(30) and a.at_target()
        rig.wait(0.3)
        t1 = rig.clock.now()
        xs.append(a.state.position_mm)
        fs.append(lc.mean_force(t1 - 0.2, t1))
    xs, fs = np.array(xs), np.array(fs)
    # the plant's law through backlash (the nut trails the motor by b/2 when pulling)
    b = rig.sim.truth()["actuators"]["spring"]["backlash_mm"]
    expected = f0 + k * (xs - b / 2 - slack) / 1000.0
    assert fs == pytest.approx(expected, abs=0.01)
    slope = np.polyfit(xs / 1000.0, fs, 1)[0]
    assert slope == pytest.approx(k, rel=0.01)             # k_s comes back from the drivers' data
    assert not rig.faults


def test_mounted_only_mode_emits_just_the_fixture_devices():
    rig = open_sim_rig(seed=1, options=SimOptions(fixture="spring", devices="mounted"))
    try:
        rig.wait(1.0)                   # longer than the watch timeouts: quiet nodes stay alive
        emitting = sorted(fw.name + ":" + fw.kind for fw in rig.sim.bench.fw.all() if not fw.quiet)
        assert emitting == ["spring:actuator", "spring_cell:force"]
        assert rig.actuators["rod_1"].hb_state == 5 and not rig.faults
        fw = rig.sim.bench.fw
        rig.wait(1.0)
        # 1 s: full rate for the mounted devices, 10 Hz for the others
        n = {name: f.frames_sent for name, f in [*fw.actuators.items(), *fw.forces.items()]}
        rig.wait(1.0)
        d = {name: f.frames_sent - n[name] for name, f in [*fw.actuators.items(), *fw.forces.items()]}
        assert d["rod_1"] == pytest.approx(10 + 10, abs=1) and d["tip"] == pytest.approx(20, abs=1)
        assert d["spring"] >= 100 + 10
    finally:
        rig.close()


def test_mount_swaps_the_plant_and_the_imu_reports_its_tip():
    rig = open_sim_rig(seed=2, fixture="gccr")
    try:
        att = []
        rig.subscribe(lambda ev: att.append((ev.payload["roll_rad"], ev.payload["pitch_rad"],
                                             ev.payload["yaw_rad"])) if ev.topic == "/imu/attitude" else None)
        rig.wait(1.0)
        rpy = rig.sim.plant.tip_rpy_rad()
        assert abs(rpy[1]) > 0.005                                       # the tip droops
        assert len(att) >= 49
        assert np.mean(att, axis=0) == pytest.approx(rpy, abs=0.0015)    # 2 mrad noise / sqrt(50)
        assert rig.sim.marker_offset_mm == pytest.approx(50.0)            # dots on the 0.1 m robot
        rig.sim.mount("spring")
        assert rig.sim.fixture == "spring" and rig.sim.truth()["fixture"] == "spring"
        rig.wait(0.2)
        assert rig.imu.attitude[1:] == pytest.approx((0.0, 0.0, 0.0), abs=0.01)
        assert not rig.faults
    finally:
        rig.close()
