"""`bench view LOG`: stream a recorded log to Foxglove / Lichtblick over the live view."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser(
        "view", help="stream a recorded log over the Foxglove WebSocket live view",
        description="Serve a recorded MCAP log over the Foxglove WebSocket protocol (as `bench run --live` "
                    "serves a run: same topics, schemas and payloads), at a chosen speed, for viewers "
                    "without file support. Needs `pip install continuum-bench[live]`. See docs/live.md.")
    p.add_argument("log", metavar="LOG", help="MCAP log")
    p.add_argument("--live", nargs="?", const="", default="", metavar="HOST:PORT",
                   help="address to serve on (default 127.0.0.1:8765; another interface needs an explicit "
                        "host; port 0 picks a free port)")
    p.add_argument("--speed", type=float, default=1.0, help="playback speed (1 = real time, 0 = as fast "
                                                             "as possible; default 1)")
    p.add_argument("--wait", type=float, default=60.0, metavar="S",
                   help="wait up to S seconds for a viewer to subscribe before streaming (default 60)")
    p.set_defaults(func=run)


def run(args) -> int:
    import sys

    from bench.live.server import LiveServer, parse_address
    from bench.live.session import announce
    from bench.live.view import check_view, view_log

    host, port = parse_address(args.live)
    check_view(args.log, args.speed)   # a missing or unreadable log: an error before a server starts
    server = LiveServer(host, port)
    announce(server)
    try:
        n = view_log(args.log, server, speed=args.speed, wait_s=args.wait,
                     say=lambda s: print(s, file=sys.stderr, flush=True))
    finally:
        stats = server.close(stop_timeout_s=10.0)  # a reading viewer gets the end of the stream
    print(f"{args.log}: {n} messages streamed" + ("" if stats.viewed else " (no viewer subscribed)"))
    print(stats.summary(), file=sys.stderr)
    return 0
