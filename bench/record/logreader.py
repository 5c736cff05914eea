"""The log reader's base: `LogReader` (typed messages by topic and time window, in log-time
order), `LogMessage`, `TopicInfo`, `Segment` and the message decoders, shared by the two readers
`bench.record.indexed.IndexedLogReader` and `bench.record.scanning.ScanningLogReader`;
`bench.record.reader.open_log` picks one (see there).

JSON messages decode to dicts, protobuf (Foxglove) messages to protobuf objects, both lazily on the
first access of `LogMessage.data`.
"""

from __future__ import annotations

import json
from bisect import bisect_right
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from operator import itemgetter
from pathlib import Path

import can
from mcap.records import Channel, Chunk, Header, Metadata, Schema
from mcap_protobuf.decoder import DecoderFactory

from bench.record.canframes import frame_to_message
from bench.record.records import (
    MAGIC,
    READ_ERRORS,
    RecordError,
    chunk_at,
    chunk_records,
    map_file,
    parse,
    read_error_text,
    records,
)
from common.errors import RecordingError

__all__ = ["LogReader", "LogMessage", "TopicInfo", "Segment", "chunk_messages", "json_depth", "MAGIC",
           "READ_ERRORS", "MAX_JSON_DEPTH"]

_t0 = itemgetter(0)
#: metadata nested deeper than this is refused (a hostile log must not exhaust the stack of its readers)
MAX_JSON_DEPTH = 64


def chunk_messages(chunk: Chunk, validate_crc: bool = True) -> list:
    """The records of a chunk (see `bench.record.records.chunk_records`); `validate_crc` is kept for
    callers of the older signature: the CRC is always checked when the chunk has one."""
    return chunk_records(chunk)


def json_depth(value) -> int:
    """How deeply a decoded JSON value nests (iterative: never recursion-limited)."""
    depth, stack = 0, [(value, 1)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, dict):
            depth = max(depth, d)
            stack.extend((x, d + 1) for x in v.values())
        elif isinstance(v, list):
            depth = max(depth, d)
            stack.extend((x, d + 1) for x in v)
    return depth


class LogMessage:
    """One message: topic, t_s (log time, s), data (decoded: dict or protobuf), schema (name).

    `LogMessage(topic, t_s, data, schema)` builds one directly (e.g. a fake log in a test);
    the reader makes them lazily: `data` is decoded from `raw` on first access.
    """

    __slots__ = ("topic", "t_s", "log_time_ns", "schema", "encoding", "raw", "_decoder", "_data")

    def __init__(self, topic: str, t_s: float, data, schema: str = "", encoding: str = "json",
                 raw: bytes | None = None):
        self.topic = topic
        self.t_s = t_s
        self.log_time_ns = round(t_s * 1e9)
        self._data = data
        self.schema = schema
        self.encoding = encoding
        self.raw = raw
        self._decoder = None

    @property
    def data(self):
        if self._data is None and self._decoder is not None:
            self._data = self._decoder(self.raw, self.topic)
        return self._data

    def typed(self, **fields) -> dict:
        """`data` checked: a dict whose `fields` (name=type or tuple of types) are present with those
        types (a bool is not a number); RecordingError naming topic, time and field otherwise. The
        validated access path for analysis code reading logs it did not write."""
        d = self.data
        if not isinstance(d, dict):
            raise RecordingError(f"message on {self.topic} at t={self.t_s:.6f} s is a {type(d).__name__}, "
                                 "not an object")
        for name, types in fields.items():
            v = d.get(name, _MISSING)
            types = types if isinstance(types, tuple) else (types,)
            if v is _MISSING or (isinstance(v, bool) and bool not in types) or not isinstance(v, types):
                got = "missing" if v is _MISSING else type(v).__name__
                want = " or ".join(t.__name__ for t in types)
                raise RecordingError(f"message on {self.topic} at t={self.t_s:.6f} s: field {name!r} is "
                                     f"{got}, expected {want} (a damaged log, or one not written by "
                                     "this bench)")
        return d

    def __repr__(self) -> str:
        size = f", {len(self.raw)} B" if self.raw is not None else ""
        return f"LogMessage({self.topic!r}, t_s={self.t_s:.6f}, schema={self.schema!r}{size})"


_new = object.__new__
_MISSING = object()


def _lazy_message(topic, log_time_ns, raw, schema, encoding, decoder) -> LogMessage:
    m = _new(LogMessage)
    m.topic = topic
    m.log_time_ns = log_time_ns
    m.t_s = log_time_ns / 1e9
    m.raw = raw
    m.schema = schema
    m.encoding = encoding
    m._decoder = decoder
    m._data = None
    return m


@dataclass(frozen=True)
class TopicInfo:
    topic: str
    schema: str
    encoding: str
    count: int


def _json_decoder(raw, topic):
    try:
        return json.loads(raw)
    except ValueError as exc:
        raise RecordingError(f"message on {topic} is not valid JSON: {exc}") from exc
    except RecursionError as exc:
        raise RecordingError(f"message on {topic} is JSON nested too deeply to read") from exc


def _undecodable(reason: str):
    def dec(raw, topic):
        raise RecordingError(f"cannot decode the messages on {topic}: {reason}")
    return dec


def _protobuf_decoder(schema: Schema):
    fn = DecoderFactory().decoder_for("protobuf", schema)
    if fn is None:
        return None

    def dec(raw, topic):
        try:
            return fn(raw)
        except Exception as exc:  # protobuf raises its own DecodeError
            raise RecordingError(f"message on {topic} is not a valid {schema.name} protobuf: {exc}") from exc
    return dec


@dataclass(frozen=True)
class Segment:
    """Where messages are: one chunk record, or a run of messages outside chunks, at bytes
    [offset, end) of the file, with their log-time range and (if known) channel ids."""

    start_ns: int
    end_ns: int
    offset: int
    end: int
    chunk: bool
    channels: frozenset[int] | None = None


class LogReader:
    """A bench log opened for reading (the common part of both readers; see the module
    docstring). Use `open_log`."""

    kind = "log"

    def __init__(self, path, buf=None):
        self.path = Path(path)
        self._buf = map_file(self.path) if buf is None else buf
        self.size = len(self._buf)
        self.metadata: dict = {}
        self.attachments: dict[str, bytes] = {}
        self.attachment_media: dict[str, str] = {}
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.counts: dict[int, int] = {}
        self.complete = False
        self.problem: str | None = None
        self.problems: list[str] = []
        self.header: Header | None = None
        self.start_ns = self.end_ns = 0
        self.message_count = 0
        self.segments: list[Segment] = []
        self.metadata_records: list[tuple[str, dict]] = []  # as stored, in file order (for recover)
        self.attachment_records: list = []
        self._decoders: dict = {}
        self.undecodable: dict[str, str] = {}

    def _finish_open(self) -> None:
        self._build_decoders()
        self.problem = "; ".join(self.problems) if self.problems else None

    # -- records shared by both readers ------------------------------------------------------------
    def _add_metadata(self, md: Metadata) -> None:
        self.metadata_records.append((md.name, dict(md.metadata)))
        if set(md.metadata) == {"json"}:
            try:
                value = json.loads(md.metadata["json"])
                if json_depth(value) > MAX_JSON_DEPTH:
                    raise ValueError(f"nested deeper than {MAX_JSON_DEPTH} levels")
                self.metadata[md.name] = value
                return
            except (ValueError, RecursionError) as exc:
                self.problems.append(f"metadata {md.name!r} is not valid JSON ({str(exc)[:80]}); "
                                     "kept as text")
        self.metadata[md.name] = dict(md.metadata)

    def _add_attachment(self, a) -> None:
        self.attachment_records.append(a)
        self.attachments[a.name] = a.data
        self.attachment_media[a.name] = a.media_type

    def _build_decoders(self) -> None:
        for cid in self.channels:
            self._add_decoder(cid)

    def _add_decoder(self, cid: int) -> None:
        ch = self.channels[cid]
        schema = self.schemas.get(ch.schema_id)
        reason = None
        dec = None
        if ch.message_encoding == "json":
            dec = _json_decoder
            if schema is not None and schema.encoding not in ("jsonschema", ""):
                reason = f"unknown schema encoding {schema.encoding!r} for JSON messages"
        elif ch.message_encoding == "protobuf":
            if schema is None or schema.encoding != "protobuf":
                reason = "protobuf messages without a protobuf schema"
            else:
                try:
                    dec = _protobuf_decoder(schema)
                except Exception as exc:  # noqa: BLE001 - a broken FileDescriptorSet
                    reason = f"the protobuf schema {schema.name!r} cannot be loaded ({exc})"
        else:
            reason = (f"unknown message encoding {ch.message_encoding!r} "
                      "(this reader decodes json and protobuf)")
        if reason is not None or dec is None:
            reason = reason or "no decoder"
            if ch.topic not in self.undecodable:
                self.undecodable[ch.topic] = reason
                self.problems.append(f"topic {ch.topic}: {reason}; its {self.counts.get(cid, 0)} messages "
                                     f"are kept raw (LogMessage.raw) but cannot be decoded")
            dec = _undecodable(reason)
        self._decoders[cid] = (ch.topic, schema.name if schema else "", ch.message_encoding, dec)

    def _learn(self, rec) -> None:
        """A Schema or Channel record met inside a chunk while reading messages."""
        if isinstance(rec, Schema):
            if rec.id not in self.schemas:
                self.schemas[rec.id] = rec
                for cid, ch in self.channels.items():  # a channel read before its schema
                    if ch.schema_id == rec.id:
                        self._add_decoder(cid)
        elif isinstance(rec, Channel) and rec.id not in self.channels:
            self.channels[rec.id] = rec
            self._add_decoder(rec.id)

    # -- info ------------------------------------------------------------------------------------
    @property
    def start_s(self) -> float:
        return self.start_ns / 1e9

    @property
    def end_s(self) -> float:
        return self.end_ns / 1e9

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9

    @property
    def topics(self) -> dict[str, TopicInfo]:
        out: dict[str, TopicInfo] = {}
        for cid, ch in sorted(self.channels.items(), key=lambda kv: kv[1].topic):
            schema = self.schemas.get(ch.schema_id)
            prev = out.get(ch.topic)
            count = self.counts.get(cid, 0) + (prev.count if prev else 0)
            out[ch.topic] = TopicInfo(ch.topic, schema.name if schema else "", ch.message_encoding, count)
        return out

    def verify(self) -> list[str]:
        """Read every chunk and check it (decompression, CRC, framing); what is corrupt. A reader
        whose open pass already checked everything returns its problems."""
        return []

    # -- messages --------------------------------------------------------------------------------
    def messages(self, topics: Iterable[str] | str | None = None, start_s: float | None = None,
                 end_s: float | None = None) -> Iterator[LogMessage]:
        """Messages of `topics` (all if None) with start_s <= t_s < end_s, in log-time order."""
        if isinstance(topics, str):
            topics = [topics]
        wanted = None
        if topics is not None:
            topics = set(topics)
            wanted = {cid for cid, ch in self.channels.items() if ch.topic in topics}
            if not wanted:
                return
        lo = None if start_s is None else round(start_s * 1e9)
        hi = None if end_s is None else round(end_s * 1e9)
        pending: list[tuple[int, LogMessage]] = []
        for chunk_start, recs in self._chunks(wanted, lo, hi):
            if pending:
                k = bisect_right(pending, chunk_start, key=_t0)
                if k:
                    for item in pending[:k]:
                        yield item[1]
                    del pending[:k]
            new = self._convert(recs, wanted, lo, hi)
            if new:
                if pending:
                    pending.extend(new)
                    pending.sort(key=_t0)
                else:
                    new.sort(key=_t0)
                    pending = new
        for item in pending:
            yield item[1]

    def _convert(self, recs, wanted, lo, hi) -> list[tuple[int, LogMessage]]:
        decs = self._decoders
        out: list[tuple[int, LogMessage]] = []
        append = out.append
        for r in recs:
            if type(r) is not tuple:
                self._learn(r)
                continue
            t, cid, raw = r
            if wanted is not None and cid not in wanted:
                continue
            if (lo is not None and t < lo) or (hi is not None and t >= hi):
                continue
            d = decs.get(cid)
            if d is None:
                raise RecordingError(f"{self.path}: a message refers to unknown channel {cid} (the log is "
                                     "corrupt; try `bench recover`)")
            append((t, _lazy_message(d[0], t, raw, d[1], d[2], d[3])))
        return out

    def _segment_records(self, seg: Segment) -> list:
        try:
            if seg.chunk:
                return chunk_records(chunk_at(self._buf, seg.offset, self.size))
            out: list = []
            for r in records(self._buf, seg.offset, seg.end):
                rec = parse(self._buf, r)
                if hasattr(rec, "log_time") and hasattr(rec, "channel_id"):
                    out.append((rec.log_time, rec.channel_id, rec.data))
                elif isinstance(rec, (Schema, Channel)):
                    out.append(rec)
            return out
        except (RecordError, *READ_ERRORS) as exc:
            what = "chunk" if seg.chunk else "record"
            raise RecordingError(f"{self.path}: the {what} at byte {seg.offset} "
                                 f"is corrupt ({exc}); run `bench info` to check the whole file, "
                                 "`bench recover` to keep what is intact") from exc

    def _chunks(self, wanted, lo, hi):
        """(start time, records) per segment, in the order of the segments' start times."""
        sel = []
        for seg in self.segments:
            if lo is not None and seg.end_ns < lo:
                continue
            if hi is not None and seg.start_ns >= hi:
                continue
            if wanted is not None and seg.channels is not None and not (wanted & seg.channels):
                continue
            sel.append(seg)
        sel.sort(key=lambda s: (s.start_ns, s.offset))
        for seg in sel:
            yield seg.start_ns, self._segment_records(seg)

    def can_frames(self, buses: Iterable[str] | None = None, directions: Iterable[str] = ("rx",),
                   start_s: float | None = None, end_s: float | None = None) -> Iterator[can.Message]:
        """Recorded raw CAN frames as `can.Message` (channel = bus, timestamp = recorded t_s), in time
        order; `buses` None = all buses."""
        directions = set(directions)
        topics = []
        for t in self.topics:
            parts = t.strip("/").split("/")
            if len(parts) == 3 and parts[0] == "can" and parts[2] in directions:
                if buses is None or parts[1] in set(buses):
                    topics.append(t)
        if not topics:
            return
        group: list[can.Message] = []
        group_t = None
        for m in self.messages(topics):
            # batches of one window share a log time: merge their frames by timestamp
            if m.log_time_ns != group_t and group:
                group.sort(key=lambda f: f.timestamp)
                yield from group
                group = []
            group_t = m.log_time_ns
            for fr in self._batch_frames(m):
                ts = fr.timestamp
                if (start_s is not None and ts < start_s) or (end_s is not None and ts >= end_s):
                    continue
                group.append(fr)
        group.sort(key=lambda f: f.timestamp)
        yield from group

    def _batch_frames(self, m: LogMessage) -> list[can.Message]:
        """The frames of one `bench.CanFrameBatch` message, checked (typed access for hostile logs)."""
        try:
            d = m.data
            m.typed(bus=str, direction=str, frames=list)
            bus, direction, frames = d["bus"], d["direction"], d["frames"]
            if direction not in ("rx", "tx"):
                raise ValueError(f"direction {direction!r}")
            out = []
            for fr in frames:
                if type(fr["t_s"]) not in (float, int) or type(fr["id"]) is not int \
                        or type(fr["dlc"]) is not int:
                    raise TypeError(f"a frame field of the wrong type in {str(fr)[:80]}")
                out.append(frame_to_message(fr, bus, direction))
            return out
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise RecordingError(f"{self.path}: a CAN frame batch on {m.topic} at t={m.t_s:.6f} s is "
                                 "malformed "
                                 f"({read_error_text(exc)}); the log is damaged or not a bench "
                                 "log") from exc

    def close(self) -> None:
        buf, self._buf = self._buf, b""
        close = getattr(buf, "close", None)
        if close is not None:
            try:
                close()
            except BufferError:  # a memoryview of a message still alive: the map goes with it
                pass

    def __enter__(self) -> LogReader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
