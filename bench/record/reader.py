"""Read bench logs: typed messages by topic and time window, in log-time order.

`open_log(path) -> LogReader` picks one of two readers, as the `mcap` package draws its
seeking and non-seeking readers:

* `bench.record.indexed.IndexedLogReader` — a file with a usable summary (statistics and
  chunk indexes): chunks outside the time window or without the wanted topics are skipped;
  channels, schemas, metadata and attachments that the summary does not repeat or index are
  read from the data section (the MCAP spec makes every summary group optional).
* `bench.record.scanning.ScanningLogReader` — every other file (a crash, a full disk, a
  writer without a summary, a damaged summary): one linear pass records where the intact
  chunks are; damaged or duplicated chunks are skipped and reported, and a truncated file is
  read up to its last complete chunk (`complete = False`, `problem = "truncated: N messages
  recoverable (...)"`).

Both read the file through `bench.record.records` (bounded: no length field of the file is
trusted before it is checked against the file's size). Messages come out in log-time order
(ties in file order): chunks are merged by their start times, so files whose chunks overlap
in time are ordered too. JSON messages decode to dicts, protobuf (Foxglove) messages to
protobuf objects, both lazily on the first access of `LogMessage.data`.
"""

from __future__ import annotations

import heapq
from collections.abc import Iterator
from operator import attrgetter
from pathlib import Path

from bench.record.indexed import IndexedLogReader, NotIndexed
from bench.record.logreader import LogMessage, LogReader, Segment, TopicInfo, chunk_messages, json_depth
from bench.record.records import MAGIC, map_file
from bench.record.scanning import ScanningLogReader
from common.errors import RecordingError

__all__ = ["LogMessage", "LogReader", "Segment", "SplitLogReader", "TopicInfo", "check_file",
           "chunk_messages", "json_depth", "open_log", "split_parts"]


class SplitLogReader(LogReader):
    """The parts of a split recording (NAME.mcap, NAME.part001.mcap, ...) read as one log:
    metadata and attachments of the first part, messages of every part merged in log-time
    order, complete only if every part is."""

    def __init__(self, paths):
        self.parts = [_open_one(p) for p in paths]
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
    return _open_one(path)


def check_file(path: Path) -> None:
    """A clear error for what is not an MCAP log at all."""
    p = Path(path)
    if not p.exists():
        raise RecordingError(f"{p}: no such file")
    if p.is_dir():
        raise RecordingError(f"{p}: is a directory, not an MCAP log")
    try:
        with open(p, "rb") as f:
            head = f.read(8)
    except OSError as exc:
        raise RecordingError(f"{p}: cannot read it ({exc.strerror or exc})") from exc
    if not head:
        raise RecordingError(f"{p}: empty file, not an MCAP log")
    if head != MAGIC[: len(head)] or len(head) < 8:
        what = "too short" if head == MAGIC[: len(head)] else f"starts with {head[:8]!r}"
        raise RecordingError(f"{p}: not an MCAP file ({what}; an MCAP log starts with {MAGIC!r})")


def _open_one(path) -> LogReader:
    path = Path(path)
    check_file(path)
    buf = map_file(path)
    try:
        return IndexedLogReader(path, buf)
    except NotIndexed as why:
        return ScanningLogReader(path, buf, why=why)
