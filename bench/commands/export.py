"""`bench export LOG --can FILE.asc|.blf|.csv` / `--csv DIR`: a log's frames or decoded signals.

Every output is written to a temporary file and renamed when complete. An export that
writes no frame is an error (exit 2), never an empty file with exit 0. `--csv` streams: one
pass over the log collects each topic's columns, a second writes the rows (memory does not
grow with the log). Topic names become file names with every character outside
`[A-Za-z0-9._-]` replaced; two topics that flatten to the same name are told apart by a
short hash of the topic.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import json
import math
import os
import re
import shutil
import tempfile
from datetime import datetime
from pathlib import Path

import can

from bench.record.outputs import add_force_arg, check_output_dir, check_output_file
from bench.record.reader import open_log
from common.errors import OutputError, RecordingError
from common.files import atomic_write, os_reason, temp_path

CAN_FORMATS = {".asc", ".blf", ".csv", ".log"}
#: what python-can's CSV writer cannot store; ASC and BLF keep everything
LOSSY = {".csv": "python-can's CSV format does not store is_fd, bitrate_switch, is_rx or the bus",
         ".log": "the candump .log format renames the buses and may change remote-frame DLCs"}
MAX_NAME_BYTES = 120


def register(sub) -> None:
    p = sub.add_parser("export", help="export a log's CAN frames (asc/blf/csv) or decoded topics (CSV)",
                       description="Export the raw CAN frames of a log with python-can's writers (--can "
                                   "FILE.asc|.blf|.csv) and/or one CSV per decoded JSON topic (--csv DIR). "
                                   "Every output appears only when all of them are complete: an error "
                                   "writes nothing. An existing output is refused unless --force.")
    p.add_argument("log", help="the .mcap log")
    p.add_argument("--all-parts", action="store_true",
                   help="read a split recording's later parts (NAME.part001.mcap, ...) too")
    p.add_argument("--can", metavar="FILE",
                   help="write the CAN frames to FILE (.asc, .blf: lossless; .csv, .log)")
    p.add_argument("--bus", action="append", help="only this bus (repeatable; default: all)")
    p.add_argument("--direction", choices=("rx", "tx", "both"), default="both",
                   help="which frames to export (default both)")
    p.add_argument("--csv", metavar="DIR", help="write one CSV per decoded topic into DIR")
    add_force_arg(p, "replace an existing --can FILE, write into a non-empty --csv DIR")
    p.set_defaults(func=run)


class PaddedASCWriter(can.ASCWriter):
    """python-can's ASC writer with the start time's milliseconds zero-padded.

    `ASCWriter._format_header_datetime` writes 50 ms as ".50" (`"{}".format(msec)`), which every
    ASC reader (python-can's included, `%f`) reads back as 500 ms: a start time of x.001..x.099 s
    shifted every frame by up to 0.45 s."""

    def _format_header_datetime(self, dt: datetime) -> str:
        return dt.strftime(self.FORMAT_DATE.format(f"{dt.microsecond // 1000 % 1000:03d}"))


def printable(text: str) -> str:
    """`text` with control characters and escape sequences shown as \\xNN (safe for a terminal)."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def export_can(log, path: Path, buses=None, directions=("rx", "tx"), *, name: Path | None = None) -> int:
    """Write the log's CAN frames to `path` (its suffix names the format); `name`: the path to say in
    messages (the final one, when `path` is a temporary file)."""
    name = name or path
    suffix = path.suffix.lower()
    if suffix not in CAN_FORMATS:
        raise RecordingError(f"export: {name}: unsupported CAN log format {suffix!r} "
                             f"(use one of {sorted(CAN_FORMATS)})")
    names = sorted({t.split("/")[2] for t in log.topics if t.startswith("/can/") and t.count("/") >= 3})
    index: dict[str, int] = {}
    for bus in names:  # bus -> channel number: "can3" keeps 3, other names get free numbers
        m = re.fullmatch(r"[A-Za-z_]*?(\d+)", bus)
        if m and int(m.group(1)) not in index.values():
            index[bus] = int(m.group(1))
    for bus in names:
        if bus not in index:
            index[bus] = max(index.values(), default=-1) + 1
    frames = log.can_frames(buses, directions)
    first = next(frames, None)
    if first is None:
        n_batches = sum(i.count for t, i in log.topics.items() if i.schema == "bench.CanFrameBatch")
        if n_batches:
            raise RecordingError(f"export: no CAN frame of {log.path} matches --bus {buses or 'all'} "
                                 f"--direction {'/'.join(directions)} (the log's buses: {', '.join(names)}); "
                                 f"nothing written to {name}")
        raise RecordingError(f"export: {log.path} holds no CAN frames; nothing written to {name}")
    n = 0
    with atomic_write(path) as tmp:
        # ASC stores the start as a date with millisecond resolution and the frames relative to the
        # first logged event; starting the measurement on a whole millisecond keeps every frame
        # exact to the microsecond when it is read back with absolute timestamps.
        writer = PaddedASCWriter(str(tmp)) if suffix == ".asc" else can.Logger(str(tmp))
        try:
            if isinstance(writer, PaddedASCWriter):
                writer.log_event("continuum-bench export", math.floor(first.timestamp * 1000) / 1000)
            for msg in _chain(first, frames):
                msg.channel = index.get(msg.channel, 0)
                writer.on_message_received(msg)
                n += 1
        finally:
            writer.stop()
    return n


def _chain(first, rest):
    yield first
    yield from rest


def flatten(d: dict) -> dict:
    """Nested dicts as dotted columns (depth first, in key order), lists as JSON text; iterative, so
    any depth the JSON parser accepted is flattened without recursion."""
    out: dict = {}
    stack = [("", iter(d.items()))]
    while stack:
        prefix, items = stack[-1]
        for k, v in items:
            key = f"{prefix}{k}"
            if isinstance(v, dict):
                stack.append((key + ".", iter(v.items())))
                break
            if isinstance(v, list):
                try:
                    out[key] = json.dumps(v, separators=(",", ":"))
                except RecursionError:
                    out[key] = "(nested too deeply)"
            else:
                out[key] = v
        else:
            stack.pop()
    return out


def _row(m) -> dict:
    d = m.data
    row = {"t_s": repr(m.t_s)}  # the log time; a payload t_s (the same clock) is overwritten
    if isinstance(d, dict):
        row.update(flatten(d))
    else:
        row["value"] = json.dumps(d)
    row["t_s"] = repr(m.t_s)
    return row


def csv_names(topics) -> dict[str, str]:
    """topic -> file name stem: safe characters only, bounded length, no two topics alike."""
    out: dict[str, str] = {}
    used: set[str] = set()
    for topic in sorted(topics):
        name = re.sub(r"[^A-Za-z0-9._-]", "_", topic.strip("/").replace("/", "_")).strip(".") or "root"
        tag = hashlib.sha1(topic.encode("utf-8", "surrogateescape")).hexdigest()[:8]
        if len(name) > MAX_NAME_BYTES:
            name = f"{name[:MAX_NAME_BYTES]}-{tag}"
        if name.lower() in used:
            name = f"{name}-{tag}"
        used.add(name.lower())
        out[topic] = name
    return out


def export_csv(log, out_dir: Path) -> dict[str, int]:
    """One CSV per decoded JSON topic into `out_dir` (made when missing)."""
    out_dir = check_output_dir(out_dir, "CSV output directory")
    topics = [t for t, i in log.topics.items()
              if i.encoding == "json" and i.schema != "bench.CanFrameBatch" and t not in log.undecodable]
    if not topics:
        return {}
    cols: dict[str, dict] = {t: {"t_s": None} for t in topics}
    for m in log.messages(topics):  # pass 1: the columns
        c = cols[m.topic]
        for k in _row(m):
            if k not in c:
                c[k] = None
    names = csv_names(topics)
    written = dict.fromkeys(topics, 0)
    try:
        with contextlib.ExitStack() as stack:  # every file renamed into place once all are written
            writers = {}
            for t in topics:
                tmp = stack.enter_context(atomic_write(out_dir / f"{names[t]}.csv"))
                f = stack.enter_context(open(tmp, "w", newline="", encoding="utf-8", errors="replace"))
                w = csv.DictWriter(f, fieldnames=list(cols[t]), extrasaction="ignore")
                w.writeheader()
                writers[t] = w
            for m in log.messages(topics):  # pass 2: the rows, streamed
                writers[m.topic].writerow(_row(m))
                written[m.topic] += 1
    except (OSError, OutputError) as exc:
        why = os_reason(exc) if isinstance(exc, OSError) else exc
        raise RecordingError(f"export: cannot write the CSV files in {out_dir}: {why}") from exc
    return {t: written[t] for t in topics}


def run(args) -> int:
    if not args.can and not args.csv:
        raise RecordingError("export: nothing to do; give --can FILE and/or --csv DIR")
    if args.can:
        check_output_file(args.can, "CAN export file", force=args.force)
    if args.csv:
        check_output_dir(args.csv, "CSV output directory", create=False)
        if Path(args.csv).is_dir() and any(Path(args.csv).iterdir()) and not args.force:
            raise OutputError(f"CSV output directory {args.csv} is not empty; add --force to write into it "
                              "(files of the same name are replaced), or choose another directory")
    staged: list[tuple[Path, Path]] = []   # (where it was written, where it goes): moved at the end
    said = []
    try:
        with open_log(args.log, all_parts=args.all_parts) as log:
            if args.can:
                can_path = Path(args.can)
                tmp = temp_path(can_path)
                staged.append((tmp, can_path))
                dirs = ("rx", "tx") if args.direction == "both" else (args.direction,)
                n = export_can(log, tmp, args.bus, dirs, name=can_path)
                said.append(f"wrote {n} CAN frames to {args.can}")
                lossy = LOSSY.get(can_path.suffix.lower())
                if lossy:
                    said.append(f"note: {lossy}; use .asc or .blf for a lossless copy")
            if args.csv:
                target = Path(args.csv)
                stage = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp",
                                              dir=_existing(target)))
                staged.append((stage, target))
                written = export_csv(log, stage)
                names = csv_names(written)
                said.append(f"wrote {len(written)} CSV files to {args.csv}: "
                            + ", ".join(f"{printable(t)} -> {names[t]}.csv ({n} rows)"
                                        for t, n in written.items()))
            if log.problem:
                said.append(f"note: {log.path}: {printable(log.problem)}")
        for tmp, final in staged:   # every output complete: now they appear, each in one rename
            _commit(tmp, final)
    finally:
        for tmp, _ in staged:
            if tmp.is_dir():
                shutil.rmtree(tmp, ignore_errors=True)
            else:
                tmp.unlink(missing_ok=True)
    print("\n".join(said))
    return 0


def _existing(p: Path) -> Path:
    """The nearest directory of `p`'s ancestors that exists (staging goes there: same file system)."""
    return next(q for q in p.absolute().parents if q.is_dir())


def _commit(tmp: Path, final: Path) -> None:
    """Put a finished output in place: a file by one rename, a CSV directory by one rename (or, into an
    existing directory, file by file)."""
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        if tmp.is_dir() and final.is_dir():
            for f in sorted(tmp.iterdir()):
                os.replace(f, final / f.name)
        else:
            os.replace(tmp, final)
    except OSError as exc:
        raise OutputError(f"export: cannot write {final}: {exc.strerror or exc}") from exc
