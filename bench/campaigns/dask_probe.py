"""Is a Dask scheduler listening at --dask ADDRESS? Asked before `distributed.Client` is made.

A Dask scheduler greets every TCP connection at once with its handshake: an 8-byte message length
(little-endian), the frames of that message, the first a msgpack map with ``python`` and
``pickle-protocol`` (distributed/comm/tcp.py, comm/core.py). Whatever else listens there is told
apart in a bounded time, and named, instead of handing it to the client: an HTTP server waits for a
request (the client would wait with it: 600 s seen), another service answers text or bytes whose
"length" makes the client allocate exabytes. `probe(address)` raises a ConfigError (exit 2) saying
what answered; only a Dask handshake passes.
"""

from __future__ import annotations

import socket
import struct
from urllib.parse import urlsplit

from common.errors import ConfigError

#: how long the scheduler has to greet (it does at once) and the longest greeting believed
GREETING_S = 10.0   # a loaded machine's scheduler greets late; the hang it prevents was 600 s
MAX_GREETING_BYTES = 1 << 20
_HOW = "start one with `dask scheduler` (it listens on 8786; 8787 is its dashboard) and workers with " \
       "`dask worker ADDRESS`"


def _printable(data: bytes, n: int = 60) -> str:
    text = data[:n].decode("latin-1")
    return "".join(c if c.isprintable() else "." for c in text).strip()


def _recv_exactly(s: socket.socket, n: int) -> bytes:
    out = b""
    while len(out) < n:
        chunk = s.recv(n - len(out))
        if not chunk:
            break
        out += chunk
    return out


def _what_answers_http(s: socket.socket) -> str | None:
    """After a silent greeting: ask as a web browser would; the status line if it is a web server."""
    try:
        s.sendall(b"HEAD / HTTP/1.0\r\nHost: bench\r\n\r\n")
        s.settimeout(2.0)
        reply = s.recv(200)
    except OSError:
        return None
    if reply.startswith(b"HTTP/"):
        return _printable(reply.split(b"\r\n", 1)[0])
    return None


def probe(address: str, *, timeout_s: float = GREETING_S) -> None:
    """ConfigError unless a Dask scheduler greets at `address` (tcp://HOST:PORT; other schemes, e.g.
    tls://, are left to the client)."""
    u = urlsplit(address if "://" in address else f"tcp://{address}")
    if u.scheme != "tcp":
        return
    if not u.hostname or not u.port:
        raise ConfigError(f"--dask {address}: expected tcp://HOST:PORT (e.g. tcp://10.0.0.5:8786)")
    where = f"--dask {address}"
    try:
        s = socket.create_connection((u.hostname, u.port), timeout=timeout_s)
    except OSError as exc:
        raise ConfigError(f"{where}: cannot reach the Dask scheduler ({exc}); {_HOW}") from None
    with s:
        s.settimeout(timeout_s)
        try:
            head = _recv_exactly(s, 8)
        except TimeoutError:
            web = _what_answers_http(s)
            what = (f"a web server answered ({web})" if web
                    else f"the service there sent nothing in {timeout_s:g} s")
            raise ConfigError(f"{where}: not a Dask scheduler: {what}; {_HOW}") from None
        except OSError as exc:
            raise ConfigError(f"{where}: the connection failed ({exc}); {_HOW}") from None
        if len(head) < 8:
            raise ConfigError(f"{where}: not a Dask scheduler: the service there closed the connection"
                              + (f" after {_printable(head)!r}" if head else "") + f"; {_HOW}")
        if all(32 <= b < 127 or b in b"\r\n\t" for b in head):   # a text protocol's banner
            try:
                s.settimeout(0.5)
                head += s.recv(120)
            except OSError:
                pass
            line = _printable(head.split(b"\n", 1)[0].rstrip(b"\r"), 80)
            raise ConfigError(f"{where}: not a Dask scheduler: the service there answered {line!r}; {_HOW}")
        (n,) = struct.unpack("<Q", head)
        if not 0 < n <= MAX_GREETING_BYTES:
            raise ConfigError(f"{where}: not a Dask scheduler: the service there answered "
                              f"{_printable(head)!r}... (read as Dask's protocol: a message of {n} bytes); "
                              f"{_HOW}")
        try:
            body = _recv_exactly(s, n)
        except OSError as exc:
            raise ConfigError(f"{where}: not a Dask scheduler: its greeting stopped ({exc}); "
                              f"{_HOW}") from None
    if not _is_handshake(body):
        raise ConfigError(f"{where}: not a Dask scheduler: the service there answered bytes that are not a "
                          f"Dask handshake ({_printable(head + body)!r}); {_HOW}")


def _is_handshake(body: bytes) -> bool:
    """The frames of a Dask handshake: a msgpack map naming the peer's python and pickle protocol."""
    try:
        import msgpack
        from distributed.protocol.utils import unpack_frames

        frames, _ = unpack_frames(body, partial=True)
        msg = msgpack.loads(frames[0], raw=False)
    except Exception:  # noqa: BLE001 - anything unparsable is simply not Dask
        return False
    return isinstance(msg, dict) and "python" in msg and "pickle-protocol" in msg
