"""The scanning reader: a log read by one linear pass over its records (no usable summary).

For a crashed recording (no summary, footer or the open chunk), a writer that wrote no
summary, or a file whose summary is damaged. The pass checks every chunk (decompression,
CRC) and remembers where the intact ones are; a damaged chunk is skipped and reported, a
chunk that repeats an earlier one byte for byte is skipped (no doubled counts or rows), and
where the record framing itself is broken the scan resynchronises on the next intact chunk.
The file is `complete` only if the pass reached the footer and found nothing damaged.
"""

from __future__ import annotations

import struct
import zlib

from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, DataEnd, Footer, Header, Metadata, Schema

from bench.record.logreader import LogReader, Segment
from bench.record.records import (
    MAGIC,
    READ_ERRORS,
    RecordError,
    chunk_key,
    chunk_records,
    frame,
    parse,
    read_error_text,
    resync,
)

_OP = {op: int(getattr(Opcode, op)) for op in ("HEADER", "SCHEMA", "CHANNEL", "MESSAGE", "CHUNK", "METADATA",
                                              "ATTACHMENT", "DATA_END", "FOOTER")}
_MSG_HEAD = struct.Struct("<HIQ")


class ScanningLogReader(LogReader):
    kind = "scanned"

    def __init__(self, path, buf, why=None, *, resynchronise: bool = True):
        super().__init__(path, buf)
        self.resynchronise = resynchronise
        self.dropped: list[str] = []  # what the scan skipped
        if why is not None and why.damaged:
            self.problems.append(f"{why.reason}; the file was read by scanning it")
        self._scan(damaged_summary=bool(why is not None and why.damaged))
        self._finish_open()

    def _scan(self, damaged_summary: bool) -> None:
        buf, size = self._buf, self.size
        n = 0
        start = end = None
        footer = False
        stop_reason = None
        keys: dict[tuple, int] = {}
        data_end = None
        run: list | None = None  # [start_ns, end_ns, offset, end, channels] of messages outside chunks

        def close_run() -> None:
            nonlocal run
            if run is not None:
                self.segments.append(Segment(run[0], run[1], run[2], run[3], False, frozenset(run[4])))
                run = None

        pos = 8
        while pos < size:
            try:
                r = frame(buf, pos, size)
            except RecordError as exc:
                close_run()
                nxt = resync(buf, pos + 1, size) if self.resynchronise else None
                if nxt is None:
                    stop_reason = exc.reason
                    break
                self.dropped.append(f"bytes {pos}..{nxt} (the record framing is broken: {exc.reason})")
                pos = nxt
                continue
            op = r.op
            try:
                if op == _OP["MESSAGE"]:
                    if r.end - r.body < 22:
                        raise RecordError(pos, "a message record shorter than its header")
                    cid, _seq, t = _MSG_HEAD.unpack_from(buf, r.body)
                    n += 1
                    self.counts[cid] = self.counts.get(cid, 0) + 1
                    start = t if start is None or t < start else start
                    end = t if end is None or t > end else end
                    if run is None:
                        run = [t, t, pos, r.end, {cid}]
                    else:
                        run[0], run[1], run[3] = min(run[0], t), max(run[1], t), r.end
                        run[4].add(cid)
                    pos = r.end
                    continue
                close_run()
                if op == _OP["CHUNK"]:
                    chunk = parse(buf, r)
                    key = chunk_key(chunk)
                    if key in keys:
                        self.dropped.append(f"the chunk at byte {pos} (a duplicate of the chunk at byte "
                                            f"{keys[key]})")
                    else:
                        recs = chunk_records(chunk)
                        keys[key] = pos
                        cids = set()
                        for x in recs:
                            if type(x) is tuple:
                                t, cid, _ = x
                                n += 1
                                cids.add(cid)
                                self.counts[cid] = self.counts.get(cid, 0) + 1
                                start = t if start is None or t < start else start
                                end = t if end is None or t > end else end
                            elif isinstance(x, Schema):
                                self.schemas.setdefault(x.id, x)
                            elif isinstance(x, Channel):
                                self.channels.setdefault(x.id, x)
                        self.segments.append(Segment(chunk.message_start_time, chunk.message_end_time, pos,
                                                     r.end, True, frozenset(cids)))
                elif op in (_OP["SCHEMA"], _OP["CHANNEL"], _OP["METADATA"], _OP["ATTACHMENT"], _OP["HEADER"]):
                    rec = parse(buf, r)
                    if isinstance(rec, Schema):
                        self.schemas.setdefault(rec.id, rec)
                    elif isinstance(rec, Channel):
                        self.channels.setdefault(rec.id, rec)
                    elif isinstance(rec, Metadata):
                        self._add_metadata(rec)
                    elif isinstance(rec, Attachment):
                        self._add_attachment(rec)
                    elif isinstance(rec, Header):
                        if pos != 8:
                            raise RecordError(pos, "a second header record")
                        self.header = rec
                elif op == _OP["DATA_END"]:
                    de = parse(buf, r)
                    data_end = r.end
                    if isinstance(de, DataEnd) and de.data_section_crc not in (0, zlib.crc32(buf[:pos])):
                        self.dropped.append("nothing identified, but the data section fails its CRC check")
                elif op == _OP["FOOTER"]:
                    ft = parse(buf, r)
                    if not isinstance(ft, Footer):
                        raise RecordError(pos, "a damaged footer")
                    if buf[r.end:r.end + 8] != MAGIC:
                        stop_reason = "the footer is not followed by the closing magic"
                        break
                    if r.end + 8 != size:
                        self.dropped.append(f"{size - r.end - 8} bytes after the file's last record")
                    if data_end is None:
                        self.dropped.append("no DataEnd record before the footer")
                    elif ft.summary_start not in (0, data_end) or (ft.summary_start == 0 and pos != data_end):
                        self.dropped.append(f"the footer points at a summary at byte {ft.summary_start}, "
                                            f"the data section ends at byte {data_end}")
                    elif ft.summary_crc != 0 and ft.summary_start:
                        if zlib.crc32(buf[ft.summary_start:pos + 25]) != ft.summary_crc:
                            self.dropped.append("the summary fails its CRC check (the data is intact: "
                                                "`bench recover` rebuilds it)")
                    footer = True
                    break
            except (RecordError, *READ_ERRORS) as exc:
                what = "chunk" if op == _OP["CHUNK"] else f"record (opcode 0x{op:02x})"
                self.dropped.append(f"the {what} at byte {pos} ({read_error_text(exc)})")
            pos = r.end
        close_run()
        self.message_count = n
        self.start_ns, self.end_ns = start or 0, end or 0
        if self.dropped:
            self.problems.insert(0, f"corrupt: {n} messages readable; skipped " + "; ".join(self.dropped[:5])
                                 + (f" (and {len(self.dropped) - 5} more)" if len(self.dropped) > 5 else ""))
        if not footer:
            why = stop_reason or "the file ends without a footer"
            self.problems.insert(0, f"truncated: {n} messages recoverable ({why}; summary and footer missing)"
                                    "; run `bench recover LOG -o OUT` for a complete, indexed copy")
        self.complete = footer and not self.dropped and not damaged_summary
