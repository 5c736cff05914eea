"""Rewrite a truncated (or otherwise damaged) log as a complete, indexed MCAP file.

Everything that parses before the first damaged record is copied — header, schemas,
channels, metadata, attachments and every message of the complete chunks (in file
order, with their sequence numbers and publish times) — into a fresh file with a new
summary, chunk and message indexes and footer (the pure-`mcap` recipe of
research/logging_anchors.md, appendix B, chunks parsed by `mcap.stream_reader`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from mcap.records import Attachment, Channel, Chunk, Header, Message, Metadata, Schema
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from bench.errors import RecordingError
from bench.record.reader import READ_ERRORS, LogReader


@dataclass
class RecoverResult:
    messages: int
    metadata: int
    attachments: int
    was_complete: bool
    problem: str | None  # what stopped the copy (None: the source was read to its footer)


def recover(src, dst, *, chunk_size: int = 4 << 20) -> RecoverResult:
    src, dst = Path(src), Path(dst)
    LogReader(src).close()  # clear errors for "not an MCAP file", "no such file"
    if dst.exists() and dst.resolve() == src.resolve():
        raise RecordingError(f"recover: the output {dst} is the input; choose another -o path")
    n = n_md = n_att = 0
    problem = None
    footer_seen = False
    schema_map: dict[int, int] = {}
    channel_map: dict[int, int] = {}
    tmp = dst.with_name(dst.name + ".tmp")
    try:
        with open(src, "rb") as fi, open(tmp, "wb") as fo:
            w = Writer(fo, chunk_size=chunk_size, compression=CompressionType.ZSTD)
            started = False

            def handle(rec) -> None:
                nonlocal n, n_md, n_att, started
                if isinstance(rec, Header):
                    if not started:
                        w.start(rec.profile, rec.library)
                        started = True
                    return
                if not started:
                    w.start("", "continuum-bench recover")
                    started = True
                if isinstance(rec, Schema):
                    if rec.id not in schema_map:
                        schema_map[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
                elif isinstance(rec, Channel):
                    if rec.id not in channel_map:
                        channel_map[rec.id] = w.register_channel(
                            rec.topic, rec.message_encoding, schema_map.get(rec.schema_id, 0), rec.metadata)
                elif isinstance(rec, Message):
                    cid = channel_map.get(rec.channel_id)
                    if cid is None:
                        raise RecordingError(f"message on unknown channel {rec.channel_id}")
                    w.add_message(cid, rec.log_time, rec.data, rec.publish_time, rec.sequence)
                    n += 1
                elif isinstance(rec, Metadata):
                    w.add_metadata(rec.name, rec.metadata)
                    n_md += 1
                elif isinstance(rec, Attachment):
                    w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
                    n_att += 1

            try:
                for rec in StreamReader(fi, emit_chunks=True).records:
                    if isinstance(rec, Chunk):
                        # a chunk is copied whole or not at all
                        for r in breakup_chunk(rec, validate_crc=True):
                            handle(r)
                    else:
                        handle(rec)
                footer_seen = True
            except CRCValidationError as exc:
                problem = f"a chunk fails its CRC check ({exc}); copied the data before it"
            except READ_ERRORS as exc:
                problem = (f"the file ends inside a record ({type(exc).__name__}: {exc}); "
                           "copied the data before it")
            if not started:
                w.start("", "continuum-bench recover")
            w.finish()
            fo.flush()
            os.fsync(fo.fileno())
        os.replace(tmp, dst)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise RecordingError(f"recover: cannot write {dst}: {exc}") from exc
    return RecoverResult(n, n_md, n_att, footer_seen, problem)
