"""`ServedBench`: the simulated devices of a bench config in a process of their own, on real transports.

What a lab's host meets on the day is its hardware backend: receive threads, wall-clock timeouts,
a python-can interface opened by name, pymavlink on a socket, `cv2.VideoCapture` on a camera,
`canopen`'s waits. The served bench puts the simulated bench (`drivers.sim.bench.SimBench`: the
firmware emulators, CANopen nodes and physics plants of the in-process simulation, unchanged)
behind those transports, as ArduPilot's and PX4's software-in-the-loop do, so the ordinary
hardware path of `bench run --config FILE` runs against it:

* CAN: each ``[buses.NAME]`` of the config is opened as the config says (``udp_multicast`` works
  across processes on any machine; ``socketcan`` on a ``vcan``) and bridged to the emulators'
  channel (`bench.sitl.bridge.BusBridge`);
* the tip IMU: MAVLink 2 datagrams to the host's ``[imu] connection = "udpin:HOST:PORT"``;
* the camera: MJPEG over HTTP on the host's ``[camera] source = "http://HOST:PORT/PATH"``
  (`bench.sitl.camera_stream`), its calibration written to ``[camera] calibration`` (and served
  at ``/calibration.json``) as an operator who calibrated the camera would have left it;
* operator steps and faults: the control channel on ``[operator] channel`` (loopback only,
  `bench.sitl.control`).

Time: the simulation keeps its `VirtualClock` (started at the wall time), advanced by one loop
thread to ``speed`` × the wall time elapsed, so its ticks, status rates and watchdogs run in
real time; between ticks the loop sleeps in `select` on the buses and wakes for a host frame,
which it hands to the emulators at once (a CANopen node answers an SDO request within the same
wake-up). Everything that touches the simulation runs on that thread (control requests are
queued to it), so the simulation itself stays single-threaded.

The served devices stand for controllers with their own processors, which never wait for a core:
the loop thread asks for real-time scheduling (SCHED_RR, `realtime`), where the system permits it
(root or CAP_SYS_NICE), and the interpreter switches threads every millisecond; without it, a busy
machine delays the devices' frames as a stalled drive would (`bench sim status` → `loop`).
"""

from __future__ import annotations

import dataclasses
import math
import os
import queue
import select
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from bench.sitl.bridge import BusBridge
from bench.sitl.camera_stream import CameraStream
from bench.sitl.control import ControlServer, is_loopback
from common.errors import ConfigError
from drivers.can_link import open_bus
from drivers.clock import VirtualClock
from drivers.config import BenchConfig, load_config, parse_host_port
from drivers.fixtures import FIXTURES
from drivers.sim.bench import SimBench
from drivers.sim.camera import MarkerStream
from drivers.sim.faults import FAULTS
from drivers.sim.firmware.codec import ACT_CMD, CMD_STOP
from drivers.sim.options import SimOptions
from drivers.sim.sim_camera import SimCamera

#: python-can interfaces that do not cross a process boundary
IN_PROCESS_INTERFACES = ("virtual", "replay")
#: faults of the link itself, only on the served bench (`BusBridge`)
LINK_FAULTS = {
    "link_cut": "the cable is pulled: no frame passes either way on the bus (option bus; duration_s)",
    "lost_stop": "the host's next STOP commands (to one actuator: option device) never reach the drives "
                 "(option count, default 1)",
}
#: simulated-bench fault kinds that make no sense across processes
NOT_SERVED = {"bus_error": "the host's own bus raising is the host's process: use link_cut"}


@dataclasses.dataclass
class LoopStats:
    """The loop thread's timing: how late the ticks ran behind the wall clock."""
    iterations: int = 0
    max_behind_s: float = 0.0
    behind_over_5ms: int = 0

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def imu_target(config: BenchConfig) -> tuple[str, int] | None:
    """Where the served IMU sends: the host's ``[imu] connection = "udpin:HOST:PORT"``."""
    imu = config.imu
    if imu is None:
        return None
    conn = imu.connection
    kind, _, rest = conn.partition(":")
    addr = parse_host_port(rest) if kind == "udpin" else None
    if addr is None:
        raise ConfigError(f"{config.path}: [imu] connection {conn!r}: the served bench sends MAVLink to a "
                          "host that listens, so it needs 'udpin:HOST:PORT' with a fixed port (e.g. "
                          "'udpin:127.0.0.1:14650')")
    host = "127.0.0.1" if addr[0] in ("0.0.0.0", "") else addr[0]
    return host, addr[1]


def camera_address(config: BenchConfig) -> tuple[str, int, str] | None:
    """(host, port, path) of the host's ``[camera] source = "http://HOST:PORT/PATH"``."""
    cam = config.camera
    if cam is None:
        return None
    src = cam.source
    url = urlsplit(src) if isinstance(src, str) else None
    if url is None or url.scheme != "http" or not url.hostname or not url.port:
        raise ConfigError(f"{config.path}: [camera] source {src!r}: the served bench streams the camera as "
                          "MJPEG over HTTP, so it needs 'http://HOST:PORT/PATH' (e.g. "
                          "'http://127.0.0.1:8770/camera.mjpg')")
    if not is_loopback(url.hostname):
        raise ConfigError(f"{config.path}: [camera] source {src!r}: the served camera listens on loopback "
                          "only")
    return url.hostname, url.port, url.path or "/"


class ServedBench:
    """The simulated bench of `config` served on its real transports (see the module docstring)."""

    def __init__(self, config: BenchConfig | str | Path, *, seed: int | None = None, speed: float = 1.0,
                 realtime: bool = True, say: Callable[[str], None] = print):
        cfg = load_config(config)
        self.config = cfg
        self.say = say
        if not (math.isfinite(speed) and speed > 0):
            raise ConfigError(f"--speed must be a positive number (1 = real time), got {speed}")
        self.speed = float(speed)
        self.realtime = realtime
        #: how the loop thread is scheduled (set when it runs)
        self.scheduling = "normal"
        for name, bc in cfg.buses.items():
            if bc.interface in IN_PROCESS_INTERFACES:
                raise ConfigError(f"{cfg.path}: [buses.{name}] interface {bc.interface!r} does not cross "
                                  "processes: the served bench needs one that does (udp_multicast, or "
                                  "socketcan on a vcan)")
        if cfg.operator is None:
            raise ConfigError(f"{cfg.path}: no [operator] channel: the served bench needs one for its "
                              "control channel (operator steps, faults), e.g. [operator] channel = "
                              "\"127.0.0.1:47800\"")
        self.clock = VirtualClock(start_s=time.time())
        self.bench = SimBench(cfg, clock=self.clock, options=SimOptions(seed=seed))
        self.bench.on_failure = self._on_failure
        self.events: list[dict[str, Any]] = []
        self._requests: queue.Queue = queue.Queue()
        self._stop = threading.Event()
        self.loop_stats = LoopStats()
        self.bridges: dict[str, BusBridge] = {}
        self.camera: CameraStream | None = None
        self.control: ControlServer | None = None
        self._simcam: SimCamera | None = None
        self._stream: MarkerStream | None = None
        self._calibration: str | None = None
        self._watch: dict[str, tuple[int, int, bool]] = {}
        self.started_s = time.time()
        try:
            for name, bc in cfg.buses.items():
                self.bridges[name] = BusBridge(name, self.bench.channels[name], open_bus(bc),
                                               now=self.clock.now, wrap=self.bench.wrap_host_bus,
                                               is_stop=self._is_stop)
            self._open_camera()
            self.control = ControlServer(cfg.operator.host, cfg.operator.port, self.request)
            self.bench.serve(imu_target(cfg))
        except BaseException:
            self.close()
            raise
        for name, fw in self.bench.fw.actuators.items():
            self._watch[name] = (fw.host_timeouts, fw.fault, fw.moving)

    # -- set-up ---------------------------------------------------------------------------------
    def _open_camera(self) -> None:
        addr = camera_address(self.config)
        cam = self.config.camera
        if addr is None or cam is None:
            return
        host, port, path = addr
        simcam = SimCamera(self.bench, dataclasses.replace(cam, source="sim", calibration=None))
        self._simcam = simcam
        self._stream = MarkerStream(simcam.model, simcam.marker_radius_mm, blur_sigma_px=simcam.blur_sigma_px,
                                    noise_sigma=simcam.noise_sigma, seed=self.bench.seed,
                                    supersample=simcam.supersample)
        self._write_calibration(simcam)
        self.camera = CameraStream(host, port, path, cam.fps or 30.0, self._camera_snapshot, self._render,
                                   lambda: self._calibration)

    def _write_calibration(self, simcam: SimCamera) -> None:
        """The served camera's calibration (checkerboard views rendered through it, `bench.backends.simcal`,
        cached like the in-process simulated camera's), written to the config's ``[camera] calibration``
        when that file is missing or differs."""
        from bench.backends.simcal import camera_calibration

        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "calibration.json"
            camera_calibration(simcam).save(path)
            text = path.read_text()
        self._calibration = text
        target = self.config.camera.calibration if self.config.camera is not None else None
        if target is not None:
            if not target.exists() or target.read_text() != text:
                target.write_text(text)
                self.say(f"camera: calibration written to {target}")

    def _camera_snapshot(self) -> Any:
        assert self._simcam is not None
        pts, _, index = self._simcam.snapshot()
        return pts, index

    def _render(self, snap: Any) -> bytes:
        assert self._simcam is not None and self._stream is not None
        pts, index = snap
        data, _ = self._simcam.encode(self._stream.render(pts, index))
        if data is None:  # [camera] encoding = "none" still streams JPEG
            from drivers.sim.camera import encode_jpeg

            data = encode_jpeg(self._stream.render(pts, index), 90)
        return data

    def _is_stop(self, msg) -> int | None:
        """The node a host frame sends STOP to (bench protocol), None for any other frame."""
        if (msg.arbitration_id & 0x780) != ACT_CMD:
            return None
        decoded = self.bench.codec.decode(msg)
        if decoded is not None and decoded[0] == "ACT_CMD" and int(decoded[2]["act_command"]) == CMD_STOP:
            return int(decoded[1])
        return None

    # -- what it serves ---------------------------------------------------------------------------
    def describe(self) -> list[str]:
        """One line per thing served (printed at start)."""
        cfg = self.config
        lines = [f"serving {cfg.path} (seed {self.bench.seed}, speed {self.speed:g}x real time)"]
        for name, bc in cfg.buses.items():
            devs = [n for n, b in self.bench._bus_of.items() if b == name]
            lines.append(f"  CAN {name}: {bc.interface} {bc.channel or ''} "
                         f"{' '.join(f'{k}={v}' for k, v in bc.kwargs.items())} — {len(devs)} devices: "
                         f"{', '.join(devs)}")
        target = imu_target(cfg)
        if target is not None and cfg.imu is not None:
            lines.append(f"  IMU: MAVLink 2 to udp {target[0]}:{target[1]} (system {cfg.imu.system_id or 1})")
        if self.camera is not None and cfg.camera is not None:
            lines.append(f"  camera: MJPEG {self.camera.url} ({cfg.camera.fps or 30:g} fps), calibration "
                         f"http://{self.camera.host}:{self.camera.port}/calibration.json")
        if self.control is not None:
            lines.append(f"  control: {self.control.address} (operator steps, `bench sim fault|status`)")
        lines.append(f"  fixture: {self.bench.fixture or 'none'} (the host mounts one through the operator "
                     "channel)")
        return lines

    # -- the loop --------------------------------------------------------------------------------
    def run(self, stop: threading.Event | None = None, on_ready: Callable[[], None] | None = None) -> None:
        """Serve until `stop` is set (or a ``stop`` request, or `close`); `on_ready()` once serving."""
        stop_ev = stop if stop is not None else self._stop
        self._schedule()
        if on_ready is not None:
            on_ready()
        clock, bridges = self.clock, list(self.bridges.values())
        fds = [b.fileno() for b in bridges]
        selectable = all(fd >= 0 for fd in fds)
        clock.advance_to(max(clock.now(), time.time()))  # the set-up took a while: catch up once
        w0, v0 = time.monotonic(), clock.now()
        st = self.loop_stats
        while not stop_ev.is_set() and not self._stop.is_set():
            self._serve_requests()
            for b in bridges:
                b.receive()
            target = v0 + (time.monotonic() - w0) * self.speed
            due = clock.next_due()
            if due is not None and due < target:
                behind = (target - due) / self.speed
                st.max_behind_s = max(st.max_behind_s, behind)
                st.behind_over_5ms += behind > 0.005
            clock.advance_to(target)
            for b in bridges:
                b.flush()
            if self.camera is not None:
                self.camera.due(clock.now())
            self._watch_drives()
            st.iterations += 1
            due = clock.next_due()
            wait = 0.002 if due is None else min(0.005, max(0.0, (due - clock.now()) / self.speed))
            if wait > 0:
                if selectable:
                    select.select(fds, [], [], wait)
                else:
                    time.sleep(min(wait, 0.0005))

    def _schedule(self) -> None:
        """Real-time scheduling for the loop thread, where permitted (see the module docstring)."""
        sys.setswitchinterval(0.001)
        if not self.realtime:
            return
        try:
            os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(10))  # this thread (Linux)
            self.scheduling = "SCHED_RR 10"
        except (AttributeError, PermissionError, OSError) as exc:
            self.scheduling = f"normal (real-time scheduling not permitted: {exc})"
        self.say(f"  loop: {self.scheduling}")

    def _watch_drives(self) -> None:
        """Events of the drives the host cannot see while it is away: watchdog stops, faults, rest."""
        now = self.clock.now()
        for name, fw in self.bench.fw.actuators.items():
            timeouts, fault, moving = self._watch[name]
            if fw.host_timeouts != timeouts:
                seen = fw.host_seen_s
                silent = None if seen is None else now - seen
                self._event("watchdog", name, host_seen_s=seen, silent_for_s=silent,
                            host_timeout_s=fw.p.host_timeout_s, position_mm=fw.position_mm,
                            velocity_mm_s=fw.v_mm_s)
            if fw.fault != fault:
                self._event("drive_fault", name, code=int(fw.fault), position_mm=fw.position_mm)
            if moving and not fw.moving:
                self._event("at_rest", name, position_mm=fw.position_mm)
            self._watch[name] = (fw.host_timeouts, fw.fault, fw.moving)

    def _event(self, kind: str, device: str | None = None, **data: Any) -> None:
        ev = {"i": len(self.events), "t_s": self.clock.now(), "kind": kind, "device": device, **data}
        self.events.append(ev)
        if kind in ("watchdog", "failure", "fault", "mount"):
            detail = ", ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}"
                               for k, v in data.items())
            self.say(f"sim: {kind} {device or ''} {detail}".rstrip())

    def _on_failure(self, device: str, message: str, exc: BaseException) -> None:
        self._event("failure", device, message=message)

    # -- control requests (run on the loop thread) --------------------------------------------------
    def call(self, request: dict[str, Any], timeout_s: float = 30.0) -> Any:
        """Run `request` on the loop thread and return its result (raises what it raised)."""
        if self._stop.is_set():
            raise ConfigError("the served bench is stopping")
        box: dict[str, Any] = {}
        done = threading.Event()
        self._requests.put((request, box, done))
        if not done.wait(timeout_s):
            raise TimeoutError(f"the served bench did not answer {request.get('op')!r} within "
                               f"{timeout_s:g} s")
        if "error" in box:
            raise box["error"]
        return box.get("result")

    def request(self, req: dict[str, Any]) -> Any:
        """A control request (the control server's threads): slow preparation here, off the real-time
        loop (building a fixture's plant), the rest on the loop thread (`call`)."""
        if req.get("op") == "mount" and isinstance(req.get("fixture"), str):
            req = {**req, "plant": self.bench.build_plant(req["fixture"])}
        return self.call(req)

    def _serve_requests(self) -> None:
        while True:
            try:
                request, box, done = self._requests.get_nowait()
            except queue.Empty:
                return
            try:
                box["result"] = self.handle(request)
            except Exception as exc:  # noqa: BLE001 - answered to the caller
                box["error"] = exc
            done.set()

    def handle(self, req: dict[str, Any]) -> Any:
        op = req["op"]
        bench = self.bench
        if op == "operator":
            action, kwargs = req.get("action"), dict(req.get("kwargs") or {})
            if action is not None:
                if bench.plant is None:
                    raise ConfigError(f"operator {action!r}: no fixture mounted (mount one first)")
                bench.plant.operator(action, **kwargs)
            self._event("operator", None, action=action, kwargs=kwargs, text=req.get("text", ""))
            return {"done": action, "t_s": self.clock.now()}
        if op == "mount":
            fixture = req.get("fixture")
            if fixture is not None and fixture not in FIXTURES:
                raise ConfigError(f"unknown fixture {fixture!r}; known: {', '.join(FIXTURES)}")
            bench.mount(req.get("plant", fixture))
            self._event("mount", fixture)
            return {"fixture": bench.fixture}
        if op == "fault":
            return self._fault(dict(req))
        if op == "clear_faults":
            bench.faults.clear_all()
            for b in self.bridges.values():
                b.cut_until_s, b.lose_stops = 0.0, 0
            self._event("faults_cleared")
            return {"cleared": True}
        if op == "estop":
            bench.send_estop(int(req.get("source", 0)))
            self._event("estop", None, source=int(req.get("source", 0)))
            return {"estop": True}
        if op == "status":
            return self.status()
        if op == "events":
            return self.events[int(req.get("since", 0)):]
        if op == "truth":
            return bench.truth()
        if op == "stop":
            self._stop.set()
            return {"stopping": True}
        raise ValueError(f"unknown op {op!r}; known: operator, mount, fault, clear_faults, estop, status, "
                         "events, truth, stop")

    def _fault(self, req: dict[str, Any]) -> Any:
        req.pop("op")
        kind = req.pop("kind", None)
        if kind in NOT_SERVED:
            raise ConfigError(f"fault {kind!r} is not served: {NOT_SERVED[kind]}")
        if kind == "link_cut":
            names = [req["bus"]] if req.get("bus") else list(self.bridges)
            unknown = [n for n in names if n not in self.bridges]
            if unknown:
                raise ConfigError(f"link_cut: unknown bus {unknown[0]!r}; buses: {', '.join(self.bridges)}")
            duration = float(req.get("duration_s", 3600.0))
            if not duration > 0:
                raise ConfigError(f"link_cut: duration_s must be > 0, got {duration}")
            for n in names:
                self.bridges[n].cut_until_s = time.monotonic() + duration / self.speed
            self._event("fault", None, fault=kind, buses=names, duration_s=duration)
            return {"kind": kind, "buses": names, "duration_s": duration}
        if kind == "lost_stop":
            count = int(req.get("count", 1))
            if count < 1:
                raise ConfigError(f"lost_stop: count must be >= 1, got {count}")
            device, node = req.get("device"), None
            if device is not None:
                fw = self.bench.fw.actuators.get(device)
                if fw is None:
                    raise ConfigError(f"lost_stop: unknown actuator {device!r}; actuators: "
                                      f"{', '.join(self.bench.fw.actuators)}")
                node = fw.node_id
            for name, b in self.bridges.items():
                if device is None or self.bench._bus_of[device] == name:
                    b.lose_stops, b.lose_stops_node = b.lose_stops + count, node
            self._event("fault", device, fault=kind, count=count)
            return {"kind": kind, "device": device, "count": count}
        if kind not in FAULTS:
            raise ConfigError(f"unknown fault kind {kind!r}; kinds: {', '.join(served_fault_kinds())}")
        if "at_s" in req:  # relative to now on the served bench (it has run for a while)
            req["at_s"] = float(req["at_s"]) + (self.clock.now() - self.bench.t0_s)
        f = self.bench.faults.inject(kind, **req)
        self._event("fault", req.get("device"), fault=kind, **{k: v for k, v in req.items() if k != "device"})
        return {"kind": f.kind, "device": f.device, "active": f.active}

    def status(self) -> dict[str, Any]:
        bench = self.bench
        acts = {n: {"position_mm": fw.position_mm, "moving": fw.moving, "fault": int(fw.fault),
                    "enabled": fw.enabled, "homed": fw.homed, "host_timeouts": fw.host_timeouts,
                    "host_seen_s": fw.host_seen_s} for n, fw in bench.fw.actuators.items()}
        return {
            "config": str(self.config.path), "seed": bench.seed, "speed": self.speed, "t_s": self.clock.now(),
            "uptime_s": time.time() - self.started_s, "fixture": bench.fixture,
            "devices": bench.devices(), "actuators": acts,
            "faults": [{"kind": f.kind, "device": f.device, "hits": f.hits}
                       for f in bench.faults.history if f.active],
            "buses": {n: b.stats.as_dict() for n, b in self.bridges.items()},
            "camera": None if self.camera is None else self.camera.stats.as_dict(),
            "imu_datagrams": None if bench.imu_emulator is None else bench.imu_emulator.datagrams_sent,
            "loop": {**self.loop_stats.as_dict(), "scheduling": self.scheduling},
            "events": len(self.events),
            "frames_from_host": bench.frames_rx,
        }

    # -- stop ---------------------------------------------------------------------------------------
    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        self._stop.set()
        for part in (self.control, self.camera):
            if part is not None:
                part.close()
        self.bench.close()
        for b in self.bridges.values():
            b.close()


def served_fault_kinds() -> list[str]:
    """Every fault the served bench injects: the simulated bench's kinds (but `NOT_SERVED`) and its links'."""
    return [k for k in FAULTS if k not in NOT_SERVED] + list(LINK_FAULTS)
