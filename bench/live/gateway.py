"""The live view's public socket: both Foxglove subprotocols, delivery counted per client.

foxglove-sdk 0.30 accepts only the WebSocket subprotocol ``foxglove.sdk.v1``; the stock
``@foxglove/ws-protocol`` client (and Lichtblick before its SDK support) offers only
``foxglove.websocket.v1`` and gets HTTP 400. The two are the same protocol under two names
(Foxglove's own statement, repeated in Lichtblick's PR #819), so the `Gateway` listens on the
address the user asked for and relays every connection to the SDK's server on a loopback
port: in the opening handshake it names the subprotocol the SDK knows and answers the client
with the one it asked for; after that the bytes pass unchanged both ways (same data for both).

While relaying it reads the WebSocket frame headers (never changing a byte): the channels the
server advertised, the client's subscriptions and every message frame delivered. That gives,
per client, the messages it was sent and the ones it lost (the SDK drops a slow client's
oldest messages without saying how many), and lets an unpaced sender (`bench view --speed 0`)
wait for its slowest client instead of overflowing it (`pending`).
"""

from __future__ import annotations

import json
import socket
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

SDK_SUBPROTOCOL = "foxglove.sdk.v1"
LEGACY_SUBPROTOCOL = "foxglove.websocket.v1"
SUBPROTOCOLS = (SDK_SUBPROTOCOL, LEGACY_SUBPROTOCOL)
_SDK = SDK_SUBPROTOCOL.encode()
_HEADER_LIMIT = 64 * 1024
_HANDSHAKE_TIMEOUT_S = 10.0
_CHUNK = 256 * 1024


def _header(b) -> tuple[int, int, bytes, int] | None:
    """(opcode, payload length, mask key, header size) of the frame header at the start of `b`."""
    if len(b) < 2:
        return None
    opcode, masked, length, used = b[0] & 0x0F, b[1] & 0x80, b[1] & 0x7F, 2
    if length == 126:
        if len(b) < 4:
            return None
        length, used = struct.unpack_from(">H", b, 2)[0], 4
    elif length == 127:
        if len(b) < 10:
            return None
        length, used = struct.unpack_from(">Q", b, 2)[0], 10
    mask = b""
    if masked:
        if len(b) < used + 4:
            return None
        mask, used = bytes(b[used:used + 4]), used + 4
    return opcode, length, mask, used


class _Frames:
    """Incremental WebSocket frame reader (RFC 6455 §5.2) that only looks: `feed(data)` returns the
    complete frames as (opcode, payload head) — text frames whole, others their first `keep` bytes."""

    def __init__(self, masked: bool, keep: int = 13):
        self.masked, self.keep = masked, keep
        self._buf = b""  # a frame header split over two reads
        self._remaining = 0  # payload bytes of the current frame still to come
        self._opcode = 0
        self._head = bytearray()
        self._want = 0  # payload bytes to keep from the current frame
        self._mask = b""

    def feed(self, data: bytes) -> list[tuple[int, bytes]]:
        out: list[tuple[int, bytes]] = []
        view, pos, n = memoryview(data), 0, len(data)
        while pos < n:
            if self._remaining:
                take = min(self._remaining, n - pos)
                keep = min(take, self._want - len(self._head))
                if keep > 0:
                    self._head += view[pos:pos + keep]
                pos += take
                self._remaining -= take
                if not self._remaining:
                    out.append(self._finish())
                continue
            if self._buf:
                more = bytes(view[pos:pos + 14])
                header = _header(self._buf + more)
                if header is None:
                    self._buf += more
                    return out
                pos += header[3] - len(self._buf)
                self._buf = b""
            else:
                header = _header(view[pos:pos + 14])
                if header is None:
                    self._buf = bytes(view[pos:])
                    return out
                pos += header[3]
            opcode, length, mask, _ = header
            self._opcode, self._mask, self._remaining = opcode, mask, length
            self._want = length if opcode in (0x0, 0x1, 0x8) else min(length, self.keep)
            if not length:
                out.append(self._finish())
        return out

    def _finish(self) -> tuple[int, bytes]:
        head = bytes(self._head)
        if self._mask:
            m = self._mask
            head = bytes(c ^ m[i % 4] for i, c in enumerate(head))
        self._head = bytearray()
        return self._opcode, head


@dataclass
class _Subscription:
    channel: int
    topic: str | None
    forwarded_at: int  # messages handed on the topic when the subscribe was relayed
    start: int | None = None  # index of the first message delivered on it
    delivered: int = 0
    ended_at: int | None = None  # messages handed when it was unsubscribed


@dataclass
class ClientStats:
    """What one client was served: `delivered` of `expected` messages since it subscribed."""
    peer: str
    subprotocol: str
    delivered: int = 0
    expected: int = 0
    stalled: bool = False

    @property
    def lost(self) -> int:
        return max(0, self.expected - self.delivered)


@dataclass
class _Counts:
    handed: Callable[[str], int]
    index_of: Callable[[str, int, int], int | None]


class Connection:
    """One relayed client connection (see the module docstring)."""

    def __init__(self, client: socket.socket, peer: str, upstream: tuple[str, int], counts: _Counts):
        self.client, self.peer, self._upstream_addr, self._counts = client, peer, upstream, counts
        self.upstream: socket.socket | None = None
        self.subprotocol = ""
        self.channels: dict[int, str] = {}
        self.subs: dict[int, _Subscription] = {}
        self.ended: list[_Subscription] = []
        self.last_progress = time.monotonic()
        self.stalled = False
        self.closed = threading.Event()
        self._lock = threading.Lock()
        threading.Thread(target=self._run, name=f"live-gateway-{peer}", daemon=True).start()

    # -- accounting ------------------------------------------------------------------------------
    def _expected(self, s: _Subscription) -> int:
        if s.topic is None:
            return s.delivered
        end = s.ended_at if s.ended_at is not None else self._counts.handed(s.topic)
        start = s.start if s.start is not None else s.forwarded_at
        return max(s.delivered, end - start)

    def pending(self) -> int:
        """Messages handed to the server on this client's subscriptions and not yet relayed to it."""
        with self._lock:
            return sum(self._expected(s) - s.delivered for s in self.subs.values())

    def stats(self) -> ClientStats:
        with self._lock:
            every = [*self.ended, *self.subs.values()]
            return ClientStats(self.peer, self.subprotocol, sum(s.delivered for s in every),
                               sum(self._expected(s) for s in every), self.stalled)

    # -- relaying --------------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            if self._handshake():
                t = threading.Thread(target=self._pump_up, name=f"live-gateway-up-{self.peer}", daemon=True)
                t.start()
                self._pump_down()
                # the server ended the connection (after its closing handshake): the client gets
                # everything relayed so far, then the end; it closes its side when it has read it
                self.client.shutdown(socket.SHUT_WR)
                t.join()
        except OSError:
            pass
        finally:
            self.close()

    def _read_header(self, sock: socket.socket) -> tuple[bytes, bytes] | None:
        sock.settimeout(_HANDSHAKE_TIMEOUT_S)
        data = b""
        while b"\r\n\r\n" not in data:
            chunk = sock.recv(4096)
            if not chunk or len(data) > _HEADER_LIMIT:
                return None
            data += chunk
        sock.settimeout(None)
        head, _, rest = data.partition(b"\r\n\r\n")
        return head, rest

    def _handshake(self) -> bool:
        got = self._read_header(self.client)
        if got is None:
            return False
        head, rest = got
        lines = head.split(b"\r\n")
        asked: list[str] = []
        out = [lines[0]]
        for line in lines[1:]:
            name, _, value = line.partition(b":")
            key = name.strip().lower()
            if key == b"sec-websocket-protocol":
                asked += [v.strip() for v in value.decode("latin-1").split(",") if v.strip()]
                continue
            if key == b"sec-websocket-extensions":
                continue  # frames stay uncompressed, so they can be read (the SDK negotiates none)
            out.append(line)
        # the SDK's name for the protocol when the client offered either name; anything else as asked
        self.subprotocol = next((p for p in SUBPROTOCOLS if p in asked), ",".join(asked))
        if asked:
            offer = SDK_SUBPROTOCOL if self.subprotocol in SUBPROTOCOLS else ", ".join(asked)
            out.append(b"Sec-WebSocket-Protocol: " + offer.encode("latin-1"))
        up = socket.create_connection(self._upstream_addr, timeout=_HANDSHAKE_TIMEOUT_S)
        up.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.upstream = up
        up.sendall(b"\r\n".join(out) + b"\r\n\r\n" + rest)
        got = self._read_header(up)
        if got is None:
            return False
        head, rest = got
        if self.subprotocol == LEGACY_SUBPROTOCOL:
            lines = head.split(b"\r\n")
            for i, line in enumerate(lines):
                name, _, value = line.partition(b":")
                if name.strip().lower() == b"sec-websocket-protocol" and value.strip() == _SDK:
                    lines[i] = name + b": " + LEGACY_SUBPROTOCOL.encode()
            head = b"\r\n".join(lines)
        self.client.sendall(head + b"\r\n\r\n")
        if not head.split(b"\r\n", 1)[0].split(b" ")[1:2] == [b"101"]:
            self.client.sendall(rest)
            return False
        self._down = _Frames(masked=False)
        self._up = _Frames(masked=True, keep=0)
        if rest:
            self._relay_down(rest)
        return True

    def _relay_down(self, data: bytes) -> None:
        for opcode, head in self._down.feed(data):
            if opcode == 0x2 and len(head) >= 13 and head[0] == 0x01:
                sub_id, t_ns = struct.unpack_from("<IQ", head, 1)
                self._delivered(sub_id, t_ns)
            elif opcode == 0x1:
                self._server_text(head)
        self.client.sendall(data)

    def _pump_down(self) -> None:
        assert self.upstream is not None
        while True:
            data = self.upstream.recv(_CHUNK)
            if not data:
                return
            self._relay_down(data)

    def _pump_up(self) -> None:
        assert self.upstream is not None
        try:
            while True:
                data = self.client.recv(_CHUNK)
                if not data:
                    break
                for opcode, head in self._up.feed(data):
                    if opcode == 0x1:
                        self._client_text(head)
                try:
                    self.upstream.sendall(data)
                except OSError:  # the server has gone; keep reading until the client closes
                    pass
        except OSError:
            pass

    def _server_text(self, payload: bytes) -> None:
        try:
            msg = json.loads(payload)
        except ValueError:
            return
        if msg.get("op") == "advertise":
            with self._lock:
                for ch in msg.get("channels", []):
                    self.channels[int(ch["id"])] = str(ch.get("topic"))
        elif msg.get("op") == "unadvertise":
            with self._lock:
                for cid in msg.get("channelIds", []):
                    self.channels.pop(int(cid), None)

    def _client_text(self, payload: bytes) -> None:
        try:
            msg = json.loads(payload)
        except ValueError:
            return
        with self._lock:
            if msg.get("op") == "subscribe":
                for s in msg.get("subscriptions", []):
                    cid = int(s["channelId"])
                    topic = self.channels.get(cid)
                    at = self._counts.handed(topic) if topic is not None else 0
                    self.subs[int(s["id"])] = _Subscription(cid, topic, at)
            elif msg.get("op") == "unsubscribe":
                for sid in msg.get("subscriptionIds", []):
                    s = self.subs.pop(int(sid), None)
                    if s is not None:
                        s.ended_at = self._counts.handed(s.topic) if s.topic is not None else 0
                        self.ended.append(s)

    def _delivered(self, sub_id: int, t_ns: int) -> None:
        with self._lock:
            s = self.subs.get(sub_id)
            if s is None:
                return
            if s.start is None and s.topic is not None:
                i = self._counts.index_of(s.topic, t_ns, s.forwarded_at)
                s.start = i if i is not None else s.forwarded_at
            s.delivered += 1
            self.last_progress = time.monotonic()

    def close(self) -> None:
        """End the connection now (both sockets)."""
        if self.closed.is_set():
            return
        self.closed.set()
        for sock in (self.client, self.upstream):
            if sock is None:
                continue
            try:
                sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            sock.close()


class Gateway:
    """Listens on (host, port) and relays each client to the SDK server at `upstream`.

    `handed(topic)` is the number of messages the server has handed to the SDK on a topic and
    `index_of(topic, log_time_ns, min_index)` the index of a handed message (so a client's
    first delivered message fixes where its subscription started).
    """

    def __init__(self, host: str, port: int, upstream: tuple[str, int], *, handed: Callable[[str], int],
                 index_of: Callable[[str, int, int], int | None]):
        self._counts = _Counts(handed, index_of)
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self._sock = socket.create_server((host, port), family=family, reuse_port=False)
        self.port = self._sock.getsockname()[1]
        self.upstream = upstream
        self.connections: list[Connection] = []
        self._closed = False
        self._thread = threading.Thread(target=self._accept, name="live-gateway", daemon=True)
        self._thread.start()

    def _accept(self) -> None:
        while not self._closed:
            try:
                client, addr = self._sock.accept()
            except OSError:
                return
            client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            peer = f"[{addr[0]}]:{addr[1]}" if ":" in addr[0] else f"{addr[0]}:{addr[1]}"
            self.connections.append(Connection(client, peer, self.upstream, self._counts))

    def pending(self, stall_s: float = 5.0) -> int:
        """The most messages any open, non-stalled client has yet to receive; a client that received
        nothing for `stall_s` while messages waited for it is marked stalled and no longer waited for."""
        worst, now = 0, time.monotonic()
        for c in self.connections:
            if c.closed.is_set() or c.stalled:
                continue
            n = c.pending()
            if n and now - c.last_progress > stall_s:
                c.stalled = True
                continue
            if not n:
                c.last_progress = now
            worst = max(worst, n)
        return worst

    def clients(self) -> list[ClientStats]:
        """Per client that subscribed to something: what it was sent and lost."""
        out = []
        for c in self.connections:
            st = c.stats()
            st.stalled = c.stalled
            if c.subs or c.ended:
                out.append(st)
        return out

    def close(self, grace_s: float = 0.0) -> None:
        """Stop accepting; give the connections up to `grace_s` to end by themselves (a client that
        keeps reading gets what was relayed to it), then end the others."""
        self._closed = True
        try:
            self._sock.close()
        except OSError:
            pass
        end = time.monotonic() + grace_s
        for c in self.connections:
            c.closed.wait(max(0.0, end - time.monotonic()))
            c.close()


@dataclass
class HandedLog:
    """Per topic: how many messages were handed to the SDK and the log times of the recent ones."""
    keep: int = 8192
    counts: dict[str, int] = field(default_factory=dict)
    recent: dict[str, list[tuple[int, int]]] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def add(self, topic: str, t_ns: int) -> None:
        with self.lock:
            i = self.counts.get(topic, 0)
            self.counts[topic] = i + 1
            ring = self.recent.setdefault(topic, [])
            ring.append((i, t_ns))
            if len(ring) > 2 * self.keep:
                del ring[:self.keep]

    def handed(self, topic: str) -> int:
        with self.lock:
            return self.counts.get(topic, 0)

    def index_of(self, topic: str, t_ns: int, min_index: int) -> int | None:
        with self.lock:
            for i, t in self.recent.get(topic, ()):
                if i >= min_index and t == t_ns:
                    return i
        return None
