"""Plan steps: what an experiment asks the engine to do.

A plan is a generator that yields these typed, immutable steps; the engine
(`bench/running/engine.py`) executes them against a rig and sends results back into
the generator (`Capture` → `CaptureResult`, `CaptureImage` → `ImageResult`).
Plans never touch hardware, so they can be listed, limit-checked and
duration-estimated (`--dry-run`) before anything moves, and unit-tested
without a rig — the bluesky idea of plans as generators of messages
(bluesky's plans).

Each step type knows itself: `describe()` (one line for the dry-run listing
and ``/events``), `check(ctx)` (the pre-run checks against the bench, through a `CheckContext`
— the preflight's `bench.running.preflight.Checker`; returns the estimated duration in s) and
`placeholder()` (what a dry run sends back into the plan). The engine runs a
step through the handler registered for its type (`bench.running.steps.register_step`);
docs/contracts.md "Steps" shows how to add a step type.

Signal names used by `Capture` and `WaitSettle`:
``actuator.<name>.position_mm`` (also ``velocity_mm_s``, ``current_a``),
``loadcell.<name>`` (N), ``tension`` (N), ``imu.roll``/``imu.pitch``/``imu.yaw`` (rad).
"""

from __future__ import annotations

from collections.abc import Generator, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from bench.running.actions import Instruction, OperatorAction

if TYPE_CHECKING:
    from bench.running.rig_info import RigInfo


#: samples one `Capture` may take (the engine holds them in memory)
MAX_CAPTURE_SAMPLES = 10_000_000


def _frozen(d: Mapping[str, Any] | None) -> Mapping[str, Any]:
    return MappingProxyType(dict(d or {}))


class CheckContext(Protocol):
    """What a step's `check(ctx)` gets (the preflight's `bench.running.preflight.Checker`): the bench
    (`info`), the planned actuator positions (`pos`), the operator `prompts` so far, and the checks."""

    info: RigInfo
    pos: dict[str, float]
    prompts: list[str]

    def need(self, ok: bool, what: str, kind: str | None = None, name: str = "") -> bool: ...

    def violation(self, text: str) -> None: ...

    def need_actuator(self, name: str) -> bool: ...

    def need_sensor(self, sensor: str) -> bool: ...

    def need_signal(self, signal: str) -> None: ...

    def check_loads(self, loads: Mapping[str, float]) -> None: ...

    def check_move(self, m: Move) -> float: ...

    def check_home(self, name: str) -> float: ...

    def check_fixture(self, fixture: str) -> None: ...


def _kv(d) -> str:
    """A step's setpoints for a person: {spring: 0.438, branch: 'up'} (numbers to 6 significant
    digits, numpy scalars as numbers: no ``np.float64(0.438)`` or ``0.30000000000000004``)."""
    def one(v) -> str:
        if hasattr(v, "item") and not isinstance(v, (list, tuple, dict)):
            v = v.item()   # numpy scalar
        if isinstance(v, float):
            return f"{v:.6g}"
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(one(x) for x in v) + "]"
        return repr(v)
    return "{" + ", ".join(f"{k}: {one(v)}" for k, v in dict(d).items()) + "}"


@dataclass(frozen=True)
class Step:
    """Base class of every plan step."""

    def setpoints(self) -> dict[str, Any]:
        """The step's setpoints, for the dry-run listing and the /events log."""
        out: dict[str, Any] = {}
        for k, v in self.__dict__.items():
            if isinstance(v, Mapping):
                v = dict(v)
            elif isinstance(v, tuple) and v and isinstance(v[0], Step):
                v = [s.setpoints() for s in v]
            out[k] = v
        return out

    @property
    def kind(self) -> str:
        return type(self).__name__

    def describe(self) -> str:
        """One line naming the step and its setpoints."""
        return repr(self)

    def check(self, ctx: CheckContext) -> float:
        """Check the step against the bench (`ctx.need`, `ctx.violation`, ...); the estimated duration (s)."""
        return 0.0

    def placeholder(self) -> Any:
        """What a dry run sends back into the plan for this step (None: nothing)."""
        return None


@dataclass(frozen=True)
class Move(Step):
    """Move one actuator to `position_mm` at `speed_mm_s` (None: the actuator's max speed).

    `wait`: block until it reached the target within `tolerance_mm`.
    `expected_loads_n`: forces the plan expects on sensors once there (checked
    against the config's load limits by the dry run). `drive_force_n`: the axial
    force the actuator itself must push with at most (checked against the drive's
    force capacity, ``[actuators.X] max_force_n``).
    """

    actuator: str
    position_mm: float
    speed_mm_s: float | None = None
    wait: bool = True
    tolerance_mm: float = 0.05
    expected_loads_n: Mapping[str, float] = field(default_factory=dict)
    drive_force_n: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "expected_loads_n", _frozen(self.expected_loads_n))

    def describe(self) -> str:
        sp = "max" if self.speed_mm_s is None else f"{self.speed_mm_s:g}"
        extra = f" loads {_kv(self.expected_loads_n)}" if self.expected_loads_n else ""
        if self.drive_force_n is not None:
            extra += f" drive ≤ {self.drive_force_n:g} N"
        return f"Move {self.actuator} → {self.position_mm:.3f} mm @ {sp} mm/s{extra}"

    def check(self, ctx: CheckContext) -> float:
        return ctx.check_move(self)


@dataclass(frozen=True)
class MoveMany(Step):
    """Start several moves together, then (if `wait`) wait for all of them."""

    moves: tuple[Move, ...]
    wait: bool = True

    def __post_init__(self):
        object.__setattr__(self, "moves", tuple(self.moves))

    def describe(self) -> str:
        return "MoveMany " + ", ".join(f"{m.actuator} → {m.position_mm:.3f} mm" for m in self.moves)

    def check(self, ctx: CheckContext) -> float:
        durations = [ctx.check_move(m) for m in self.moves]
        return max(durations or [0.0]) if self.wait else 0.0


@dataclass(frozen=True)
class Home(Step):
    """Enable and home actuators (to their limit switch)."""

    actuators: tuple[str, ...]

    def __post_init__(self):
        object.__setattr__(self, "actuators", tuple(self.actuators))

    def describe(self) -> str:
        return "Home " + ", ".join(self.actuators)

    def check(self, ctx: CheckContext) -> float:
        return max([ctx.check_home(name) for name in self.actuators] or [0.0])


@dataclass(frozen=True)
class Tare(Step):
    """Tare force sensors ("tension" or load-cell names)."""

    sensors: tuple[str, ...]

    def __post_init__(self):
        object.__setattr__(self, "sensors", tuple(self.sensors))

    def describe(self) -> str:
        return "Tare " + ", ".join(self.sensors)

    def check(self, ctx: CheckContext) -> float:
        for s in self.sensors:
            ctx.need_sensor(s)
        return 0.2


@dataclass(frozen=True)
class Wait(Step):
    """Let `duration_s` pass (devices keep being serviced)."""

    duration_s: float

    def describe(self) -> str:
        return f"Wait {self.duration_s:g} s"

    def check(self, ctx: CheckContext) -> float:
        if not self.duration_s >= 0:
            ctx.violation(f"Wait of {self.duration_s} s")
        return max(0.0, self.duration_s)


@dataclass(frozen=True)
class WaitSettle(Step):
    """Wait until `signal` stays within `tolerance` (its units) for `window_s`, at most `timeout_s`.

    Settling that times out is recorded as an event, not an error.
    """

    signal: str
    tolerance: float
    window_s: float = 0.2
    timeout_s: float = 5.0

    def describe(self) -> str:
        return (f"WaitSettle {self.signal} ±{self.tolerance:g} for {self.window_s:g} s "
                f"(timeout {self.timeout_s:g} s)")

    def check(self, ctx: CheckContext) -> float:
        ctx.need_signal(self.signal)
        return self.window_s


@dataclass(frozen=True)
class Capture(Step):
    """Sample `signals` at `rate_hz` for `duration_s`; the engine sends back a `CaptureResult`.

    The samples are recorded on ``/capture`` with `label` and `tags`, which is
    what the analysis reads.
    """

    signals: tuple[str, ...]
    duration_s: float
    rate_hz: float = 100.0
    label: str = ""
    tags: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "signals", tuple(self.signals))
        object.__setattr__(self, "tags", _frozen(self.tags))

    def describe(self) -> str:
        return (f"Capture {', '.join(self.signals)} for {self.duration_s:g} s @ {self.rate_hz:g} Hz"
                f" [{self.label}] {_kv(self.tags)}")

    def check(self, ctx: CheckContext) -> float:
        for s in self.signals:
            ctx.need_signal(s)
        if not (self.duration_s > 0 and self.rate_hz > 0):
            ctx.violation("Capture needs duration_s > 0 and rate_hz > 0")
        elif not self.duration_s * self.rate_hz <= MAX_CAPTURE_SAMPLES:
            ctx.violation(f"Capture of {self.duration_s:g} s at {self.rate_hz:g} Hz takes more than "
                          f"{MAX_CAPTURE_SAMPLES:,} samples; lower rate_hz or the duration")
        return max(0.0, self.duration_s)

    def samples(self) -> int:
        """The number of samples the capture takes."""
        return max(1, int(round(self.duration_s * self.rate_hz)))

    def placeholder(self) -> CaptureResult:
        n = self.samples()
        return CaptureResult(np.linspace(0.0, self.duration_s, n), {s: np.zeros(n) for s in self.signals})


@dataclass(frozen=True)
class CaptureImage(Step):
    """Grab a camera frame and measure the marker dots in the bending plane.

    Recorded on ``/markers`` (plane mm and robot-frame mm) with `label`/`tags`;
    `plane_offset_mm` None: the config's marker offset (the robot's radius).
    The engine sends back an `ImageResult`.
    """

    label: str = ""
    tags: Mapping[str, Any] = field(default_factory=dict)
    plane_offset_mm: float | None = None
    frames: int = 1
    #: drawn on the frame's /camera/annotations: ``model_robot_mm`` (the model's predicted shape)
    #: and ``target_robot_mm`` (target points), robot-frame mm
    overlay: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "tags", _frozen(self.tags))
        object.__setattr__(self, "overlay", _frozen(self.overlay))

    def describe(self) -> str:
        return f"CaptureImage [{self.label}] {_kv(self.tags)}"

    def check(self, ctx: CheckContext) -> float:
        ctx.need(ctx.info.camera, "camera", "camera", "camera")
        return 0.05 * self.frames

    def placeholder(self) -> ImageResult:
        return ImageResult(0.0, np.zeros((0, 2)), np.zeros((0, 2)))


@dataclass(frozen=True, init=False)
class Mark(Step):
    """Record an experiment event on ``/events``: ``Mark("condition", length_m=0.2)``."""

    event: str
    data: Mapping[str, Any]

    def __init__(self, event: str, **data: Any):
        object.__setattr__(self, "event", event)
        object.__setattr__(self, "data", _frozen(data))

    def describe(self) -> str:
        return f"Mark {self.event} {_kv(self.data)}"


@dataclass(frozen=True)
class Prompt(Step):
    """A manual step: an operator action (`bench.running.actions`, e.g. ``HangLoad(0.5)``; a text is
    an `Instruction`) that the backend answers — a person on hardware, the plant in simulation, the
    recorded answer on replay. The plan does not know which. `expected_loads_n`: forces the plan
    expects after the step (dry-run check)."""

    action: OperatorAction | str
    expected_loads_n: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "expected_loads_n", _frozen(self.expected_loads_n))
        if isinstance(self.action, str):
            object.__setattr__(self, "action", Instruction(self.action))
        if not isinstance(self.action, OperatorAction):
            raise TypeError(f"Prompt: an OperatorAction or a text, got {self.action!r}")

    @property
    def operator_action(self) -> OperatorAction:
        assert isinstance(self.action, OperatorAction)
        return self.action

    @property
    def message(self) -> str:
        """What the person at the bench is told."""
        return self.operator_action.instruction()

    def setpoints(self) -> dict[str, Any]:
        return {"action": self.operator_action.kind, **self.operator_action.params(),
                "expected_loads_n": dict(self.expected_loads_n)}

    def describe(self) -> str:
        a = self.operator_action
        params = _kv(a.params())
        return f"Prompt {self.message!r} [{a.kind}{' ' + params if params else ''}]"

    def check(self, ctx: CheckContext) -> float:
        ctx.prompts.append(self.message)
        ctx.check_loads(self.expected_loads_n)
        return 0.0


@dataclass(frozen=True)
class RecordTruth(Step):
    """Ask the backend for the world's true state now and record it on ``/truth`` with `label` and
    `tags` (the simulated plant's truth and diagnostics; a real bench has none: nothing is recorded).
    What an analysis compares with the truth reads it back (`RunLog.truth_snapshots`); the plan
    gets nothing back, so it cannot behave differently in simulation."""

    label: str = ""
    tags: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "tags", _frozen(self.tags))

    def describe(self) -> str:
        return f"RecordTruth [{self.label}] {dict(self.tags)}"


@dataclass(frozen=True)
class Mount(Step):
    """Mount a fixture ("gccr", "notched", "friction", "cylinder", "spring")."""

    fixture: str

    def describe(self) -> str:
        return f"Mount {self.fixture}"

    def check(self, ctx: CheckContext) -> float:
        ctx.check_fixture(self.fixture)
        return 0.0


@dataclass(frozen=True)
class Checkpoint(Step):
    """A labelled safe point (motion complete), recorded on ``/events``; a requested pause happens
    before the next step, so at a checkpoint at the latest."""

    label: str = ""

    def describe(self) -> str:
        return f"Checkpoint {self.label}"


@dataclass(frozen=True)
class CaptureResult:
    """Samples of one `Capture`: ``t_s`` (n,) and ``values[signal]`` (n,)."""

    t_s: np.ndarray
    values: dict[str, np.ndarray]

    def mean(self, signal: str) -> float:
        v = self.values[signal]
        return float(np.mean(v)) if len(v) else float("nan")


@dataclass(frozen=True)
class ImageResult:
    """One measured frame: markers (N, 2) in plane mm and in the robot frame (mm, x/y)."""

    t_s: float
    plane_mm: np.ndarray
    robot_mm: np.ndarray
    rejected: int = 0
    pixels: np.ndarray | None = None  # (N, 2) marker centres in the image, for annotations
    plane_offset_mm: float | None = None  # the measurement plane's offset toward the camera used
    measures: Mapping[str, float] | None = None  # the measurement tools (vision.shape_measures)
    annotations: list | None = None  # annotation groups of the frame (vision.overlay.frame_annotations)


Plan = Generator[Step, Any, None]


def signal_device(signal: str) -> tuple[str, str | None]:
    """The device kind and name a signal reads: ("actuator", "rod_1"), ("loadcell", "tip"),
    ("tension", None), ("imu", None). Raises ValueError on a malformed name."""
    parts = signal.split(".")
    if parts[0] == "actuator" and len(parts) == 3 and parts[2] in (
        "position_mm", "velocity_mm_s", "current_a"
    ):
        return "actuator", parts[1]
    if parts[0] == "loadcell" and len(parts) == 2:
        return "loadcell", parts[1]
    if parts == ["tension"]:
        return "tension", None
    if parts[0] == "imu" and len(parts) == 2 and parts[1] in ("roll", "pitch", "yaw"):
        return "imu", None
    raise ValueError(
        f"unknown signal {signal!r} (use actuator.<name>.position_mm|velocity_mm_s|current_a, "
        "loadcell.<name>, tension, imu.roll|pitch|yaw)"
    )

