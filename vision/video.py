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


def video_fps(path: str) -> float | None:
    """The container's frame rate (None when unknown)."""
    cap = cv2.VideoCapture(str(path))
    fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0) if cap.isOpened() else 0.0
    cap.release()
    return fps if fps > 0 else None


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


class VideoWriter:
    """An annotated video (MPEG-4 Part 2, fourcc ``mp4v``: the encoder every OpenCV wheel has;
    VLC, ffmpeg, Kinovea and most players read it, browsers may not).  Frames of another size
    than the first are resized to it.  The file is written where it is opened; the CLI opens it
    under a temporary name and renames it on success."""

    def __init__(self, path: str, fps: float, size: tuple[int, int] | None = None):
        self.path = str(path)
        self.fps = float(fps) if fps and fps > 0 else 10.0
        self.size = size
        self._w: cv2.VideoWriter | None = None
        self.frames = 0

    def write(self, image: np.ndarray) -> None:
        if image.ndim == 2:
            image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
        h, w = image.shape[:2]
        if self.size is None:
            self.size = (w, h)
        size = self.size
        if self._w is None:
            self._w = cv2.VideoWriter(self.path, cv2.VideoWriter.fourcc(*"mp4v"), self.fps, size)
            if not self._w.isOpened():
                raise VisionError(f"cannot write video {self.path} (the mp4v encoder did not open)")
        if (w, h) != tuple(size):
            image = cv2.resize(image, tuple(size), interpolation=cv2.INTER_AREA)
        self._w.write(np.ascontiguousarray(image))
        self.frames += 1

    def close(self) -> None:
        if self._w is not None:
            self._w.release()
            self._w = None

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def playback_fps(times_s, default: float = 10.0, lo: float = 1.0, hi: float = 60.0) -> float:
    """A frame rate for an annotated video of frames at `times_s`: the median rate, within
    [lo, hi] (a log's frames may be seconds apart: the video plays them at `lo` fps)."""
    t = np.asarray(list(times_s), float)
    dt = np.diff(t[np.isfinite(t)])
    dt = dt[dt > 0]
    if not len(dt):
        return default
    return float(np.clip(1.0 / np.median(dt), lo, hi))
