"""The `--live` options of `bench run` / `bench demo` and their session (start, announce, report)."""

from __future__ import annotations

import sys

from bench.live.server import DEFAULT_HOST, DEFAULT_PORT, LiveServer, parse_address
from bench.live.session import Pacer, announce, live_recorder_factory
from common.errors import ConfigError


def add_live_arguments(p) -> None:
    """--live[=HOST:PORT], --live-rate, --live-wait on a subparser."""
    p.add_argument("--live", nargs="?", const="", default=None, metavar="HOST:PORT",
                   help=f"serve the run live over the Foxglove WebSocket protocol (default "
                        f"{DEFAULT_HOST}:{DEFAULT_PORT}, loopback only; another interface needs an "
                        "explicit host, port 0 picks a free port; needs `pip install continuum-bench[live]`)")
    p.add_argument("--live-rate", type=float, default=None, metavar="RATE",
                   help="with --live: pace the bench clock to RATE x wall time (1.0 = real time; default: "
                        "as fast as it runs)")
    p.add_argument("--live-wait", type=float, default=0.0, metavar="S",
                   help="with --live: wait up to S seconds (wall time) for a viewer to subscribe before "
                        "the run starts (default 0)")


class LiveSession:
    """The server of one command (`open_live(args)`): `factory` is the run's recorder_factory,
    `subscribers` what the run's bus gets (the `Pacer` of --live-rate)."""

    def __init__(self, server: LiveServer, rate: float | None, wait_s: float):
        self.server = server
        self.factory = live_recorder_factory(server, wait_s=wait_s)
        self.subscribers = [Pacer(rate)] if rate else []

    def close(self) -> None:
        stats = self.server.close()
        print(stats.summary(), file=sys.stderr, flush=True)


def open_live(args) -> LiveSession | None:
    """The live session asked for by the arguments, or None without --live (a ConfigError, exit 2,
    for a bad address, rate or a missing foxglove-sdk)."""
    if getattr(args, "live", None) is None:
        if getattr(args, "live_rate", None) is not None:
            raise ConfigError("--live-rate needs --live")
        return None
    host, port = parse_address(args.live)
    rate = args.live_rate
    if rate is not None and not (rate > 0 and rate < float("inf")):
        raise ConfigError(f"--live-rate must be a positive number (1.0 = real time), got {rate}")
    wait = args.live_wait or 0.0
    if not wait >= 0:
        raise ConfigError(f"--live-wait must be >= 0 seconds, got {wait}")
    server = LiveServer(host, port)
    announce(server)
    return LiveSession(server, rate, wait)
