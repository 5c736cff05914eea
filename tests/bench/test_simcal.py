"""The simulated camera's calibration (bench.backends.simcal) against the renderer's exact camera model."""

from __future__ import annotations

import numpy as np
import pytest

from bench.backends.simcal import board_for, plane_board_offset_mm, sim_calibration
from drivers.sim.bench import open_sim_rig
from vision.plane import pixels_to_plane


@pytest.fixture(scope="module")
def rig():
    r = open_sim_rig(None, seed=1)
    yield r
    r.close()


def test_calibration_maps_pixels_back_to_the_plane_frame(rig):
    cam = rig.sim.bench.camera
    cal = sim_calibration(rig)
    assert cal.rms_px < 0.2 and cal.image_size == (cam.model.width, cam.model.height)
    # robot-like points on the plane 50 mm toward the camera, across the view (truth: the renderer)
    pts = np.array([[60.0, 420.0, 50.0], [300.0, 480.0, 50.0], [550.0, 560.0, 50.0], [760.0, 600.0, 50.0]])
    back = pixels_to_plane(cam.model.project(pts), cal, 50.0)
    assert np.max(np.abs(back - pts[:, :2])) < 0.15  # mm, over a ~1.5 m wide field


def test_plane_board_is_laid_inside_the_view(rig):
    cam = rig.sim.bench.camera
    board = board_for(cam.model)
    off = plane_board_offset_mm(cam, board)
    from vision.boards import BoardSpec

    x0, y0, x1, y1 = BoardSpec.parse(board).extent_mm()
    corners = np.array([[off[0] + x0, off[1] + y0, 0.0], [off[0] + x1, off[1] + y1, 0.0],
                        [off[0] + x0, off[1] + y1, 0.0], [off[0] + x1, off[1] + y0, 0.0]])
    px = cam.model.project(corners)
    assert np.all(px >= 0) and np.all(px[:, 0] < cam.model.width) and np.all(px[:, 1] < cam.model.height)
