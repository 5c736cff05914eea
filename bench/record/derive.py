"""A derived log: every record of a complete log, copied unchanged, plus new topics and metadata.

`derive_log(src, dst, extra, metadata)` copies the header, schemas, channels, metadata,
attachments and every message (log and publish time, sequence) of `src` (a split recording:
all its parts, as one log) into a fresh MCAP file, then adds the `extra` messages — (topic,
t_s, JSON payload, schema name) — on channels of their own and the `metadata` records. It is
written to a temporary name and renamed only when complete; the source is never touched (what
was recorded stays as it was: a derived log is the non-destructive way to add derived data).
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from bench.record.reader import check_file, split_parts
from bench.record.recorder import dumps, schema_record
from common.errors import RecordingError
from common.files import atomic_write

__all__ = ["derive_log"]


def derive_log(src, dst, extra: Iterable[tuple[str, float, dict, str]] = (), metadata: dict | None = None,
               *, chunk_size: int = 4 << 20) -> int:
    """Write `dst` = `src` + `extra` messages + `metadata` records; returns the messages written."""
    src, dst = Path(src), Path(dst)
    check_file(src)
    parts = split_parts(src)
    if dst.exists() and any(dst.resolve() == p.resolve() for p in parts):
        raise RecordingError(f"the derived log {dst} would replace its source; choose another output path")
    n = 0
    with atomic_write(dst) as tmp, open(tmp, "wb") as fo:
        w = Writer(fo, chunk_size=chunk_size, compression=CompressionType.ZSTD, enable_data_crcs=True)
        schemas: dict[tuple, int] = {}
        channels: dict[tuple, int] = {}
        started = False
        for part in parts:
            with open(part, "rb") as fi:
                try:
                    reader = make_reader(fi)
                    header = reader.get_header()
                    summary = reader.get_summary()
                except Exception as exc:  # noqa: BLE001 - mcap raises several kinds on a damaged file
                    raise RecordingError(f"{part}: not a complete MCAP log ({exc}); `bench recover` it "
                                         "first") from exc
                if summary is None:
                    raise RecordingError(f"{part}: the log has no summary (truncated?); `bench recover` it "
                                         "first")
                if not started:
                    w.start(header.profile, header.library)
                    started = True
                ids: dict[int, int] = {}
                for cid, ch in summary.channels.items():
                    s = summary.schemas.get(ch.schema_id)
                    skey = (s.name, s.encoding, s.data) if s is not None else None
                    if skey is not None and skey not in schemas:
                        schemas[skey] = w.register_schema(*skey)
                    ckey = (ch.topic, ch.message_encoding, skey)
                    if ckey not in channels:
                        channels[ckey] = w.register_channel(ch.topic, ch.message_encoding,
                                                            schemas[skey] if skey else 0, ch.metadata)
                    ids[cid] = channels[ckey]
                for _s, ch, msg in reader.iter_messages(log_time_order=False):
                    w.add_message(ids[ch.id], msg.log_time, msg.data, msg.publish_time, msg.sequence)
                    n += 1
                for md in reader.iter_metadata():
                    w.add_metadata(md.name, md.metadata)
                for a in reader.iter_attachments():
                    w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        for name, value in (metadata or {}).items():
            w.add_metadata(name, {"json": dumps(value)})
        own: dict[tuple[str, str], int] = {}
        for topic, t_s, payload, schema in extra:
            key = (topic, schema)
            if key not in own:
                enc, sdata = schema_record(schema)
                sid = w.register_schema(schema, enc, sdata)
                own[key] = w.register_channel(topic, "json", sid)
            t_ns = int(round(t_s * 1e9))
            w.add_message(own[key], t_ns, dumps(payload).encode(), t_ns)
            n += 1
        w.finish()
        fo.flush()
        os.fsync(fo.fileno())
    return n
