"""The bench recorder: every frame, sample, image and event of a run into MCAP.

Topics and schemas: `bench.record.topics` (the TOPICS table). The recorder drives
`mcap.writer.Writer` directly (zstd chunks, every index) and

* batches raw CAN frames: one `bench.CanFrameBatch` message per bus and direction per
  `can_batch_s` (10 ms) window of log time; the batch's log time is the window's end
  minus 1 ns, each frame keeps its own timestamp;
* flushes (ends the chunk and hands every byte to the OS) at least every
  `flush_interval_s` of log time (checked on every write) and of wall time (a
  background thread), so after `kill -9` everything older than about one interval
  is in complete chunks that `open_log` / `bench recover` read back (`fsync=True`
  also syncs the disk at every flush, against power loss);
* on a write error (full disk, I/O error) stops writing, sets `rec.error`
  (`RecordingError` saying what was kept) and calls `on_error(error)` so the engine
  stops the motion; the bytes already written stay readable;
* optionally splits into parts by size or duration (`split_bytes`, `split_s`); every
  part carries the metadata and attachments (paths: `rec.paths`).
"""

from __future__ import annotations

import json
import math
import mimetypes
import os
import platform
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path

import can
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.Point2_pb2 import Point2
from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation
from foxglove_schemas_protobuf.TextAnnotation_pb2 import TextAnnotation
from mcap.writer import CompressionType, Writer
from mcap_protobuf.schema import build_file_descriptor_set

from bench.record import canframes
from bench.record.messages import EventMessage
from bench.record.topics import SCHEMA_VERSION, schema_bytes, schema_for_topic
from common.errors import RecordingError
from common.jsonsafe import json_safe
from drivers.protocol import node_dbc_attachment

PROFILE = ""
LIBRARY = "continuum-bench recorder"
_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
_PROTO = {"foxglove.CompressedImage": CompressedImage, "foxglove.ImageAnnotations": ImageAnnotations,
          "foxglove.CameraCalibration": CameraCalibration}
#: how often (log time) /camera/calibration is repeated next to the images (late live viewers, seeking)
CALIBRATION_EVERY_S = 1.0


def schema_record(name: str) -> tuple[str, bytes]:
    """(schema encoding, schema data) of a schema name, exactly as the recorder registers it."""
    cls = _PROTO.get(name)
    if cls is not None:
        return "protobuf", build_file_descriptor_set(cls).SerializeToString()
    return "jsonschema", schema_bytes(name)


_encode = json.JSONEncoder(separators=(",", ":"), allow_nan=False, default=json_safe).encode


def dumps(obj) -> str:
    """Compact JSON of `common.jsonsafe.json_safe(obj)` (NaN/inf → null); values that are JSON
    already are encoded without the copy."""
    try:
        return _encode(obj)
    except ValueError:  # a NaN/inf float: allow_nan=False refuses it
        return _encode(json_safe(obj))


def _calibration_message(cal) -> CameraCalibration | None:
    """foxglove.CameraCalibration from a calibration dict (`vision.Calibration.to_dict()`): the
    pinhole K, the OpenCV distortion (plumb_bob for 5 coefficients, rational_polynomial for 8),
    R = I and P = [K | 0] (a single, unrectified camera); None without a usable calibration."""
    if not isinstance(cal, dict) or "camera_matrix" not in cal or "image_size" not in cal:
        return None
    try:
        k = [float(v) for row in cal["camera_matrix"] for v in row]
        d = [float(v) for v in cal.get("dist_coeffs") or []]
        w, h = (int(v) for v in cal["image_size"])
    except (TypeError, ValueError):
        return None
    if len(k) != 9 or not all(math.isfinite(v) for v in k + d):
        return None
    model = "plumb_bob" if len(d) <= 5 else "rational_polynomial"
    d = d + [0.0] * ((5 if len(d) <= 5 else 8) - len(d))
    return CameraCalibration(width=w, height=h, distortion_model=model, D=d, K=k,
                             R=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
                             P=[k[0], k[1], k[2], 0.0, k[3], k[4], k[5], 0.0, k[6], k[7], k[8], 0.0])


def _ns(t_s) -> int:
    """Seconds -> integer nanoseconds of log time; a clear error for NaN, None, negative."""
    try:
        t_ns = round(t_s * 1e9)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"Recorder: t_s must be a finite number of seconds, got {t_s!r}") from None
    if t_ns < 0:
        raise ValueError(f"Recorder: t_s must be >= 0 (epoch-like seconds), got {t_s!r}")
    return t_ns


_software: dict | None = None


def software_info() -> dict:
    """bench version, git commit (None outside a checkout), python and library versions."""
    global _software
    if _software is None:
        import mcap

        import bench

        info = {"bench_version": bench.__version__, "git_commit": None, "git_dirty": None,
                "python": platform.python_version(), "python_can": can.__version__,
                "mcap": getattr(mcap, "__version__", None), "platform": platform.platform()}
        root = Path(bench.__file__).resolve().parent.parent
        try:
            out = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                                 text=True, timeout=5)
            if out.returncode == 0:
                info["git_commit"] = out.stdout.strip()
                st = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                    capture_output=True, text=True, timeout=5)
                info["git_dirty"] = bool(st.stdout.strip()) if st.returncode == 0 else None
        except (OSError, subprocess.SubprocessError):
            pass
        _software = info
    return dict(_software)


def _utc_now_ms() -> str:
    t = time.time()
    return time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(t)) + f".{int(t % 1 * 1000):03d}Z"


def part_path(path: Path, part: int) -> Path:
    """Path of part `part` of a split recording: part 0 is `path` itself, then NAME.partNNN.mcap."""
    if part == 0:
        return path
    return path.with_name(f"{path.stem}.part{part:03d}{path.suffix}")


class Recorder:
    """Write a bench run to MCAP (see the module docstring and `bench.record.topics`).

    `metadata`: name -> JSON-able object (dicts, lists, numbers, strings, dataclasses,
    numpy arrays); `attachments`: name -> bytes or a file path. `on_error(RecordingError)`
    is called once when writing fails, outside the recorder's lock, from the thread that hit
    the failure (possibly the flush thread). Thread-safe (one lock).
    """

    def __init__(self, path, *, metadata: dict | None = None, attachments: dict | None = None,
                 flush_interval_s: float = 0.5, split_bytes: int | None = None, split_s: float | None = None,
                 can_batch_s: float = 0.01, compression: str = "zstd", chunk_size: int = 4 << 20,
                 on_error: Callable[[RecordingError], None] | None = None, flush_thread: bool = True,
                 fsync_on_close: bool = True, fsync: bool = False):
        if not flush_interval_s > 0:
            raise ValueError(f"Recorder: flush_interval_s must be > 0, got {flush_interval_s}")
        if compression not in _COMPRESSION:
            raise ValueError(f"Recorder: compression must be one of {sorted(_COMPRESSION)}, "
                             f"got {compression!r}")
        if split_bytes is not None and split_bytes <= 0:
            raise ValueError(f"Recorder: split_bytes must be > 0, got {split_bytes}")
        if split_s is not None and split_s <= 0:
            raise ValueError(f"Recorder: split_s must be > 0, got {split_s}")
        self.path = Path(path)
        self.paths: list[Path] = []
        self.error: RecordingError | None = None
        self.on_error = on_error
        self.messages_written = 0
        #: messages handed to the OS by the last successful flush (what a failure surely keeps)
        self.messages_flushed = 0
        self.messages_dropped = 0
        #: live views of the same stream (`bench.live`): each gets every written message as
        #: sink.write(topic, schema_name, schema_encoding, schema_data, message_encoding, t_ns, data);
        #: called with the recorder's lock held, so it must not block; a raising sink is dropped
        self.sinks: list = []
        self.sink_errors: list[str] = []
        self._calibration = _calibration_message((metadata or {}).get("calibration"))
        self._calibration_ns: int | None = None
        self._metadata = {"software": software_info(), **(metadata or {})}
        for k in self._metadata:
            if not isinstance(k, str) or not k:
                raise ValueError(f"Recorder: metadata names must be non-empty strings, got {k!r}")
        self._metadata_text = {}
        for k, v in self._metadata.items():
            try:
                self._metadata_text[k] = dumps(v)
            except TypeError as exc:
                raise ValueError(f"Recorder: metadata {k!r} is not JSON-serialisable ({exc})") from exc
        self._attachments = {}
        attachments = dict(attachments or {})
        cfg = self._metadata.get("bench_config")
        if "layout.json" not in attachments and isinstance(cfg, dict) and cfg:
            from bench.record.layout import layout_json  # the Foxglove layout of the run's own devices

            attachments["layout.json"] = layout_json(cfg)
        for name, a in attachments.items():
            if isinstance(a, (str, Path)):
                try:
                    a = Path(a).read_bytes()
                except OSError as exc:
                    raise RecordingError(f"attachment {name!r}: cannot read {a}: {exc}") from exc
            elif not isinstance(a, (bytes, bytearray, memoryview)):
                raise ValueError(f"Recorder: attachment {name!r} must be bytes or a path, "
                                 f"got {type(a).__name__}")
            self._attachments[name] = bytes(a)
        for name, data in node_dbc_attachment(self._metadata).items():  # per-node DBC for DBC tools
            self._attachments.setdefault(name, data)  # unless given (the runner's, from the live rig)
        self._flush_ns = int(flush_interval_s * 1e9)
        self._flush_interval_s = float(flush_interval_s)
        self._split_bytes = split_bytes
        self._split_ns = int(split_s * 1e9) if split_s else None
        self._batch_ns = int(round(can_batch_s * 1e9))
        self._compression = _COMPRESSION[compression]
        self._chunk_size = chunk_size
        self._fsync_on_close = fsync_on_close
        self._fsync = fsync
        self._lock = threading.RLock()
        self._notify_pending = False
        self._closed = False
        self._dead = False
        self._part = -1
        self._last_ns = 0
        self._pending: dict[tuple[str, str], list[str]] = {}
        self._window_end = math.inf
        self._bus_topics: dict[str, tuple[str, str]] = {}
        self._open_part(0)
        if self._notify_pending:
            self._notify()
        self._stop_evt = threading.Event()
        self._thread = None
        if flush_thread:
            self._thread = threading.Thread(target=self._flusher, name="recorder-flush", daemon=True)
            self._thread.start()

    # -- parts ---------------------------------------------------------------------------------
    def _open_part(self, part: int) -> None:
        path = part_path(self.path, part)
        try:
            if path.parent and not path.parent.exists():
                path.parent.mkdir(parents=True, exist_ok=True)
            self._stream = open(path, "wb")
        except OSError as exc:
            raise RecordingError(f"cannot create the log {path}: {exc}") from exc
        self.paths.append(path)
        self._part = part
        # data-section CRC on: `bench info` can then tell any damaged byte of a finished log
        self._writer = Writer(self._stream, chunk_size=self._chunk_size, compression=self._compression,
                              enable_data_crcs=True)
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._schema_records: dict[str, tuple[str, bytes]] = {}
        self._channel_info: dict[int, tuple] = {}
        self._seq = 0
        self._part_start_ns: int | None = None
        try:
            self._writer.start(PROFILE, LIBRARY)
            rec = {"part": part, "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                   "schema_version": SCHEMA_VERSION, "first_part": self.path.name}
            self._writer.add_metadata("recording", {"json": dumps(rec)})
            for name, text in self._metadata_text.items():
                self._writer.add_metadata(name, {"json": text})
            for name, data in self._attachments.items():
                media = mimetypes.guess_type(name)[0] or ("text/plain" if name.endswith(".dbc")
                                                         else "application/octet-stream")
                now_ns = time.time_ns()
                self._writer.add_attachment(now_ns, now_ns, name, media, data)
            self._stream.flush()
        except OSError as exc:
            self._fail(exc)
        self._last_flush_ns = -(1 << 62)
        self._last_flush_wall = time.monotonic()

    def _finish_part(self) -> None:
        self._writer.finish()
        self._stream.flush()
        if self._fsync_on_close:
            try:
                os.fsync(self._stream.fileno())
            except OSError:
                pass
        self._stream.close()

    # -- channels ------------------------------------------------------------------------------
    def _schema_id(self, name: str) -> int:
        sid = self._schemas.get(name)
        if sid is None:
            encoding, data = self._schema_records[name] = schema_record(name)
            sid = self._writer.register_schema(name, encoding, data)
            self._schemas[name] = sid
        return sid

    def _channel(self, topic: str, schema: str | None = None) -> int:
        schema = schema or schema_for_topic(topic)
        encoding = "protobuf" if schema in _PROTO else "json"
        cid = self._writer.register_channel(topic, encoding, self._schema_id(schema))
        self._channels[topic] = cid
        self._channel_info[cid] = (topic, schema, *self._schema_records[schema], encoding)
        return cid

    # -- writing -------------------------------------------------------------------------------
    def _admit(self, t_ns: int) -> bool:
        """With the lock held: False (and one more dropped message) once the log is dead or
        closed; else write the CAN batches whose window `t_ns` has passed and return True."""
        if self._dead or self._closed:
            self.messages_dropped += 1
            return False
        if t_ns >= self._window_end:
            self._emit_batches()
        return True

    def _put(self, topic: str, t_ns: int, encode: Callable[[], bytes], schema: str | None = None) -> None:
        """Write one message on `topic` (its channel made on first use, schema by topic unless
        given); `encode()` runs only for a message that is written."""
        with self._lock:
            if not self._admit(t_ns):
                return
            cid = self._channels.get(topic)
            if cid is None:
                cid = self._channel(topic, schema)
            self._add(cid, t_ns, encode())
        if self._notify_pending:
            self._notify()

    def _add(self, cid: int, t_ns: int, data: bytes) -> None:
        try:
            self._writer.add_message(cid, t_ns, data, t_ns, self._seq)
        except OSError as exc:
            self._fail(exc)
            return
        self._seq += 1
        self.messages_written += 1
        if self.sinks:
            self._tap(cid, t_ns, data)
        if t_ns > self._last_ns:
            self._last_ns = t_ns
        if self._part_start_ns is None:
            self._part_start_ns = t_ns
        if t_ns - self._last_flush_ns >= self._flush_ns:
            self._last_flush_ns = t_ns  # the log-time schedule depends on the data only
            self._flush()

    def _tap(self, cid: int, t_ns: int, data: bytes) -> None:
        """Hand a written message to the live sinks (never lets one disturb the recording)."""
        info = self._channel_info[cid]
        for sink in list(self.sinks):
            try:
                sink.write(*info, t_ns, data)
            except Exception as exc:  # a live view must never endanger the log
                self.sinks.remove(sink)
                self.sink_errors.append(f"{type(sink).__name__}: {type(exc).__name__}: {exc}")

    def write(self, topic: str, payload: dict, t_s: float) -> None:
        """A bench JSON message (schema by topic, see TOPICS); log time = t_s."""
        self._put(topic, _ns(t_s), lambda: dumps(payload).encode())

    def event(self, kind: str, t_s: float, **fields) -> None:
        """An experiment event on /events (step_start, step_end, note, ...)."""
        self.write(EventMessage.TOPIC, EventMessage(kind=kind, t_s=t_s, fields=fields).to_json(), t_s)

    def note(self, text: str, t_s: float) -> None:
        """An operator note on /events."""
        self.event("note", t_s, text=text)

    def write_shape(self, topic: str, t_s: float, points_mm, *, source: str | None = None, **extra) -> None:
        """A shape in plane coordinates: points_mm = [(x_mm, y_mm), ...] (e.g. /shape/measured)."""
        pts = [{"x_mm": float(x), "y_mm": float(y)} for x, y in points_mm]
        src = source or topic.rsplit("/", 1)[-1]
        self.write(topic, {"t_s": t_s, "source": src, "points": pts, **extra}, t_s)

    def write_score(self, t_s: float, name: str, value, unit: str, limit=None, verdict: str | None = None,
                    **extra) -> None:
        self.write("/scores", {"t_s": t_s, "name": name, "value": value, "unit": unit, "limit": limit,
                               "verdict": verdict, **extra}, t_s)

    def write_can(self, msg: can.Message, bus: str, direction: str, t_s: float | None = None) -> None:
        """A raw frame of `bus` ("rx" or "tx"); its time is `t_s` or else `msg.timestamp`."""
        if t_s is None:
            t_s = msg.timestamp
        t_ns = _ns(t_s)
        frag = canframes.frame_json(msg, t_s)
        with self._lock:
            if not self._admit(t_ns):
                return
            key = (bus, direction)
            lst = self._pending.get(key)
            if lst is None:
                if direction not in ("rx", "tx"):
                    raise ValueError(f"write_can: direction must be 'rx' or 'tx', got {direction!r}")
                lst = self._pending[key] = []
            if not lst and self._window_end == math.inf:
                self._window_end = (t_ns // self._batch_ns + 1) * self._batch_ns
            lst.append(frag)
            if t_ns > self._last_ns:
                self._last_ns = t_ns
        if self._notify_pending:
            self._notify()

    def _emit_batches(self) -> None:
        """Write every pending CAN batch (log time = end of the window - 1 ns)."""
        t_ns = int(self._window_end - 1) if self._window_end != math.inf else self._last_ns
        self._window_end = math.inf
        for (bus, direction), frames in self._pending.items():
            if not frames:
                continue
            topic = f"/can/{bus}/{direction}"
            cid = self._channels.get(topic)
            if cid is None:
                cid = self._channel(topic, "bench.CanFrameBatch")
            data = canframes.batch_json(bus, direction, frames)
            frames.clear()
            self._add(cid, t_ns, data)
            if self._dead:
                return

    def write_image(self, topic: str, t_s: float, data: bytes, format: str, frame_id: str = "camera") -> None:
        """A camera frame as foxglove.CompressedImage (format "jpeg" or "png")."""
        t_ns = _ns(t_s)
        sec, nsec = divmod(t_ns, 1_000_000_000)
        if self._calibration is not None and (self._calibration_ns is None
                                              or t_ns - self._calibration_ns >= CALIBRATION_EVERY_S * 1e9):
            self._calibration_ns = t_ns
            self.write_calibration(t_s, frame_id)
        msg = CompressedImage(frame_id=frame_id, data=data, format=format)
        msg.timestamp.seconds = sec
        msg.timestamp.nanos = nsec
        blob = msg.SerializeToString()
        self._put(topic, t_ns, lambda: blob, "foxglove.CompressedImage")

    def write_calibration(self, t_s: float, frame_id: str = "camera") -> None:
        """The run's camera calibration (metadata "calibration") as foxglove.CameraCalibration on
        /camera/calibration; written with the first image and then every CALIBRATION_EVERY_S."""
        if self._calibration is None:
            return
        t_ns = _ns(t_s)
        msg = CameraCalibration()
        msg.CopyFrom(self._calibration)
        msg.frame_id = frame_id
        msg.timestamp.seconds, msg.timestamp.nanos = divmod(t_ns, 1_000_000_000)
        blob = msg.SerializeToString()
        self._put("/camera/calibration", t_ns, lambda: blob, "foxglove.CameraCalibration")

    @staticmethod
    def _annotation_group(ann: ImageAnnotations, sec: int, nsec: int, points_px, labels=None, *,
                          color=(1.0, 0.2, 0.1, 1.0), thickness_px: float = 6.0, font_size_px: float = 14.0,
                          lines_px=None, strips_px=None, texts=None, line_px: float = 2.0) -> None:
        col = Color(r=color[0], g=color[1], b=color[2], a=color[3])

        def strip(pts, kind=PointsAnnotation.LINE_STRIP, thickness=line_px) -> None:
            pa = PointsAnnotation(type=kind, thickness=thickness, outline_color=col)
            pa.timestamp.seconds, pa.timestamp.nanos = sec, nsec
            pa.points.extend(Point2(x=float(u), y=float(v)) for u, v in pts)
            ann.points.append(pa)

        if len(points_px):
            strip(points_px, PointsAnnotation.POINTS, thickness_px)
        for line in ([lines_px] if lines_px is not None else []) + list(strips_px or ()):
            if len(line) >= 2:
                strip(line)
        placed = [(float(u) + 6, float(v) - 6, t) for (u, v), t in zip(points_px, labels or ())]
        for u, v, text in placed + [(float(u), float(v), t) for u, v, t in texts or ()]:
            ta = TextAnnotation(position=Point2(x=u, y=v), text=str(text),
                                font_size=font_size_px, text_color=col,
                                background_color=Color(r=0, g=0, b=0, a=0.5))
            ta.timestamp.seconds, ta.timestamp.nanos = sec, nsec
            ann.texts.append(ta)

    def write_annotations(self, topic: str, t_s: float, points_px, labels=None, *,
                          color=(1.0, 0.2, 0.1, 1.0), thickness_px: float = 6.0, font_size_px: float = 14.0,
                          lines_px=None) -> None:
        """Detected markers as foxglove.ImageAnnotations: POINTS at points_px [(u, v) px, origin
        top-left], optional text labels next to them and an optional LINE_STRIP (e.g. a fitted curve).
        Colours are RGBA in 0..1."""
        self.write_annotation_groups(topic, t_s, [dict(points_px=points_px, labels=labels, color=color,
                                                       thickness_px=thickness_px, font_size_px=font_size_px,
                                                       lines_px=lines_px)])

    def write_annotation_groups(self, topic: str, t_s: float, groups: list[dict]) -> None:
        """Several annotation groups (each: the keyword arguments of `write_annotations`, plus
        ``strips_px`` (more polylines), ``texts`` ((u, v, text) at a pixel) and ``line_px`` (the
        polylines' width), e.g. from `vision.annotation_groups` / `vision.overlay.frame_annotations`)
        in ONE foxglove.ImageAnnotations message — Foxglove shows the
        latest message of a topic, so one frame's groups must travel together."""
        t_ns = _ns(t_s)
        sec, nsec = divmod(t_ns, 1_000_000_000)
        ann = ImageAnnotations()
        for g in groups:
            self._annotation_group(ann, sec, nsec, **g)
        blob = ann.SerializeToString()
        self._put(topic, t_ns, lambda: blob, "foxglove.ImageAnnotations")

    def on_rig_event(self, event) -> None:
        """Route a RigEvent (docs/contracts.md) to the right writer."""
        kind = event.kind
        if kind == "can":
            bd = self._bus_topics.get(event.topic)
            if bd is None:
                parts = event.topic.strip("/").split("/")
                if len(parts) != 3 or parts[0] != "can" or parts[2] not in ("rx", "tx"):
                    raise ValueError(f"on_rig_event: CAN topic must be /can/<bus>/rx|tx, got {event.topic!r}")
                bd = self._bus_topics[event.topic] = (parts[1], parts[2])
            self.write_can(event.payload, bd[0], bd[1], event.t_s)
        elif kind == "image":
            frame = event.payload
            data, fmt = frame.encoded, frame.format
            if data is None:
                import cv2

                ok, buf = cv2.imencode(".jpg", frame.image, [cv2.IMWRITE_JPEG_QUALITY, 90])
                if not ok:
                    raise RecordingError(f"cannot JPEG-encode the camera frame at t={event.t_s}")
                data, fmt = buf.tobytes(), "jpeg"
            self.write_image(event.topic, event.t_s, data, fmt)
        elif kind == "fault":
            p = event.payload
            self.write(event.topic, p.as_dict() if hasattr(p, "as_dict") else p, event.t_s)
        else:  # "state", "imu", "command" and anything else JSON-able
            self.write(event.topic, event.payload, event.t_s)

    # -- flushing, splitting, errors ------------------------------------------------------------
    def _flush(self, emit: bool = True) -> None:
        if emit and self._pending and self._window_end != math.inf:
            self._emit_batches()
            if self._dead:
                return
        try:
            self._writer.flush()
            if self._fsync:  # also survive a power loss / kernel crash, at the cost of a disk sync
                os.fsync(self._stream.fileno())
        except OSError as exc:
            self._fail(exc)
            return
        self.messages_flushed = self.messages_written
        self._last_flush_wall = time.monotonic()
        if self._part_start_ns is not None and (
                (self._split_bytes and self._stream.tell() >= self._split_bytes)
                or (self._split_ns and self._last_ns - self._part_start_ns >= self._split_ns)):
            self._split()

    def _split(self) -> None:
        try:
            self._finish_part()
        except OSError as exc:
            self._fail(exc)
            return
        try:
            self._open_part(self._part + 1)
        except RecordingError as exc:
            self._fail(exc)

    def flush(self) -> None:
        """Flush now (end the chunk, hand the bytes to the OS)."""
        with self._lock:
            if not (self._dead or self._closed):
                self._flush()
        if self._notify_pending:
            self._notify()

    def _flusher(self) -> None:
        """Wall-time flushes. While log time advances they only hand the complete messages to the
        OS (the CAN batches are cut by log time alone, so a simulated run's messages do not depend
        on wall time); once log time has stalled for a whole interval they also write the pending
        CAN batches."""
        period = self._flush_interval_s / 4
        seen_ns, seen_wall = None, time.monotonic()
        while not self._stop_evt.wait(period):
            with self._lock:
                if self._dead or self._closed:
                    break
                now = time.monotonic()
                if self._last_ns != seen_ns:
                    seen_ns, seen_wall = self._last_ns, now
                if now - self._last_flush_wall >= self._flush_interval_s:
                    self._flush(emit=now - seen_wall >= self._flush_interval_s)
        if self._notify_pending:
            self._notify()

    def _fail(self, exc: BaseException) -> None:
        if self._dead:
            return
        self._dead = True
        t = self._last_ns / 1e9
        self.error = RecordingError(
            f"writing the log {part_path(self.path, max(self._part, 0))} failed ({exc}); recording "
            f"stopped at log time {t:.3f} s. Of the {self.messages_written} messages written, at least "
            f"the {self.messages_flushed} flushed before the failure are kept in complete chunks; "
            f"make the file complete and indexed with `bench recover LOG -o OUT`.")
        try:
            self._stream.close()
        except OSError:
            pass
        self._notify_pending = True  # on_error runs after the lock is released (no lock-order deadlock)

    def _notify(self) -> None:
        with self._lock:
            if not self._notify_pending:
                return
            self._notify_pending = False
        if self.on_error is not None and self.error is not None:
            self.on_error(self.error)

    def close(self) -> None:
        """Write the pending batches, the summary and the footer; close the file. Never raises;
        a failure sets `error` (and calls on_error)."""
        with self._lock:
            if self._closed:
                return
            self._stop_evt.set()
            if not self._dead:
                try:
                    if self._pending:
                        self._emit_batches()
                    if not self._dead:
                        ident = self._metadata.get("identity")
                        if isinstance(ident, dict):   # the run's end time, when it closes
                            self._writer.add_metadata("run_end", {"json": dumps(
                                {"uid": ident.get("uid"), "end_utc": _utc_now_ms()})})
                        self._finish_part()
                except OSError as exc:
                    self._fail(exc)
            self._closed = True
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2)
        if self._notify_pending:
            self._notify()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()
        if exc_type is None and self.error is not None:
            raise self.error
