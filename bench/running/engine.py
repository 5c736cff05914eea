"""The engine: the loop that drives an experiment's plan against a rig, its signals, pause and abort.

The engine iterates the plan, runs each step through the handler registered for its type
(`bench.running.steps`: the built-in handlers and every lab's own get the same public
`StepContext`), sends the result back into the plan, and owns what surrounds the steps:

* **Before anything moves** the plan is walked by `bench.running.preflight`: missing
  devices, travel/speed/load limit violations and (on hardware without a
  terminal) operator prompts stop the run with a clear message.
* **Recording.** ``/events`` (run start/end, every step, pause/resume, faults; the handlers add
  marks, prompts, settling, ...); the handlers' messages (``/capture``, ``/markers``,
  ``/shape/measured``, ``/camera/markers``, ``/truth``) go out through `publish`. Device traffic
  comes from the rig.
* **Safety.** A rig fault (`SafetyFault`, raised by `rig.wait`) or any other
  failure → every actuator stops, the run is marked faulted, the fault is
  recorded, and the error is re-raised with what happened (non-zero exit in the
  CLI). After a trip or an abort the engine keeps recording until the safety
  layer has seen every drive at rest (or gone through its escalation and the
  drives' watchdog time: drivers/stop_confirm.py), then records the final state
  (``stop_confirmed`` / ``stop_escalated`` on /events; `bench.running.safe_stop`). A failed recorder is such
  a rig fault: its failure is an event on the bus that the safety subscriber acts
  on (`bench.running.events`), on the failure itself. On hardware, every device
  the plan uses must answer before the first step (a silent bus faults before any prompt).
* **Pause/abort.** SIGINT once asks for a pause before the next step (after a
  move started without waiting has ended; motion stopped, log consistent);
  SIGINT again aborts — also out of the pause or an operator prompt at once.
  Without a terminal (and the default pause handler) SIGINT aborts at once.
  SIGTERM aborts without the park moves (`RunTerminated`, exit 143; later
  SIGTERMs are ignored while the run shuts down: bench/termination.py). Abort
  always leaves the actuators safe: stop, confirmed, then the optional park moves.
* **Steps.** `register_step` (every engine) / `Engine.register_step` (this one); a step type
  without a handler is refused before anything moves (docs/contracts.md "Steps").
* **Progress.** a tqdm bar on stderr over the plan (the handlers show their own on long steps);
  plain lines when stderr is not a terminal (`bench.running.progress`).

After the run, the experiment's ``analyse(log)`` reads only the closed log.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from bench import termination
from bench.record.messages import EventMessage
from bench.running.plan import Checkpoint, Step
from bench.running.preflight import Preflight, describe, iterate
from bench.running.progress import RunProgress
from bench.running.rig_info import RigInfo
from bench.running.safe_stop import DEVICE_ANSWER_S, devices_answer, safe_state
from bench.running.steps import POLL_S, STEP_HANDLERS, MeasureFrame, StepContext, StepHandler, find_handler
from common.errors import NoAnswer, RunAborted, RunTerminated, SafetyFault, SafetyKind
from common.events import MESSAGE, EventHub
from common.jsonsafe import json_safe

if TYPE_CHECKING:
    from drivers.interfaces import RigApi

__all__ = ["DEVICE_ANSWER_S", "Engine", "RunResult"]


@dataclass
class RunResult:
    """A plan run to its end: the steps done, the bench-clock duration, the engine's events."""

    steps_done: int
    duration_s: float
    events: list[dict] = field(default_factory=list)


class Engine:
    """Execute plans against `rig`.

    rig: any `drivers.interfaces.RigApi` (`drivers.rig.Rig` on every backend; the engine uses its
    `safety` supervisor's `trip`, `confirm_stop()`, `confirming`, `max_confirm_s`, `stop_report()`).
    bus: the run's event stream the engine publishes on (default `rig.hub`; `common.events`):
    whoever records the run subscribes to it (`bench.running.events.attach_recorder`).
    progress: a bar over the plan on stderr (a `RunProgress` subscriber) and the steps' own bars.
    interactive: operator prompts read stdin (default: stdin is a terminal).
    pause_handler(engine) -> "resume" | "abort": called before the next step after a pause
    request (default: ask on stdin; without a terminal SIGINT aborts instead of pausing;
    a pause requested otherwise waits for SIGUSR1 = resume or SIGINT = abort).
    park: actuator → position (mm) to move to after an abort.
    """

    def __init__(self, rig: RigApi, *, bus: EventHub | None = None, progress: bool = True,
                 interactive: bool | None = None,
                 pause_handler: Callable[[Engine], str] | None = None,
                 park: Mapping[str, float] | None = None, measure_frame: MeasureFrame | None = None,
                 info: RigInfo | None = None):
        self.rig = rig
        self.bus: EventHub = bus if bus is not None else rig.hub
        self.progress = progress
        self.interactive = sys.stdin.isatty() if interactive is None else interactive
        self.pause_handler = pause_handler or _default_pause_handler
        self.park = dict(park or {})
        self.measure_frame = measure_frame
        self.info = info
        self.pause_requested = False
        self.abort_requested = False
        self.resume_requested = False
        self.terminated = False
        #: blocked in input() (a prompt): an abort signal raises there instead of waiting for Enter
        self._blocked = False
        self.events: list[dict] = []
        self.step_index = -1
        self.handlers: dict[type, StepHandler] = dict(STEP_HANDLERS)
        #: what every step handler gets (bench.running.steps.StepContext)
        self.context = StepContext(self)

    # ----------------------------------------------------------------- signals
    def handle_sigint(self, signum=None, frame=None) -> None:
        """SIGINT: first asks for a pause before the next step, second aborts (at once, also out of
        an operator prompt). Without a terminal (and the default pause handler, which could only
        wait) the first SIGINT aborts: a script or CI job that sends SIGINT never hangs."""
        if self.abort_requested:
            pass
        elif not self.interactive and self.pause_handler is _default_pause_handler:
            self.abort_requested = True
            _say("SIGINT without a terminal: aborting the run (stopping all actuators, closing the log)")
        elif not self.pause_requested:
            self.pause_requested = True
            _say("pause requested: pausing before the next step (Ctrl-C again to abort)")
        else:
            self.abort_requested = True
            _say("abort requested: stopping all actuators")
        if self.abort_requested and self._blocked:  # in input(): leave it now
            self._blocked = False
            raise RunAborted("run aborted by the operator (Ctrl-C at the prompt); actuators stopped")

    def handle_sigterm(self, signum=None, frame=None) -> None:
        """SIGTERM (systemd, `timeout`, a batch system): abort — stop every actuator, close the log,
        exit 143 (no park moves: the sender expects a prompt end)."""
        first = not self.terminated
        termination.request()   # the CLI ignores later SIGTERMs while the run's clean-up goes on
        self.abort_requested = self.terminated = True
        if first:
            _say("SIGTERM: aborting the run (stopping all actuators, closing the log)")
        if self._blocked:
            self._blocked = False
            raise RunTerminated("run terminated (SIGTERM); actuators stopped")

    def handle_resume(self, signum=None, frame=None) -> None:
        self.resume_requested = True

    # ----------------------------------------------------------------- recording
    def publish(self, kind: str, topic: str, t_s: float, payload: Any) -> None:
        """Put one item of the run on its bus (`common.events`: "message", "annotations", ...)."""
        self.bus.emit(kind, topic, t_s, payload)

    def write(self, topic: str, payload: dict) -> None:
        """Publish `payload` (made JSON-safe) as a message on `topic` at the rig clock's time."""
        self.publish(MESSAGE, topic, self.rig.clock.now(), json_safe(payload))

    def event(self, event: str, text: str = "", **data: Any) -> None:
        """Record an event on /events (schema bench.Event: kind, step, text + fields)."""
        payload = EventMessage(kind=event, step=self.step_index, text=text or event, fields=data).to_json()
        self.events.append(payload)
        self.write(EventMessage.TOPIC, payload)

    # ----------------------------------------------------------------- running
    def run(self, plan, *, name: str = "plan", checked: Preflight | None = None) -> RunResult:
        """Execute `plan` (a generator of steps). Raises SafetyFault / RunAborted / BenchError."""
        n_steps = len(checked.steps) if checked is not None else None
        if checked is not None:  # a step type without a handler is refused before anything moves
            for t in {type(p.step) for p in checked.steps}:
                self.handler_for(t)
        t0 = self.rig.clock.now()
        old_handlers = self._install_signals()
        bar = RunProgress() if self.progress else None
        off_bar = self.bus.subscribe(bar) if bar is not None else None
        done = 0
        try:
            self.event("run_start", experiment=name, planned_steps=n_steps,
                       estimated_s=None if checked is None else checked.duration_s)
            devices_answer(self.rig, checked.used.get("actuator", set()) if checked is not None else None,
                           self.context.wait_until)
            for _step in iterate(plan, self._execute_and_respond):
                done += 1
            self.step_index = -1
            duration_s = self.rig.clock.now() - t0
            self.event("run_end", steps=done, duration_s=duration_s)
            return RunResult(done, duration_s, events=self.events)
        except RunAborted as exc:
            self._safe_state("abort", park=not isinstance(exc, RunTerminated))
            self._try_event("run_aborted", steps=done,
                            reason="SIGTERM" if isinstance(exc, RunTerminated) else "by the operator")
            raise
        except SafetyFault as exc:
            self._safe_state(f"fault: {exc}", park=False)
            self._try_event("run_faulted", fault_kind=exc.kind, device=exc.device, message=str(exc))
            where = f"step {self.step_index}" if self.step_index >= 0 else "start"
            failed = next((f for f in [exc, *self.rig.faults] if f.kind == SafetyKind.RECORDER), None)
            if failed is not None:
                t_stop = failed.t_s if failed.t_s is not None else self.rig.clock.now()
                kept = (f"all actuators stopped at {t_stop:.3f} s on the recorder's failure (not in the "
                        "log: it stopped recording); the log holds only what was flushed before it")
            else:
                kept = "all actuators stopped; the log is kept"
            cls = NoAnswer if isinstance(exc, NoAnswer) else SafetyFault   # its exit code stays
            raise cls(exc.kind, f"run {name!r} faulted at {where}: {exc} — {kept}",
                      device=exc.device, t_s=exc.t_s) from exc
        except BaseException as exc:
            self._safe_state(f"error: {exc!r}", park=False)
            self._try_event("run_faulted", fault_kind="error", device=None,
                            message=f"{type(exc).__name__}: {exc}")
            raise
        finally:
            if off_bar is not None and bar is not None:
                off_bar()
                bar.close()
            self._restore_signals(old_handlers)

    def _try_event(self, event: str, **data) -> None:
        try:
            self.event(event, **data)
        except Exception:  # noqa: BLE001 - the run's end is recorded where it still can be
            pass

    def _safe_state(self, reason: str, *, park: bool) -> None:
        """STOP every actuator, keep recording until the stop is confirmed, then park if asked
        (`bench.running.safe_stop`)."""
        safe_state(self.rig, reason, self._try_event, park=self.park if park else None)

    def _install_signals(self):
        if threading.current_thread() is not threading.main_thread():
            return None
        old = {signal.SIGINT: signal.signal(signal.SIGINT, self.handle_sigint),
               signal.SIGTERM: signal.signal(signal.SIGTERM, self.handle_sigterm)}
        if hasattr(signal, "SIGUSR1"):
            old[signal.SIGUSR1] = signal.signal(signal.SIGUSR1, self.handle_resume)
        return old

    def _restore_signals(self, old) -> None:
        if old:
            for sig, h in old.items():
                signal.signal(sig, h)

    def check(self) -> None:
        """Raise what must end the run now: an abort, a rig fault (a failed recorder is one)."""
        if self.abort_requested:
            if self.terminated:
                raise RunTerminated("run terminated (SIGTERM); actuators stopped, log closed")
            raise RunAborted("run aborted by the operator (Ctrl-C); actuators stopped")
        if self.rig.faults:
            raise self.rig.faults[0]

    def _execute_and_respond(self, step: Step) -> Any:
        self.step_index += 1
        self.check()
        if self.pause_requested and not self.context.motion_in_flight:
            self._pause(step)
        self.event("step", text=describe(step), step_kind=step.kind)
        out = self.execute(step)
        self.check()
        return out

    # ----------------------------------------------------------------- steps
    def register_step(self, step_type: type[Step], handler: StepHandler) -> None:
        """Run steps of `step_type` (and its subclasses) with `handler(ctx, step)` in this engine
        only (bluesky's ``RunEngine.register_command``); `register_step` registers for every engine."""
        self.handlers[step_type] = handler

    def handler_for(self, step_type: type) -> StepHandler:
        """The handler registered for `step_type` or its nearest base class."""
        return find_handler(self.handlers, step_type)

    def execute(self, step: Step) -> Any:
        """Run one step through the handler registered for its type; what the plan gets back."""
        return self.handler_for(type(step))(self.context, step)

    def request_abort(self) -> None:
        """Abort the run at the next check (as a second Ctrl-C; the operator typed 'abort')."""
        self.abort_requested = True

    def _pause(self, step: Step) -> None:
        """A requested pause, before `step`: stop the motion, ask the pause handler, go on or abort."""
        label = step.label if isinstance(step, Checkpoint) else ""
        self.rig.stop_all("pause")
        self.event("paused", label=label, before=describe(step))
        where = f"checkpoint {label!r}" if label else f"before step {self.step_index} ({describe(step)})"
        _say(f"paused {where}; motion stopped")
        decision = self.pause_handler(self)
        self.pause_requested = False
        self.resume_requested = False
        if decision == "abort" or self.abort_requested:
            self.request_abort()
            self.check()
        self.event("resumed", label=label)
        _say("resumed")

    def prompt_input(self, text: str) -> str:
        """input() that a second Ctrl-C or a SIGTERM leaves at once (RunAborted / RunTerminated)."""
        self._blocked = True
        try:
            if self.abort_requested:
                self.check()
            return input(text)
        finally:
            self._blocked = False


def _default_pause_handler(engine: Engine) -> str:
    if engine.interactive:
        try:
            answer = engine.prompt_input("paused — press Enter to resume, or type 'abort': ")
        except EOFError:
            return "abort"
        return "abort" if answer.strip().lower().startswith("a") else "resume"
    _say("paused — send SIGUSR1 to resume, SIGINT to abort")
    while not (engine.resume_requested or engine.abort_requested):
        engine.rig.wait(POLL_S) if not engine.rig.clock.virtual else signal.pause()
    return "abort" if engine.abort_requested else "resume"


def _say(msg: str) -> None:
    print(f"bench: {msg}", file=sys.stderr, flush=True)



