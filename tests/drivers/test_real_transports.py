"""What the hardware path needs on real transports (the served bench runs it end to end: tests/sitl):
udp_multicast echoes dropped, frames stamped with their arrival, a live camera read on a thread of
its own, the operator channel, and a host that stalled noticed by its supervisor."""

from __future__ import annotations

import itertools
import json
import os
import socket
import socketserver
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import can
import cv2
import numpy as np
import pytest

from common.errors import ConfigError
from drivers.can_link import EchoSuppressedBus, _receive_time, open_bus
from drivers.config import BusConfig, parse_config

_groups = itertools.count(1)


def _udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _multicast() -> BusConfig:
    group = f"239.74.{os.getpid() % 250 + 1}.{next(_groups) % 250 + 1}"
    return BusConfig("can0", "udp_multicast", group, None, {"port": _udp_port()})


def test_udp_multicast_echoes_are_dropped_and_other_senders_pass():
    cfg = _multicast()
    a, b = open_bus(cfg), open_bus(cfg)
    try:
        assert isinstance(a, EchoSuppressedBus)
        for i in range(5):
            a.send(can.Message(arbitration_id=0x201, data=[i], is_extended_id=False))
        b.send(can.Message(arbitration_id=0x281, data=[9, 9], is_extended_id=False))
        got_a = [m for m in iter(lambda: a.recv(0.3), None)]
        got_b = [m for m in iter(lambda: b.recv(0.3), None)]
    finally:
        a.shutdown()
        b.shutdown()
    assert [(m.arbitration_id, bytes(m.data)) for m in got_a] == [(0x281, b"\x09\x09")]
    assert [bytes(m.data)[0] for m in got_b] == [0, 1, 2, 3, 4]     # every frame of the other sender
    assert a.echoes == 5 and b.echoes == 1
    assert all(abs(m.timestamp - time.time()) < 5 for m in got_a + got_b)  # kernel receive time (epoch)


def test_an_echo_that_never_comes_is_forgotten():
    class Quiet(can.BusABC):
        def __init__(self):
            super().__init__(channel="quiet")
            self.sent = []

        def send(self, msg, timeout=None):
            self.sent.append(msg)

        def _recv_internal(self, timeout):
            return None, False

    bus = EchoSuppressedBus(Quiet(), forget_s=0.05)
    bus.send(can.Message(arbitration_id=0x201, data=[1], is_extended_id=False))
    time.sleep(0.1)
    bus.send(can.Message(arbitration_id=0x202, data=[1], is_extended_id=False))
    assert bus.echoes_missing == 1 and len(bus._sent) == 1


def test_a_frame_keeps_its_receive_time_when_it_is_on_the_clocks_time_base():
    now = 1_800_000_000.0
    assert _receive_time(now - 2.5, now) == now - 2.5    # waited in the socket while the host stalled
    assert _receive_time(now + 0.0005, now) == now + 0.0005
    assert _receive_time(1234.5, now) == now             # an adapter's time since power-up
    assert _receive_time(0.0, now) == now


def test_operator_config_and_a_channel_that_is_not_there():
    from drivers.operator import OperatorChannel, OperatorError

    cfg = parse_config({"operator": {"channel": "127.0.0.1:1", "timeout_s": 2.0}})
    assert (cfg.operator.host, cfg.operator.port, cfg.operator.timeout_s) == ("127.0.0.1", 1, 2.0)
    with pytest.raises(OperatorError, match="cannot reach it"):
        OperatorChannel(cfg.operator).mount("spring")
    for bad in ({"channel": "no-port"}, {"channel": "h:0"}, {"channel": "h:1", "other": 1}):
        with pytest.raises(ConfigError, match=r"\[operator\]"):
            parse_config({"operator": bad})


def test_operator_channel_round_trip_and_refusal():
    from drivers.operator import OperatorChannel, OperatorError

    seen = []

    class Handler(socketserver.StreamRequestHandler):
        def handle(self):
            req = json.loads(self.rfile.readline())
            seen.append(req)
            ok = req.get("action") != "explode"
            answer = {"ok": ok, "result": "done", "error": "no such step"}
            self.wfile.write(json.dumps(answer).encode() + b"\n")

    srv = socketserver.ThreadingTCPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    try:
        port = srv.server_address[1]
        ch = OperatorChannel(parse_config({"operator": {"channel": f"127.0.0.1:{port}"}}).operator)
        assert ch.step("hang_weight", {"mass_kg": 0.5}, text="hang 0.5 kg") == "done"
        assert ch.mount("spring") == "done"
        with pytest.raises(OperatorError, match="no such step"):
            ch.step("explode")
    finally:
        srv.shutdown()
        srv.server_close()
    assert seen[0] == {"op": "operator", "action": "hang_weight", "kwargs": {"mass_kg": 0.5},
                       "text": "hang 0.5 kg"}
    assert seen[1] == {"op": "mount", "fixture": "spring"}


class _Mjpeg:
    """A camera that keeps streaming numbered frames (MJPEG over HTTP) whether anyone reads or not."""

    def __init__(self, fps: float = 50.0):
        self.n = 0
        cam = self

        class H(BaseHTTPRequestHandler):
            def log_message(self, *a):
                pass

            def do_GET(self):
                self.send_response(200)
                self.send_header("Content-Type", "multipart/x-mixed-replace; boundary=f")
                self.end_headers()
                try:
                    while True:
                        img = np.zeros((48, 64, 3), np.uint8)
                        img[:] = cam.n % 250
                        jpg = cv2.imencode(".jpg", img)[1].tobytes()
                        cam.n += 1
                        self.wfile.write(b"--f\r\nContent-Type: image/jpeg\r\nContent-Length: "
                                         + str(len(jpg)).encode() + b"\r\n\r\n" + jpg + b"\r\n")
                        time.sleep(1.0 / fps)
                except OSError:
                    pass

        self.srv = ThreadingHTTPServer(("127.0.0.1", 0), H)
        self.srv.daemon_threads = True
        threading.Thread(target=self.srv.serve_forever, daemon=True).start()
        self.url = f"http://127.0.0.1:{self.srv.server_address[1]}/stream.mjpg"

    def close(self):
        self.srv.shutdown()
        self.srv.server_close()


def test_a_live_stream_gives_the_frame_after_the_request_not_a_buffered_one():
    from drivers.camera import OpenCVBackend, is_live_source

    assert is_live_source(0) and is_live_source("http://x/y") and is_live_source("/dev/video2")
    assert not is_live_source("run.mp4")
    cam = _Mjpeg()
    backend = OpenCVBackend(cam.url)
    try:
        assert backend.live
        backend.read(time.time())
        time.sleep(1.0)                     # the stream goes on: ~50 frames nobody read
        t = time.time()
        frame = backend.read(t)
        value_then = cam.n % 250
    finally:
        backend.close()
        cam.close()
    assert frame.t_s >= t                   # arrived after the request
    assert abs(int(frame.image[0, 0, 0]) - value_then) <= 4   # the current frame, not one from 1 s ago
    assert backend.skipped > 20


def test_the_supervisor_notices_a_host_that_did_not_run(monkeypatch):
    """The rig's supervisor thread measures the gap between its own turns (CLOCK_MONOTONIC runs on
    while the process is stopped): a gap longer than the heartbeat timeout is a `host` fault, and the
    devices' watches count from the resume (what they sent meanwhile is still being received)."""
    from common.events import EventHub
    from drivers.clock import WallClock
    from drivers.safety import SafetySupervisor

    cfg = parse_config({"safety": {"heartbeat_timeout_s": 0.5}})
    stops = []
    sup = SafetySupervisor(cfg.safety, WallClock(), EventHub(),
                           lambda reason, disable: stops.append(reason) or [])
    sup.watch("rod_1", "actuator rod_1", 0.5, lambda: time.time() - 2.0)   # silent since the stall began
    sup.host_stalled(2.3, 0.5)
    assert sup.faults[0].kind == "host" and "did not run for 2.30 s" in str(sup.faults[0])
    assert stops == ["safety: host (host)"]
    sup.check()
    assert [f.kind for f in sup.faults] == ["host"]      # no heartbeat fault for the host's own silence
