"""Marker measurement for the engine's CaptureImage steps: the camera calibration of the bench
(its file, or on the simulated bench one made from rendered views), `vision.measure` on each
frame, and the plane → robot frame conversion."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

import vision
from bench.running.plan import ImageResult
from bench.running.rig_info import RigInfo
from common.errors import ConfigError
from vision.plane import plane_to_robot_mm

__all__ = ["camera_calibration", "make_measurer", "plane_to_robot_mm"]


def make_measurer(rig, info: RigInfo, calibration) -> Callable:
    """frame → ImageResult, through `vision.measure` with the bench's camera calibration.

    The result also carries the frame's measurement tools (`vision.shape_measures`, robot frame)
    and its annotation groups (`vision.overlay.frame_annotations`: marker ids, the trails of the
    last measured frames, the measured centreline, the model's shape and the target the step
    gives in its ``overlay``, a scale bar, the time) for the log's ``/shape/measures`` and
    ``/camera/annotations``."""
    from collections import deque

    from vision.overlay import frame_annotations, target_group
    from vision.plane import robot_to_plane_mm
    from vision.shape_measures import measure_shape

    offset_default = _marker_offset_mm(rig)
    frame_cfg = dict(info.camera_frame)
    base_plane = frame_cfg.get("base_mm")
    base_mm = tuple(base_plane) if base_plane else None
    trail: deque = deque(maxlen=TRAIL_FRAMES)
    t_first: list[float] = []

    def measure(frame, plane_offset_mm=None, overlay=None) -> ImageResult:
        off = offset_default if plane_offset_mm is None else plane_offset_mm
        res = vision.measure(frame.image, calibration, "red", plane_offset_mm=off, base_mm=base_mm,
                             what="camera frame")
        plane = np.asarray(res.points_mm, float).reshape(-1, 2)
        px = np.asarray(res.points_px, float).reshape(-1, 2)
        robot = plane_to_robot_mm(plane, frame_cfg)
        trail.append(px)
        t_first[:] = t_first or [frame.t_s]
        trails = {i: np.asarray([p[i] for p in trail if len(p) > i]) for i in range(len(px))}
        ov = dict(overlay or {})
        model = ov.get("model_robot_mm")
        groups = frame_annotations(res, calibration, offset_mm=float(off), trails=trails,
                                   model_mm=None if model is None else robot_to_plane_mm(model, frame_cfg),
                                   time_text=f"t {frame.t_s - t_first[0]:8.3f} s")
        if ov.get("target_robot_mm") is not None:
            groups.append(target_group(robot_to_plane_mm(ov["target_robot_mm"], frame_cfg), calibration,
                                       float(off)))
        measures = measure_shape(robot).columns() if len(robot) else {}
        return ImageResult(frame.t_s, plane, robot, len(res.rejected), px, plane_offset_mm=float(off),
                           measures=measures, annotations=groups)

    return measure


#: frames in the trails of the live annotations
TRAIL_FRAMES = 20


def camera_calibration(rig):
    """The config's calibration file; without one, the calibration the backend makes itself (the
    simulated bench: from rendered checkerboard views, `bench.backends.simcal`), if it can."""
    cam = rig.config.camera
    cfg_cal = cam.calibration if cam is not None else None
    if cfg_cal:
        if not Path(cfg_cal).exists():
            raise ConfigError(f"[camera] calibration = {cfg_cal}: file not found (make one with "
                              "`bench vision calibrate`)")
        return vision.load_calibration(cfg_cal)
    calibrate = rig.capabilities.calibrate_camera
    if calibrate is not None:
        return calibrate()
    raise ConfigError("the plan captures images but the bench config's [camera] has no calibration file "
                      "(make one with `bench vision calibrate`)")


def _marker_offset_mm(rig) -> float:
    """Default plane offset of the marker dots (CaptureImage steps normally give their own)."""
    return 0.0
