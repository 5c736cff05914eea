"""The live view: a Foxglove WebSocket server fed from the recorder's own stream.

"Live and recorded views are one stream": a `LiveServer` is a recorder sink
(`Recorder.sinks`), so it sees every message the recorder writes, with the same topic,
schema (name, encoding, bytes) and payload bytes, and serves it with `foxglove-sdk`
(`foxglove.start_server`) behind a `bench.live.gateway.Gateway` on the public address, which
speaks both subprotocols (``foxglove.sdk.v1`` and the stock clients' ``foxglove.websocket.v1``,
same data) and counts what each client received. Timestamps are the log times, i.e. the bench
clock (virtual time in simulation).

The live path never slows or endangers the run: `write` (called by the recorder with its
lock held) only appends to a bounded queue and counts a drop when the queue is full; one
server thread creates the channels and hands the messages to the SDK, whose per-client
backlog (`backlog` messages) drops a slow client's oldest messages instead of blocking.
Every loss is counted: the live queue's drops, messages of a topic that was not advertised
before its first message (no client can have subscribed to it yet: `advertise` every topic
first), and per client the messages it was sent but never received (`LiveStats.clients`).
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from dataclasses import dataclass, field

from bench.live.gateway import ClientStats, Gateway, HandedLog
from common.errors import ConfigError

INSTALL_HINT = ("the live view needs the optional foxglove-sdk package: "
                "pip install 'continuum-bench[live]' (or pip install foxglove-sdk)")
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
_LOOPBACK = {"127.0.0.1", "localhost", "::1"}
_STOP = object()


def import_foxglove():
    """The foxglove-sdk module, or a ConfigError saying how to install it."""
    try:
        import foxglove
    except ImportError as exc:
        raise ConfigError(f"{INSTALL_HINT} ({exc})") from None
    return foxglove


def parse_address(text: str | None) -> tuple[str, int]:
    """`--live[=HOST:PORT]` → (host, port). None/"" → loopback, DEFAULT_PORT; "PORT" alone → loopback;
    "HOST:PORT" needs both parts (port 0 = an ephemeral port). IPv6: "[::1]:8765"."""
    if text is None or text == "":
        return DEFAULT_HOST, DEFAULT_PORT
    text = text.strip()
    host, port_s = DEFAULT_HOST, text
    if text.startswith("["):
        h, sep, rest = text[1:].partition("]")
        if not sep or not rest.startswith(":"):
            raise ConfigError(f"--live={text}: write an IPv6 address as [ADDR]:PORT, e.g. [::1]:8765")
        host, port_s = h, rest[1:]
    elif ":" in text:
        host, _, port_s = text.rpartition(":")
    if not host:
        raise ConfigError(f"--live={text}: the host is empty (use HOST:PORT, e.g. 127.0.0.1:8765)")
    try:
        port = int(port_s)
    except ValueError:
        raise ConfigError(f"--live={text}: the port {port_s!r} is not a number (use HOST:PORT, e.g. "
                          "127.0.0.1:8765; port 0 picks a free port)") from None
    if not 0 <= port <= 65535:
        raise ConfigError(f"--live={text}: the port must be 0..65535, got {port}")
    return host, port


@dataclass
class LiveStats:
    """What the live path did: messages offered by the recorder, handed to the server, dropped."""
    offered: int = 0
    sent: int = 0
    dropped: int = 0
    #: messages that created their channel (not advertised before): lost to every connected client
    unadvertised: int = 0
    unadvertised_topics: list[str] = field(default_factory=list)
    #: per client that subscribed: what it was sent and what it lost
    clients: list[ClientStats] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    #: a viewer subscribed to at least one channel (else nothing reached anyone: said so)
    viewed: bool = False

    @property
    def slow_clients(self) -> list[str]:
        """The clients that lost messages (they read too slowly: the server dropped their oldest)."""
        return [c.peer for c in self.clients if c.lost]

    @property
    def lost(self) -> int:
        """Every message some subscribed client did not get (queue drops, unadvertised, per client)."""
        return self.dropped + self.unadvertised + sum(c.lost for c in self.clients)

    def summary(self) -> str:
        if not self.viewed and not self.errors:
            return (f"live view: no viewer subscribed, so none of the {self.offered} messages reached one. "
                    "The recording is complete either way.")
        s = (f"live view: {self.sent} of {self.offered} messages served, {self.dropped} dropped "
             f"(live queue full)")
        if self.unadvertised:
            s += (f", {self.unadvertised} lost to the viewers (not advertised before their first message: "
                  f"{', '.join(self.unadvertised_topics[:5])})")
        for c in self.clients:
            s += f"; client {c.peer} ({c.subprotocol}) received {c.delivered} of {c.expected}"
            if c.lost:
                s += f" ({c.lost} lost: it read too slowly{', then stopped' if c.stalled else ''})"
        if self.errors:
            s += f"; errors: {'; '.join(self.errors[:3])}"
        return s + ". The recording is complete either way."


class _SdkLog(logging.Handler):
    """Keeps the SDK's error records in the stats (its 'outbox full' drops are counted by the gateway)."""

    def __init__(self, stats: LiveStats):
        super().__init__(logging.INFO)
        self.stats = stats

    def emit(self, record: logging.LogRecord) -> None:
        try:
            text = record.getMessage()
        except Exception:
            return
        if record.levelno >= logging.ERROR and len(self.stats.errors) < 10:
            self.stats.errors.append(f"server: {text}")


class _Listener:
    """foxglove ServerListener: counts the subscriptions (so a run can wait for its viewer)."""

    def __init__(self):
        self.subscribed = threading.Event()
        self.subscriptions = 0

    def on_subscribe(self, client, channel) -> None:
        self.subscriptions += 1
        self.subscribed.set()

    def on_unsubscribe(self, client, channel) -> None:
        self.subscriptions = max(0, self.subscriptions - 1)


#: /events kinds that are shown as a status message (a banner in Foxglove) as well
STATUS_EVENTS = {"prompt", "operator", "paused", "resumed", "abort", "fault"}


class LiveServer:
    """A Foxglove WebSocket server that serves the recorder's stream (see the module docstring).

    `host` other than loopback must be asked for explicitly (the caller passes it); `port` 0 picks
    a free port (`.port`). `queue_size` bounds the messages waiting for the server thread,
    `backlog` the messages the SDK buffers per client.
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *, name: str = "continuum-bench",
                 queue_size: int = 4096, backlog: int = 1024):
        fg = import_foxglove()
        self._fg = fg
        self.stats = LiveStats()
        self._ctx = fg.Context()
        self._log_handler = _SdkLog(self.stats)
        # the SDK logs through Python logging once enabled; its records stay out of the user's terminal
        # (a slow client's "outbox full" is counted, errors are kept in the stats)
        self._sdk_log = logging.getLogger("foxglove")
        self._sdk_log.propagate = False
        if not any(isinstance(h, logging.NullHandler) for h in self._sdk_log.handlers):
            self._sdk_log.addHandler(logging.NullHandler())  # after close too: never the last-resort stderr
        self._sdk_log.setLevel(logging.INFO)
        self._sdk_log.addHandler(self._log_handler)
        fg.set_log_level("INFO")
        self._listener = _Listener()
        self._handed = HandedLog()
        try:
            # the SDK on a private loopback port; the gateway on the address asked for
            self.server = fg.start_server(name=name, host="127.0.0.1", port=0, context=self._ctx,
                                          message_backlog_size=backlog, server_listener=self._listener)
        except Exception as exc:
            self._sdk_log.removeHandler(self._log_handler)
            raise ConfigError(f"--live: cannot start the Foxglove server ({exc})") from None
        try:
            self.gateway = Gateway(host, port, ("127.0.0.1", self.server.port), handed=self._handed.handed,
                                   index_of=self._handed.index_of)
        except OSError as exc:  # address in use, no such interface, ...
            self.server.stop()
            self._sdk_log.removeHandler(self._log_handler)
            raise ConfigError(f"--live: cannot serve on {host}:{port} ({exc}); choose another port "
                              "(--live=127.0.0.1:0 picks a free one)") from None
        self.host = host
        self.port = self.gateway.port
        self.backlog_size = backlog
        self._channels: dict[str, object] = {}
        self.queue_size = queue_size
        self._queue: queue.Queue = queue.Queue(maxsize=queue_size)
        self._closed = False
        self._thread = threading.Thread(target=self._serve, name="live-server", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    @property
    def loopback(self) -> bool:
        return self.host in _LOOPBACK

    # -- the sink interface (called by the recorder with its lock held: never blocks) ------------
    def write(self, topic: str, schema_name: str, schema_encoding: str, schema_data: bytes,
              message_encoding: str, t_ns: int, data: bytes) -> None:
        self.stats.offered += 1
        if self._closed:
            self.stats.dropped += 1
            return
        try:
            self._queue.put_nowait((topic, schema_name, schema_encoding, schema_data, message_encoding,
                                    t_ns, data))
        except queue.Full:
            self.stats.dropped += 1

    def advertise(self, topic: str, schema_name: str, schema_encoding: str, schema_data: bytes,
                  message_encoding: str) -> None:
        """Advertise a channel before its first message (clients can subscribe from the start)."""
        self._queue.put((topic, schema_name, schema_encoding, schema_data, message_encoding, None, None))

    # -- the server thread ---------------------------------------------------------------------
    def _channel(self, topic, schema_name, schema_encoding, schema_data, message_encoding, first=None):
        ch = self._channels.get(topic)
        if ch is None:
            if first is not None and self.gateway.connections:
                # created by its first message: no connected client can have subscribed to it
                self.stats.unadvertised += 1
                if topic not in self.stats.unadvertised_topics:
                    self.stats.unadvertised_topics.append(topic)
            schema = self._fg.Schema(name=schema_name, encoding=schema_encoding, data=schema_data)
            ch = self._fg.Channel(topic, schema=schema, message_encoding=message_encoding, context=self._ctx)
            self._channels[topic] = ch
        return ch

    def _serve(self) -> None:
        while True:
            item = self._queue.get()
            if item is _STOP:
                return
            topic, sname, senc, sdata, menc, t_ns, data = item
            try:
                ch = self._channel(topic, sname, senc, sdata, menc, first=data)
                if data is not None:
                    self._handed.add(topic, t_ns)
                    ch.log(data, log_time=t_ns)
                    self.stats.sent += 1
                    if topic in ("/events", "/faults"):
                        self._status(topic, data)
            except Exception as exc:  # keep serving the other topics
                if len(self.stats.errors) < 10:
                    self.stats.errors.append(f"{topic}: {type(exc).__name__}: {exc}")

    def _status(self, topic: str, data: bytes) -> None:
        """Operator prompts, pauses and faults also as a server status message (a banner)."""
        import json

        try:
            msg = json.loads(data)
        except ValueError:
            return
        if topic == "/faults":
            text, level = f"FAULT {msg.get('kind')}: {msg.get('message')}", self._fg.StatusLevel.Error
        elif msg.get("kind") in STATUS_EVENTS:
            text = str(msg.get("message") or msg.get("text") or msg.get("kind"))
            if msg.get("kind") == "prompt" and msg.get("automated") is False:
                text = f"operator: {text} (done)"
            elif msg.get("kind") == "operator":
                text = f"operator: {text}"
            level = self._fg.StatusLevel.Info
        else:
            return
        self.server.publish_status(text, level, id="bench-operator")

    def wait_for_subscriber(self, timeout_s: float, settle_s: float = 0.0) -> bool:
        """Block (wall time, at most timeout_s) until a client subscribed to a channel; then, with
        `settle_s`, until its subscriptions stop coming for settle_s (a viewer subscribes to several
        channels one after the other)."""
        if not self._listener.subscribed.wait(timeout_s):
            return False
        end = time.monotonic() + timeout_s
        seen = -1
        while settle_s > 0 and seen != self._listener.subscriptions and time.monotonic() < end:
            seen = self._listener.subscriptions
            time.sleep(settle_s)
        return True

    def backlog(self) -> int:
        """Messages waiting for the server thread."""
        return self._queue.qsize()

    def pending(self, stall_s: float = 5.0) -> int:
        """Messages not yet received by the slowest reading client, queued ones included (flow control
        for an unpaced sender; a client that stopped reading for `stall_s` is no longer waited for)."""
        return self._queue.qsize() + self.gateway.pending(stall_s)

    def drain(self, timeout_s: float = 5.0) -> None:
        """Wait (wall time, bounded) until the queued messages are handed to the server."""
        end = time.monotonic() + timeout_s
        while not self._queue.empty() and time.monotonic() < end:
            time.sleep(0.005)

    def close(self, stop_timeout_s: float = 2.0) -> LiveStats:
        """Stop serving and return the stats of the run. The queued messages are handed over; then
        each client has up to `stop_timeout_s` in all to read what was sent to it and answer the
        closing handshake (one that stopped reading is cut off after that)."""
        if not self._closed:
            self._closed = True
            end = time.monotonic() + stop_timeout_s
            try:
                self._queue.put(_STOP, timeout=5)
            except queue.Full:
                pass
            self._thread.join(timeout=5)
            while self.gateway.pending(stall_s=0.5) and time.monotonic() < end:
                time.sleep(0.01)  # what the server holds reaches the clients that keep reading
            # the SDK's stop waits for every client's closing handshake, which a stalled client
            # never completes: stop in the background and give it a bounded time
            stopper = threading.Thread(target=self.server.stop, name="live-server-stop", daemon=True)
            stopper.start()
            stopper.join(timeout=max(0.0, end - time.monotonic()))
            self.gateway.close(grace_s=max(0.0, end - time.monotonic()))
            self.stats.clients = self.gateway.clients()
            self._sdk_log.removeHandler(self._log_handler)
            self.stats.viewed = self._listener.subscribed.is_set()
        return self.stats

    def __enter__(self) -> LiveServer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
