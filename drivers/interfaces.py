"""What the engine, the plans and the CLI may use of a rig and its devices, as `typing.Protocol`s.

Each protocol is named for the class it describes plus ``Api`` (`RigApi`, `ActuatorApi`,
`ForceSensorApi`, `TipImuApi`, `CameraApi`), so the contract and an implementation never share
a name. The CAN drivers (`drivers.actuator.Actuator`, `drivers.force.ForceSensor`, `drivers.imu.TipImu`,
`drivers.camera.Camera`) and the `drivers.rig.Rig` satisfy these structurally (mypy checks it:
`_conformance` below, with the CANopen drivers); another implementation — a test double, a
new device protocol — satisfies them by having the same members, no base class needed. The
bench (`bench/`) types its rig and device arguments with these (the engine, the step context),
not with the CAN classes.

Units are in the names (mm, mm/s, N, rad, s of the bench clock `rig.clock`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from common.errors import SafetyFault
from common.events import EventHub, RigEvent
from drivers.actuator import ActuatorState
from drivers.camera import Frame
from drivers.clock import Clock
from drivers.config import BenchConfig
from drivers.force import ForceState
from drivers.safety import SafetySupervisor

__all__ = ["ActuatorApi", "ActuatorState", "CameraApi", "ForceSensorApi", "ForceState", "Frame", "RigApi",
           "TipImuApi"]


@runtime_checkable
class ActuatorApi(Protocol):
    """A linear axis (a lead-screw stage, a tendon drive), positions in mm from its home end.

    Attributes:

    * ``name``: the ``[actuators.<name>]`` config name;
    * ``limits_mm``: the soft travel limits ``(lo, hi)`` (mm); no command may target outside them;
    * ``max_speed_mm_s``: the fastest speed a command may ask for (mm/s, > 0);
    * ``state``: the latest `ActuatorState` reported by the drive — ``t_s`` (bench clock),
      ``position_mm``, ``velocity_mm_s``, ``current_a``, the flags ``enabled``, ``homed``,
      ``moving``, ``limit_low``, ``limit_high`` and ``fault`` (0 = none) — or None before the
      first report. It changes only while the rig is serviced (``rig.wait``/``wait_until``, or
      the hardware's receive threads).

    Commands send at once and return without waiting for the motion (wait with
    ``rig.wait_until(lambda: a.state.homed and not a.state.moving, timeout_s)``):

    * ``enable()`` / ``disable()``: power the stage / let it go (disable and stop always go out);
    * ``home()``: find the home end, then ``state.homed`` is True and positions are absolute;
    * ``move_to(position_mm, speed_mm_s)``: a ramped move; raises `common.errors.LimitError`
      (outside ``limits_mm``, speed ≤ 0 or above ``max_speed_mm_s``, not homed, not enabled)
      before anything is sent;
    * ``jog(velocity_mm_s)``: move at a signed velocity until ``stop()`` or a travel limit;
    * ``stop(reason=None)``: ramp to rest (``reason`` goes into the command log);
    * ``reset_fault()``: clear a latched drive fault (after the cause was fixed);
    * ``on_clear_faults()``: called by ``rig.clear_faults()`` (a CiA 402 drive in FAULT sends FAULT
      RESET; the bench-protocol drive does nothing);
    * ``device_info()``: extra columns of ``bench devices`` (a dict; empty for a bench-protocol drive).

    Motion commands raise `common.errors.SafetyFault` while the rig's safety layer is tripped.
    """

    name: str
    limits_mm: tuple[float, float]
    max_speed_mm_s: float
    state: ActuatorState | None

    def enable(self) -> None: ...

    def disable(self) -> None: ...

    def home(self) -> None: ...

    def move_to(self, position_mm: float, speed_mm_s: float) -> None: ...

    def jog(self, velocity_mm_s: float) -> None: ...

    def stop(self, reason: str | None = None) -> None: ...

    def reset_fault(self) -> None: ...

    def on_clear_faults(self) -> None: ...

    def device_info(self) -> dict[str, Any]: ...


@runtime_checkable
class ForceSensorApi(Protocol):
    """A load cell or the cable tension sensor: ``force_n`` (latest, calibrated and tared, N; None
    before the first sample), ``state`` (`ForceState`), ``tare(n)`` (average n samples as the new
    zero; returns the offset, N), ``device_info()`` (extra columns of ``bench devices``, a dict;
    empty for a bench-protocol sensor)."""

    name: str

    @property
    def force_n(self) -> float | None: ...

    state: ForceState | None

    def tare(self, n: int = 100) -> float: ...

    def device_info(self) -> dict[str, Any]: ...


@runtime_checkable
class TipImuApi(Protocol):
    """The tip IMU: ``attitude`` = (t_s, roll_rad, pitch_rad, yaw_rad), None before the first message."""

    attitude: tuple[float, float, float, float] | None

    def close(self) -> None: ...


@runtime_checkable
class CameraApi(Protocol):
    """The bench camera: ``grab()`` -> `Frame` (t_s, BGR image (H, W, 3) uint8, encoded bytes, format)."""

    def grab(self) -> Frame: ...

    def close(self) -> None: ...


@runtime_checkable
class RigApi(Protocol):
    """One bench's devices and time (docs/contracts.md "Rig"; `drivers.rig.Rig` on any backend)."""

    # read-only members (properties): an implementation may hold more specific types
    @property
    def clock(self) -> Clock: ...

    @property
    def config(self) -> BenchConfig: ...

    @property
    def actuators(self) -> Mapping[str, ActuatorApi]: ...

    @property
    def loadcells(self) -> Mapping[str, ForceSensorApi]: ...

    @property
    def tension(self) -> ForceSensorApi | None: ...

    @property
    def imu(self) -> TipImuApi | None: ...

    @property
    def camera(self) -> CameraApi | None: ...

    @property
    def sim(self) -> Any:
        """The simulated bench's controls (`drivers.sim.control.SimControl`); None on hardware and replay."""

    @property
    def faults(self) -> list[SafetyFault]: ...

    @property
    def safety(self) -> SafetySupervisor:
        """The safety layer (`drivers.safety`): the engine trips it on a recorder failure and asks
        it for the stop-path state; `wait`/`wait_until` raise its `SafetyFault`s."""

    @property
    def capabilities(self) -> Capabilities:
        """What the backend answers itself (`drivers.backend.Capabilities`)."""

    @property
    def threaded(self) -> bool:
        """True when receive threads service the devices; else the caller services them (`pump`)."""

    def pump(self) -> int:
        """Service the devices once (receive what the buses hold, run the safety checks); the frames
        handled."""

    def wait(self, duration_s: float) -> None: ...

    def wait_until(self, pred: Callable[[], bool], timeout_s: float) -> bool: ...

    @property
    def hub(self) -> EventHub:
        """The rig's event stream (`common.events`): the run's bus, which the engine publishes on too."""

    def subscribe(self, cb: Callable[[RigEvent], None], *, startup: bool = False) -> Callable[[], None]:
        """``startup=True``: the events since the rig started opening first (the devices' start-up)."""

    @property
    def notes(self) -> list[str]:
        """What opening the devices skipped or decided, one line each (the log's events, the console)."""

    def device_records(self) -> dict[str, dict[str, Any]]:
        """What the log's metadata keeps of each device ("actuators.NAME": a CANopen node's mapping)."""

    def stop_all(self, reason: str = "stop_all") -> list[tuple[str, BaseException]]: ...

    def close(self) -> None: ...


if TYPE_CHECKING:
    from drivers.backend import Capabilities

if TYPE_CHECKING:  # the static check that the CAN drivers satisfy the protocols (mypy, .ci/run)
    import drivers.actuator
    import drivers.camera
    import drivers.canopen.actuator
    import drivers.canopen.force
    import drivers.force
    import drivers.imu
    import drivers.rig

    def _conformance(a: drivers.actuator.Actuator, f: drivers.force.ForceSensor, i: drivers.imu.TipImu,
                     c: drivers.camera.Camera, r: drivers.rig.Rig) -> None:
        _a: ActuatorApi = a
        _f: ForceSensorApi = f
        _i: TipImuApi = i
        _c: CameraApi = c
        _r: RigApi = r

    def _canopen_conformance(a: drivers.canopen.actuator.Cia402Actuator,
                             f: drivers.canopen.force.CanopenForceSensor) -> None:
        _a: ActuatorApi = a
        _f: ForceSensorApi = f
