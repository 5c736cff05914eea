"""`bench export LOG --can FILE.asc|.blf|.csv` / `--csv DIR`: a log's frames or decoded signals."""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path

import can

from bench.errors import RecordingError
from bench.record.reader import open_log

CAN_FORMATS = {".asc", ".blf", ".csv", ".log"}
#: what python-can's writers cannot store (research/logging_anchors.md 3.1); ASC and BLF keep everything
LOSSY = {".csv": "python-can's CSV format does not store is_fd, bitrate_switch, is_rx or the bus",
         ".log": "the candump .log format renames the buses and may change remote-frame DLCs"}


def register(sub) -> None:
    p = sub.add_parser("export", help="export a log's CAN frames (asc/blf/csv) or decoded topics (CSV)",
                       description="Export the raw CAN frames of a log with python-can's writers (--can "
                                   "FILE.asc|.blf|.csv) and/or one CSV per decoded JSON topic (--csv DIR).")
    p.add_argument("log", help="the .mcap log")
    p.add_argument("--all-parts", action="store_true",
                   help="read a split recording's later parts (NAME.part001.mcap, ...) too")
    p.add_argument("--can", metavar="FILE",
                   help="write the CAN frames to FILE (.asc, .blf: lossless; .csv, .log)")
    p.add_argument("--bus", action="append", help="only this bus (repeatable; default: all)")
    p.add_argument("--direction", choices=("rx", "tx", "both"), default="both",
                   help="which frames to export (default both)")
    p.add_argument("--csv", metavar="DIR", help="write one CSV per decoded topic into DIR")
    p.set_defaults(func=run)


def export_can(log, path: Path, buses=None, directions=("rx", "tx")) -> int:
    suffix = path.suffix.lower()
    if suffix not in CAN_FORMATS:
        raise RecordingError(f"export: {path}: unsupported CAN log format {suffix!r} "
                             f"(use one of {sorted(CAN_FORMATS)})")
    names = sorted({t.split("/")[2] for t in log.topics if t.startswith("/can/")})
    index = {}
    for name in names:  # bus -> channel number: "can3" keeps 3, other names get free numbers
        m = re.fullmatch(r"[A-Za-z_]*?(\d+)", name)
        if m and int(m.group(1)) not in index.values():
            index[name] = int(m.group(1))
    for name in names:
        if name not in index:
            index[name] = max(index.values(), default=-1) + 1
    frames = log.can_frames(buses, directions)
    first = next(frames, None)
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".asc":
        # ASC stores the start as a date with millisecond resolution and the frames relative to the
        # first logged event; starting the measurement on a whole millisecond keeps every frame
        # exact to the microsecond when it is read back with absolute timestamps.
        writer = can.ASCWriter(str(path))
    else:
        writer = can.Logger(str(path))
    n = 0
    try:
        if first is not None:
            if suffix == ".asc":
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


def _flatten(d: dict, prefix: str = "", out: dict | None = None) -> dict:
    out = {} if out is None else out
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            _flatten(v, key + ".", out)
        elif isinstance(v, list):
            out[key] = json.dumps(v, separators=(",", ":"))
        else:
            out[key] = v
    return out


def export_csv(log, out_dir: Path) -> dict[str, int]:
    out_dir.mkdir(parents=True, exist_ok=True)
    topics = [t for t, i in log.topics.items()
              if i.encoding == "json" and i.schema != "bench.CanFrameBatch" and t not in log.undecodable]
    written = {}
    for topic in topics:
        rows, cols = [], {"t_s": None}
        for m in log.messages(topic):
            d = m.data
            row = {"t_s": repr(m.t_s)}  # the log time; a payload t_s (the same clock) is overwritten
            row.update(_flatten(d) if isinstance(d, dict) else {"value": json.dumps(d)})
            row["t_s"] = repr(m.t_s)
            for k in row:
                cols.setdefault(k, None)
            rows.append(row)
        name = topic.strip("/").replace("/", "_") or "root"
        with open(out_dir / f"{name}.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(cols), extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)
        written[topic] = len(rows)
    return written


def run(args) -> int:
    if not args.can and not args.csv:
        raise RecordingError("export: nothing to do; give --can FILE and/or --csv DIR")
    with open_log(args.log, all_parts=args.all_parts) as log:
        if args.can:
            dirs = ("rx", "tx") if args.direction == "both" else (args.direction,)
            n = export_can(log, Path(args.can), args.bus, dirs)
            print(f"wrote {n} CAN frames to {args.can}")
            lossy = LOSSY.get(Path(args.can).suffix.lower())
            if lossy:
                print(f"note: {lossy}; use .asc or .blf for a lossless copy")
        if args.csv:
            written = export_csv(log, Path(args.csv))
            print(f"wrote {len(written)} CSV files to {args.csv}: "
                  + ", ".join(f"{t} ({n} rows)" for t, n in written.items()))
        if log.problem:
            print(f"note: {log.path}: {log.problem}")
    return 0
