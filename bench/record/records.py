"""MCAP records from an untrusted file: bounded framing, parsing and chunk decoding.

Both log readers (`bench.record.indexed`, `bench.record.scanning`) and `recover` read the
file through an `mmap` and this module, never through `mcap`'s stream reads: every length
field is checked against the bytes that exist before anything is allocated (a hostile
length of 2^63 is an error, not a MemoryError), a chunk's declared uncompressed size is
capped and checked, and record bodies are parsed by `mcap.records.*.read` from a bounded
slice, so a wrong field inside a record cannot read past it (MCAP spec: a record is
`opcode u8, length u64, body`; readers skip unknown opcodes and trailing bytes).
"""

from __future__ import annotations

import io
import mmap
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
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
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b"\x89MCAP0\r\n"
#: what a damaged record raises while it is parsed
READ_ERRORS = (McapError, struct.error, ValueError, EOFError, zstandard.ZstdError, MemoryError,
               OverflowError, UnicodeDecodeError, IndexError)
#: the largest chunk (uncompressed) a reader accepts: the bench writes 4 MiB chunks, other writers up to tens
MAX_CHUNK_BYTES = 1 << 30
FOOTER_LEN = 9 + 20
_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")
_OP_MESSAGE = int(Opcode.MESSAGE)
_OP_SCHEMA = int(Opcode.SCHEMA)
_OP_CHANNEL = int(Opcode.CHANNEL)
_OP_CHUNK = int(Opcode.CHUNK)
_PARSERS: dict[int, Any] = {int(Opcode.HEADER): Header, _OP_MESSAGE: Message, int(Opcode.FOOTER): Footer,
            _OP_SCHEMA: Schema,
            _OP_CHANNEL: Channel, _OP_CHUNK: Chunk, int(Opcode.MESSAGE_INDEX): MessageIndex,
            int(Opcode.CHUNK_INDEX): ChunkIndex,
            int(Opcode.ATTACHMENT): Attachment, int(Opcode.ATTACHMENT_INDEX): AttachmentIndex,
            int(Opcode.STATISTICS): Statistics, int(Opcode.METADATA): Metadata,
            int(Opcode.METADATA_INDEX): MetadataIndex, int(Opcode.SUMMARY_OFFSET): SummaryOffset,
            int(Opcode.DATA_END): DataEnd}


def read_error_text(exc: BaseException) -> str:
    """What a read error means, in words (no Python class names in a user's message)."""
    if isinstance(exc, RecordError):
        return exc.reason
    if isinstance(exc, zstandard.ZstdError):
        return f"zstd: {exc}"
    if isinstance(exc, struct.error):
        return f"a field is cut short ({exc})"
    if isinstance(exc, MemoryError):
        return "too large to read"
    if isinstance(exc, UnicodeDecodeError):
        return f"text that is not UTF-8 ({exc.reason})"
    if isinstance(exc, KeyError):
        return f"the field {exc} is missing"
    return str(exc) or "damaged"


class RecordError(Exception):
    """A record that cannot be framed or parsed; `offset` is where it starts."""

    def __init__(self, offset: int, reason: str):
        super().__init__(f"byte {offset}: {reason}")
        self.offset = offset
        self.reason = reason


def map_file(path) -> mmap.mmap | bytes:
    """The file's bytes, memory-mapped (read-only); b"" for an empty file."""
    with open(Path(path), "rb") as f:
        try:
            return mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        except ValueError:  # empty file
            return b""


@dataclass(frozen=True)
class Raw:
    """One framed record: opcode, where it starts, where its body starts and ends."""

    op: int
    offset: int
    body: int
    end: int


def frame(buf, pos: int, end: int) -> Raw:
    """The record at `pos`, its length checked against `end`."""
    if pos + 9 > end:
        raise RecordError(pos, f"the file ends inside a record header ({end - pos} of 9 bytes)")
    op, length = _REC.unpack_from(buf, pos)
    if length > end - pos - 9:
        raise RecordError(pos, f"a record (opcode 0x{op:02x}) claims {length} bytes, only {end - pos - 9} "
                               "are left")
    return Raw(op, pos, pos + 9, pos + 9 + length)


def records(buf, start: int, end: int) -> Iterator[Raw]:
    """Framed records from `start` to `end`; raises RecordError where the framing breaks."""
    pos = start
    while pos < end:
        r = frame(buf, pos, end)
        yield r
        pos = r.end


def parse(buf, r: Raw):
    """The `mcap.records` object of a framed record (None for an unknown opcode)."""
    cls = _PARSERS.get(r.op)
    if cls is None:
        return None
    body = bytes(buf[r.body:r.end])
    try:
        stream = ReadDataStream(io.BytesIO(body))
        return cls.read(stream, len(body)) if cls is Message else cls.read(stream)
    except READ_ERRORS as exc:
        raise RecordError(r.offset, f"a damaged {cls.__name__} record ({read_error_text(exc)})") from exc


def decompress(chunk: Chunk) -> bytes:
    """A chunk's records, decompressed with a bounded output and checked against its CRC."""
    n = chunk.uncompressed_size
    if n > MAX_CHUNK_BYTES:
        raise McapError(f"a chunk claims {n} uncompressed bytes (more than the {MAX_CHUNK_BYTES} accepted)")
    if chunk.compression == "zstd":
        data = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=max(n, 1))
    elif chunk.compression == "lz4":
        import lz4.frame

        try:
            data = lz4.frame.LZ4FrameDecompressor().decompress(chunk.data, max_length=n)
        except RuntimeError as exc:
            raise McapError(f"lz4: {exc}") from exc
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise McapError(f"unsupported chunk compression {chunk.compression!r}")
    if len(data) != n:
        raise McapError(f"a chunk holds {len(data)} bytes, its header says {n}")
    if chunk.uncompressed_crc != 0:
        crc = zlib.crc32(data)
        if crc != chunk.uncompressed_crc:
            raise McapError(f"a chunk fails its CRC check (expected {chunk.uncompressed_crc}, got {crc})")
    return data


def chunk_records(chunk: Chunk) -> list:
    """The records of a chunk: `(log_time, channel_id, data)` tuples for messages, `Schema` and
    `Channel` records as parsed by `mcap`.

    `mcap.stream_reader.breakup_chunk` builds a `Message` object through five stream reads per
    message (about 6 us); this reads the same Message layout (MCAP spec: channel_id u16, sequence
    u32, log_time u64, publish_time u64, data) with one `struct.unpack_from`, which is what lets the
    reader reach 150,000 messages/s. The test suite checks it against `breakup_chunk`.
    """
    data = decompress(chunk)
    out: list = []
    append = out.append
    rec = _REC.unpack_from
    msg = _MSG.unpack_from
    pos, n = 0, len(data)
    while pos < n:
        if pos + 9 > n:
            raise McapError(f"a chunk ends inside a record header ({n - pos} of 9 bytes)")
        op, length = rec(data, pos)
        pos += 9
        end = pos + length
        if end > n:
            raise McapError(f"chunk record of {length} bytes overruns the chunk ({n} bytes)")
        if op == _OP_MESSAGE:
            if length < 22:
                raise McapError(f"a message record of {length} bytes (at least 22)")
            cid, _seq, log_time, _pub = msg(data, pos)
            append((log_time, cid, data[pos + 22:end]))
        elif op == _OP_SCHEMA:
            append(Schema.read(ReadDataStream(io.BytesIO(data[pos:end]))))
        elif op == _OP_CHANNEL:
            append(Channel.read(ReadDataStream(io.BytesIO(data[pos:end]))))
        pos = end
    return out


def chunk_at(buf, offset: int, end: int) -> Chunk:
    """The Chunk record at `offset` (framed and parsed, not decompressed)."""
    r = frame(buf, offset, end)
    if r.op != _OP_CHUNK:
        raise RecordError(offset, f"expected a chunk record, found opcode 0x{r.op:02x}")
    return parse(buf, r)


def resync(buf, start: int, end: int) -> int | None:
    """The offset of the next intact chunk after `start` (framed, parsed, decompressed and
    CRC-checked), or None: where a scan continues after damaged bytes."""
    pos = start
    while True:
        pos = buf.find(b"\x06", pos, end)
        if pos < 0:
            return None
        try:
            chunk = chunk_at(buf, pos, end)
            if chunk.message_start_time <= chunk.message_end_time and chunk.uncompressed_crc != 0:
                decompress(chunk)
                return pos
        except (RecordError, *READ_ERRORS):
            pass
        pos += 1


def chunk_key(chunk: Chunk) -> tuple:
    """What identifies a chunk's content: a second chunk with the same key is a duplicate."""
    return (chunk.message_start_time, chunk.message_end_time, chunk.uncompressed_size, chunk.uncompressed_crc,
            chunk.compression, len(chunk.data), zlib.crc32(chunk.data))
