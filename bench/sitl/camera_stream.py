"""The served bench's camera: MJPEG over HTTP, which `cv2.VideoCapture("http://...")` opens.

``GET <path>`` (the path of the config's ``[camera] source`` URL) streams
``multipart/x-mixed-replace`` JPEG parts, the format of IP cameras and of FFmpeg's ``mpjpeg``
demuxer; ``GET /calibration.json`` is the calibration of the served camera (made from rendered
checkerboard views, as an operator would, `bench.backends.simcal`); ``GET /`` says what is served.

Frames are taken at the camera's ``fps`` of served-bench time while a client watches: the loop
thread takes a `snapshot` of the plant (cheap) when a frame is due; a render thread draws it
(`drivers.sim.camera.MarkerStream`), encodes the JPEG and hands it to every client. A snapshot
taken while the previous one is still being drawn replaces it (counted as skipped: the stream
runs at what the machine can render); a client that reads slower than the stream gets the latest
frame when it is ready for one (counted per client as dropped), never an old one.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

BOUNDARY = "continuum-bench-frame"


@dataclass
class StreamStats:
    """What the stream did: snapshots taken, frames rendered and sent, frames skipped or dropped."""
    snapshots: int = 0
    rendered: int = 0
    skipped: int = 0
    clients: int = 0
    sent: int = 0
    dropped: int = 0
    render_s: list[float] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        d = dict(self.__dict__)
        times = d.pop("render_s")
        d["render_ms_mean"] = 1000 * sum(times) / len(times) if times else None
        return d


class CameraStream:
    """Serves frames drawn by `render(snapshot) -> JPEG bytes` on http://host:port/path."""

    def __init__(self, host: str, port: int, path: str, fps: float,
                 snapshot: Callable[[], Any], render: Callable[[Any], bytes],
                 calibration_json: Callable[[], str | None] | None = None):
        self.path = path or "/"
        self.period_s = 1.0 / float(fps)
        self._snapshot, self._render = snapshot, render
        self._calibration_json = calibration_json
        self.stats = StreamStats()
        self._cond = threading.Condition()
        self._pending: Any = None
        self._frame: tuple[int, bytes] | None = None
        self._next_s = -1.0
        self._closed = False
        self._watchers = 0
        self.server = ThreadingHTTPServer((host, port), self._handler())
        self.server.daemon_threads = True
        address, port = self.server.server_address[:2]
        self.host: str = address.decode() if isinstance(address, bytes | bytearray) else address  # AF_INET
        self.port: int = int(port)
        self._threads = [threading.Thread(target=self.server.serve_forever, name="camera-http", daemon=True),
                         threading.Thread(target=self._render_loop, name="camera-render", daemon=True)]
        for t in self._threads:
            t.start()

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}{self.path}"

    # -- the loop thread ------------------------------------------------------------------------
    def due(self, t_s: float) -> None:
        """Called by the served bench's loop at bench time `t_s`: take a snapshot when a frame is due
        and someone watches."""
        if t_s < self._next_s or not self._watchers:
            return
        self._next_s = max(self._next_s + self.period_s, t_s) if self._next_s > 0 else t_s + self.period_s
        snap = self._snapshot()
        with self._cond:
            self.stats.snapshots += 1
            if self._pending is not None:
                self.stats.skipped += 1
            self._pending = snap
            self._cond.notify_all()

    # -- the render thread ----------------------------------------------------------------------
    def _render_loop(self) -> None:
        seq = 0
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._pending is not None or self._closed)
                if self._closed:
                    return
                snap, self._pending = self._pending, None
            t0 = time.perf_counter()
            try:
                jpeg = self._render(snap)
            except Exception:  # noqa: BLE001 - a frame that cannot be drawn is skipped, the stream goes on
                with self._cond:
                    self.stats.skipped += 1
                continue
            seq += 1
            with self._cond:
                st = self.stats
                st.rendered += 1
                if len(st.render_s) < 10_000:
                    st.render_s.append(time.perf_counter() - t0)
                self._frame = (seq, jpeg)
                self._cond.notify_all()

    def _next_frame(self, after: int, timeout_s: float) -> tuple[int, bytes] | None:
        with self._cond:
            self._cond.wait_for(lambda: self._closed or (self._frame is not None and self._frame[0] > after),
                                timeout=timeout_s)
            if self._closed or self._frame is None or self._frame[0] <= after:
                return None
            return self._frame

    # -- HTTP -----------------------------------------------------------------------------------
    def _handler(self):
        stream = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.0"

            def log_message(self, format: str, *args: Any) -> None:  # quiet: the bench prints its own
                pass

            def do_GET(self) -> None:  # noqa: N802 - http.server's name
                path = self.path.split("?", 1)[0]
                if path == stream.path:
                    stream._serve_mjpeg(self)
                elif path == "/calibration.json" and stream._calibration_json is not None:
                    body = (stream._calibration_json() or "").encode()
                    if not body:
                        self.send_error(404, "no calibration")
                        return
                    self._send(200, "application/json", body)
                elif path == "/":
                    self._send(200, "text/plain", f"continuum-bench served camera: MJPEG at {stream.path}, "
                                                  "calibration at /calibration.json\n".encode())
                else:
                    self.send_error(404)

            def _send(self, code: int, ctype: str, body: bytes) -> None:
                self.send_response(code)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

        return Handler

    def _serve_mjpeg(self, h: BaseHTTPRequestHandler) -> None:
        h.send_response(200)
        h.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
        h.send_header("Cache-Control", "no-cache")
        h.end_headers()
        with self._cond:
            self._watchers += 1
            self.stats.clients += 1
        last = self._frame[0] if self._frame is not None else 0
        try:
            while not self._closed:
                frame = self._next_frame(last, 1.0)
                if frame is None:
                    continue
                seq, jpeg = frame
                with self._cond:
                    self.stats.dropped += max(0, seq - last - 1)
                    self.stats.sent += 1
                last = seq
                head = f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: {len(jpeg)}\r\n\r\n"
                h.wfile.write(head.encode() + jpeg + b"\r\n")
                h.wfile.flush()
        except (BrokenPipeError, ConnectionResetError, OSError):
            pass
        finally:
            with self._cond:
                self._watchers -= 1

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self.server.shutdown()
        self.server.server_close()
