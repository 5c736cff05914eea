"""The Rig: what the engine drives (docs/contracts.md "Rig").

::

    rig = open_rig(config, *, backend=None, hub=None) -> Rig   (hardware: HardwareBackend by default)
    rig = Rig(config, backend=Backend)                         (any backend)
    rig.clock  rig.config  rig.actuators[name]  rig.loadcells[name]  rig.tension  rig.imu  rig.camera
    rig.wait(duration_s)           time passes while devices are serviced; raises SafetyFault once tripped
    rig.wait_until(pred, timeout_s) -> bool   (also raises SafetyFault once tripped)
    rig.subscribe(cb) -> unsubscribe   cb(RigEvent) for every frame, state, IMU message, image, command, fault
    rig.stop_all(reason)           every actuator gets STOP
    rig.faults                     list[SafetyFault], the first one is why the run stopped
    rig.sim                        SimControl | None (the simulated bench's knobs: tests, `bench sim`)
    rig.capabilities               what the backend answers itself (`drivers.backend.Capabilities`)
    rig.close()

The Rig runs on one `drivers.backend.Backend` (clock, buses, IMU link, camera, scheduling,
hooks) and switches on its `Scheduling` only, never on a clock's type:

* THREADS (hardware, `HardwareBackend`): one receive thread per bus (recv with a timeout,
  dispatch under one lock) and a supervisor thread (heartbeat checks, IMU poll). Device
  states update in the background; `wait` sleeps.
* VIRTUAL (the simulated bench `drivers.sim.backend.SimBackend`, or any virtual clock): the
  backend calls `Rig.pump()` from its clock tick (``pumps_rig``), else the rig schedules
  `pump` itself; `wait(d)` advances the clock (in slices, stopping at a fault).
* LOG (replay, `bench.backends.replay.ReplayBackend`): a `LogClock` and replay buses;
  the clock follows the frames' timestamps and `wait` pumps until the log time has passed.
* POLL: no threads on a real clock; `wait` pumps the buses.

What the rig runs on (clock, ready-made buses, IMU link, camera, scheduling, supervision, the
host heartbeat) is the backend's to say: ``Rig(config, backend=HardwareBackend(clock, buses=...,
scheduling=..., supervise=..., host_heartbeat=...))``. The simulated bench is composed by
`bench.backends.compose` (drivers never import drivers.sim).

Extensions beyond the contract: `pump()`, `safety` (the `SafetySupervisor`),
`clear_faults()`, `links` (per-bus `CanLink` with counters), `bus_stats()`,
`devices()` (rows for `bench devices`), `force_sensors`, `attach_camera(backend)`, `hub`.
`Actuator.state` / `ForceSensor.force_n` are None until the first frame arrives.

`Rig(config, *, backend=None, schedule_pump=None, pump_period_s=0.001, dbc_path=None, set_rates=True,
hub=None)`:

* ``backend``: what the rig runs on (default `HardwareBackend()`: the config's buses, a wall clock);
  its ``supervise`` (heartbeat/data-loss watches) and ``host_heartbeat`` (the host's own HEARTBEAT,
  0x700 + ``[bench] host_node`` at ``[safety] host_heartbeat_hz``, `drivers.host_heartbeat`; both
  off for LogClock replay, whose log holds the recorded ones). On a virtual clock the heartbeat
  beats from a clock task, on hardware from the supervisor thread (or `pump`). `rig.host_heartbeat`;
* ``schedule_pump``: on a virtual clock, pump every ``pump_period_s`` (default: unless the
  backend pumps);
* ``hub``: the `common.events.EventHub` to emit into (the run's bus, subscribed before the rig
  opens; default: a new one);
* ``set_rates``: send FORCE_CMD SET_RATE with each sensor's ``rate_hz`` when opening.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import can

from common.errors import ConfigError, SafetyFault
from common.events import EventHub, RigEvent, Subscriber
from drivers.actuator import Actuator
from drivers.backend import Backend, Capabilities, HardwareBackend, Scheduling
from drivers.camera import Camera, CameraBackend, GrabBackend
from drivers.can_link import ESTOP_ID, CanLink, Codec, DeviceStats
from drivers.clock import Clock, LogClock, VirtualClock
from drivers.config import BenchConfig, load_config
from drivers.device_protocols import driver_class, host_heartbeat_formats, table_of
from drivers.force import ForceSensor
from drivers.host_heartbeat import HostHeartbeat
from drivers.safety import SafetySupervisor

if TYPE_CHECKING:
    from drivers.imu import TipImu

__all__ = ["STARTUP_EVENTS", "Backend", "Rig", "RigEvent", "Scheduling", "open_rig"]

#: the events a rig keeps from the start of its opening until a subscriber takes them
STARTUP_EVENTS = 50_000

#: the host is behind its bus when it handles frames this fraction of the heartbeat timeout after they
#: arrived: the fault then says so, before the heartbeat watches blame the devices for the same delay
BEHIND_FRACTION = 0.8


class Rig:
    """The device layer of one bench, on one `Backend`. Build with `open_rig` or `bench.backends.compose`."""

    def __init__(
        self,
        config: BenchConfig | str | Path,
        *,
        backend: Backend | None = None,
        schedule_pump: bool | None = None,
        pump_period_s: float = 0.001,
        dbc_path: str | Path | None = None,
        set_rates: bool = True,
        hub: EventHub | None = None,
    ):
        self.config: BenchConfig = load_config(config)
        if backend is None:
            backend = HardwareBackend()
        #: what the rig runs on (drivers/backend.py)
        self.backend: Backend = backend
        self.scheduling: Scheduling = backend.scheduling
        self.clock: Clock = backend.clock
        #: the simulated bench's controls (`SimControl`), set by the simulation backend; None otherwise
        self.sim: Any = None
        #: who performs the operator's steps on hardware (`drivers.operator`, ``[operator] channel``);
        #: None: a person at the terminal
        self.operator = backend.operator_channel(self.config)
        self.closed = False
        self._lock = threading.RLock()
        #: the event stream the rig emits into: the run's bus when one was given (its subscribers
        #: then see everything from the first frame the rig sends while opening)
        self.hub = hub if hub is not None else EventHub()
        self.hub.on_error = self._subscriber_error
        # the devices' start-up (NMT reset, boot-up, SDO configuration) happens before anything can
        # subscribe: keep it until a subscriber takes it (`subscribe(cb, startup=True)`)
        self.hub.hold(limit=STARTUP_EVENTS)
        self.codec = Codec(dbc_path if dbc_path is not None else self.config.dbc_path)
        self.safety = SafetySupervisor(self.config.safety, self.clock, self.hub, self._stop_all_for_safety,
                                       lock=self._lock)
        self._threads: list[threading.Thread] = []
        self._stop_threads = threading.Event()
        self._cancel_pump: Callable[[], None] | None = None
        self.pump_period_s = float(pump_period_s)
        self.estop_stats = DeviceStats()
        self._startup_notes: list[str] = []
        #: periodic tasks of the devices run by `pump` when nothing else schedules them (POLL scheduling,
        #: e.g. a CANopen SYNC producer): fn(now)
        self.services: list[Callable[[float], None]] = []
        self.links: dict[str, CanLink] = {}
        self.actuators: dict[str, Actuator] = {}
        self.loadcells: dict[str, ForceSensor] = {}
        self.tension: ForceSensor | None = None
        self.imu: TipImu | None = None
        self.camera: Camera | None = None
        unknown = set(backend.given_buses) - set(self.config.buses)
        if unknown:
            raise ConfigError(f"open_rig: buses {sorted(unknown)} are not in the config's [buses]")
        self._link_list: list[CanLink] = []
        try:
            self._open_devices()
        except BaseException:
            self.close(stop=False)
            raise
        self._link_list = list(self.links.values())
        self._next_imu_poll = -math.inf
        self._imu_period = self.config.imu.poll_period_s if self.config.imu else 0.005
        self.threaded = self.scheduling is Scheduling.THREADS
        self.safety.arm()
        # replay: heartbeats are history, not supervision (the log's own faults are recorded)
        self.safety.enabled = backend.supervise
        #: the host's own HEARTBEAT, which the devices' watchdogs supervise
        self.host_heartbeat = HostHeartbeat(self._link_list, self.codec, self.clock, self.config.host_node,
                                            self.config.safety.host_heartbeat_hz,
                                            host_heartbeat_formats(self.config))
        if backend.host_heartbeat:
            if self.scheduling is Scheduling.VIRTUAL:
                self.host_heartbeat.start_virtual()
            else:
                self.host_heartbeat.start()
        if set_rates:
            try:
                for s in self.force_sensors.values():
                    s.set_rate(s.config.rate_hz)
            except BaseException:
                self.close(stop=False)
                raise
        if self.threaded:
            self.hub.lock = self._lock  # callbacks from receive threads and the engine never overlap
            self._start_threads()
        elif self.scheduling is Scheduling.VIRTUAL and (
                schedule_pump if schedule_pump is not None else not backend.pumps_rig):
            self._cancel_pump = cast(VirtualClock, self.clock).call_every(self.pump_period_s, self.pump)
        try:
            backend.attach(self)
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------ set-up
    def _open_devices(self) -> None:
        cfg = self.config
        backend = self.backend
        for name, bcfg in cfg.buses.items():
            bus, owns = backend.bus(name, bcfg)
            bus = backend.wrap_host_bus(name, bus)
            link = CanLink(name, bus, self.codec, self.clock, self.hub, owns_bus=owns,
                           on_bus_error=self._bus_error, on_handler_error=self._handler_error)
            link.register(ESTOP_ID, "ESTOP", partial(self._on_estop, name), self.estop_stats)
            self.links[name] = link
        for name, acfg in cfg.actuators.items():  # each device by the driver of its protocol
            self.actuators[name] = driver_class(acfg)(acfg, self.links[acfg.bus], self)
        for name, fcfg in cfg.loadcells.items():
            self.loadcells[name] = driver_class(fcfg)(fcfg, self.links[fcfg.bus], self)
        if cfg.tension is not None:
            self.tension = driver_class(cfg.tension)(cfg.tension, self.links[cfg.tension.bus], self)
        if cfg.imu is not None:
            from drivers.imu import TipImu

            self.imu = TipImu(cfg.imu, self.clock, self.hub, self.safety, connection=backend.imu_connection())
        camera = backend.camera_backend(cfg.camera)
        if camera is not None:
            self.attach_camera(camera)

    def attach_camera(self, backend: CameraBackend | GrabBackend) -> Camera:
        """Use `backend` (read(t_s) -> Frame, or grab() -> Frame) as rig.camera."""
        self.camera = Camera(self.config.camera, backend, self.clock, self.hub)
        return self.camera

    def device_records(self) -> dict[str, dict[str, Any]]:
        """What each device's protocol records in a log about it (a CANopen node: identity and its PDO
        mapping as read back), by config table ("actuators.NAME", `table_of`); devices with nothing to
        record are left out."""
        devs = (*self.actuators.values(), *self.force_sensors.values())
        return {table_of(d.config): rec for d in devs if (rec := d.log_record())}

    @property
    def notes(self) -> list[str]:
        """What opening the devices skipped or decided (e.g. an object a vendor's EDS lacks), one line
        each: the runner writes them to the log's events and the console."""
        devs = (*self.actuators.values(), *self.force_sensors.values())
        return [n for dev in devs for n in dev.notes] + self._startup_notes

    @property
    def capabilities(self) -> Capabilities:
        """What the backend answers itself: operator actions, truth, camera calibration (`Capabilities`)."""
        return self.backend.capabilities()

    @property
    def force_sensors(self) -> dict[str, ForceSensor]:
        """Load cells and the tension sensor by name."""
        out: dict[str, ForceSensor] = dict(self.loadcells)
        if self.tension is not None:
            out[self.tension.name] = self.tension
        return out

    # ------------------------------------------------------------------ servicing
    def pump(self) -> int:
        """Drain every bus without blocking and dispatch; poll the IMU; run the safety checks.

        The simulated bench calls this from its virtual-clock tick. Returns the number of CAN frames.
        """
        n = 0
        for link in self._link_list:
            n += link.poll()
        self._service(self.clock.now())
        return n

    def _service(self, now: float) -> None:
        hb = self.host_heartbeat
        if hb.running and self.scheduling in (Scheduling.LOG, Scheduling.POLL):
            hb.service(now)
        for fn in self.services:
            fn(now)
        imu = self.imu
        if imu is not None and now >= self._next_imu_poll:
            self._next_imu_poll = now + self._imu_period
            self.poll_imu()
        self.safety.check(now)

    def poll_imu(self) -> None:
        """Read what the tip IMU sent (a failed receive trips safety, it does not raise).

        `pump` polls every ``[imu] poll_period_s``; a backend whose IMU emulator just sent calls
        it directly so the message is consumed in the same virtual tick."""
        if self.imu is None:
            return
        try:
            self.imu.poll()
        except Exception as exc:
            self.safety.trip("bus", f"tip IMU link {self.imu.config.connection!r}: receive failed: {exc}",
                             device="imu")

    @property
    def threads_running(self) -> bool:
        """A receive or supervisor thread of the rig is alive (False before they start and after close)."""
        return any(th.is_alive() for th in self._threads)

    def _start_threads(self) -> None:
        for link in self._link_list:
            th = threading.Thread(target=self._receive_thread, args=(link,), name=f"rig-rx-{link.name}",
                                  daemon=True)
            self._threads.append(th)
        self._threads.append(threading.Thread(target=self._supervisor_thread, name="rig-supervisor",
                                              daemon=True))
        for th in self._threads:
            th.start()

    def _receive_thread(self, link: CanLink) -> None:
        try:
            link.run_receive_thread(self._stop_threads, self._lock)
        except BaseException as exc:  # never die silently
            if not self._stop_threads.is_set():
                with self._lock:
                    self.safety.bus_error(link.name, "receive thread", exc)

    def _supervisor_thread(self) -> None:
        period = min(self.config.safety.check_period_s, self._imu_period)
        hb = self.host_heartbeat
        if hb.running:
            period = min(period, 0.1 * hb.period_s)
        # a host that did not run for longer than a device's heartbeat timeout (the process stopped,
        # swapped out, a starved machine) stalled: the drives' own watchdogs may have stopped them
        stall_s = self.config.safety.heartbeat_timeout_s
        last = time.monotonic()
        resumed_t = -math.inf  # after a stall, the frames that waited meanwhile are late, not the host

        def ran_on() -> None:
            nonlocal last, resumed_t
            now = time.monotonic()
            gap, last = now - last, now
            if gap > stall_s:
                self.safety.host_stalled(gap, stall_s)
                resumed_t = self.clock.now()

        while not self._stop_threads.wait(period):
            try:
                with self._lock:
                    ran_on()
                    hb.service(self.clock.now())
                    self.poll_imu()
                    # again right before the checks: a stop that fell inside this turn must not reach
                    # the watches as the devices' silence or the frames' lateness
                    ran_on()
                    for link in self._link_list:  # said before the watches trip on the same lateness
                        if link.lag_s > BEHIND_FRACTION * stall_s and link.last_arrival_t > resumed_t:
                            self.safety.host_behind(link.name, link.lag_s, stall_s)
                    self.safety.check()
            except BaseException as exc:  # noqa: BLE001 - report, keep supervising
                with self._lock:
                    self.safety.trip("bus", f"rig supervisor failed: {exc!r}", device="supervisor")

    # ------------------------------------------------------------------ time
    def wait(self, duration_s: float) -> None:
        """Let `duration_s` pass while devices are serviced; raises SafetyFault once safety has tripped."""
        if not (isinstance(duration_s, int | float) and duration_s >= 0 and math.isfinite(duration_s)):
            raise ValueError(f"rig.wait: duration_s must be a finite number >= 0, got {duration_s!r}")
        self.safety.raise_if_faulted()
        clock = self.clock
        end = clock.now() + duration_s
        scheduling = self.scheduling
        if scheduling is Scheduling.THREADS:
            self.safety.tripped.wait(duration_s)
        elif scheduling is Scheduling.VIRTUAL:
            step = max(self.pump_period_s, self.config.safety.check_period_s)
            advance_to = cast(VirtualClock, clock).advance_to  # VIRTUAL scheduling: a virtual clock
            while clock.now() < end and not self.safety.faulted:
                advance_to(min(end, clock.now() + step))
        elif scheduling is Scheduling.LOG:
            self._wait_following_log(end)
        else:
            self._wait_pumping(end)
        self.safety.raise_if_faulted()

    def _wait_following_log(self, end: float) -> None:
        """Replay: consume frames only up to the end of the wait (the clock follows them)."""
        clock = cast(LogClock, self.clock)  # LOG scheduling: a clock set from the log
        while clock.now() < end and not self.safety.faulted:
            n = 0
            for link in self._link_list:
                n += link.poll(until_t=end)
            self._service(clock.now())
            if n == 0:  # the log has no more frames for now: let its time pass
                clock.set(end)
                break

    def _wait_pumping(self, end: float) -> None:
        clock = self.clock
        while clock.now() < end and not self.safety.faulted:
            if self.pump() == 0:
                time.sleep(0.0005)

    def wait_until(self, pred: Callable[[], bool], timeout_s: float) -> bool:
        """Service devices until `pred()` is true (True) or `timeout_s` has passed (False).

        Raises SafetyFault once safety has tripped.
        """
        if not (isinstance(timeout_s, int | float) and timeout_s >= 0):
            raise ValueError(f"rig.wait_until: timeout_s must be >= 0, got {timeout_s!r}")
        self.safety.raise_if_faulted()
        if pred():
            return True
        clock = self.clock
        deadline = clock.now() + timeout_s
        step = self.pump_period_s if self.scheduling is not Scheduling.THREADS else 0.005
        while True:
            remaining = deadline - clock.now()
            if remaining <= 0:
                return bool(pred())
            self.wait(min(step, remaining))
            if pred():
                return True

    # ------------------------------------------------------------------ events and safety
    def subscribe(self, cb: Subscriber, *, startup: bool = False) -> Callable[[], None]:
        """cb(RigEvent) for every raw frame, decoded state, IMU message, image, command and fault.

        ``startup=True`` (the recorder): first every event since the rig started opening (the NMT
        reset, boot-up, SDO configuration and identity reads of the start-up), held by the rig's hub
        until then (at most STARTUP_EVENTS; `notes` says how many were not kept), then the live
        events. The held events go to the first such subscriber."""
        with self._lock:
            if not startup:
                return self.hub.subscribe(cb)
            off = self.hub.subscribe(cb, backlog=True)
            if self.hub.release():
                self._startup_notes.append(f"the start-up held more than {STARTUP_EVENTS} events before the "
                                           f"recording started: the first {STARTUP_EVENTS} are in the log")
            return off

    @property
    def faults(self) -> list[SafetyFault]:
        return self.safety.faults

    def clear_faults(self) -> None:
        """Accept new motion commands again (after the cause of the faults was fixed)."""
        with self._lock:
            self.safety.clear()
            for a in self.actuators.values():  # CiA 402 drives: FAULT RESET
                a.on_clear_faults()

    def stop_all(self, reason: str = "stop_all") -> list[tuple[str, BaseException]]:
        """STOP to every actuator (each attempted even if one fails); returns the failures."""
        return self._stop_all(reason, False)

    def _stop_all(self, reason: str, disable: bool) -> list[tuple[str, BaseException]]:
        failures: list[tuple[str, BaseException]] = []
        with self._lock:
            for name, act in self.actuators.items():
                try:
                    act.stop(reason=reason)
                    if disable:
                        act.disable()
                except Exception as exc:
                    failures.append((name, exc))
        return failures

    def _stop_all_for_safety(self, reason: str, disable: bool) -> list[tuple[str, BaseException]]:
        return self._stop_all(reason, disable)

    def _on_estop(self, bus: str, v: dict, t: float) -> None:
        if v["estop_active"]:
            self.safety.estop(bus, v["estop_source"])

    def _bus_error(self, link: CanLink, direction: str, exc: BaseException) -> None:
        self.safety.bus_error(link.name, direction, exc)

    def _handler_error(self, link: CanLink, msg: can.Message, exc: BaseException) -> None:
        self.safety.trip("bus", f"CAN bus {link.name!r}: handling frame 0x{msg.arbitration_id:03X} failed: "
                         f"{type(exc).__name__}: {exc}", device=link.name)

    def _subscriber_error(self, cb: Subscriber, exc: BaseException) -> None:
        name = getattr(cb, "__qualname__", None) or repr(cb)
        self.safety.trip("recorder", f"event subscriber {name} raised {type(exc).__name__}: {exc}; "
                         "motion stopped", device="subscriber")

    # ------------------------------------------------------------------ inspection
    def devices(self) -> list[dict[str, Any]]:
        """One row per configured device: name, kind, bus, node, state, value, age_s, counters."""
        now = self.clock.now()
        rows: list[dict[str, Any]] = []

        def age(t):
            return None if t is None else now - t

        for a in self.actuators.values():
            st = a.state
            if st is None:
                state, value = "no status", None
            else:
                flags = [f for f, on in (("enabled", st.enabled), ("homed", st.homed), ("moving", st.moving),
                                         ("LIMIT_LOW", st.limit_low), ("LIMIT_HIGH", st.limit_high)) if on]
                if st.fault:
                    flags.append(f"FAULT {a.fault_name}")
                state, value = " ".join(flags) or "idle", f"{st.position_mm:.3f} mm {st.current_a:+.2f} A"
            rows.append(dict(name=a.name, kind="actuator", protocol=a.config.protocol, bus=a.bus, node=a.node,
                             state=state, value=value,
                             age_s=age(st.t_s if st else None), rate_hz=a.status_rate_hz,
                             heartbeat=a.hb_state_name,
                             heartbeat_age_s=age(a.last_heartbeat_t), frames=a.stats.frames,
                             protocol_errors=a.stats.protocol_errors, last_problem=a.stats.last_problem,
                             **a.device_info()))
        for s in self.force_sensors.values():
            fs = s.state
            value = None if fs is None else f"{fs.force_n:+.4f} N ({fs.counts} counts)"
            state = "no data" if fs is None else ("OVERLOAD" if fs.overload else "ok") + (
                " tared" if fs.tared or s.tare_n else "")
            rows.append(dict(name=s.name, kind=s.kind, protocol=s.config.protocol, bus=s.bus, node=s.node,
                             state=state, value=value,
                             age_s=age(fs.t_s if fs else None), rate_hz=s.sample_rate_hz,
                             heartbeat=s.hb_state_name,
                             heartbeat_age_s=age(s.last_heartbeat_t), frames=s.stats.frames,
                             protocol_errors=s.stats.protocol_errors, dropped=s.dropped,
                             duplicates=s.duplicates, last_problem=s.stats.last_problem,
                             **s.device_info()))
        if self.imu is not None:
            att = self.imu.attitude
            value = None if att is None else "rpy {:+.2f} {:+.2f} {:+.2f} deg".format(
                *(math.degrees(x) for x in att[1:]))
            rows.append(dict(name="imu", kind="imu", bus="mavlink", node=self.imu.config.system_id,
                             state="no data" if att is None else "ok", value=value,
                             age_s=age(att[0] if att else None), heartbeat="-" if
                             self.imu.last_heartbeat_t is None else "ok",
                             heartbeat_age_s=age(self.imu.last_heartbeat_t), frames=self.imu.messages,
                             protocol_errors=self.imu.protocol_errors, last_problem=self.imu.last_problem))
        if self.camera is not None:
            lf = self.camera.last_frame
            rows.append(dict(name="camera", kind="camera", bus="-", node=None,
                             state="ready" if lf is None else "ok",
                             value=None if lf is None else f"{lf.image.shape[1]}x{lf.image.shape[0]}",
                             age_s=age(lf.t_s if lf else None), heartbeat="-", heartbeat_age_s=None,
                             frames=self.camera.frames, protocol_errors=0, last_problem=None))
        return rows

    def bus_stats(self) -> dict[str, dict[str, Any]]:
        return {name: link.stats.as_dict() for name, link in self.links.items()}

    # ------------------------------------------------------------------ close
    def close(self, *, stop: bool = True) -> None:
        """STOP every actuator (best effort), stop the threads, close buses, IMU and camera."""
        if self.closed:
            return
        if stop:
            try:
                self.stop_all("rig closed")
            except Exception:  # noqa: BLE001 - best effort
                pass
        self.closed = True
        hb = getattr(self, "host_heartbeat", None)
        if hb is not None:
            hb.stop()
        self._stop_threads.set()
        for th in self._threads:
            th.join(timeout=1.0)
        if self._cancel_pump is not None:
            self._cancel_pump()
        if self.imu is not None:
            self.imu.close()
        if self.camera is not None:
            self.camera.close()
        self._close_links()
        self.backend.close()

    def _close_links(self) -> None:
        for link in self.links.values():
            link.close()

    def __enter__(self) -> Rig:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_rig(config: BenchConfig | str | Path | None = None, *, backend: Backend | None = None,
             **kwargs: Any) -> Rig:
    """Open the bench of `config` (a BenchConfig or a TOML path) on hardware: `HardwareBackend()`
    (the config's buses, a `WallClock`, receive threads) unless another ``backend=`` is given;
    `kwargs` as `Rig`. The simulated bench is not opened here (drivers never import drivers.sim):
    ``bench.backends.compose.open_bench(config, mode="sim")`` or `drivers.sim.bench.open_sim_rig`.
    """
    if config is None:
        raise ConfigError("open_rig: no bench config given (pass a TOML path; the simulated bench: "
                          "bench.backends.compose.open_bench(mode='sim'))")
    return Rig(config, backend=backend, **kwargs)
