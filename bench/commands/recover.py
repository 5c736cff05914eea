"""`bench recover LOG -o OUT`: rewrite a truncated or damaged log as a complete, indexed file."""

from __future__ import annotations

from bench.record.outputs import add_force_arg, check_output_file
from bench.record.reader import open_log
from bench.record.recover import recover
from common.errors import RecordingError


def register(sub) -> None:
    p = sub.add_parser("recover", help="rewrite a truncated or damaged log as a complete, indexed MCAP file",
                       description="Copy every intact chunk, schema, channel, metadata record and attachment "
                                   "of a truncated or damaged log into a new complete, indexed MCAP "
                                   "file (damaged chunks are skipped and reported, duplicated chunks "
                                   "copied once), "
                                   "then check the result. The output is written to a temporary file and "
                                   "renamed when complete; an existing OUTPUT is refused unless --force.")
    p.add_argument("log", help="the damaged .mcap log")
    p.add_argument("-o", "--output", required=True, help="the recovered .mcap file to write")
    add_force_arg(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    if Path(args.output).resolve() == Path(args.log).resolve():
        raise RecordingError(f"recover: the output {args.output} is the input; choose another -o path")
    check_output_file(args.output, "recover output", force=args.force)
    res = recover(args.log, args.output)
    with open_log(args.output) as out:
        if not out.complete or out.message_count != res.messages:
            raise RecordingError(f"recover: the output {args.output} does not check out "
                                 f"({out.problem or f'{out.message_count} != {res.messages} messages'})")
    state = "was complete" if res.was_complete else "was damaged or truncated"
    detail = f": {res.problem})" if res.problem else ")"
    print(f"recovered {res.messages} messages, {res.metadata} metadata records and {res.attachments} "
          f"attachments into {args.output} (the source {state}{detail}")
    for d in res.dropped:
        print(f"dropped: {d}")
    return 0
