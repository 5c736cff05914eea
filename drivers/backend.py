"""The backend seam under the Rig: what a bench runs on (hardware, simulation, replay).

As python-can draws `can.BusABC` under every interface, a `Backend` is everything the
`drivers.rig.Rig` needs from the world below it, so the Rig has one code path:

* ``clock``              the time source (`drivers.clock`);
* ``scheduling``         how devices are serviced and how ``rig.wait`` lets time pass
                         (`Scheduling`: receive threads / virtual-time pump / log-following / polling);
* ``bus(name, cfg)``     the python-can bus of a ``[buses.NAME]`` entry (and whether the rig owns it);
* ``wrap_host_bus``      a hook around each host bus (the simulation injects bus errors there);
* ``imu_connection()``   a ready pymavlink connection, or None to open ``[imu] connection``;
* ``camera_backend(c)``  the `drivers.camera.CameraBackend` of ``[camera]``, or None;
* ``operator_channel(c)`` who performs the operator's steps: the `drivers.operator.OperatorChannel`
                         of ``[operator] channel``, or None (a person at the terminal; the simulated
                         bench does them itself through ``rig.sim``; replay has none);
* ``supervise``, ``host_heartbeat``  whether safety watches data loss and the host beats
                         (off in replay: the log holds the recorded heartbeats and faults);
* ``pumps_rig``          the backend calls ``rig.pump()`` itself (the simulated bench's tick);
* ``attach(rig)``        called once the Rig's devices are open; ``close()`` when the Rig closes;
* ``capabilities()``     what the backend answers itself (`Capabilities`: operator actions, the
                         world's truth, a camera calibration of its own, whether devices must be
                         heard from in real time), so the bench never asks which backend it is.

Backends: `HardwareBackend` (here: real buses, `WallClock`, OpenCV camera), the simulated
bench's `drivers.sim.backend.SimBackend`, and replay's `bench.backends.replay.ReplayBackend`.
To add one, subclass `Backend` and override what differs; `bench.backends.compose.open_bench` is the
one place that chooses and builds a backend (docs/contracts.md "Backends").
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import can

from drivers.camera import GENICAM_PREFIX, CameraBackend, OpenCVBackend
from drivers.can_link import open_bus
from drivers.clock import Clock, WallClock
from drivers.config import BenchConfig, BusConfig, CameraConfig
from drivers.operator import OperatorChannel

__all__ = ["Backend", "Capabilities", "HardwareBackend", "OperatorCapability", "Scheduling"]


class Scheduling(enum.Enum):
    """How a Rig services its devices and lets time pass in ``wait``."""

    #: receive threads per bus + a supervisor thread; ``wait`` sleeps (hardware, wall clock)
    THREADS = "threads"
    #: no threads: the clock's tasks service the devices; ``wait`` advances virtual time
    VIRTUAL = "virtual"
    #: no threads: ``wait`` consumes the log's frames up to its end, the clock follows them (replay)
    LOG = "log"
    #: no threads on a real clock: ``wait`` pumps the buses until the time has passed
    POLL = "poll"

    @classmethod
    def for_clock(cls, clock: Clock, *, threaded: bool | None = None) -> Scheduling:
        """The scheduling a clock implies (`Clock.advances`): wall → THREADS, virtual → VIRTUAL,
        log → LOG; ``threaded=True`` forces THREADS, ``threaded=False`` on a wall clock gives POLL."""
        if threaded:
            return cls.THREADS
        advances = clock.advances
        if advances == "virtual":
            return cls.VIRTUAL
        if advances == "log":
            return cls.LOG
        return cls.THREADS if threaded is None else cls.POLL


class OperatorCapability(Protocol):
    """Answers an operator action (duck-typed: ``action.kind``, ``action.params()``,
    ``action.instruction()``; bench.running.actions) without a person: returns what is recorded of
    the answer (a dict, e.g. ``{"automated": True}``), or raises naming what it cannot do."""

    def perform(self, action: Any) -> dict[str, Any]: ...


@dataclass(frozen=True)
class Capabilities:
    """What a backend declares it answers itself (docs/contracts.md "Backends").

    * ``mode``: "hardware", "sim", "replay" (or a lab's backend name), recorded in the log;
    * ``operator``: answers operator actions (`OperatorCapability`); None: a person is asked;
    * ``truth``: ``() -> dict``, the world's true state now (the simulated plants); None: unknown;
    * ``truth_snapshot``: ``() -> dict``, the truth with the plant's diagnostics (for `RecordTruth`);
    * ``calibrate_camera``: ``() -> Calibration`` made by the backend itself (the simulated camera's
      rendered boards); None: the config's calibration file;
    * ``notes``: what the backend replaced (one line each, e.g. a simulated IMU), recorded;
    * ``check_devices_answer``: devices answer in their own (real) time: before the first step the
      engine checks each device the plan uses has been heard from (off in virtual time).
    """

    mode: str = "hardware"
    operator: OperatorCapability | None = None
    truth: Callable[[], dict] | None = None
    truth_snapshot: Callable[[], dict] | None = None
    calibrate_camera: Callable[[], Any] | None = None
    notes: tuple[str, ...] = ()
    check_devices_answer: bool = True


class Backend:
    """Base backend: a clock plus optional ready-made buses, IMU link and camera.

    ``buses`` (by config name) are used as given and never closed by the rig; every other
    configured bus is opened from its config (`drivers.can_link.open_bus`) and closed with
    the rig. Subclasses override the hooks that differ.
    """

    name = "custom"

    def __init__(self, clock: Clock, *, buses: Mapping[str, can.BusABC] | None = None,
                 scheduling: Scheduling | None = None, imu_connection: Any = None,
                 camera_backend: CameraBackend | None = None, supervise: bool | None = None,
                 host_heartbeat: bool | None = None, pumps_rig: bool = False):
        self.clock = clock
        #: the ``[operator]`` channel once `operator_channel` made it (the operator capability)
        self.channel: OperatorChannel | None = None
        self.given_buses: dict[str, can.BusABC] = dict(buses or {})
        self.scheduling = scheduling if scheduling is not None else Scheduling.for_clock(clock)
        replaying = self.scheduling is Scheduling.LOG
        self.supervise = (not replaying) if supervise is None else bool(supervise)
        self.host_heartbeat = (not replaying) if host_heartbeat is None else bool(host_heartbeat)
        self.pumps_rig = bool(pumps_rig)
        self._imu_connection = imu_connection
        self._camera_backend = camera_backend

    # -- what the Rig asks for while opening its devices
    def bus(self, name: str, config: BusConfig) -> tuple[can.BusABC, bool]:
        """(the bus of ``[buses.<name>]``, whether the rig owns it and closes it)."""
        given = self.given_buses.get(name)
        if given is not None:
            return given, False
        return open_bus(config), True

    def wrap_host_bus(self, name: str, bus: can.BusABC) -> can.BusABC:
        """A hook around each host bus (identity here)."""
        return bus

    def imu_connection(self) -> Any:
        """A ready pymavlink connection for the tip IMU, or None (the IMU opens ``[imu] connection``)."""
        return self._imu_connection

    def camera_backend(self, config: CameraConfig | None) -> CameraBackend | None:
        """The camera of ``[camera]``: the one given, else OpenCV on ``source`` ("sim": none here)."""
        if self._camera_backend is not None:
            return self._camera_backend
        if config is None or config.source == "sim":
            return None
        if isinstance(config.source, str) and config.source.startswith(GENICAM_PREFIX):
            from drivers.genicam import genicam_backend  # Aravis is an optional extra

            return genicam_backend(config)
        return OpenCVBackend(config.source, width=config.width, height=config.height, fps=config.fps)

    def operator_channel(self, config: BenchConfig) -> OperatorChannel | None:
        """The channel of ``[operator]`` (not in replay: the log's operator steps are history)."""
        if config.operator is None or self.scheduling is Scheduling.LOG:
            return None
        self.channel = OperatorChannel(config.operator)
        return self.channel

    # -- life cycle
    def attach(self, rig: Any) -> None:
        """Called once the rig's devices are open (wire emulators, start tasks); `rig` is the
        `drivers.rig.Rig` (not imported here: the rig imports its backend, not the reverse)."""

    def close(self) -> None:
        """Called when the rig closes, after its devices and buses."""

    def capabilities(self) -> Capabilities:
        """What this backend answers itself (default: the ``[operator]`` channel answers the operator
        when the config has one, else a person)."""
        return Capabilities(mode=self.name, operator=self.channel)


class HardwareBackend(Backend):
    """The real bench: buses from the config, a `WallClock`, receive threads, OpenCV camera."""

    name = "hardware"

    def __init__(self, clock: Clock | None = None, **kwargs: Any):
        super().__init__(clock if clock is not None else WallClock(), **kwargs)
