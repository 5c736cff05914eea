"""Benchmark of the served bench (`bench sim serve`) against the hardware path, at the real rates.

Two processes, as on the day: `bench sim serve` (a child process) and the host (this process,
`open_bench(mode="hardware")` with a recorder, as `bench run` does), on python-can udp_multicast.
The config is drivers/bench.sitl.toml on private addresses with the spring actuator's status at
1 kHz (`status_rate_hz`), the load cells at 500 Hz, the camera at 30 fps, the spring rig mounted.
Measured:

* command → status latency: a MOVE sent (its tx timestamp) to the first ACT_STATUS that shows
  the drive moving (its receive timestamp), p50 / p99 / max over `--moves` moves;
* the heartbeat period of every device as received (p50 / p99 / max), the ACT_STATUS period of the
  1 kHz drive, FORCE_DATA frames lost (sequence gaps);
* the camera: frames the host read through `cv2.VideoCapture` per second, and frames lost between
  the served stream and the host (the stream's skipped + dropped, the reader's unread);
* CPU of each process (the served bench from /proc, the host from `time.process_time`), % of a core.

Baseline measured in the same run: the bare transport, a frame echoed back by another process on
the same udp_multicast group (round trip); the latency ratio is command → status over that round
trip. A second baseline is the served bench's CPU while no host is connected.

    python benchmarks/sitl.py [--seconds 20] [--moves 40]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.curdir) != _HERE]

import can  # noqa: E402
import numpy as np  # noqa: E402

from bench.sitl.addresses import free_port, private_copy, set_key  # noqa: E402
from bench.sitl.process import ServeError, ServeProcess  # noqa: E402

REPO = Path(_HERE).parent

ECHO = r"""
import sys, can
from drivers.can_link import open_bus
from drivers.config import BusConfig
bus = open_bus(BusConfig("b", "udp_multicast", sys.argv[1], None, {"port": int(sys.argv[2])}))
print("ready", flush=True)
while True:
    m = bus.recv(5.0)
    if m is None:
        break
    if m.arbitration_id == 0x123:
        bus.send(can.Message(arbitration_id=0x124, data=m.data, is_extended_id=False))
"""


def config(tmp: Path) -> Path:
    """drivers/bench.sitl.toml on free addresses, the spring drive's status at 1 kHz."""
    text = (REPO / "drivers" / "bench.sitl.toml").read_text()
    text = text.replace('role = "spring_stretch"', 'role = "spring_stretch"\nstatus_rate_hz = 1000.0')
    # timeouts that a machine shared with other work does not trip: this measures the timing (the
    # host's lag is one of the figures), it does not test the watches; the drives' watchdogs alike
    text = set_key(text, "safety", "heartbeat_timeout_s", "60.0")
    acts = re.findall(r"^\[actuators\.(\w+)\]", text, re.M)
    text += "".join(f"\n[sim.actuators.{a}]\nhost_timeout_s = 60.0\n" for a in acts)
    return private_copy(REPO / "drivers" / "bench.sitl.toml", tmp, text)


def stats(xs) -> str:
    a = np.asarray(xs, float) * 1000.0
    if not a.size:
        return "-"
    p50, p99 = np.percentile(a, 50), np.percentile(a, 99)
    return f"p50 {p50:6.2f}  p99 {p99:6.2f}  max {a.max():6.2f} ms (n={a.size})"


def proc_cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def transport_round_trip(group: str, port: int, n: int = 200) -> list[float]:
    """The bare transport: a frame to another process on the group and back (its echo), n times."""
    from drivers.can_link import open_bus
    from drivers.config import BusConfig

    echo = subprocess.Popen([sys.executable, "-c", ECHO, group, str(port)], stdout=subprocess.PIPE, text=True)
    try:
        assert echo.stdout is not None and echo.stdout.readline().strip() == "ready"
        bus = open_bus(BusConfig("b", "udp_multicast", group, None, {"port": port}))
        out = []
        for i in range(n):
            t0 = time.time()
            bus.send(can.Message(arbitration_id=0x123, data=[i & 0xFF], is_extended_id=False))
            while True:
                m = bus.recv(1.0)
                if m is None or m.arbitration_id == 0x124:
                    break
            if m is not None:
                out.append(m.timestamp - t0)
            time.sleep(0.002)
        bus.shutdown()
        return out
    finally:
        echo.kill()
        echo.wait(5)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="traffic measured at the real rates")
    ap.add_argument("--moves", type=int, default=40, help="MOVE commands for the latency")
    args = ap.parse_args()

    from bench.backends.compose import open_bench
    from bench.record import Recorder

    tmp = Path(tempfile.mkdtemp(prefix="bench-sitl-"))
    cfg = config(tmp)
    rtt = transport_round_trip(f"239.74.{os.getpid() % 250 + 1}.251", free_port(socket.SOCK_DGRAM))
    try:
        served = ServeProcess(cfg, ready_s=300)
    except ServeError as exc:
        print(exc)
        return 1
    try:
        time.sleep(1.0)
        c0, t0 = proc_cpu_s(served.pid), time.monotonic()
        time.sleep(5.0)
        idle_cpu = (proc_cpu_s(served.pid) - c0) / (time.monotonic() - t0)

        from drivers.config import load_config

        bench_cfg = load_config(cfg)
        # the camera is read below by a reader of its own (the rig would open a second one)
        rig = open_bench(dataclasses.replace(bench_cfg, camera=None), mode="hardware")
        rec = Recorder(tmp / "sitl.mcap", metadata={"benchmark": "sitl"})
        rig.subscribe(rec.on_event)
        frames: dict[int, list[float]] = {}
        moves: list[float] = []
        pending: list[float] = []  # the tx time of the MOVE waiting for its answer

        lags: list[float] = []

        def on_event(ev) -> None:
            if ev.kind == "can" and ev.topic.endswith("/rx"):
                frames.setdefault(ev.payload.arbitration_id, []).append(ev.t_s)
                if len(lags) < 2_000_000:
                    lags.append(time.time() - ev.t_s)
            elif ev.kind == "state" and ev.topic == "/actuators/spring/state" and pending:
                if ev.payload["moving"] and ev.t_s > pending[0]:
                    moves.append(ev.t_s - pending.pop())

        rig.subscribe(on_event)
        act = rig.actuators["spring"]
        rig.operator.mount("spring")
        rig.wait_until(lambda: act.state is not None, 5.0)
        act.enable()
        rig.wait_until(lambda: act.state.enabled, 5.0)
        t_home = rig.clock.now()
        act.home()
        rig.wait_until(lambda: act.state.t_s > t_home and (act.state.moving or not act.state.homed), 2.0)
        rig.wait_until(lambda: act.state.homed and not act.state.moving, 60.0)
        from drivers.camera import OpenCVBackend

        camera = OpenCVBackend(bench_cfg.camera.source)
        cam_frames = [0]
        cam_stop = threading.Event()

        def grab() -> None:
            while not cam_stop.is_set():
                camera.read(time.time())
                cam_frames[0] += 1

        # the measured period: the camera read as fast as it comes, the drive moved back and forth
        h0, s0 = proc_cpu_s(served.pid), time.process_time()
        w0 = time.monotonic()
        for k in frames:
            frames[k] = []
        lags.clear()
        lost0 = sum(s.dropped for s in rig.force_sensors.values())
        reader = threading.Thread(target=grab, daemon=True)
        reader.start()
        x = 5.0
        for _ in range(args.moves):
            x = 5.0 if x > 5.0 else 10.0
            pending[:] = [rig.clock.now()]
            act.move_to(x, 10.0)  # its answer: the first status after it that reports motion
            rig.wait_until(lambda: not pending, 2.0)
            rig.wait_until(lambda: not act.state.moving, 5.0)
        while time.monotonic() - w0 < args.seconds:
            rig.wait(0.2)
        wall = time.monotonic() - w0
        cam_stop.set()
        reader.join(5)
        served_cpu = (proc_cpu_s(served.pid) - h0) / wall
        host_cpu = (time.process_time() - s0) / wall
        lost = sum(s.dropped for s in rig.force_sensors.values()) - lost0
        served_cam = served.request("status")
        camera.close()
        rec.close()
        rig.close()
    finally:
        served.stop(20)

    def periods(fid: int) -> list[float]:
        return list(np.diff(sorted(frames.get(fid, []))))

    hb = [p for fid in range(0x701, 0x780) for p in periods(fid)]
    status_1k = periods(0x288)
    force = periods(0x313)
    cam = served_cam["camera"]
    lat = stats(moves)
    base = stats(rtt)
    print(f"served bench benchmark ({args.seconds:g} s at the real rates; spring status 1 kHz, load cells "
          f"500 Hz, camera 30 fps)")
    print(f"  transport round trip (baseline, udp_multicast echo): {base}")
    print(f"  command -> status latency:                            {lat}")
    if moves and rtt:
        print(f"    ratio to the transport round trip (p50): x{np.median(moves) / np.median(rtt):.1f}")
    print(f"  host: frames handled after their arrival (lag):     {stats(lags)}")
    print(f"  heartbeat period (every device, 10 Hz):              {stats(hb)}")
    print(f"  ACT_STATUS period (spring, 1 kHz):                   {stats(status_1k)}")
    print(f"  FORCE_DATA period (spring load cell, 500 Hz):        {stats(force)}; lost (sequence gaps) "
          f"{lost} of {len(force) + lost}")
    print(f"  camera: {cam_frames[0] / wall:.1f} fps read by the host (cv2.VideoCapture on the stream); "
          f"stream rendered {cam['rendered']}, skipped {cam['skipped']} "
          f"(render {cam['render_ms_mean']:.1f} ms mean), dropped for a slow reader {cam['dropped']}, "
          f"unread by the host {camera.skipped}")
    print(f"  CPU: served bench {100 * served_cpu:.0f} % of a core (idle, no host: {100 * idle_cpu:.0f} %, "
          f"x{served_cpu / max(idle_cpu, 1e-3):.1f}); host {100 * host_cpu:.0f} % "
          f"(loop {served_cam['loop']['scheduling']}, max {1000 * served_cam['loop']['max_behind_s']:.1f} ms "
          "behind the wall clock)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
