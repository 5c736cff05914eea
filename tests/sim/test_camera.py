"""The simulated camera backend: the plant's markers (robot frame) rendered where the config's
base pose puts them in the plane frame, measured back by the vision pipeline."""

from __future__ import annotations

import numpy as np
import pytest


def test_markers_come_back_in_the_robot_frame(sim_rig):
    import vision

    rig = sim_rig(camera=True)
    rig.wait(0.1)
    f = rig.camera.grab()
    assert f.image.shape == (360, 480, 3) and f.format == "jpeg" and f.encoded[:2] == b"\xff\xd8"
    assert f.t_s == rig.clock.now()
    cal = rig.sim.camera_calibration(truth=True)
    off = rig.sim.marker_offset_mm
    assert off == pytest.approx(5.0)
    cam = rig.config.camera
    m = vision.measure(f.image, cal, "red", plane_offset_mm=off, base_mm=tuple(cam.base_mm))
    plane = np.asarray(m.points_mm)
    # plane → robot: x along base_axis_plane, y along up_plane (both unit, orthogonal here)
    d = plane - np.asarray(cam.base_mm)
    robot = np.stack([d @ np.asarray(cam.base_axis_plane), d @ np.asarray(cam.up_plane)], axis=1) / 1000.0
    truth = rig.sim.plant.markers_robot_m()[:, :2]
    assert robot.shape == truth.shape
    assert np.abs(robot - truth).max() < 0.2e-3                 # < 0.2 mm at ~1 mm/px


def test_frames_follow_the_plant(sim_rig):
    rig = sim_rig(camera=True)
    a = rig.actuators["a1"]
    rig.wait(0.05)
    a.enable()
    rig.wait(0.05)
    a.home()
    assert a.wait_idle(30)
    img0 = rig.camera.grab().image
    a.move_to(90.0, 20.0)                    # the test plant's markers sag with its force
    assert a.wait_idle(30)
    img1 = rig.camera.grab().image
    assert np.abs(img0.astype(int) - img1.astype(int)).max() > 100
