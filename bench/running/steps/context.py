"""The public face of a run for step handlers: `StepContext`, and the step-handler registry.

A step handler is ``handler(ctx: StepContext, step) -> result`` (the result is sent back into the
plan). The built-in handlers (`bench.running.steps.motion`, `.sensing`, `.operator`) use exactly this
context, no more — a handler of a lab's own step type gets the same one (docs/contracts.md "Steps").

`register_step(StepType)` registers a handler for every engine; `Engine.register_step` for one
engine only. A step type uses the handler of its nearest registered base class.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any, Protocol

from bench.running.plan import ImageResult, Step, signal_device
from common.errors import ConfigError
from common.jsonsafe import json_safe

if TYPE_CHECKING:
    from bench.running.rig_info import RigInfo
    from drivers.interfaces import RigApi

__all__ = ["LONG_STEP_S", "POLL_S", "STEP_HANDLERS", "MeasureFrame", "StepContext", "StepHandler",
           "find_handler", "register_step"]

#: virtual/wall seconds above which a step gets its own progress bar
LONG_STEP_S = 2.0
#: a handler never blocks longer than this without `ctx.check()` (an abort or a fault ends it)
POLL_S = 0.25

#: a step handler: ``handler(ctx, step)`` runs the step and returns what the plan gets back
StepHandler = Callable[["StepContext", Any], Any]
#: a marker measurement of a camera frame: ``measure(frame, plane_offset_mm)`` -> ImageResult
class MeasureFrame(Protocol):
    """frame, plane offset (None: the default) → ImageResult; ``overlay`` (the step's model shape and
    targets to draw) is passed only when the step has one."""

    def __call__(self, frame: Any, plane_offset_mm: float | None, /, *,
                 overlay: dict | None = None) -> ImageResult: ...
#: step type → handler, for every engine (`register_step`); an engine copies it at creation
STEP_HANDLERS: dict[type, StepHandler] = {}


def register_step(step_type: type[Step]) -> Callable[[StepHandler], StepHandler]:
    """Decorator: ``@register_step(MyStep) def run_my_step(ctx, step): ...`` runs every `MyStep` (and
    subclass) of every engine with that handler; what it returns is sent back into the plan."""
    if not (isinstance(step_type, type) and issubclass(step_type, Step)):
        raise TypeError(f"register_step: {step_type!r} is not a bench.running.plan.Step subclass")

    def deco(handler: StepHandler) -> StepHandler:
        STEP_HANDLERS[step_type] = handler
        return handler
    return deco


def find_handler(handlers: dict[type, StepHandler], step_type: type) -> StepHandler:
    """The handler registered for `step_type` or its nearest base class (ConfigError: none)."""
    for t in step_type.__mro__:
        h = handlers.get(t)
        if h is not None:
            return h
    raise ConfigError(f"no engine handler for step type {step_type.__name__}: register one with "
                      "bench.running.steps.register_step (docs/contracts.md, Steps)")


class RunControl(Protocol):
    """What the context needs from the engine that runs it (`bench.running.engine.Engine`)."""

    rig: RigApi
    abort_requested: bool
    progress: bool
    interactive: bool
    info: RigInfo | None
    measure_frame: MeasureFrame | None
    step_index: int

    def check(self) -> None: ...

    def event(self, event: str, text: str = "", **data: Any) -> None: ...

    def publish(self, kind: str, topic: str, t_s: float, payload: Any) -> None: ...

    def request_abort(self) -> None: ...

    def prompt_input(self, text: str) -> str: ...


class StepContext:
    """What a step handler may use (one per run; docs/contracts.md "Steps").

    Devices and knowledge:
      ``ctx.rig``            the `drivers.interfaces.RigApi` (actuators, loadcells, tension, imu, camera,
                             ``sim`` (None on hardware and replay), ``stop_all(reason)``, ``clock``)
      ``ctx.info``           the `RigInfo` the plan was checked against (limits, capacities), or None
      ``ctx.step_index``     the index of the running step (also on every event it records)
      ``ctx.now()``          the bench clock's time (s)
      ``ctx.reader(signal)`` a function reading one plan signal (``actuator.<name>.position_mm``, ...)
    Time (each checks for an abort, a rig fault or a failed recorder, raising it):
      ``ctx.wait(duration_s, label=None)``; ``ctx.wait_until(pred, timeout_s, label=None,
      expected_s=0.0) -> bool``; ``ctx.check()``. A long handler calls one of them at least every
      `POLL_S`.
    Recording (on the run's event stream, so the recorder and live views get it):
      ``ctx.event(kind, text="", **fields)`` on ``/events``; ``ctx.write(topic, payload)`` a JSON
      message; ``ctx.write_shape(topic, t_s, points_mm, label=)``; ``ctx.write_annotations(topic, t_s,
      points_px, labels, lines_px=None)`` (foxglove.ImageAnnotations over the camera image).
    Motion and the operator:
      ``ctx.motion_in_flight`` set True while a move started without waiting is under way (a pause
      then waits for the step that waits for it); ``ctx.interactive``; ``ctx.ask(text) -> str``
      (input() that an abort leaves at once; EOFError without stdin); ``ctx.abort(reason)`` (raises
      `RunAborted`); ``ctx.measure_frame(frame, plane_offset_mm)`` (None: no measurement
      configured); ``ctx.progress_bar(total=, desc=, unit=)`` (a bar on a terminal, when progress is on).
    """

    def __init__(self, run: RunControl):
        self._run = run
        #: a move started without waiting is under way (see the class docstring)
        self.motion_in_flight = False

    # -- devices and knowledge
    @property
    def rig(self) -> Any:
        return self._run.rig

    @property
    def info(self) -> RigInfo | None:
        return self._run.info

    @property
    def interactive(self) -> bool:
        return self._run.interactive

    @property
    def step_index(self) -> int:
        return self._run.step_index

    @property
    def measure_frame(self) -> MeasureFrame | None:
        return self._run.measure_frame

    def now(self) -> float:
        return float(self._run.rig.clock.now())

    def reader(self, signal_name: str) -> Callable[[], float]:
        """A function reading `signal_name` now (see `bench.running.plan` for the signal names)."""
        kind, name = signal_device(signal_name)
        rig = self.rig
        if kind == "actuator":
            attr = signal_name.split(".")[2]
            act = rig.actuators[name]
            return lambda: float(getattr(act.state, attr))
        if kind == "loadcell":
            cell = rig.loadcells[name]
            return lambda: float(cell.force_n)
        if kind == "tension":
            return lambda: float(rig.tension.force_n)
        idx = {"roll": 1, "pitch": 2, "yaw": 3}[signal_name.split(".")[1]]

        def imu() -> float:
            att = rig.imu.attitude
            return float("nan") if att is None else float(att[idx])

        return imu

    # -- time
    def check(self) -> None:
        """Raise what must end the run now: an abort, a rig fault, a failed recorder."""
        self._run.check()

    def wait(self, duration_s: float, label: str | None = None) -> None:
        """Let `duration_s` pass in chunks of at most `POLL_S`, checking; a bar when `label` is given
        and the wait is long."""
        rig = self.rig
        end = rig.clock.now() + duration_s
        bar = self.progress_bar(total=round(duration_s, 2), desc=label, unit="s",
                                disable=label is None or duration_s < LONG_STEP_S)
        try:
            while True:
                self.check()
                left = end - rig.clock.now()
                if left <= 1e-9:
                    break
                dt = min(POLL_S, left)
                rig.wait(dt)
                bar.update(round(dt, 2))
        finally:
            bar.close()
        self.check()

    def wait_until(self, pred: Callable[[], bool], timeout_s: float, *, label: str | None = None,
                   expected_s: float = 0.0) -> bool:
        """Let time pass until `pred()` (True) or `timeout_s` (False), checking. With a `label`: in
        chunks of at most 1 s, with a progress bar when `expected_s` is long."""
        if label is None:
            return self._wait_until(pred, timeout_s)
        clock = self.rig.clock
        end = clock.now() + timeout_s
        t0 = clock.now()
        bar = self.progress_bar(total=round(expected_s, 1), desc=label, unit="s",
                                disable=expected_s < LONG_STEP_S)
        try:
            while True:
                left = end - clock.now()
                if left <= 0:
                    return pred()
                if self._wait_until(pred, min(1.0, left)):
                    return True
                bar.n = round(min(clock.now() - t0, expected_s), 1)
                bar.refresh()
        finally:
            bar.close()

    def _wait_until(self, pred: Callable[[], bool], timeout_s: float) -> bool:
        run = self._run
        ok = bool(run.rig.wait_until(lambda: run.abort_requested or pred(), timeout_s))
        self.check()
        return ok

    # -- recording
    def event(self, kind: str, text: str = "", **fields: Any) -> None:
        """An event on ``/events`` (schema bench.Event: kind, step, text + fields)."""
        self._run.event(kind, text, **fields)

    def write(self, topic: str, payload: dict) -> None:
        """A JSON message on `topic` (made JSON-safe) at the bench clock's time."""
        self._run.publish("message", topic, self.now(), json_safe(payload))

    def write_shape(self, topic: str, t_s: float, points_mm: Iterable, *, label: str = "") -> None:
        """A shape in plane coordinates [(x_mm, y_mm), ...] (e.g. ``/shape/measured``)."""
        pts = [{"x_mm": float(x), "y_mm": float(y)} for x, y in points_mm]
        self._run.publish("message", topic, t_s, {"t_s": t_s, "source": topic.rsplit("/", 1)[-1],
                                                  "points": pts, "label": label})

    def write_annotations(self, topic: str, t_s: float, points_px: list, labels: list[str] | None = None,
                          *, lines_px: list | None = None) -> None:
        """Markers over the camera image (foxglove.ImageAnnotations): points, labels, a line strip."""
        self._run.publish("annotations", topic, t_s, [dict(points_px=points_px, labels=labels,
                                                           lines_px=lines_px)])

    def write_annotation_groups(self, topic: str, t_s: float, groups: list[dict]) -> None:
        """Several annotation groups in one foxglove.ImageAnnotations message (e.g. the frame's
        `vision.overlay.frame_annotations`: ids, trails, centreline, model shape, scale bar, time)."""
        self._run.publish("annotations", topic, t_s, list(groups))

    # -- operator and progress
    def ask(self, text: str) -> str:
        """input() that a second Ctrl-C or a SIGTERM leaves at once (RunAborted / RunTerminated)."""
        return self._run.prompt_input(text)

    def abort(self) -> None:
        """End the run as an operator abort (raises RunAborted; the actuators are made safe)."""
        self._run.request_abort()
        self.check()

    def progress_bar(self, *, total: float | None, desc: str | None, unit: str, disable: bool = False) -> Any:
        """A step's own progress bar: on a terminal only, and only when the run shows progress."""
        from bench.running.progress import progress_bar

        return progress_bar(total=total, desc=desc, unit=unit, leave=False, plain=False,
                            disable=disable or not self._run.progress)
