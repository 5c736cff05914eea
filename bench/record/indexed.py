"""The indexed reader: a log opened through its summary (footer -> statistics, chunk indexes).

What the summary does not hold is read from the data section, as the MCAP spec allows
every summary group to be left out: channels and schemas not repeated in the summary (the
official writer's `repeat_channels=False` / `repeat_schemas=False`) come from the data
section and the chunks; metadata and attachments without an index (fewer indexes than the
statistics count) by scanning the data section's top-level records. A summary that fails
its CRC, or an index that points outside the data section, is not used: `NotIndexed`, and
`open_log` reads the file with the scanning reader instead.
"""

from __future__ import annotations

import zlib

from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
)

from bench.record.logreader import LogReader, Segment
from bench.record.records import (
    FOOTER_LEN,
    MAGIC,
    READ_ERRORS,
    RecordError,
    chunk_at,
    chunk_key,
    chunk_records,
    frame,
    parse,
    records,
)

_OP_CHUNK = int(Opcode.CHUNK)
_OP_DATA_END = int(Opcode.DATA_END)
_TOP = (int(Opcode.SCHEMA), int(Opcode.CHANNEL), int(Opcode.METADATA), int(Opcode.ATTACHMENT))


class NotIndexed(Exception):
    """Why a file cannot be read through its summary; `damaged`: the summary exists but is corrupt."""

    def __init__(self, reason: str, damaged: bool = False):
        super().__init__(reason)
        self.reason = reason
        self.damaged = damaged


class IndexedLogReader(LogReader):
    kind = "indexed"

    def __init__(self, path, buf):
        super().__init__(path, buf)
        try:
            self._open()
        except RecordError as exc:
            raise NotIndexed(f"the summary is damaged ({exc})", damaged=True) from exc
        self._finish_open()

    def _open(self) -> None:
        buf, size = self._buf, self.size
        if size < 8 + FOOTER_LEN + 8 or buf[size - 8:size] != MAGIC:
            raise NotIndexed("the file does not end with a footer and the closing magic")
        footer_off = size - 8 - FOOTER_LEN
        footer = parse(buf, frame(buf, footer_off, size - 8))
        if not isinstance(footer, Footer):
            raise NotIndexed("the footer is damaged", damaged=True)
        s0 = footer.summary_start
        if s0 == 0:
            raise NotIndexed("the file has no summary")
        if not 8 < s0 <= footer_off:
            raise NotIndexed(f"the footer points at a summary at byte {s0}, outside the file", damaged=True)
        if footer.summary_crc != 0:
            crc = zlib.crc32(buf[s0:footer_off + 25])
            if crc != footer.summary_crc:
                raise NotIndexed("the summary fails its CRC check", damaged=True)
        stats = None
        chunk_idx: list[ChunkIndex] = []
        md_idx: list[MetadataIndex] = []
        att_idx: list[AttachmentIndex] = []
        for r in records(buf, s0, footer_off):
            rec = parse(buf, r)
            if isinstance(rec, Schema):
                self.schemas.setdefault(rec.id, rec)
            elif isinstance(rec, Channel):
                self.channels.setdefault(rec.id, rec)
            elif isinstance(rec, Statistics):
                stats = rec
            elif isinstance(rec, ChunkIndex):
                chunk_idx.append(rec)
            elif isinstance(rec, MetadataIndex):
                md_idx.append(rec)
            elif isinstance(rec, AttachmentIndex):
                att_idx.append(rec)
        if stats is None:
            raise NotIndexed("the summary has no statistics")
        if stats.message_count and not chunk_idx:
            raise NotIndexed("the summary indexes no chunk (messages outside chunks, or no chunk index)")
        # the data section ends with DataEnd just before the summary
        data_end = s0 - 13
        if data_end < 8 or buf[data_end] != _OP_DATA_END:
            raise NotIndexed("no DataEnd record before the summary", damaged=True)
        self._data_end = data_end
        self.header = parse(buf, frame(buf, 8, data_end))
        if not isinstance(self.header, Header):
            raise NotIndexed("the header record is damaged", damaged=True)
        seen = set()
        for ci in chunk_idx:
            off = ci.chunk_start_offset
            if off in seen:
                self.problems.append(f"the chunk at byte {off} is indexed twice; read once")
                continue
            seen.add(off)
            inside = 8 <= off and off + ci.chunk_length <= data_end
            if not inside or ci.message_start_time > ci.message_end_time:
                raise NotIndexed(f"a chunk index points outside the data section (byte {off})", damaged=True)
            r = frame(buf, off, data_end)
            if r.op != _OP_CHUNK or r.end - r.offset != ci.chunk_length:
                raise NotIndexed(f"a chunk index points at no chunk (byte {off})", damaged=True)
            offs = ci.message_index_offsets
            self.segments.append(Segment(ci.message_start_time, ci.message_end_time, off, r.end, True,
                                         frozenset(offs) if offs else None))
        self._stats = stats
        needed = set(stats.channel_message_counts)
        for ci in chunk_idx:
            needed |= set(ci.message_index_offsets)
        missing = (needed - set(self.channels)) or (stats.message_count and not self.channels) or any(
            ch.schema_id and ch.schema_id not in self.schemas for ch in self.channels.values())
        top = None
        if missing or stats.metadata_count > len(md_idx) or stats.attachment_count > len(att_idx):
            top = self._top_level(data_end)
        if missing:
            self._channels_from_data(top or [])
        for mi in md_idx:
            md = self._indexed(mi.offset, mi.length, Metadata, data_end)
            self._add_metadata(md)
        for ai in att_idx:
            a = self._indexed(ai.offset, ai.length, Attachment, data_end)
            self._add_attachment(a)
        if stats.metadata_count > len(md_idx) or stats.attachment_count > len(att_idx):
            have_md = {mi.offset for mi in md_idx}
            have_att = {ai.offset for ai in att_idx}
            for off, rec in top or []:
                if isinstance(rec, Metadata) and off not in have_md:
                    self._add_metadata(rec)
                elif isinstance(rec, Attachment) and off not in have_att:
                    self._add_attachment(rec)
        self.counts = dict(stats.channel_message_counts)
        self.message_count = stats.message_count
        self.start_ns, self.end_ns = stats.message_start_time, stats.message_end_time
        self.complete = True

    def _indexed(self, offset: int, length: int, cls, end: int):
        if not 8 <= offset < end:
            raise NotIndexed(f"an index points outside the data section (byte {offset})", damaged=True)
        r = frame(self._buf, offset, end)
        rec = parse(self._buf, r)
        if not isinstance(rec, cls) or r.end - r.offset != length:
            raise NotIndexed(f"a {cls.__name__} index points at no {cls.__name__} record (byte {offset})",
                             damaged=True)
        return rec

    def _top_level(self, data_end: int) -> list:
        """(offset, record) of the data section's records outside chunks (chunks not decompressed)."""
        out = []
        for r in records(self._buf, 8, data_end):
            if r.op in _TOP:
                out.append((r.offset, parse(self._buf, r)))
            elif r.op == _OP_CHUNK:
                out.append((r.offset, Chunk))  # a marker: decompressed only when channels are missing
        return out

    def _channels_from_data(self, top) -> None:
        def done() -> bool:
            return all(ch.schema_id == 0 or ch.schema_id in self.schemas for ch in self.channels.values()) \
                and set(self._stats.channel_message_counts) <= set(self.channels)

        for _off, rec in top:
            if isinstance(rec, (Schema, Channel)):
                self._learn_record(rec)
        for off, rec in top:
            if rec is Chunk and not done():
                try:
                    for r in chunk_records(chunk_at(self._buf, off, self._data_end)):
                        if type(r) is not tuple:
                            self._learn_record(r)
                except (RecordError, *READ_ERRORS) as exc:
                    self.problems.append(f"the chunk at byte {off} is corrupt ({exc})")

    def _learn_record(self, rec) -> None:
        if isinstance(rec, Schema):
            self.schemas.setdefault(rec.id, rec)
        else:
            self.channels.setdefault(rec.id, rec)

    def verify(self) -> list[str]:
        """Decompress and CRC-check every chunk, check the data section's CRC and that every chunk
        of the data section is indexed once; what is corrupt is added to `problems`."""
        found = []
        n = 0
        per_channel: dict[int, int] = {}
        keys: dict[tuple, int] = {}
        for seg in sorted(self.segments, key=lambda s: s.offset):
            try:
                chunk = chunk_at(self._buf, seg.offset, self._data_end)
                recs = chunk_records(chunk)
            except (RecordError, *READ_ERRORS) as exc:
                found.append(f"the chunk at byte {seg.offset} is corrupt ({exc})")
                continue
            key = chunk_key(chunk)
            if key in keys:
                found.append(f"the chunk at byte {seg.offset} duplicates the chunk at byte {keys[key]}")
            keys.setdefault(key, seg.offset)
            for r in recs:
                if type(r) is tuple:
                    n += 1
                    per_channel[r[1]] = per_channel.get(r[1], 0) + 1
        try:
            indexed = {s.offset for s in self.segments}
            for r in records(self._buf, 8, self._data_end):
                if r.op == _OP_CHUNK and r.offset not in indexed:
                    found.append(f"the chunk at byte {r.offset} is not in the chunk index "
                                 "(duplicated or foreign)")
        except RecordError as exc:
            found.append(f"the data section is damaged ({exc})")
        try:
            de = parse(self._buf, frame(self._buf, self._data_end, self.size))
        except RecordError as exc:
            de = None
            found.append(f"the DataEnd record is damaged ({exc})")
        if isinstance(de, DataEnd) and de.data_section_crc != 0:
            if zlib.crc32(self._buf[:self._data_end]) != de.data_section_crc:
                found.append("the data section fails its CRC check")
        counts = {k: v for k, v in self.counts.items() if v}
        if not found and (n != self.message_count or per_channel != counts):
            found.append(f"the chunks hold {n} messages, the statistics say {self.message_count}")
        if found:
            self.complete = False
            self.problems.insert(0, "corrupt: " + "; ".join(found[:5])
                                 + (f" (and {len(found) - 5} more)" if len(found) > 5 else ""))
            self.problem = "; ".join(self.problems)
        return found
