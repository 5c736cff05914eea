"""`bench view LOG`: stream a recorded log over the live view at a chosen speed.

The log's own channels (topic, schema name, encoding and bytes) and payloads are served, with
their log times, exactly as the live run served them; pacing follows the log times. Every
channel is advertised before the first message. Unpaced (`speed=0`) the stream waits for its
slowest reading client (`LiveServer.pending`), so a client that keeps reading gets every
message; one that stops reading for a few seconds is no longer waited for, and what it lost is
counted and reported.
"""

from __future__ import annotations

import time
from pathlib import Path

from common.errors import ConfigError


def _messages(path: Path):
    """(topic, schema name, schema encoding, schema data, message encoding, log time ns, data)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
            yield (channel.topic, schema.name if schema else "", schema.encoding if schema else "",
                   schema.data if schema else b"", channel.message_encoding, message.log_time, message.data)


def check_view(path, speed: float = 1.0) -> Path:
    """What `view_log` needs, checked before a server is started: a readable log with messages and
    a speed >= 0; ConfigError otherwise."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such log")
    if not speed >= 0:
        raise ConfigError(f"--speed must be >= 0 (1 = real time, 0 = as fast as possible), got {speed}")
    try:
        first = next(_messages(path), None)
    except Exception as exc:
        raise ConfigError(f"{path}: not a readable MCAP log ({exc}); try `bench recover {path} -o OUT`"
                          ) from None
    if first is None:
        raise ConfigError(f"{path}: the log has no messages")
    return path


def view_log(path, server, *, speed: float = 1.0, wait_s: float = 0.0, stall_s: float = 5.0,
             say=print) -> int:
    """Serve the messages of `path` on `server` (a LiveServer); `speed` x real time (0: as fast as
    the slowest reading client takes them; one that read nothing for `stall_s` is no longer waited
    for). Returns the number of messages served."""
    path = check_view(path, speed)
    # advertise every channel first so a viewer can subscribe before the stream starts
    seen = set()
    for m in _messages(path):
        if m[0] not in seen:
            seen.add(m[0])
            server.advertise(*m[:5])
    if wait_s > 0:
        say(f"view: waiting up to {wait_s:g} s for a viewer to subscribe ...")
        if not server.wait_for_subscriber(wait_s, settle_s=0.3):
            say("view: no viewer subscribed; streaming anyway")
    t0_log, t0_wall, n = None, time.monotonic(), 0
    try:
        for m in _messages(path):
            t_ns = m[5]
            if t0_log is None:
                t0_log = t_ns
            if speed > 0:
                ahead = t0_wall + (t_ns - t0_log) / 1e9 / speed - time.monotonic()
                if ahead > 0.002:
                    time.sleep(ahead)
            else:  # as fast as the slowest reading client takes them (its backlog never overflows)
                while server.pending(stall_s) > server.backlog_size // 2:
                    time.sleep(0.001)
            server.write(*m)
            n += 1
    except Exception as exc:
        raise ConfigError(f"{path}: reading stopped after {n} messages ({exc}); the log may be truncated: "
                          f"`bench recover {path} -o OUT`") from None
    server.drain()
    return n
