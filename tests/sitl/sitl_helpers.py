"""Helpers of the served-bench (software-in-the-loop) tests: configs on private addresses, the
`bench sim serve` process, and a listener on the wire.

Every test config is the shipped one with its addresses replaced by free ones (a multicast port
of its own, ephemeral TCP/UDP ports), so parallel tests and other users of the machine never
cross-talk; every child process is ended by the fixture that started it.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import threading
from pathlib import Path

import can
import pytest

from bench.sitl.addresses import private_copy, set_key
from bench.sitl.process import BENCH, ServeError, ServeProcess

REPO = Path(__file__).resolve().parents[2]
SITL = REPO / "drivers" / "bench.sitl.toml"
SITL_CANOPEN = REPO / "drivers" / "bench.cia402.sitl.toml"


#: timeouts of the test configs: the served bench and the host share the machine with other test
#: runs, whose load can hold a process off a core for a second (a bench's controllers never are)
TIMEOUT_S = 4.0


#: the force sensors' sample rate, the actuators' status rate and the camera's frame rate in the test
#: configs (the shipped 500 Hz, 100 Hz and 30 fps: benchmarks/sitl.py): a host sharing a loaded machine
#: decodes a fraction of the frames
RATE_HZ = 100.0
STATUS_HZ = 50.0
CAMERA_FPS = 10.0


def sitl_config(tmp: Path, base: Path = SITL, *, heartbeat_timeout_s: float = TIMEOUT_S,
                host_timeout_s: float = TIMEOUT_S, rate_hz: float = RATE_HZ, extra: str = "") -> Path:
    """The shipped SITL config on free addresses (`bench.sitl.addresses`), with timeouts and rates
    for a machine shared with other test runs."""
    text = base.read_text()
    text = re.sub(r"^rate_hz = 500\.0", f"rate_hz = {rate_hz}", text, flags=re.M)
    text = re.sub(r"^(role = .*)$", rf"\1\nstatus_rate_hz = {STATUS_HZ}", text, flags=re.M)
    text = set_key(text, "safety", "heartbeat_timeout_s", str(heartbeat_timeout_s))
    text = set_key(text, "imu", "heartbeat_timeout_s", str(2 * heartbeat_timeout_s))
    if "[camera]" in text:
        text = set_key(text, "camera", "fps", str(CAMERA_FPS))
    acts = re.findall(r"^\[actuators\.(\w+)\]", text, re.M)
    text += "".join(f"\n[sim.actuators.{a}]\nhost_timeout_s = {host_timeout_s}\n" for a in acts)
    return private_copy(base, tmp, text + extra)


class Served(ServeProcess):
    """`bench sim serve --config CONFIG` as a child process (ended by `stop`); a test fails with its
    output when it does not come up."""

    def wait_for(self, text: str, timeout_s: float) -> str:
        try:
            return super().wait_for(text, timeout_s)
        except ServeError as exc:
            pytest.fail(str(exc))


def bench_cmd(*args: str, timeout_s: float = 240.0) -> subprocess.CompletedProcess:
    """`bench ARGS...` as a child process, bounded in time: at `timeout_s` it is ended with SIGABRT
    (its threads' stacks on stderr, faulthandler) and the test fails with them."""
    env = {**os.environ, "PYTHONFAULTHANDLER": "1"}
    proc = subprocess.Popen([BENCH, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGABRT)
        try:
            out, err = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate()
        pytest.fail(f"`bench {' '.join(args)}` did not end within {timeout_s:g} s:\n{err[-20000:]}")
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


class WireListener:
    """Another member of the config's bus (python-can udp_multicast): every frame on the wire."""

    def __init__(self, config: Path, bus: str = "can0"):
        from drivers.can_link import open_bus
        from drivers.config import load_config

        self.bus = open_bus(load_config(config).buses[bus])
        self.frames: list[can.Message] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self.bus.recv(0.05)
            if msg is not None:
                self.frames.append(msg)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.bus.shutdown()
