"""Videos and recorded bench logs: frames with timestamps, and marker tracks over all frames.

A frame source yields ``(index, t_s, BGR image)``: :func:`iter_video` (a video file, t_s =
index / fps) or :class:`LogFrames` / :func:`iter_log_frames` (the ``/camera/image`` topic of
an MCAP log written by ``bench.record.Recorder``, t_s = log time).  :func:`track_source`
tracks markers over any such source with one :class:`vision.track.Tracker`.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from pathlib import Path

import cv2
import numpy as np

from vision.calibration import Calibration
from vision.errors import VisionError
from vision.markers import MarkerSpec
from vision.track import Tracker, TrackFrame

VIDEO_EXTENSIONS = {".mp4", ".avi", ".mov", ".mkv", ".m4v", ".webm", ".mpg", ".mpeg", ".wmv"}
LOG_EXTENSIONS = {".mcap"}
CAMERA_TOPIC = "/camera/image"


def is_log(path) -> bool:
    return Path(str(path)).suffix.lower() in LOG_EXTENSIONS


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


class LogFrames:
    """The camera frames of a bench log (MCAP), in log-time order.

    Iterating yields ``(index, t_s, BGR image)``: index counts the topic's messages, t_s is
    the log time in seconds; the foxglove.CompressedImage bytes (JPEG/PNG) are decoded with
    ``cv2.imdecode``; the parts of a split recording (``NAME.part001.mcap``, ...) are read
    as one log.  A frame whose bytes do not decode is skipped and listed in
    ``bad_frames``.  A truncated log is read up to its last complete chunk (``problem``
    says so).  ``count`` is the number of camera messages the log holds (recoverable ones
    for a truncated log).  Raises VisionError if the file is not a readable MCAP log or has
    no camera frames.
    """

    def __init__(self, path, topic: str = CAMERA_TOPIC):
        from bench.errors import RecordingError
        from bench.record import open_log

        self.path = str(path)
        self.topic = topic
        try:
            self.log = open_log(path, all_parts=True)  # a split recording: NAME.part001.mcap, ...
        except RecordingError as exc:
            raise VisionError(f"log {exc}") from None
        self.problem: str | None = self.log.problem
        self.complete = self.log.complete
        info = self.log.topics.get(topic)
        if info is None:
            self.log.close()
            topics = ", ".join(self.log.topics) or "none"
            trunc = f"; {self.problem}" if self.problem else ""
            raise VisionError(f"log {path}: no camera frames (no topic {topic}; topics: {topics}{trunc})")
        if info.schema != "foxglove.CompressedImage":
            self.log.close()
            raise VisionError(f"log {path}: topic {topic} holds {info.schema or 'unknown'} messages, "
                              "not foxglove.CompressedImage camera frames")
        self.count = info.count
        self.bad_frames: list[tuple[int, float, str]] = []

    def calibration(self) -> Calibration:
        """The camera calibration the log was recorded with: the ``calibration.json``
        attachment, else the ``calibration`` metadata record (as ``bench run`` writes them)."""
        where = f"log {self.path}"
        raw = self.log.attachments.get("calibration.json")
        if raw is not None:
            try:
                d = json.loads(raw)
            except (ValueError, UnicodeDecodeError) as exc:
                raise VisionError(f"{where}: attachment calibration.json is not JSON ({exc})") from None
            if isinstance(d, dict) and d:
                return Calibration.from_dict(d, f"{where}, attachment calibration.json")
        d = self.log.metadata.get("calibration")
        if isinstance(d, dict) and d:
            return Calibration.from_dict(d, f"{where}, metadata record 'calibration'")
        raise VisionError(f"{where}: no camera calibration recorded (neither a calibration.json "
                          "attachment nor a 'calibration' metadata record); give --calibration CAL.json")

    def geometry(self) -> dict:
        """What the log knows of the marker geometry: ``base_mm`` (the rig's camera frame) and
        ``plane_offset_mm`` with ``plane_offset_from`` (where it came from), where recorded.

        The plane offset is the one the engine recorded with its measurements (``/markers``
        ``plane_offset_mm``, the first frame that has it); older logs without it fall back to
        the experiment's ``marker_offset_mm`` parameter."""
        out = {}
        md = self.log.metadata
        frame = (md.get("rig") or {}).get("camera_frame") if isinstance(md.get("rig"), dict) else None
        if isinstance(frame, dict) and frame.get("base_mm") is not None:
            out["base_mm"] = tuple(float(v) for v in frame["base_mm"])
        recorded = self._recorded_plane_offset_mm()
        if recorded is not None:
            out["plane_offset_mm"] = recorded
            out["plane_offset_from"] = "/markers plane_offset_mm"
            return out
        exp = md.get("experiment")
        params = exp.get("params") if isinstance(exp, dict) else None
        if isinstance(params, dict) and isinstance(params.get("marker_offset_mm"), (int, float)):
            out["plane_offset_mm"] = float(params["marker_offset_mm"])
            out["plane_offset_from"] = "experiment marker_offset_mm"
        return out

    def _recorded_plane_offset_mm(self) -> float | None:
        from bench.errors import RecordingError

        if "/markers" not in self.log.topics:
            return None
        try:
            for m in self.log.messages("/markers"):
                d = m.data
                v = d.get("plane_offset_mm") if isinstance(d, dict) else None
                if isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v):
                    return float(v)
        except RecordingError:
            return None
        return None

    def __iter__(self) -> Iterator[tuple[int, float, np.ndarray]]:
        from bench.errors import RecordingError

        for i, m in enumerate(self.log.messages(self.topic)):
            try:
                pb = m.data
                img = cv2.imdecode(np.frombuffer(bytes(pb.data), np.uint8), cv2.IMREAD_COLOR)
                fmt = pb.format or "image"
            except RecordingError as exc:
                img, fmt = None, str(exc)
            if img is None:
                self.bad_frames.append((i, m.t_s, f"{fmt} bytes do not decode"))
                continue
            yield i, m.t_s, img

    def close(self) -> None:
        self.log.close()

    def __enter__(self) -> LogFrames:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def iter_log_frames(path, topic: str = CAMERA_TOPIC) -> Iterator[tuple[int, float, np.ndarray]]:
    """(index, t_s, BGR image) for every camera frame of a bench log, in log-time order."""
    with LogFrames(path, topic) as frames:
        yield from frames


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


def track_log(path, calibration: Calibration | None = None, spec: MarkerSpec | str | None = "red", *,
              plane_offset_mm: float = 0.0, base_mm=None, new_tracks: bool = False,
              topic: str = CAMERA_TOPIC) -> Iterator[tuple[np.ndarray, TrackFrame, Tracker]]:
    """(frame image, TrackFrame, tracker) for every camera frame of a bench log, markers tracked
    with identity exactly as in a video; ``calibration`` None: the log's own calibration."""
    with LogFrames(path, topic) as frames:
        cal = frames.calibration() if calibration is None else calibration
        tracker = Tracker(spec, cal, plane_offset_mm=plane_offset_mm, base_mm=base_mm, new_tracks=new_tracks)
        for frame, fr in track_source(frames, tracker, f"log {path}"):
            yield frame, fr, tracker
