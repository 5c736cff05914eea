"""The camera frames of a recorded bench log as a vision frame source, and tracking over them.

`LogFrames` / `iter_log_frames` read the ``/camera/image`` topic of an MCAP log written by
`bench.record.Recorder` (t_s = log time) and yield ``(index, t_s, BGR image)`` like
`vision.video.iter_video`; `track_log` tracks markers over them with the log's own calibration.
What the log knows of the geometry (the rig's camera frame, the plane offset the engine
recorded on ``/markers``) is read here: vision knows images, not logs.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from bench.record import open_log
from bench.record.messages import CAMERA_IMAGE_TOPIC, EVENTS_TOPIC, MARKERS_TOPIC, MarkersMessage
from common.errors import RecordingError, VisionError
from vision.calibration import Calibration
from vision.markers import MarkerSpec
from vision.track import Tracker, TrackFrame
from vision.video import track_source

LOG_EXTENSIONS = {".mcap"}
CAMERA_TOPIC = CAMERA_IMAGE_TOPIC


def is_log(path) -> bool:
    """True for a bench log (an .mcap file)."""
    return Path(str(path)).suffix.lower() in LOG_EXTENSIONS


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
        out: dict[str, Any] = {}
        md = self.log.metadata
        frame = self.camera_frame()
        if frame:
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

    def camera_frame(self) -> dict:
        """The rig's camera frame (base_mm, base_axis_plane, up_plane) the log recorded, or {}."""
        rig = self.log.metadata.get("rig")
        frame = rig.get("camera_frame") if isinstance(rig, dict) else None
        return dict(frame) if isinstance(frame, dict) and frame.get("base_mm") is not None else {}

    def growth(self) -> str | None:
        """How the log says the robot grows (None: it does not): the robot lengths of its
        ``length`` events (`Mark("length", length_m=...)`), else the experiment's ``lengths_m``."""
        lengths = []
        if EVENTS_TOPIC in self.log.topics:
            try:
                for m in self.log.messages(EVENTS_TOPIC):
                    d = m.data if isinstance(m.data, dict) else {}
                    if d.get("kind") == "length" and isinstance(d.get("length_m"), int | float):
                        lengths.append(float(d["length_m"]))
            except RecordingError:
                pass
        where = "its 'length' events"
        if len(set(lengths)) < 2:
            exp = self.log.metadata.get("experiment")
            params = exp.get("params") if isinstance(exp, dict) else None
            lm = params.get("lengths_m") if isinstance(params, dict) else None
            lengths = [float(v) for v in lm if isinstance(v, int | float)] if isinstance(lm, list) else []
            where = "the experiment's lengths_m"
        if len(set(lengths)) < 2:
            return None
        return f"the robot length changes {min(lengths):g} → {max(lengths):g} m ({where})"

    def times(self) -> list[float]:
        """The log time (s) of every camera message, in order (the messages are not decoded)."""
        return [m.t_s for m in self.log.messages(self.topic)]

    def markers(self) -> list[tuple[float, MarkersMessage]]:
        """The engine's measurements: (log time, MarkersMessage) of every ``/markers`` message."""
        if MARKERS_TOPIC not in self.log.topics:
            return []
        return [(m.t_s, MarkersMessage.from_json(m.data)) for m in self.log.messages(MARKERS_TOPIC)
                if isinstance(m.data, dict)]

    def _recorded_plane_offset_mm(self) -> float | None:
        if MARKERS_TOPIC not in self.log.topics:
            return None
        try:
            for m in self.log.messages(MARKERS_TOPIC):
                if isinstance(m.data, dict):
                    v = MarkersMessage.from_json(m.data).plane_offset_mm
                    if v is not None:
                        return v
        except RecordingError:
            return None
        return None

    def __iter__(self) -> Iterator[tuple[int, float, np.ndarray]]:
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


def model_shapes(path) -> dict[float, np.ndarray]:
    """The model's predicted shape for the engine's measured frames of a run log: {frame t_s:
    (M, 2) robot-frame mm}, from the experiment's optional ``model_shapes(run)`` (the same model
    its analysis scores with); {} for an experiment without one, or a log that is not a run."""
    from bench import experiments
    from bench.experiments._common import RunLog
    from common.errors import BenchError

    log = open_log(path, all_parts=True)
    try:
        exp = log.metadata.get("experiment")
        if not isinstance(exp, dict) or "name" not in exp:
            return {}
        try:
            desc = experiments.get(exp["name"])
            fn = desc.model_shapes
            return {} if fn is None else dict(fn(RunLog(log, experiment=desc)))
        except (BenchError, ValueError):
            return {}
    finally:
        log.close()
