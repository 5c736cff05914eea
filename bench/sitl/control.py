"""The served bench's control channel: JSON lines over TCP, loopback only.

It is the operator channel of `drivers.operator` (ops ``operator`` and ``mount``, what the
hardware backend asks for when the config has ``[operator] channel``) plus the served bench's
own ops, which `bench sim` sends:

| op | fields | does |
|---|---|---|
| `operator` | `action`, `kwargs`, `text` | an operator step on the plant (`action` null: acknowledged) |
| `mount` | `fixture` (null: none) | mounts a fixture |
| `fault` | `kind` + the kind's options | arms a fault (`bench sim fault --help` lists the kinds) |
| `clear_faults` | - | ends every armed fault |
| `estop` | `source` | presses the e-stop (an ESTOP frame on every bus) |
| `status` | - | what is served, counters, armed faults |
| `events` | `since` | the served bench's events from index `since` (watchdog stops, faults, ...) |
| `truth` | - | the plant's truth |
| `stop` | - | stops serving |

Each request runs on the served bench's loop thread (`ServedBench.call`), between two ticks.
"""

from __future__ import annotations

import ipaddress
import json
import socket
import socketserver
import threading
from collections.abc import Callable
from typing import Any

from common.errors import ConfigError


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class ControlServer:
    """Listens on (host, port) — loopback only — and answers each request with `handle(request)`."""

    def __init__(self, host: str, port: int, handle: Callable[[dict[str, Any]], Any]):
        if not is_loopback(host):
            raise ConfigError(f"[operator] channel {host}:{port}: the served bench's control channel listens "
                              "on loopback only (127.0.0.1, ::1 or localhost): anyone who reaches it can "
                              "move the simulated bench and inject faults")
        server = self

        class Handler(socketserver.StreamRequestHandler):
            def handle(self) -> None:
                line = self.rfile.readline(1 << 20)
                if not line:
                    return
                try:
                    req = json.loads(line)
                    if not isinstance(req, dict) or not isinstance(req.get("op"), str):
                        raise ValueError("a request is a JSON object with an 'op'")
                    answer = {"ok": True, "result": server.handle(req)}
                except (ValueError, TypeError, KeyError) as exc:
                    answer = {"ok": False, "error": f"bad request: {exc}"}
                except Exception as exc:  # noqa: BLE001 - every failure is an answer, never a dead server
                    answer = {"ok": False, "error": str(exc) or type(exc).__name__}
                self.wfile.write(json.dumps(answer, default=str).encode() + b"\n")

        family = socket.AF_INET6 if ":" in host else socket.AF_INET

        class Server(socketserver.ThreadingTCPServer):
            address_family = family
            allow_reuse_address = True
            daemon_threads = True

        self.handle = handle
        try:
            self.server = Server((host, port), Handler)
        except OSError as exc:
            raise ConfigError(f"[operator] channel {host}:{port}: cannot listen there ({exc}); another "
                              "`bench sim serve` may be running, or choose another port") from None
        address, port = self.server.server_address[:2]
        self.host: str = address.decode() if isinstance(address, bytes | bytearray) else address  # AF_INET
        self.port: int = int(port)
        self._thread = threading.Thread(target=self.server.serve_forever, name="sitl-control", daemon=True)
        self._thread.start()

    @property
    def address(self) -> str:
        return f"[{self.host}]:{self.port}" if ":" in str(self.host) else f"{self.host}:{self.port}"

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()
