"""Marker measurement for the engine's CaptureImage steps: the camera calibration of the bench
(its file, or on the simulated bench one made from rendered views), `vision.measure` on each
frame, and the plane → robot frame conversion."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

import vision
from bench.backends.simcal import sim_calibration
from bench.running.plan import ImageResult
from bench.running.preflight import RigInfo
from common.errors import ConfigError


def plane_to_robot_mm(plane_mm: np.ndarray, frame: dict) -> np.ndarray:
    """Plane-frame points (N, 2) mm → robot frame (x along the base axis, y up), mm."""
    p = np.asarray(plane_mm, dtype=float).reshape(-1, 2)
    if not frame:
        return p.copy()
    base = np.asarray(frame["base_mm"], float)
    ex = np.asarray(frame["base_axis_plane"], float)
    ey = np.asarray(frame["up_plane"], float)
    ex, ey = ex / np.linalg.norm(ex), ey / np.linalg.norm(ey)
    d = p - base
    # solve d = x ex + y ey (ex, ey need not be orthogonal)
    m = np.stack([ex, ey], axis=1)
    return np.linalg.solve(m, d.T).T


def make_measurer(rig, info: RigInfo, calibration) -> Callable:
    """frame → ImageResult, through `vision.measure` with the bench's camera calibration."""
    offset_default = _marker_offset_mm(rig)
    frame_cfg = dict(info.camera_frame)
    base_plane = frame_cfg.get("base_mm")
    base_mm = tuple(base_plane) if base_plane else None

    def measure(frame, plane_offset_mm=None) -> ImageResult:
        off = offset_default if plane_offset_mm is None else plane_offset_mm
        res = vision.measure(frame.image, calibration, "red", plane_offset_mm=off, base_mm=base_mm,
                             what="camera frame")
        plane = np.asarray(res.points_mm, float).reshape(-1, 2)
        px = np.asarray(res.points_px, float).reshape(-1, 2)
        robot = plane_to_robot_mm(plane, frame_cfg)
        return ImageResult(frame.t_s, plane, robot, len(res.rejected), px, plane_offset_mm=float(off))

    return measure


def camera_calibration(rig):
    """The config's calibration file; on the simulated bench without one, a calibration made from
    rendered checkerboard views (`bench.backends.simcal`)."""
    cam = rig.config.camera
    cfg_cal = cam.calibration if cam is not None else None
    if cfg_cal:
        if not Path(cfg_cal).exists():
            raise ConfigError(f"[camera] calibration = {cfg_cal}: file not found (make one with "
                              "`bench vision calibrate`)")
        return vision.load_calibration(cfg_cal)
    if rig.sim is not None and rig.sim.camera is not None:
        return sim_calibration(rig)
    raise ConfigError("the plan captures images but the bench config's [camera] has no calibration file "
                      "(make one with `bench vision calibrate`)")


def _marker_offset_mm(rig) -> float:
    """Default plane offset of the marker dots (CaptureImage steps normally give their own)."""
    return 0.0
