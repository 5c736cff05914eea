"""Read bench logs: typed messages by topic and time window, in log-time order.

`open_log(path) -> LogReader`. A complete file is read through its summary (chunk
indexes: chunks outside the time window or without the wanted topics are skipped).
A truncated file (a crash, a full disk) is read linearly up to its last complete
chunk — `mcap`'s stream reader never yields a partly written chunk — and the reader
reports `complete = False`, `problem = "truncated: N messages recoverable (...)"`.

Messages come out in log-time order (ties in file order): chunks are merged by their
start times, so files whose chunks overlap in time are ordered too. JSON messages
decode to dicts, protobuf (Foxglove) messages to protobuf objects, both lazily on the
first access of `LogMessage.data`.
"""

from __future__ import annotations

import heapq
import io
import json
import struct
import zlib
from bisect import bisect_right
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from operator import attrgetter, itemgetter
from pathlib import Path

import can
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError, UnsupportedCompressionError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, Chunk, Header, Message, Metadata, Schema
from mcap.stream_reader import CRCValidationError, StreamReader
from mcap_protobuf.decoder import DecoderFactory

from bench.errors import RecordingError
from bench.record.canframes import frame_to_message

MAGIC = b"\x89MCAP0\r\n"
#: what a damaged tail of an MCAP file raises inside the mcap library
READ_ERRORS = (McapError, struct.error, ValueError, EOFError, zstandard.ZstdError, MemoryError)
_t0 = itemgetter(0)
_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")
_OP_MESSAGE = int(Opcode.MESSAGE)
_OP_SCHEMA = int(Opcode.SCHEMA)
_OP_CHANNEL = int(Opcode.CHANNEL)


def chunk_messages(chunk: Chunk, validate_crc: bool = True) -> list:
    """The records of a chunk: `(log_time, channel_id, data)` tuples for messages, `Schema` and
    `Channel` records as parsed by `mcap`.

    `mcap.stream_reader.breakup_chunk` builds a `Message` object through five stream reads
    per message (about 6 us); this reads the same Message layout (MCAP spec: channel_id u16,
    sequence u32, log_time u64, publish_time u64, data) with one `struct.unpack_from`, which
    is what lets the reader reach 150,000 messages/s. The test suite checks it against
    `breakup_chunk` record for record.
    """
    if chunk.compression == "zstd":
        data = zstandard.decompress(chunk.data, max_output_size=chunk.uncompressed_size)
    elif chunk.compression == "lz4":
        import lz4.frame

        data = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise UnsupportedCompressionError(chunk.compression)
    if validate_crc and chunk.uncompressed_crc != 0:
        crc = zlib.crc32(data)
        if crc != chunk.uncompressed_crc:
            raise CRCValidationError(expected=chunk.uncompressed_crc, actual=crc, record=chunk)
    out = []
    append = out.append
    rec = _REC.unpack_from
    msg = _MSG.unpack_from
    pos, n = 0, len(data)
    while pos < n:
        op, length = rec(data, pos)
        pos += 9
        end = pos + length
        if end > n:
            raise McapError(f"chunk record of {length} bytes overruns the chunk ({n} bytes)")
        if op == _OP_MESSAGE:
            cid, _seq, log_time, _pub = msg(data, pos)
            append((log_time, cid, data[pos + 22:end]))
        elif op == _OP_SCHEMA:
            append(Schema.read(ReadDataStream(io.BytesIO(data[pos:end]))))
        elif op == _OP_CHANNEL:
            append(Channel.read(ReadDataStream(io.BytesIO(data[pos:end]))))
        pos = end
    return out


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

    def __repr__(self) -> str:
        size = f", {len(self.raw)} B" if self.raw is not None else ""
        return f"LogMessage({self.topic!r}, t_s={self.t_s:.6f}, schema={self.schema!r}{size})"


_new = object.__new__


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


class LogReader:
    """A bench log opened for reading (see the module docstring). Use `open_log`."""

    def __init__(self, path):
        self.path = Path(path)
        self._check_file()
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
        self._summary = None
        self._f = open(self.path, "rb")
        try:
            self._open_indexed()
        except (*READ_ERRORS, OSError):  # OSError: a file shorter than a footer
            self._summary = None
        if self._summary is None:
            self._scan()
        self._build_decoders()
        self.problem = "; ".join(self.problems) if self.problems else None

    # -- opening ---------------------------------------------------------------------------------
    def _check_file(self) -> None:
        p = self.path
        if not p.exists():
            raise RecordingError(f"{p}: no such file")
        if p.is_dir():
            raise RecordingError(f"{p}: is a directory, not an MCAP log")
        with open(p, "rb") as f:
            head = f.read(8)
        if not head:
            raise RecordingError(f"{p}: empty file, not an MCAP log")
        if head != MAGIC[: len(head)] or len(head) < 8:
            what = "too short" if head == MAGIC[: len(head)] else f"starts with {head[:8]!r}"
            raise RecordingError(f"{p}: not an MCAP file ({what}; an MCAP log starts with {MAGIC!r})")

    def _open_indexed(self) -> None:
        r = SeekingReader(self._f, validate_crcs=True)
        summary = r.get_summary()
        if summary is None or summary.statistics is None:
            return
        if not summary.chunk_indexes and summary.statistics.message_count:
            return  # messages outside chunks (an unchunked writer): read linearly
        self.header = r.get_header()
        for md in r.iter_metadata():
            self._add_metadata(md)
        for a in r.iter_attachments():
            self.attachments[a.name] = a.data
            self.attachment_media[a.name] = a.media_type
        self.schemas = dict(summary.schemas)
        self.channels = dict(summary.channels)
        st = summary.statistics
        self.counts = dict(st.channel_message_counts)
        self.message_count = st.message_count
        self.start_ns, self.end_ns = st.message_start_time, st.message_end_time
        self._summary = summary
        self.complete = True

    def _add_metadata(self, md: Metadata) -> None:
        if set(md.metadata) == {"json"}:
            try:
                self.metadata[md.name] = json.loads(md.metadata["json"])
                return
            except ValueError:
                self.problems.append(f"metadata {md.name!r} is not valid JSON; kept as text")
        self.metadata[md.name] = dict(md.metadata)

    def _scan(self) -> None:
        """Linear pass over a file without a usable summary: what the complete chunks hold."""
        self.metadata.clear()
        self.attachments.clear()
        n = 0
        start = end = None
        err = None
        footer = False
        self._f.seek(0)
        try:
            for rec in StreamReader(self._f, emit_chunks=True).records:
                if isinstance(rec, Chunk):
                    for r in chunk_messages(rec):
                        if type(r) is tuple:
                            n += 1
                            t, cid, _ = r
                            self.counts[cid] = self.counts.get(cid, 0) + 1
                            start = t if start is None or t < start else start
                            end = t if end is None or t > end else end
                        elif isinstance(r, Schema):
                            self.schemas.setdefault(r.id, r)
                        elif isinstance(r, Channel):
                            self.channels.setdefault(r.id, r)
                elif isinstance(rec, Message):
                    n += 1
                    self.counts[rec.channel_id] = self.counts.get(rec.channel_id, 0) + 1
                    t = rec.log_time
                    start = t if start is None or t < start else start
                    end = t if end is None or t > end else end
                elif isinstance(rec, Schema):
                    self.schemas.setdefault(rec.id, rec)
                elif isinstance(rec, Channel):
                    self.channels.setdefault(rec.id, rec)
                elif isinstance(rec, Metadata):
                    self._add_metadata(rec)
                elif isinstance(rec, Attachment):
                    self.attachments[rec.name] = rec.data
                    self.attachment_media[rec.name] = rec.media_type
                elif isinstance(rec, Header):
                    self.header = rec
            footer = True
        except CRCValidationError as exc:
            err = f"a chunk fails its CRC check ({exc}); reading stopped there"
        except READ_ERRORS as exc:
            err = f"the file ends inside a record ({type(exc).__name__}: {exc}); summary and footer missing"
        self.message_count = n
        self.start_ns, self.end_ns = start or 0, end or 0
        if footer:
            self.complete = True
        else:
            self.problems.insert(0, f"truncated: {n} messages recoverable ({err})")

    def _build_decoders(self) -> None:
        self._decoders = {}
        self.undecodable: dict[str, str] = {}
        for cid, ch in self.channels.items():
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
                    except Exception as exc:  # a broken FileDescriptorSet
                        reason = f"the protobuf schema {schema.name!r} cannot be loaded ({exc})"
            else:
                reason = (f"unknown message encoding {ch.message_encoding!r} "
                          "(this reader decodes json and protobuf)")
            if reason is not None or dec is None:
                reason = reason or "no decoder"
                self.undecodable[ch.topic] = reason
                self.problems.append(f"topic {ch.topic}: {reason}; its {self.counts.get(cid, 0)} messages "
                                     f"are kept raw (LogMessage.raw) but cannot be decoded")
                dec = _undecodable(reason)
            self._decoders[cid] = (ch.topic, schema.name if schema else "", ch.message_encoding, dec)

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
        for chunk_start, records in self._chunks(wanted, lo, hi):
            if pending:
                k = bisect_right(pending, chunk_start, key=_t0)
                if k:
                    for item in pending[:k]:
                        yield item[1]
                    del pending[:k]
            new = self._convert(records, wanted, lo, hi)
            if new:
                if pending:
                    pending.extend(new)
                    pending.sort(key=_t0)
                else:
                    new.sort(key=_t0)
                    pending = new
        for item in pending:
            yield item[1]

    def _convert(self, records, wanted, lo, hi) -> list[tuple[int, LogMessage]]:
        decs = self._decoders
        out = []
        append = out.append
        for r in records:
            if type(r) is not tuple:
                continue
            t, cid, raw = r
            if wanted is not None and cid not in wanted:
                continue
            if (lo is not None and t < lo) or (hi is not None and t >= hi):
                continue
            d = decs.get(cid)
            if d is None:
                raise RecordingError(f"{self.path}: a message refers to unknown channel {cid}")
            append((t, _lazy_message(d[0], t, raw, d[1], d[2], d[3])))
        return out

    def _chunks(self, wanted, lo, hi):
        """(start time, records) per chunk, in the order of the chunks' start times."""
        if self._summary is not None:
            idx = self._summary.chunk_indexes
            sel = []
            for ci in idx:
                if lo is not None and ci.message_end_time < lo:
                    continue
                if hi is not None and ci.message_start_time >= hi:
                    continue
                offs = ci.message_index_offsets
                if wanted is not None and offs and not (wanted & offs.keys()):
                    continue
                sel.append(ci)
            sel.sort(key=lambda c: (c.message_start_time, c.chunk_start_offset))
            for ci in sel:
                self._f.seek(ci.chunk_start_offset)
                raw = self._f.read(ci.chunk_length)
                try:
                    chunk = Chunk.read(ReadDataStream(io.BytesIO(raw[9:])))
                    records = chunk_messages(chunk)
                except READ_ERRORS as exc:
                    raise RecordingError(f"{self.path}: the chunk at byte {ci.chunk_start_offset} is corrupt "
                                         f"({type(exc).__name__}: {exc}); try `bench recover`") from exc
                yield ci.message_start_time, records
            return
        # no summary: stream, stop silently at the damaged tail (reported by .problem). Own file
        # handle: several iterators (a replay bus and a replay camera) may be open at once.
        with open(self.path, "rb") as f:
            try:
                for rec in StreamReader(f, emit_chunks=True).records:
                    if isinstance(rec, Chunk):
                        if lo is not None and rec.message_end_time < lo:
                            continue
                        if hi is not None and rec.message_start_time >= hi:
                            continue
                        yield rec.message_start_time, chunk_messages(rec)
                    elif isinstance(rec, Message):
                        yield rec.log_time, [(rec.log_time, rec.channel_id, rec.data)]
            except READ_ERRORS:
                return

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
            d = m.data
            bus, direction = d["bus"], d["direction"]
            for fr in d["frames"]:
                t = fr["t_s"]
                if (start_s is not None and t < start_s) or (end_s is not None and t >= end_s):
                    continue
                group.append(frame_to_message(fr, bus, direction))
        group.sort(key=lambda f: f.timestamp)
        yield from group

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> LogReader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class SplitLogReader(LogReader):
    """The parts of a split recording (NAME.mcap, NAME.part001.mcap, ...) read as one log:
    metadata and attachments of the first part, messages of every part merged in log-time
    order, complete only if every part is."""

    def __init__(self, paths):
        self.parts = [LogReader(p) for p in paths]
        first = self.parts[0]
        self.path = first.path
        self.metadata, self.attachments = first.metadata, first.attachments
        self.attachment_media, self.header = first.attachment_media, first.header
        self.complete = all(p.complete for p in self.parts)
        self.problems = [f"{p.path.name}: {q}" for p in self.parts for q in p.problems]
        self.problem = "; ".join(self.problems) if self.problems else None
        if not self.complete and not self.problems[0].startswith("truncated"):
            self.problems.insert(0, f"truncated: {sum(p.message_count for p in self.parts)} messages "
                                    "recoverable")
        self.message_count = sum(p.message_count for p in self.parts)
        with_msgs = [p for p in self.parts if p.message_count]
        self.start_ns = min((p.start_ns for p in with_msgs), default=0)
        self.end_ns = max((p.end_ns for p in with_msgs), default=0)
        self.undecodable = {k: v for p in self.parts for k, v in p.undecodable.items()}

    @property
    def topics(self) -> dict[str, TopicInfo]:
        out: dict[str, TopicInfo] = {}
        for p in self.parts:
            for t, i in p.topics.items():
                prev = out.get(t)
                out[t] = i if prev is None else TopicInfo(t, i.schema, i.encoding, prev.count + i.count)
        return dict(sorted(out.items()))

    def messages(self, topics=None, start_s=None, end_s=None) -> Iterator[LogMessage]:
        if isinstance(topics, str):
            topics = [topics]
        its = [p.messages(topics, start_s, end_s) for p in self.parts]
        return heapq.merge(*its, key=attrgetter("log_time_ns"))

    def close(self) -> None:
        for p in self.parts:
            p.close()


def split_parts(path) -> list[Path]:
    """NAME.mcap and its parts NAME.part001.mcap, NAME.part002.mcap, ... that exist, in order."""
    path = Path(path)
    out = [path]
    k = 1
    while (p := path.with_name(f"{path.stem}.part{k:03d}{path.suffix}")).exists():
        out.append(p)
        k += 1
    return out


def open_log(path, *, all_parts: bool = False) -> LogReader:
    """Open a bench log (complete or truncated); raises RecordingError if it is not an MCAP file.

    all_parts: also read the later parts of a split recording (`Recorder(split_bytes=/split_s=)`)
    as one log."""
    if all_parts:
        parts = split_parts(path)
        if len(parts) > 1:
            return SplitLogReader(parts)
    return LogReader(path)
