"""`bench info LOG`: what a log holds and whether it is whole."""

from __future__ import annotations

import json
import sys
import time

from bench.commands.export import printable
from bench.record.outcome import verify_log
from bench.record.reader import open_log

#: `bench info` verifies every chunk of files up to this size unless told otherwise
VERIFY_LIMIT_BYTES = 256 << 20


def register(sub) -> None:
    p = sub.add_parser("info", help="summarise a log: duration, topics, metadata, attachments, integrity",
                       description="Summarise a bench MCAP log: duration, topics with counts and rates, "
                                   "metadata, attachments, the file's integrity (intact / truncated: N "
                                   "messages recoverable / corrupt: what is damaged) and, on a line of its "
                                   "own, the run's outcome (complete / aborted / safety stop / failed to "
                                   "start / unfinished / unknown).")
    p.add_argument("log", help="the .mcap log")
    p.add_argument("--all-parts", action="store_true",
                   help="read a split recording's later parts (NAME.part001.mcap, ...) too")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--frames", action="store_true",
                   help="also count the raw CAN frames inside the batches (reads every CAN batch)")
    v = p.add_mutually_exclusive_group()
    v.add_argument("--verify", dest="verify", action="store_true", default=None,
                   help="read and check every chunk (decompression, CRCs, the data section's CRC, "
                        "duplicates); "
                        f"the default for files up to {VERIFY_LIMIT_BYTES >> 20} MB")
    v.add_argument("--no-verify", dest="verify", action="store_false",
                   help="trust the summary (fast on large files; corruption inside chunks goes unseen)")
    p.set_defaults(func=run)


def _utc(t: float) -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(t)) + f".{int(t % 1 * 1000):03d}Z"


def _summary(value, width: int = 90) -> str:
    text = json.dumps(value, separators=(", ", ": "), default=str)
    if isinstance(value, dict) and len(text) > width:
        keys = ", ".join(list(value)[:12]) + (", ..." if len(value) > 12 else "")
        return f"{{{keys}}} ({len(value)} keys)"
    return text if len(text) <= width else text[: width - 3] + "..."


def can_frame_counts(log) -> dict[str, int]:
    """Frames per CAN topic, counted in the batch JSON without parsing it."""
    topics = [t for t, i in log.topics.items() if i.schema == "bench.CanFrameBatch"]
    counts = dict.fromkeys(topics, 0)
    for m in log.messages(topics):
        counts[m.topic] += m.raw.count(b'{"t_s":')
    return counts


def info_dict(log, frames: bool = False) -> dict:
    from bench.record.outcome import integrity, run_outcome

    dur = log.duration_s
    outcome = run_outcome(log)
    fc = can_frame_counts(log) if frames else {}
    return {
        "path": str(log.path), "parts": [str(p.path) for p in getattr(log, "parts", [log])],
        "size_bytes": sum(p.path.stat().st_size for p in getattr(log, "parts", [log])),
        "integrity": integrity(log),
        "outcome": None if outcome is None else outcome.as_dict(),
        "problems": log.problems, "messages": log.message_count,
        "start_s": log.start_s, "end_s": log.end_s, "duration_s": dur,
        "topics": {t: {"schema": i.schema, "encoding": i.encoding, "count": i.count,
                       "rate_hz": i.count / dur if dur > 0 else None,
                       **({"frames": fc[t], "frames_per_s": fc[t] / dur if dur > 0 else None}
                          if t in fc else {})}
                   for t, i in log.topics.items()},
        "metadata": log.metadata,
        "attachments": {n: {"media_type": log.attachment_media.get(n, ""), "size_bytes": len(d)}
                        for n, d in log.attachments.items()},
    }


def run(args) -> int:
    with open_log(args.log, all_parts=args.all_parts) as log:
        size = sum(p.path.stat().st_size for p in getattr(log, "parts", [log]))
        if args.verify or (args.verify is None and size <= VERIFY_LIMIT_BYTES):
            verify_log(log)
        d = info_dict(log, frames=args.frames)
        if args.json:
            print(json.dumps(d, indent=2, default=str))
        else:
            print(f"log:          {d['path']} ({d['size_bytes'] / 1e6:.2f} MB)")
            if len(d["parts"]) > 1:
                print(f"parts:        {len(d['parts'])} ({', '.join(d['parts'][1:])})")
            print(f"integrity:    {d['integrity']}")   # the file
            if d["outcome"] is not None:                  # the run
                o = d["outcome"]
                print(f"outcome:      {o['outcome']}"
                      + (f": {printable(o['detail'])}" if o["detail"] else ""))
            if log.message_count:
                print(f"time:         {_utc(log.start_s)} .. {_utc(log.end_s)}  ({d['duration_s']:.3f} s)")
            print(f"messages:     {d['messages']}")
            print("topics:")
            w = min(max((len(printable(t)) for t in d["topics"]), default=5), 60)
            for t, i in d["topics"].items():
                rate = f"{i['rate_hz']:10.1f} Hz" if i["rate_hz"] is not None else "         - Hz"
                extra = f"  [{i['frames']} frames, {i['frames_per_s']:.0f}/s]" if "frames" in i else ""
                print(f"  {printable(t):<{w}}  {i['count']:9d} msgs {rate}  {printable(i['schema'])} "
                      f"({printable(i['encoding'])}){extra}")
            from bench.record.identity import identity_lines

            print("\n".join(identity_lines(d["metadata"])) or "identity:     none (an older log)")
            print("metadata:")
            for name, value in d["metadata"].items():
                if name == "run_end":   # the recording's close time: in the identity block above
                    continue
                print(f"  {printable(name)}: {printable(_summary(value))}")
            print("attachments:" + ("" if d["attachments"] else " none"))
            for name, a in d["attachments"].items():
                print(f"  {printable(name)} ({printable(a['media_type'])}, {a['size_bytes']} bytes)")
            for p in log.problems[0 if log.complete else 1:]:
                print(f"problem:      {printable(p)}")
        if log.problem:
            hint = "" if log.complete else "; `bench recover LOG -o OUT` keeps what is intact"
            print(f"bench info: {log.path}: {printable(log.problem)}{hint}", file=sys.stderr)
            return 1
    return 0
