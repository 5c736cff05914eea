"""Videos: frames with timestamps, and marker tracks over a whole video."""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import cv2
import numpy as np

from vision.calibration import Calibration
from vision.errors import VisionError
from vision.markers import MarkerSpec
from vision.track import Tracker, TrackFrame

VIDEO_EXTENSIONS = {".mp4", ".avi", ".mov", ".mkv", ".m4v", ".webm", ".mpg", ".mpeg", ".wmv"}


def frame_count(path: str) -> int | None:
    cap = cv2.VideoCapture(str(path))
    n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0) if cap.isOpened() else 0
    cap.release()
    return n or None


def iter_video(path: str) -> Iterator[tuple[int, float, np.ndarray]]:
    """(index, t_s, BGR frame) for every frame; t_s = index / fps (container timestamps if
    the frame rate is unknown)."""
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise VisionError(f"cannot open video {path} (missing, unreadable or unsupported codec)")
    fps = cap.get(cv2.CAP_PROP_FPS) or 0.0
    i = 0
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            t_s = i / fps if fps > 0 else cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
            yield i, float(t_s), frame
            i += 1
    finally:
        cap.release()
    if i == 0:
        raise VisionError(f"video {path} has no readable frames")


def track_frames(frames: Iterable[tuple[float, np.ndarray]], calibration: Calibration | None = None,
                 spec: MarkerSpec | str | None = "red", *, plane_offset_mm: float = 0.0,
                 base_mm=None) -> Iterator[TrackFrame]:
    """TrackFrames for ``(t_s, BGR image)`` pairs (e.g. camera frames read back from a log)."""
    tracker = Tracker(spec, calibration, plane_offset_mm=plane_offset_mm, base_mm=base_mm)
    for t_s, image in frames:
        yield tracker.update(image, t_s)


def track_video(path: str, calibration: Calibration | None = None, spec: MarkerSpec | str | None = "red",
                *, plane_offset_mm: float = 0.0,
                base_mm=None) -> Iterator[tuple[np.ndarray, TrackFrame, Tracker]]:
    """(frame image, TrackFrame, tracker) for every frame of a video, markers tracked with identity."""
    tracker = Tracker(spec, calibration, plane_offset_mm=plane_offset_mm, base_mm=base_mm)
    for i, t_s, frame in iter_video(path):
        try:
            fr = tracker.update(frame, t_s)
        except VisionError as exc:
            raise VisionError(f"{path}, frame {i}: {exc}") from None
        yield frame, fr, tracker
