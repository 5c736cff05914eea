"""Calibrated marker measurement in the bending plane.

Public API::

    cal = vision.calibrate(images, "checkerboard:9x6:25", plane_image=None)   # -> Calibration
    cal.save("cal.json"); cal = vision.Calibration.load("cal.json")
    m = vision.measure(image, cal, "red", plane_offset_mm=5.0, base_mm=(0, 0))  # -> Measurement
    px = vision.detect_markers(image, "red" | "hue:H1-H2" | "aruco:DICT")       # (N, 2) px
    tr = vision.Tracker("red", cal); frame = tr.update(image, t_s)              # identity tracking
    groups = vision.annotation_groups(m)   # kwargs for Recorder.write_annotations
    for fr in vision.track_frames((t_s, image) for ...): ...                   # any frames
    for frame, fr, tracker in vision.track_video("run.mp4"): ...              # a video, tracked
(the camera frames of a bench log: bench.analysis.vision_log.LogFrames / iter_log_frames / track_log)
"""

from common.errors import VisionError
from vision.boards import BoardSpec
from vision.calibration import Calibration, calibrate, detect_board, set_plane
from vision.centerline import Centerline
from vision.markers import Detections, MarkerSpec, Rejected, detect_markers, find_markers
from vision.measure import Measurement, measure
from vision.order import order_from_base
from vision.overlay import annotation_groups, draw_overlay
from vision.plane import pixels_to_plane, plane_to_pixels
from vision.track import Tracker, TrackFrame
from vision.video import iter_video, track_frames, track_video

__all__ = [
    "BoardSpec", "Calibration", "Centerline", "Detections", "MarkerSpec", "Measurement", "Rejected",
    "TrackFrame", "Tracker", "VisionError", "annotation_groups", "calibrate", "detect_board",
    "detect_markers", "draw_overlay", "find_markers", "measure", "order_from_base", "pixels_to_plane",
    "plane_to_pixels", "set_plane", "load_calibration", "iter_video", "track_frames",
    "track_video",
]

load_calibration = Calibration.load
