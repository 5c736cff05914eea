"""The simulated camera renderer: geometry, config, encoding."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from drivers.sim.camera import (
    SimCameraModel,
    encode_jpeg,
    look_at_pose,
    render_board,
    render_markers,
    robot_to_plane_mm,
)
from vision import pixels_to_plane, plane_to_pixels


def test_from_dict_and_truth_calibration_round_trip():
    m = SimCameraModel.from_dict({"image_size": [320, 240], "fx": 300.0, "k1": -0.1, "p1": 0.001,
                                  "distance_mm": 250.0, "target_mm": [10.0, 5.0], "tilt_x_deg": 20.0})
    assert (m.width, m.height, m.cx, m.cy) == (320, 240, 159.5, 119.5)
    assert m.dist == (-0.1, 0.0, 0.001, 0.0, 0.0)
    np.testing.assert_allclose(m.project([[10.0, 5.0]]), [[159.5, 119.5]], atol=1e-9)  # on the axis
    cal = m.calibration()
    pts = np.array([[0.0, 0.0, 4.0], [40.0, -20.0, 4.0], [-30.0, 35.0, 4.0]])
    px = m.project(pts)
    np.testing.assert_allclose(pixels_to_plane(px, cal, 4.0), pts[:, :2], atol=1e-6)
    np.testing.assert_allclose(plane_to_pixels(pts[:, :2], cal, 4.0), px, atol=1e-9)
    with pytest.raises(ValueError):
        SimCameraModel(dist=(0.1, 0.2))


def test_offset_toward_camera_is_closer():
    m = SimCameraModel.from_dict({"distance_mm": 300.0, "tilt_y_deg": 10.0})
    p0 = m.plane_to_3d([[50.0, 0.0, 0.0]])
    p1 = m.plane_to_3d([[50.0, 0.0, 10.0]])
    r, t = m.R, np.array(m.tvec_mm)
    assert np.linalg.norm(r @ p1[0] + t) < np.linalg.norm(r @ p0[0] + t) - 9.0
    rvec, tvec = look_at_pose(300.0, tilt_x_deg=180.0)  # seen from behind: the sign flips
    assert m.with_pose(rvec, tvec).toward_camera == -m.toward_camera


def test_rendered_dot_area_matches_analytic():
    """Supersampled coverage integrates to the projected disc area (fronto-parallel)."""
    m = SimCameraModel(width=200, height=160, fx=500.0, tvec_mm=(-50.0, -40.0, 250.0))
    r_mm = 3.0
    img = render_markers(m, [[50.0, 40.0, 0.0]], r_mm, background_bgr=(0.0, 0.0, 0.0),
                         color_bgr=(0.0, 0.0, 200.0))
    area_px = img[..., 2].astype(float).sum() / 200.0
    expect = np.pi * (r_mm * 500.0 / 250.0) ** 2
    assert area_px == pytest.approx(expect, rel=0.01)


def test_board_corners_match_projection():
    m = SimCameraModel.from_dict({"width": 400, "height": 300, "fx": 450.0, "dist": [-0.1, 0, 0, 0, 0],
                                  "distance_mm": 300.0, "target_mm": [60.0, 40.0], "tilt_x_deg": 10.0})
    img = render_board(m, "checkerboard:7x5:20", blur_sigma_px=0.6)
    ok, c = cv2.findChessboardCornersSB(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), (7, 5),
                                        flags=cv2.CALIB_CB_ACCURACY)
    assert ok
    c = c.reshape(-1, 2)
    if c[0].sum() > c[-1].sum():
        c = c[::-1]
    from vision import BoardSpec

    truth = m.project(BoardSpec.parse("checkerboard:7x5:20").object_points())
    assert np.sqrt(np.mean(np.sum((c - truth) ** 2, axis=1))) < 0.06


def test_jpeg_and_robot_mapping():
    img = np.zeros((40, 60, 3), np.uint8)
    img[10:20, 10:30] = (0, 0, 255)
    data = encode_jpeg(img, 95)
    assert data[:2] == b"\xff\xd8"
    back = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    assert back.shape == img.shape and np.abs(back.astype(int) - img).max() < 40
    p = robot_to_plane_mm([[0.1, 0.02, 0.005]], base_mm=[10.0, 200.0], base_axis_plane=[1.0, 0.0],
                          up_plane=[0.0, -1.0])
    np.testing.assert_allclose(p, [[110.0, 180.0, 5.0]])
