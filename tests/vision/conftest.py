"""Shared rendered scenes for the vision tests (drivers/sim/camera.py, exact ground truth)."""

from __future__ import annotations

import os
import sys

import cv2
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # vision_testlib

from vision_testlib import BOARD  # noqa: E402

from drivers.sim.camera import SimCameraModel, calibration_poses, render_board

CAM = dict(width=640, height=480, fx=720.0, fy=722.0, cx=322.5, cy=236.0,
           dist=[-0.18, 0.06, 0.0008, -0.0004, 0.0], distance_mm=380.0, target_mm=(80.0, 50.0),
           tilt_x_deg=12.0, tilt_y_deg=-9.0, roll_deg=2.0)


@pytest.fixture(scope="session")
def sim_cam() -> SimCameraModel:
    return SimCameraModel.from_dict(CAM)


@pytest.fixture(scope="session")
def board_images(sim_cam):
    """(views, plane view): 7 tilted calibration views and the board lying in the plane."""
    poses = calibration_poses(sim_cam, BOARD, 7, seed=3, max_tilt_deg=35.0)
    views = [render_board(sim_cam, BOARD, p, blur_sigma_px=0.7, noise_sigma=1.0, seed=i)
             for i, p in enumerate(poses)]
    plane = render_board(sim_cam, BOARD, None, blur_sigma_px=0.7, noise_sigma=1.0, seed=100)
    return views, plane


@pytest.fixture(scope="session")
def calibration(board_images):
    import vision

    views, plane = board_images
    return vision.calibrate(views, BOARD, plane_image=plane)


@pytest.fixture(scope="session")
def board_files(board_images, tmp_path_factory):
    d = tmp_path_factory.mktemp("boards")
    views, plane = board_images
    paths = []
    for i, v in enumerate(views):
        p = d / f"view{i}.png"
        cv2.imwrite(str(p), v)
        paths.append(str(p))
    pp = d / "plane.png"
    cv2.imwrite(str(pp), plane)
    return paths, str(pp)
