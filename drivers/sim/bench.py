"""The simulated bench: emulators + plant + camera in virtual time, behind a real Rig.

`open_sim_rig(config=None, *, seed=None, fixture=None, faults=()) -> Rig` builds

* a `VirtualClock` (drivers/clock.py) — nothing here sleeps or starts a thread;
* one `SimCanBus` per configured CAN bus, on a channel name unique to this
  instance (parallel tests never cross-talk); the host's Rig (drivers/rig.py,
  unchanged) runs on a `SimBackend` (drivers/sim/backend.py): a `SimHostBus` (a
  python-can VirtualBus) on the same channel, wrapped in a `FaultyBus` for bus-error
  injection, the virtual clock, and this bench's tick pumping the rig;
* the firmware emulators of every configured actuator / force sensor
  (`drivers/sim/firmware.py`), the MAVLink IMU emulator (`mavlink_imu.py`)
  and the rendered camera (`SimCamera` in sim_camera.py, the renderer `drivers/sim/camera.py`);
* the physics plant of the mounted fixture (`drivers/sim/plants/`).

Any bench config can be dry-run here: whatever its [imu] connection (a serial device, a
network address) the host IMU listens on a free loopback port fed by the emulator, and
whatever its [camera] source the camera is the rendered one (its calibration file belongs
to the real camera and is dropped); each substitution is a line of `notes` (`rig.sim.notes`,
printed by the device commands, in the run metadata).

One tick task on the clock (`tick_hz`, default the fastest device rate) does, in
this order: deliver host frames to the emulators (they act after their latency),
integrate the moving actuators' motion (`motion_hz`, default 250 Hz; idle ones
only when a status is due), step the plant (`plant_hz`, default 100 Hz, or the
plant's own `step_hz` if slower), sample the force sensors, emit the frames due,
run the IMU emulator, then `rig.pump()` so the drivers consume every frame in the
same virtual tick: the run is a pure function of the seed.

Other [sim] keys: `seed`, `fixture`, `devices` ("all" | "mounted": other devices
send status/data at 10 Hz only | a list of names), `[sim.actuators.NAME]` /
`[sim.loadcells.NAME]` / `[sim.tension]` (ActuatorParams / ForceParams fields:
backlash, latency, noise, start position, stall force, the host watchdog
`host_timeout_s`, ...), `[sim.imu]`
(MavlinkImuEmulator options), `[sim.camera]` (SimCamera optics),
`[sim.plants.FIXTURE]` (the plant's truth), `[[sim.faults]]` (kind, at_s, ...).

`rig.sim` is a `SimControl` (control.py; docs/contracts.md "Simulated bench"). The other parts:
options.py (`SimOptions`, the [sim] keys), sim_camera.py, control.py, backend.py.
"""

from __future__ import annotations

import dataclasses
import itertools
import os
import select
from collections.abc import Callable, Iterable
from functools import partial
from pathlib import Path
from typing import Any

import can

from common.errors import ConfigError
from common.events import EventHub
from drivers.clock import VirtualClock
from drivers.config import BenchConfig, load_config, load_sim_config
from drivers.fixtures import FIXTURES
from drivers.rig import Rig
from drivers.sim.backend import SimBackend
from drivers.sim.control import SimControl
from drivers.sim.emulators import emulator
from drivers.sim.faults import FaultInjector, FaultyBus
from drivers.sim.firmware import (
    ESTOP_ID,
    ActuatorFirmware,
    FirmwareSet,
    FrameCodec,
    SimCanBus,
    SimHostBus,
    device_rng,
)
from drivers.sim.mavlink_imu import MavlinkImuEmulator
from drivers.sim.options import SIM_IMU_CONNECTION, SimOptions, SimSpec, parse_sim
from drivers.sim.plant import Plant
from drivers.sim.plants import make_plant, robot_truth
from drivers.sim.sim_camera import SimCamera

_instances = itertools.count(1)


class SimBench:
    """Everything simulated behind one Rig. Build with `open_sim_rig`."""

    def __init__(self, config, *, seed: int | None = None, clock: VirtualClock | None = None,
                 options: SimOptions | None = None):
        self.config = config
        self.codec = FrameCodec()
        #: the [sim] table and `options`, checked completely (drivers/sim/options.py)
        self.spec = spec = parse_sim(config, options, seed=seed, codec=self.codec)
        self.seed = spec.seed
        self.clock = clock if clock is not None else VirtualClock()
        if self.clock.advances != "virtual":
            raise ConfigError("the simulated bench needs a VirtualClock (drivers.clock.VirtualClock)")
        self.t0_s = self.clock.now()
        self.instance = f"{os.getpid()}-{next(_instances)}"
        self._rng_faults = device_rng(self.seed, "__faults__")
        self.faults = FaultInjector(self, self._rng_faults)
        self.plant_params: dict[str, dict] = spec.plants
        #: the robot description the plants follow (the papers' prototypes with the config's [robot])
        self.robot = config.robot_tables() if hasattr(config, "robot_tables") else None

        # buses: unique channels per instance, the host config points at them
        self.channels: dict[str, str] = {}
        self._host_buses: dict[str, can.BusABC] = {}
        self.buses: dict[str, SimCanBus] = {}
        new_buses = {}
        for name, bc in config.buses.items():
            ch = f"{bc.channel or name}@sim-{self.instance}"
            self.channels[name] = ch
            self.buses[name] = SimCanBus(ch)
            new_buses[name] = dataclasses.replace(bc, interface="virtual", channel=ch,
                                                  kwargs={**bc.kwargs, "preserve_timestamps": True})
        #: what the simulation put in place of the config's hardware (shown by the CLI, kept in logs)
        self.notes: list[str] = []
        self.host_config = dataclasses.replace(config, buses=new_buses, imu=self._sim_imu(config.imu),
                                               camera=self._sim_camera(config.camera))

        try:
            self._build(config, spec)
        except BaseException:
            for bus in self.buses.values():
                bus.shutdown()
            raise

    def _sim_imu(self, imu):
        """[imu] of the host in simulation: always the MAVLink emulator on a free loopback UDP
        port (a serial device or a network address of the hardware config is never opened)."""
        if imu is None or imu.connection.startswith("udpin:127.0.0.1:"):
            return imu
        self.notes.append(f"[imu] connection {imu.connection!r} replaced by the MAVLink IMU emulator "
                          f"on {SIM_IMU_CONNECTION!r} (simulation)")
        return dataclasses.replace(imu, connection=SIM_IMU_CONNECTION)

    def _sim_camera(self, cam):
        """[camera] of the host in simulation: always the rendered camera ("sim"); the base pose
        and image size stay, the hardware's calibration file does not apply to it (the
        simulated camera is calibrated from rendered views, `bench.backends.simcal`)."""
        if cam is None or cam.source == "sim":
            return cam
        note = f"[camera] source {cam.source!r} replaced by the simulated camera (simulation)"
        if cam.calibration is not None:
            note += f"; its calibration {str(cam.calibration)!r} is not used"
        self.notes.append(note)
        return dataclasses.replace(cam, source="sim", calibration=None)

    def _build(self, config, spec: SimSpec) -> None:
        # firmware
        self.fw = FirmwareSet()
        self._by_bus_node: dict[tuple[str, int], Any] = {}
        self._bus_of: dict[str, str] = {}
        self._bus_by_fw: dict[Any, SimCanBus] = {}
        # what an emulator factory gets of [sim]: the checked [sim.canopen.NAME] options and faults
        sim_all = {"canopen": {n: o.as_dict() for n, o in spec.canopen.items()},
                   "faults": [{"kind": f.kind, "device": f.device, **f.params()} for f in spec.faults],
                   "seed": self.seed}
        for name, ac in config.actuators.items():
            fw = emulator(ac)(name, ac, spec.actuators[name], self.codec, self._tx,
                              device_rng(self.seed, name), sim_all)
            self.fw.actuators[name] = fw
            self._register(fw, ac.bus)
        for name, fc in config.force_sensors.items():
            p = spec.forces[name]
            fw = emulator(fc)(name, fc, p, self.codec, self._tx,
                              device_rng(self.seed, p.noise_stream or name), sim_all)
            self.fw.forces[name] = fw
            self._register(fw, fc.bus)

        #: node id of the host's HEARTBEAT ([bench] host_node), routed to the actuators' watchdogs
        self.host_node = int(config.host_node)
        self._host_hb_id = 0x700 + self.host_node
        self._acts_on_bus: dict[str, list[ActuatorFirmware]] = {b: [] for b in self.buses}
        for fw in self.fw.actuators.values():
            self._acts_on_bus[self._bus_of[fw.name]].append(fw)
        rates = [f.p.rate_hz for f in self.fw.forces.values()]
        rates += [a.p.status_hz for a in self.fw.actuators.values()]
        self.tick_hz = float(spec.tick_hz or max(rates + [100.0]))
        self.tick_s = 1.0 / self.tick_hz
        self.plant_hz = float(spec.plant_hz or min(100.0, self.tick_hz))
        self._plant_every_default = max(1, int(round(self.tick_hz / self.plant_hz)))
        self._plant_every = self._plant_every_default
        self.motion_hz = float(spec.motion_hz or min(250.0, self.tick_hz))
        self._motion_every = max(1, int(round(self.tick_hz / self.motion_hz)))
        pump_hz = float(spec.pump_hz or self.tick_hz)
        self._pump_every = max(1, int(round(self.tick_hz / pump_hz)))
        self.devices_mode = spec.devices

        self.plant: Plant | None = None
        self.fixture: str | None = None
        self.rig: Rig | None = None
        self.imu_emulator: MavlinkImuEmulator | None = None
        self._imu_sock: Any = None  # the host IMU's socket (select() on it before the pump)
        self._imu_poll: Callable[[], None] | None = None
        self.camera: SimCamera | None = None
        self._pump: Callable[[], int] | None = None
        self._n = 0
        self._cancel: Callable[[], None] | None = None
        self._closed = False
        self.frames_rx = 0
        self.host_frames_unknown = 0
        self._positions: dict[str, float] = {}
        self.plant_failed = False
        self.failures: list[str] = []
        #: (device, message, exception) of a failure when no rig is attached (the served bench)
        self.on_failure: Callable[[str, str, BaseException], None] | None = None
        if spec.fixture is not None:
            self.mount(spec.fixture)

    # -- registry helpers used by the fault injector
    def _register(self, fw, bus: str) -> None:
        self._by_bus_node[(bus, fw.node_id)] = fw
        self._bus_of[fw.name] = bus
        self._bus_by_fw[fw] = self.buses[bus]
        fw.tx = self.buses[bus].send
        fw.attach_bus(self.buses[bus])  # CANopen nodes: host frames delivered synchronously

    def firmware(self, name: str, kind: str | None = None):
        """The emulator of a device by name; `kind` ("actuator" | "force") picks one of an actuator and a
        force sensor that share a name (the spring rig's "spring")."""
        if kind == "force":
            return self.fw.forces.get(name) or self.fw.actuators.get(name)
        return self.fw.actuators.get(name) or self.fw.forces.get(name)

    def devices(self) -> list[str]:
        return list(self.fw.actuators) + list(self.fw.forces)

    def bus_names(self) -> list[str]:
        return list(self.buses)

    # -- plant
    def mount(self, fixture: str | Plant | None, **params) -> Plant | None:
        """Swap the plant: a fixture name (built from drivers/sim/plants with the bench seed and
        [sim.plants.<fixture>] + `params`), a Plant instance, or None (nothing mounted: forces
        and loads are zero)."""
        self.plant_failed = False
        if fixture is None:
            self.plant, self.fixture = None, None
        elif isinstance(fixture, Plant):
            self.plant, self.fixture = fixture, fixture.fixture
            self._step_plant(self.clock.now(), 0.0)
        else:
            self.plant = self.build_plant(fixture, **params)
            self.fixture = fixture
            self._step_plant(self.clock.now(), 0.0)
        # a plant may ask for a slower step (`step_hz`, e.g. an expensive quasi-static solve)
        hz = self.plant.step_hz if self.plant is not None else None
        self._plant_every = self._plant_every_default
        if hz:
            self._plant_every = max(self._plant_every_default, int(round(self.tick_hz / float(hz))))
        self._apply_device_mode()
        return self.plant

    def build_plant(self, fixture: str, **params) -> Plant:
        """The plant of a fixture name with this bench's seed and [sim.plants.<fixture>] + `params`,
        not mounted (`mount` it; a served bench builds it off its real-time loop)."""
        if fixture not in FIXTURES:
            raise ConfigError(f"sim: unknown fixture {fixture!r}; known: {', '.join(FIXTURES)}")
        # the bench's robot description ([robot]), then [sim.plants.<fixture>], then `params`
        merged = robot_truth(fixture, self.robot, {**dict(self.plant_params.get(fixture, {})), **params})
        try:
            return make_plant(fixture, truth=merged or None, seed=self.seed)
        except ValueError as exc:
            if isinstance(exc, ConfigError):
                raise
            raise ConfigError(f"sim: cannot mount {fixture!r} ([sim.plants.{fixture}]): {exc}") from None

    def _apply_device_mode(self) -> None:
        mode = self.devices_mode
        if mode == "all":
            return
        if mode == "mounted":
            used = set(self.plant.forces_n()) | set(self.plant.actuator_loads_n()) if self.plant else set()
            used |= set(self.plant.devices) if self.plant else set()
        elif isinstance(mode, list | tuple):
            used = set(mode)
        else:
            raise ConfigError(f"[sim] devices must be 'all', 'mounted' or a list of names, got {mode!r}")
        for fw in self.fw.all():
            fw.quiet = fw.name not in used

    def _step_plant(self, t: float, dt: float) -> None:
        plant = self.plant
        if plant is None:
            for sensor in self.fw.forces.values():
                sensor.true_force_n = 0.0
            for act in self.fw.actuators.values():
                act.load_n = 0.0
            return
        pos = self._positions
        for name, act in self.fw.actuators.items():
            pos[name] = act.plant_position_mm
        plant.step(t, dt, pos)
        forces = plant.forces_n()
        for name, sensor in self.fw.forces.items():
            sensor.true_force_n = float(forces.get(name, 0.0))
        loads = plant.actuator_loads_n()
        for name, act in self.fw.actuators.items():
            act.load_n = float(loads.get(name, 0.0))

    # -- CAN tx/rx
    def route(self, name: str) -> None:
        """Point a node's transmit path at its bus, or through the fault injector while a
        frame fault is armed for it."""
        fw = self.firmware(name)
        if fw is None:
            return
        if name in self.faults.tx_faults:
            fw.tx = lambda msg, fw=fw: self._tx(fw, msg)
        else:
            fw.tx = self._bus_by_fw[fw].send

    def _tx(self, fw, msg: can.Message) -> None:
        bus = self._bus_by_fw[fw]
        if not self.faults.tx_faults:
            bus.send(msg)
            return
        for t_deliver, m in self.faults.on_tx(fw.name, msg, msg.timestamp, self.codec):
            if t_deliver <= self.clock.now():
                bus.send(m)
            else:
                m.timestamp = t_deliver
                self.clock.call_at(t_deliver, partial(_send_if_open, bus, m))

    def send_estop(self, source: int = 0) -> None:
        """The e-stop button: ESTOP (estop_active=1) on every bus, seen by every node."""
        t = self.clock.now()
        for bus in self.buses.values():
            msg = self.codec.frame("ESTOP", 0, {"estop_active": 1, "estop_source": source}, t)
            msg.arbitration_id = ESTOP_ID
            bus.send(msg)
        for fw in self.fw.actuators.values():
            fw.on_frame("ESTOP", {"estop_active": 1, "estop_source": source}, t)

    def _deliver_host_frames(self, t: float) -> None:
        for bus_name, bus in self.buses.items():
            for msg in bus.drain():
                self.frames_rx += 1
                if msg.arbitration_id == self._host_hb_id and len(msg.data) == 1:
                    # the CiA 301 host heartbeat (one byte): the CANopen drives' consumers see it
                    for fw in self._acts_on_bus[bus_name]:
                        fw.on_host_heartbeat({"hb_state": msg.data[0]}, t)
                    continue
                decoded = self.codec.decode(msg)
                if decoded is None:
                    self.host_frames_unknown += 1
                    continue
                name, node, values = decoded
                if name == "ESTOP":
                    for fw in self.fw.actuators.values():
                        if self._bus_of[fw.name] == bus_name:
                            fw.on_frame(name, values, t)
                    continue
                if name == "HEARTBEAT" and node == self.host_node:
                    # the host's heartbeat: every actuator's watchdog on this bus sees it
                    for fw in self._acts_on_bus[bus_name]:
                        fw.on_host_heartbeat(values, t)
                    continue
                target = self._by_bus_node.get((bus_name, node))
                if target is not None:
                    target.on_frame(name, values, t)

    # -- the tick
    def start(self) -> None:
        self._act_list = list(self.fw.actuators.values())
        self._force_list = list(self.fw.forces.values())
        if self._cancel is None:
            self._cancel = self.clock.call_every(self.tick_s, self._tick, phase_s=self.tick_s)

    def _tick(self) -> None:
        if self._closed:
            return
        try:
            self._tick_body()
        except Exception as exc:  # noqa: BLE001 - never let the bench die silently
            self._failure("sim", f"the simulated bench failed in its tick: {type(exc).__name__}: {exc}", exc)

    def _failure(self, device: str, message: str, exc: BaseException) -> None:
        """Report a failure of the simulation to the rig's safety layer (the run stops with a
        clear fault); without a rig, to `on_failure` (the served bench) or raise (bare SimBench)."""
        self.failures.append(message)
        if self.rig is None:
            if self.on_failure is None:
                raise exc
            self.on_failure(device, message, exc)
            return
        self.rig.safety.trip("device", message, device=device)

    def _tick_body(self) -> None:
        t = self.clock.now()
        dt = self.tick_s
        self._deliver_host_frames(t)
        h = 0.5 * dt
        # moving actuators integrate at motion_hz; idle ones only when a frame is due
        motion = self._n % self._motion_every == 0
        for fw in self._act_list:
            if (motion and fw.mode != "idle") or t + h >= fw.next_due_s or (
                    fw._pending and t + h >= fw._pending[0][0]):
                last = fw.last_service_s
                fw.service(t, dt if last is None else t - last)
        self._n += 1
        if self._n % self._plant_every == 0 and not self.plant_failed:
            try:
                self._step_plant(t, dt * self._plant_every)
            except Exception as exc:  # noqa: BLE001 - a plant error stops the run, with its message
                self.plant_failed = True
                self._failure(f"plant:{self.fixture}", f"simulated plant {self.fixture!r} failed: {exc}; "
                              "its forces and shape are frozen (remount it to continue)", exc)
        for sensor in self._force_list:
            if sensor._pending or t + h >= sensor.next_due_s:
                sensor.service(t, dt)
        imu = self.imu_emulator
        if imu is not None and imu.service(t, 0.5 * dt):
            imu.drain()
            # loopback UDP is delivered synchronously on Linux; make sure before the pump, so the
            # host reads the datagram in this same virtual tick (determinism)
            if self._imu_sock is not None:
                select.select([self._imu_sock], [], [], 0.1)
            if self._imu_poll is not None:
                self._imu_poll()
        if self._pump is not None and self._n % self._pump_every == 0:
            self._pump()

    # -- attaching the host side (drivers.sim.backend.SimBackend calls this from the Rig)
    def attach(self, rig: Rig) -> None:
        """Wire a Rig opened on `host_config` to this bench: IMU target, camera, pump, faults."""
        self.rig = rig
        self._pump = rig.pump
        imu = rig.imu
        host = self.host_config
        if imu is not None and host.imu is not None:
            addr = imu.local_address
            if addr is None:
                raise ConfigError("sim: the host IMU has no local UDP address to send to")
            isim = {"raw_messages": (host.imu.raw_message,), **self.spec.imu.kwargs()}
            self.imu_emulator = MavlinkImuEmulator(
                (addr[0] if addr[0] not in ("", "0.0.0.0") else "127.0.0.1", int(addr[1])),
                self.tip_rpy, device_rng(self.seed, "__imu__"), t0_s=self.t0_s,
                system_id=host.imu.system_id or 1, **isim)
            self._imu_sock = imu.socket
            # consume what was just sent in this same tick (the rig's own poll, with its error
            # handling; its periodic poll in pump() then finds nothing new)
            self._imu_poll = rig.poll_imu
        cam = host.camera
        if cam is not None and cam.source == "sim" and rig.camera is None:
            self.camera = SimCamera(self, cam)
            rig.attach_camera(self.camera)
        self._arm_config_faults()
        self.start()

    def serve(self, imu_target: tuple[str, int] | None = None) -> None:
        """Start without a Rig of its own (the served bench, `bench sim serve`: a host in another
        process reaches the buses through bridges): the IMU emulator sends to `imu_target`, the
        config's [[sim.faults]] are armed, the tick starts. The caller advances the clock."""
        imu = self.config.imu
        if imu is not None and imu_target is not None:
            isim = {"raw_messages": (imu.raw_message,), **self.spec.imu.kwargs()}
            self.imu_emulator = MavlinkImuEmulator(imu_target, self.tip_rpy, device_rng(self.seed, "__imu__"),
                                                   t0_s=self.t0_s, system_id=imu.system_id or 1, **isim)
        self._arm_config_faults()
        self._apply_device_mode()  # [sim] devices = "mounted" and nothing mounted yet: every device quiet
        self.start()

    def _arm_config_faults(self) -> None:
        for spec in self.spec.faults:   # checked with the config (parse_sim)
            self.faults.inject_checked(spec)

    def host_buses(self) -> dict[str, can.BusABC]:
        """The host's buses on this bench's channels (`SimHostBus`, closed with the bench)."""
        if not self._host_buses:
            self._host_buses = {name: SimHostBus(ch) for name, ch in self.channels.items()}
        return dict(self._host_buses)

    def wrap_host_bus(self, name: str, bus: can.BusABC) -> can.BusABC:
        """The host's bus with bus-error injection (`FaultyBus`)."""
        return FaultyBus(bus, name, self.faults.bus_errors)

    def tip_rpy(self) -> tuple[float, float, float]:
        return self.plant.tip_rpy_rad() if self.plant is not None else (0.0, 0.0, 0.0)

    def truth(self) -> dict:
        out: dict[str, Any] = {"seed": self.seed, "fixture": self.fixture}
        if self.plant is not None:
            out["plant"] = self.plant.truth()
        out["actuators"] = {n: {"backlash_mm": f.p.backlash_mm, "start_mm": f.p.start_mm,
                                "true_nut_mm": f.nut_mm} for n, f in self.fw.actuators.items()}
        out["force_sensors"] = {n: {"noise_n": f.p.noise_n, "gain_n_per_count": f.p.gain_n_per_count,
                                    "offset_n": f.p.offset_n} for n, f in self.fw.forces.items()}
        return out

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._cancel is not None:
            self._cancel()
        if self.imu_emulator is not None:
            self.imu_emulator.close()
        for bus in [*self.faults.bus_errors.wrappers, *self.buses.values(), *self._host_buses.values()]:
            bus.shutdown()
        for fw in self.fw.all():
            fw.detach()


def _send_if_open(bus: SimCanBus, msg: can.Message) -> None:
    """A delayed frame is delivered unless its bus was closed meanwhile."""
    if bus._open is not False:
        bus.send(msg)


def _load(config) -> BenchConfig:
    if config is None:
        return load_sim_config()
    if isinstance(config, BenchConfig):
        return config
    if isinstance(config, str | Path):
        return load_config(config)
    raise ConfigError(f"open_sim_rig: config must be a path or a BenchConfig, got {type(config).__name__}")


def open_sim_rig(config=None, *, seed: int | None = None, fixture: str | None = None, faults: Iterable = (),
                 options: SimOptions | None = None, calibrator: Callable[[Rig], Any] | None = None,
                 hub: EventHub | None = None) -> Rig:
    """A Rig (drivers/rig.py) on the simulated bench; `rig.sim` is its SimControl.

    `config`: a BenchConfig, a TOML path or None (drivers/bench.sim.toml); `seed` (default the
    config's [sim] seed, else 0) seeds every noise source; `fixture` (default [sim] fixture;
    "none": nothing) is mounted; `faults` are armed like ``[[sim.faults]]`` entries;
    `calibrator(rig)` makes the simulated camera's calibration (`rig.sim.camera_calibration()`;
    the composition root `bench.backends.compose` passes `bench.backends.simcal.sim_calibration`);
    `hub`: the event stream the rig emits into (`drivers.rig.Rig`).
    """
    cfg = _load(config)
    opts = dataclasses.replace(options) if options is not None else SimOptions()
    if opts.seed is None:
        opts.seed = seed
    if fixture is not None:
        opts.fixture = fixture
    opts.faults = list(opts.faults) + list(faults)
    bench = SimBench(cfg, clock=VirtualClock(), options=opts)
    try:
        backend = SimBackend(bench, calibrator=calibrator)
    except BaseException:
        bench.close()
        raise
    return Rig(bench.host_config, backend=backend, hub=hub)


__all__ = ["FIXTURES", "SIM_IMU_CONNECTION", "SimBench", "SimCamera", "SimControl", "SimOptions",
           "open_sim_rig"]
