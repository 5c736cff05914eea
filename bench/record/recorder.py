"""The bench recorder's core: the MCAP file of a run, fed by the run's event stream.

`Recorder` is a subscriber of the run's bus (`on_event`, `common.events`): rig events, the
engine's messages and overlays. Topics and schemas: `bench.record.topics` (the TOPICS table). The
kinds that need encoding go to the encoder sinks of `bench.record.encoders` (images,
annotations, the calibration, the attachments made from the metadata); everything else is a
JSON message. The core drives `mcap.writer.Writer` directly (zstd chunks, every index) and

* batches raw CAN frames: one `bench.CanFrameBatch` message per bus and direction per
  `can_batch_s` (10 ms) window of log time; the batch's log time is the window's end
  minus 1 ns, each frame keeps its own timestamp;
* flushes (ends the chunk and hands every byte to the OS) at least every
  `flush_interval_s` of log time (checked on every write) and of wall time (a
  background thread), so after `kill -9` everything older than about one interval
  is in complete chunks that `open_log` / `bench recover` read back (`fsync=True`
  also syncs the disk at every flush, against power loss);
* on a write error (full disk, I/O error) stops writing, sets `rec.error`
  (`RecordingError` saying what was kept) and calls `on_error(error)` — wired by
  `bench.running.events.attach_recorder` to a "recorder_failed" event on the bus, on which the
  safety subscriber stops the motion; the bytes already written stay readable;
* optionally splits into parts by size or duration (`split_bytes`, `split_s`); every
  part carries the metadata and attachments (paths: `rec.paths`).
"""

from __future__ import annotations

import json
import math
import mimetypes
import os
import threading
import time
from collections.abc import Callable
from pathlib import Path

import can
from mcap.writer import CompressionType, Writer

from bench.record import canframes
from bench.record.encoders import (
    ATTACHMENT_ENCODERS,
    PROTOBUF_SCHEMAS,
    AnnotationEncoder,
    CalibrationEncoder,
    ImageEncoder,
    schema_record,
)
from bench.record.identity import now_utc, software_info
from bench.record.messages import EventMessage
from bench.record.topics import SCHEMA_VERSION, schema_for_topic
from common.errors import RecordingError
from common.events import NOT_RECORDED, RigEvent
from common.jsonsafe import json_safe

PROFILE = ""
LIBRARY = "continuum-bench recorder"
_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}

_encode = json.JSONEncoder(separators=(",", ":"), allow_nan=False, default=json_safe).encode


def dumps(obj) -> str:
    """Compact JSON of `common.jsonsafe.json_safe(obj)` (NaN/inf → null); values that are JSON
    already are encoded without the copy."""
    try:
        return _encode(obj)
    except ValueError:  # a NaN/inf float: allow_nan=False refuses it
        return _encode(json_safe(obj))


def _ns(t_s) -> int:
    """Seconds -> integer nanoseconds of log time; a clear error for NaN, None, negative."""
    try:
        t_ns = round(t_s * 1e9)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"Recorder: t_s must be a finite number of seconds, got {t_s!r}") from None
    if t_ns < 0:
        raise ValueError(f"Recorder: t_s must be >= 0 (epoch-like seconds), got {t_s!r}")
    return t_ns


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
        self._metadata = {"software": software_info(), **(metadata or {})}
        self.calibration = CalibrationEncoder(self._metadata.get("calibration"))
        self.images = ImageEncoder(self.calibration)
        self.annotations = AnnotationEncoder()
        #: event kind → encoder sink (`bench.record.encoders`); other kinds are JSON messages
        self.encoders = {k: e for e in (self.images, self.annotations) for k in e.kinds}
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
        for make in ATTACHMENT_ENCODERS:  # layout.json, bench-nodes.dbc (unless given by name)
            for name, data in make(self._metadata).items():
                attachments.setdefault(name, data)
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
        encoding = "protobuf" if schema in PROTOBUF_SCHEMAS else "json"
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

    @property
    def last_t_s(self) -> float:
        """The latest log time written or pending (s)."""
        return self._last_ns / 1e9

    @staticmethod
    def ns(t_s) -> int:
        """Seconds → integer nanoseconds of log time (a clear error for NaN, None, negative)."""
        return _ns(t_s)

    def put(self, topic: str, t_ns: int, encode: Callable[[], bytes], schema: str | None = None) -> None:
        """Write one message on `topic` (its channel made on first use, schema by topic unless
        given); `encode()` runs only for a message that is written. What encoders call."""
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
        self.put(topic, _ns(t_s), lambda: dumps(payload).encode())

    def event(self, kind: str, t_s: float, **fields) -> None:
        """An experiment event on /events (step_start, step_end, note, ...)."""
        self.write(EventMessage.TOPIC, EventMessage(kind=kind, t_s=t_s, fields=fields).to_json(), t_s)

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
        """A camera frame as foxglove.CompressedImage (format "jpeg" or "png"; `ImageEncoder`)."""
        self.images.write(self, topic, _ns(t_s), data, format, frame_id)

    def write_annotations(self, topic: str, t_s: float, points_px, labels=None, *,
                          color=(1.0, 0.2, 0.1, 1.0), thickness_px: float = 6.0, font_size_px: float = 14.0,
                          lines_px=None) -> None:
        """Markers as foxglove.ImageAnnotations: POINTS at points_px [(u, v) px, origin top-left],
        optional text labels and an optional LINE_STRIP; RGBA colours in 0..1 (`AnnotationEncoder`)."""
        self.write_annotation_groups(topic, t_s, [dict(points_px=points_px, labels=labels, color=color,
                                                       thickness_px=thickness_px, font_size_px=font_size_px,
                                                       lines_px=lines_px)])

    def write_annotation_groups(self, topic: str, t_s: float, groups: list[dict]) -> None:
        """Several annotation groups (each: the keyword arguments of `write_annotations`, plus
        ``strips_px`` (more polylines), ``texts`` ((u, v, text) at a pixel) and ``line_px`` (the
        polylines' width), e.g. from `vision.annotation_groups` / `vision.overlay.frame_annotations`)
        in ONE foxglove.ImageAnnotations message (`AnnotationEncoder`)."""
        self.annotations.write(self, topic, _ns(t_s), groups)

    def on_event(self, event: RigEvent) -> None:
        """The run's bus subscriber: route one event (`common.events`) to its writer."""
        kind = event.kind
        if kind == "can":
            bd = self._bus_topics.get(event.topic)
            if bd is None:
                parts = event.topic.strip("/").split("/")
                if len(parts) != 3 or parts[0] != "can" or parts[2] not in ("rx", "tx"):
                    raise ValueError(f"on_event: CAN topic must be /can/<bus>/rx|tx, got {event.topic!r}")
                bd = self._bus_topics[event.topic] = (parts[1], parts[2])
            self.write_can(event.payload, bd[0], bd[1], event.t_s)
            return
        encoder = self.encoders.get(kind)
        if encoder is not None:
            encoder.on_event(self, event)
        elif kind == "fault":
            p = event.payload
            self.write(event.topic, p.as_dict() if hasattr(p, "as_dict") else p, event.t_s)
        elif kind not in NOT_RECORDED:  # MESSAGE, "state", "imu", "command" and anything else JSON-able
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
                                {"uid": ident.get("uid"), "end_utc": now_utc()})})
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
