"""Rewrite a truncated or damaged log as a complete, indexed MCAP file.

The source is read by the scanning reader (`bench.record.scanning`): every intact chunk
and record is kept; a damaged chunk is skipped and the scan resynchronises on the next
intact chunk (as the official `mcap recover` skips invalid chunks), duplicated chunks are
copied once. Header, schemas, channels, metadata, attachments and every kept message (with
its sequence number and publish time) go into a fresh file with a new summary, chunk and
message indexes and footer, written to a temporary name and renamed only when complete.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from mcap.records import Channel, Message, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, Writer

from bench.record.reader import check_file
from bench.record.records import READ_ERRORS, RecordError, chunk_at, decompress, map_file, parse, records
from bench.record.scanning import ScanningLogReader
from common.errors import RecordingError
from common.files import atomic_write


@dataclass
class RecoverResult:
    messages: int
    metadata: int
    attachments: int
    was_complete: bool
    problem: str | None  # what was damaged or missing in the source (None: it was whole)
    dropped: list[str] = field(default_factory=list)  # what was skipped


def _segment_messages(buf, seg, size):
    if seg.chunk:
        chunk = chunk_at(buf, seg.offset, size)
        decompress(chunk)  # bounded and CRC-checked before mcap parses it
        return breakup_chunk(chunk, validate_crc=False)
    return [parse(buf, r) for r in records(buf, seg.offset, seg.end)]


def recover(src, dst, *, chunk_size: int = 4 << 20) -> RecoverResult:
    src, dst = Path(src), Path(dst)
    check_file(src)  # clear errors for "not an MCAP file", "no such file"
    if dst.exists() and dst.resolve() == src.resolve():
        raise RecordingError(f"recover: the output {dst} is the input; choose another -o path")
    buf = map_file(src)
    log = ScanningLogReader(src, buf)
    n = lost = 0
    dropped = list(log.dropped)
    try:
        with atomic_write(dst) as tmp, open(tmp, "wb") as fo:
            w = Writer(fo, chunk_size=chunk_size, compression=CompressionType.ZSTD, enable_data_crcs=True)
            h = log.header
            w.start(h.profile if h else "", h.library if h else "continuum-bench recover")
            schema_map = {sid: w.register_schema(s.name, s.encoding, s.data)
                          for sid, s in sorted(log.schemas.items())}
            channel_map = {cid: w.register_channel(c.topic, c.message_encoding,
                                                   schema_map.get(c.schema_id, 0), c.metadata)
                           for cid, c in sorted(log.channels.items())}
            for name, value in log.metadata_records:
                w.add_metadata(name, value)
            for a in log.attachment_records:
                w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
            for seg in log.segments:  # file order
                try:
                    recs = _segment_messages(buf, seg, log.size)
                except (RecordError, *READ_ERRORS) as exc:  # checked by the scan already; a race or a bug
                    dropped.append(f"the chunk at byte {seg.offset} ({exc})")
                    continue
                for rec in recs:
                    if isinstance(rec, Message):
                        cid = channel_map.get(rec.channel_id)
                        if cid is None:
                            lost += 1
                            continue
                        w.add_message(cid, rec.log_time, rec.data, rec.publish_time, rec.sequence)
                        n += 1
                    elif isinstance(rec, (Schema, Channel)):
                        pass  # registered above from the scan
            if dropped or lost or not log.complete:   # what the copy lacks, for whoever scores it
                w.add_metadata("recovered", {"json": json.dumps({
                    "source": src.name, "problem": log.problems[0] if log.problems else None,
                    "dropped": dropped + ([f"{lost} messages on channels whose channel record was lost"]
                                          if lost else [])})})
            w.finish()
            fo.flush()
            os.fsync(fo.fileno())
    finally:
        log.close()
    if lost:
        dropped.append(f"{lost} messages on channels whose channel record was lost")
    problem = log.problems[0] if not log.complete and log.problems else None
    return RecoverResult(n, len(log.metadata_records), len(log.attachment_records), log.complete, problem,
                         dropped)
