"""Videos and image sequences: frames with timestamps, and marker tracks over all frames.

A frame source yields ``(index, t_s, BGR image)``: :func:`iter_video` (a video file, t_s =
index / fps), or any other iterable of that shape (the camera frames of a recorded bench log
are such a source: ``bench.analysis.vision_log.LogFrames``; vision itself knows no logs).
:func:`track_source` tracks markers over any such source with one :class:`vision.track.Tracker`.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import cv2
import numpy as np

from common.errors import VisionError
from vision.calibration import Calibration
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


def track_source(frames: Iterable[tuple[int, float, np.ndarray]], tracker: Tracker,
                 what: str = "") -> Iterator[tuple[np.ndarray, TrackFrame]]:
    """(image, TrackFrame) for every ``(index, t_s, image)`` of a frame source; the TrackFrame's
    index is the source's frame index."""
    for i, t_s, frame in frames:
        try:
            fr = tracker.update(frame, t_s)
        except VisionError as exc:
            raise VisionError(f"{what}, frame {i}: {exc}" if what else f"frame {i}: {exc}") from None
        fr.index = i
        yield frame, fr


def track_frames(frames: Iterable[tuple[float, np.ndarray]], calibration: Calibration | None = None,
                 spec: MarkerSpec | str | None = "red", *, plane_offset_mm: float = 0.0,
                 base_mm=None, new_tracks: bool = False) -> Iterator[TrackFrame]:
    """TrackFrames for ``(t_s, BGR image)`` pairs (e.g. camera frames read back from a log)."""
    tracker = Tracker(spec, calibration, plane_offset_mm=plane_offset_mm, base_mm=base_mm,
                      new_tracks=new_tracks)
    for t_s, image in frames:
        yield tracker.update(image, t_s)


def track_video(path: str, calibration: Calibration | None = None, spec: MarkerSpec | str | None = "red",
                *, plane_offset_mm: float = 0.0, base_mm=None,
                new_tracks: bool = False) -> Iterator[tuple[np.ndarray, TrackFrame, Tracker]]:
    """(frame image, TrackFrame, tracker) for every frame of a video, markers tracked with identity."""
    tracker = Tracker(spec, calibration, plane_offset_mm=plane_offset_mm, base_mm=base_mm,
                      new_tracks=new_tracks)
    for frame, fr in track_source(iter_video(path), tracker, str(path)):
        yield frame, fr, tracker
