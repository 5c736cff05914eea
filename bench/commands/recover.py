"""`bench recover LOG -o OUT`: rewrite a truncated log as a complete, indexed file."""

from __future__ import annotations

from bench.errors import RecordingError
from bench.record.reader import open_log
from bench.record.recover import recover


def register(sub) -> None:
    p = sub.add_parser("recover", help="rewrite a truncated log as a complete, indexed MCAP file",
                       description="Copy every complete chunk, schema, channel, metadata record and "
                                   "attachment of a (truncated) log into a new complete, indexed MCAP file, "
                                   "then check the result.")
    p.add_argument("log", help="the damaged .mcap log")
    p.add_argument("-o", "--output", required=True, help="the recovered .mcap file to write")
    p.set_defaults(func=run)


def run(args) -> int:
    res = recover(args.log, args.output)
    with open_log(args.output) as out:
        if not out.complete or out.message_count != res.messages:
            raise RecordingError(f"recover: the output {args.output} does not check out "
                                 f"({out.problem or f'{out.message_count} != {res.messages} messages'})")
    state = "was complete" if res.was_complete else "was truncated"
    detail = f": {res.problem})" if res.problem else ")"
    print(f"recovered {res.messages} messages, {res.metadata} metadata records and {res.attachments} "
          f"attachments into {args.output} (the source {state}{detail}")
    return 0
