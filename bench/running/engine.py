"""The engine: executes an experiment's plan against a rig and records it.

The engine owns the clock (`rig.clock`), the recorder (subscribed to the rig,
plus its own topics), safety, progress, and pause/abort:

* **Before anything moves** the plan is walked by `bench.running.preflight`: missing
  devices, travel/speed/load limit violations and (on hardware without a
  terminal) operator prompts stop the run with a clear message.
* **Recording.** Metadata: bench config, calibration, model parameter sets,
  software version and git commit, experiment name and resolved parameters,
  seed, plant truth (simulation). Topics written by the engine:
  ``/events`` (run start/end, every step, marks, prompts, pause/resume, faults),
  ``/capture`` (samples of a `Capture`), ``/markers`` (a measured frame: plane and
  robot-frame mm, the plane offset used), ``/shape/measured`` and ``/camera/markers`` (Foxglove overlays),
  ``/truth`` (after a mount, simulation). Device traffic comes from the rig.
* **Safety.** A rig fault (`SafetyFault`, raised by `rig.wait`), a recorder
  error or any other failure → every actuator stops, the run is marked
  faulted, the fault is recorded, the log is closed, and the error is
  re-raised with what happened (non-zero exit in the CLI). After a trip the
  engine waits until the safety layer confirmed the stop (or escalated it:
  drivers/safety.py). A recorder failure stops the motion from the recorder's
  `on_error`, on the failure itself. On hardware, every device the plan uses
  must answer before the first step (a silent bus faults before any prompt).
* **Pause/abort.** SIGINT once asks for a pause before the next step (after a
  move started without waiting has ended; motion stopped, log consistent);
  SIGINT again aborts — also out of the pause or an operator prompt at once.
  Without a terminal (and the default pause handler) SIGINT aborts at once.
  SIGTERM aborts without the park moves (`RunTerminated`, exit 143). Abort
  always leaves the actuators safe: stop, then the optional park moves.
* **Steps.** Each step type runs through the handler registered for it
  (`register_step`; docs/contracts.md "Steps").
* **Progress.** tqdm bars on stderr over the plan and on every long step;
  plain lines when stderr is not a terminal (`bench.running.progress`).

After the run, the experiment's ``analyse(log)`` reads only the closed log.
"""

from __future__ import annotations

import math
import signal
import sys
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from bench.errors import BenchError, ConfigError, RecordingError, SafetyFault
from bench.record.messages import CaptureMessage, EventMessage, MarkersMessage
from bench.record.messages import plain as _plain
from bench.running.plan import (
    Capture,
    CaptureImage,
    CaptureResult,
    Checkpoint,
    Home,
    ImageResult,
    Mark,
    Mount,
    Move,
    MoveMany,
    Prompt,
    Step,
    Tare,
    Wait,
    WaitSettle,
    signal_device,
)
from bench.running.preflight import Preflight, RigInfo, describe, iterate

if TYPE_CHECKING:
    from bench.record.recorder import Recorder

#: virtual/wall seconds above which a step gets its own progress bar
LONG_STEP_S = 2.0
#: the engine never blocks longer than this without checking for abort
POLL_S = 0.25
#: a drive at rest this long after a move command, short of its target, has stalled
STALL_GRACE_S = 0.2
#: on hardware, every device the plan uses must have answered within this before the first step
DEVICE_ANSWER_S = 2.0

#: a step handler: ``handler(engine, step)`` runs the step and returns what the plan gets back
StepHandler = Callable[["Engine", Any], Any]
#: step type → handler, for every engine (`register_step`); an engine copies it at creation
STEP_HANDLERS: dict[type, StepHandler] = {}


class RunAborted(BenchError):
    """The operator aborted the run (second SIGINT, or 'abort' at a pause)."""

    exit_code = 130


class RunTerminated(RunAborted):
    """SIGTERM ended the run (actuators stopped, log closed): exit 143 = 128 + SIGTERM."""

    exit_code = 143


@dataclass
class RunResult:
    log_path: Path
    steps_done: int
    duration_s: float
    faulted: bool = False
    aborted: bool = False
    events: list[dict] = field(default_factory=list)


class Engine:
    """Execute plans against `rig`.

    rig: a `drivers.rig.Rig` (the `drivers.interfaces.Rig` contract plus its `safety` supervisor:
    `trip`, `confirming`, `escalations`, `stop_confirmed`; `threaded`, `pump()`).
    recorder: a `bench.record.recorder.Recorder` (or None: no log).
    interactive: operator prompts read stdin (default: stdin is a terminal).
    pause_handler(engine) -> "resume" | "abort": called before the next step after a pause
    request (default: ask on stdin; without a terminal SIGINT aborts instead of pausing;
    a pause requested otherwise waits for SIGUSR1 = resume or SIGINT = abort).
    park: actuator → position (mm) to move to after an abort.
    """

    def __init__(self, rig, *, recorder: Recorder | None = None, progress: bool = True,
                 interactive: bool | None = None,
                 pause_handler: Callable[[Engine], str] | None = None,
                 park: Mapping[str, float] | None = None, measure_frame: Callable | None = None,
                 info: RigInfo | None = None):
        self.rig = rig
        self.rec = recorder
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
        #: a move started without waiting is still under way (a pause waits for its waiting step)
        self._in_flight = False
        self.events: list[dict] = []
        self.step_index = -1
        self._bar: Any = None
        self.handlers: dict[type, StepHandler] = dict(STEP_HANDLERS)
        self.recorder_failed_t: float | None = None
        self._chained_on_error: Callable[[RecordingError], None] | None = None
        if recorder is not None:  # a failed recorder stops the motion on the failure itself
            self._chained_on_error = recorder.on_error
            recorder.on_error = self.on_recorder_error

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
        self.abort_requested = self.terminated = True
        if first:
            _say("SIGTERM: aborting the run (stopping all actuators, closing the log)")
        if self._blocked:
            self._blocked = False
            raise RunTerminated("run terminated (SIGTERM); actuators stopped")

    def handle_resume(self, signum=None, frame=None) -> None:
        self.resume_requested = True

    # ----------------------------------------------------------------- recording
    def write(self, topic: str, payload: dict) -> None:
        """Record `payload` (made JSON-able) on `topic` at the rig clock's time."""
        if self.rec is None:
            return
        self.rec.write(topic, _plain(payload), self.rig.clock.now())
        self._check_recorder()

    def on_recorder_error(self, err: RecordingError) -> None:
        """The recorder's `on_error` (full disk, I/O error): stop every actuator now — from the
        thread that saw the failure, not at the engine's next poll — and make the run fault."""
        t = self.rig.clock.now()
        if self.recorder_failed_t is None:
            self.recorder_failed_t = t
            try:
                self.rig.safety.trip("recorder", f"recording failed: {err}", device="recorder")
            except Exception as exc:  # noqa: BLE001 - the run faults on the recorder error anyway
                _say(f"warning: stopping after the recorder failure failed: {exc}")
            _say(f"recording failed at {t:.3f} s: STOP sent to every actuator ({err})")
        if self._chained_on_error is not None:
            self._chained_on_error(err)

    def _check_recorder(self) -> None:
        """A failed recorder is a fault: the run must not go on unrecorded."""
        err = self.rec.error if self.rec is not None else None
        if err is not None:
            raise SafetyFault("recorder", f"recording failed: {err}", t_s=self.rig.clock.now())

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
        self._bar = _tqdm(total=n_steps, desc=name, unit="step", disable=not self.progress)
        done = 0
        try:
            self.event("run_start", experiment=name, planned_steps=n_steps,
                       estimated_s=None if checked is None else checked.duration_s)
            self._devices_answer(checked)
            for _step in iterate(plan, self._execute_and_respond):
                done += 1
                self._bar.update(1)
            self.step_index = -1
            self._bar.total = done       # a data-dependent plan may take fewer steps than planned
            self._bar.refresh()
            duration_s = self.rig.clock.now() - t0
            self.event("run_end", steps=done, duration_s=duration_s)
            return RunResult(Path(self.rec.path if self.rec is not None else ""), done, duration_s,
                             events=self.events)
        except RunAborted as exc:
            self._safe_state("abort", park=not isinstance(exc, RunTerminated))
            self._try_event("run_aborted", steps=done)
            raise
        except SafetyFault as exc:
            self._safe_state(f"fault: {exc}", park=False)
            self._confirm_stop()
            self._try_event("run_faulted", fault_kind=exc.kind, device=exc.device, message=str(exc))
            where = f"step {self.step_index}" if self.step_index >= 0 else "start"
            if self.recorder_failed_t is not None or exc.kind == "recorder":
                t_stop = self.recorder_failed_t if self.recorder_failed_t is not None else exc.t_s
                kept = (f"all actuators stopped at {t_stop:.3f} s on the recorder's failure (not in the "
                        "log: it stopped recording); the log holds only what was flushed before it")
            else:
                kept = "all actuators stopped; the log is kept"
            raise SafetyFault(exc.kind, f"run {name!r} faulted at {where}: {exc} — {kept}",
                              device=exc.device, t_s=exc.t_s) from exc
        except BaseException as exc:
            self._safe_state(f"error: {exc!r}", park=False)
            self._try_event("run_faulted", fault_kind="error", device=None,
                            message=f"{type(exc).__name__}: {exc}")
            raise
        finally:
            self._bar.close()
            self._restore_signals(old_handlers)

    def _try_event(self, event: str, **data) -> None:
        try:
            self.event(event, **data)
        except Exception:  # the recorder itself may be what failed
            pass

    def _safe_state(self, reason: str, *, park: bool) -> None:
        try:
            self.rig.stop_all(reason)
        except Exception as exc:  # pragma: no cover - best effort on a broken rig
            _say(f"warning: stop_all failed: {exc}")
        if park and self.park and not self.rig.faults:
            try:
                for name, pos in self.park.items():
                    act = self.rig.actuators[name]
                    act.move_to(pos, act.max_speed_mm_s)
                def parked() -> bool:
                    return all(not self.rig.actuators[n].state.moving
                               and abs(self.rig.actuators[n].state.position_mm - p) <= 0.05
                               for n, p in self.park.items())

                if not self.rig.wait_until(parked, 60.0):
                    _say("warning: parking did not complete within 60 s")
            except Exception as exc:
                _say(f"warning: parking failed: {exc}")
                self.rig.stop_all("park failed")

    def _devices_answer(self, checked: Preflight | None, timeout_s: float = DEVICE_ANSWER_S) -> None:
        """On hardware, before the first step (and so before any operator prompt): every actuator the
        plan uses has sent a status, or the run faults naming the silent ones (a silent bus, a drive
        without power). Force sensors are checked by their own data watch and by `Tare`."""
        if self.rig.sim is not None:
            return
        names = checked.used.get("actuator", set()) if checked is not None else set(self.rig.actuators)
        acts = self.rig.actuators
        devices = [(f"actuator {n!r}", acts[n]) for n in sorted(names) if n in acts]
        if not devices or self.wait_until(lambda: all(d.state is not None for _, d in devices), timeout_s):
            return
        silent = [what for what, d in devices if d.state is None]
        raise SafetyFault("device", f"no answer within {timeout_s:g} s from {', '.join(silent)} (before "
                          "anything moved or was asked): check the power, the bus (interface, channel, "
                          "bitrate) and the node ids; `bench devices --config FILE` lists them",
                          device=None, t_s=self.rig.clock.now())

    def _confirm_stop(self, limit_s: float = 10.0) -> None:
        """After a trip, let time pass until the safety layer has confirmed that every drive is at
        rest or has run its escalation (STOP again, ESTOP, heartbeat off; drivers/safety.py)."""
        safety = self.rig.safety
        clock = self.rig.clock
        end = clock.now() + limit_s
        try:
            while safety.confirming and clock.now() < end:
                if not (self.rig.threaded or clock.virtual):
                    self.rig.pump()      # a rig without threads is serviced by its caller
                clock.sleep(0.01)
        except Exception as exc:  # noqa: BLE001 - best effort on a broken rig
            _say(f"warning: confirming the stop failed: {exc}")
        if safety.escalations:
            state = "confirmed at rest" if safety.stop_confirmed else "NOT confirmed: check the drives"
            _say(f"the stop after the fault was not confirmed in time, escalated: "
                 f"{', '.join(safety.escalations)} ({state})")
            self._try_event("stop_escalated", escalations=list(safety.escalations),
                            confirmed=bool(safety.stop_confirmed))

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
        """Raise what must end the run now: an abort, a rig fault, a failed recorder."""
        if self.abort_requested:
            if self.terminated:
                raise RunTerminated("run terminated (SIGTERM); actuators stopped, log closed")
            raise RunAborted("run aborted by the operator (Ctrl-C); actuators stopped")
        if self.rig.faults:
            raise self.rig.faults[0]
        self._check_recorder()

    def wait(self, duration_s: float, label: str | None = None) -> None:
        """Let time pass in chunks, checking for abort and faults."""
        end = self.rig.clock.now() + duration_s
        bar = _tqdm(total=round(duration_s, 2), desc=label, unit="s", leave=False,
                    disable=not self.progress or label is None or duration_s < LONG_STEP_S)
        try:
            while True:
                self.check()
                left = end - self.rig.clock.now()
                if left <= 1e-9:
                    break
                dt = min(POLL_S, left)
                self.rig.wait(dt)
                bar.update(round(dt, 2))
        finally:
            bar.close()
        self.check()

    def wait_until(self, pred: Callable[[], bool], timeout_s: float) -> bool:
        """Let time pass until `pred()` (True) or `timeout_s` (False); checks as `check`."""
        ok = self.rig.wait_until(lambda: self.abort_requested or pred(), timeout_s)
        self.check()
        return ok

    def _wait_chunked(self, pred: Callable[[], bool], timeout_s: float, expected_s: float,
                      label: str) -> bool:
        """`_wait_until` in chunks of at most 1 s, with a progress bar when `expected_s` is long."""
        clock = self.rig.clock
        end = clock.now() + timeout_s
        t0 = clock.now()
        bar = _tqdm(total=round(expected_s, 1), desc=label, unit="s", leave=False,
                    disable=not self.progress or expected_s < LONG_STEP_S)
        try:
            while True:
                left = end - clock.now()
                if left <= 0:
                    return pred()
                if self.wait_until(pred, min(1.0, left)):
                    return True
                bar.n = round(min(clock.now() - t0, expected_s), 1)
                bar.refresh()
        finally:
            bar.close()

    def _execute_and_respond(self, step: Step) -> Any:
        self.step_index += 1
        self.check()
        if self.pause_requested and not self._in_flight:
            self._pause(step)
        self.event("step", text=describe(step), step_kind=step.kind)
        out = self.execute(step)
        self.check()
        return out

    # ----------------------------------------------------------------- steps
    def register_step(self, step_type: type[Step], handler: StepHandler) -> None:
        """Run steps of `step_type` (and its subclasses) with `handler(engine, step)` in this engine
        only (bluesky's ``RunEngine.register_command``); `register_step` registers for every engine."""
        self.handlers[step_type] = handler

    def handler_for(self, step_type: type) -> StepHandler:
        """The handler registered for `step_type` or its nearest base class."""
        for t in step_type.__mro__:
            h = self.handlers.get(t)
            if h is not None:
                return h
        raise ConfigError(f"no engine handler for step type {step_type.__name__}: register one with "
                          "bench.running.engine.register_step (docs/contracts.md, Steps)")

    def execute(self, step: Step) -> Any:
        """Run one step through the handler registered for its type; what the plan gets back."""
        return self.handler_for(type(step))(self, step)

    def _moves(self, moves: list[Move], wait: bool) -> None:
        spans = []
        for m in moves:
            act = self.rig.actuators[m.actuator]
            speed = act.max_speed_mm_s if m.speed_mm_s is None else m.speed_mm_s
            start = act.state.position_mm if act.state is not None else m.position_mm
            act.move_to(m.position_mm, speed)
            spans.append(abs(m.position_mm - start) / speed)
        if not wait:
            self._in_flight = True
            return
        expected_s = max(spans, default=0.0)
        timeout = 1.5 * expected_s + 2.0

        t_cmd = self.rig.clock.now()

        def reached() -> bool:
            for m in moves:
                s = self.rig.actuators[m.actuator].state
                if s is None or s.moving or abs(s.position_mm - m.position_mm) > m.tolerance_mm:
                    return False
            return True

        def stalled() -> list[Move]:
            """Drives at rest (for STALL_GRACE_S after the command) short of their target."""
            out = []
            for m in moves:
                s = self.rig.actuators[m.actuator].state
                if s is not None and not s.moving and s.t_s >= t_cmd + STALL_GRACE_S \
                        and abs(s.position_mm - m.position_mm) > m.tolerance_mm:
                    out.append(m)
            return out

        done = self._wait_chunked(lambda: reached() or bool(stalled()), timeout, expected_s, "move")
        short = [] if reached() else stalled()
        if short:
            self._stall(short)
        if not done:
            late = [f"{m.actuator} at {self.rig.actuators[m.actuator].state.position_mm:.3f} mm "
                    f"(target {m.position_mm:.3f} mm)" for m in moves]
            raise SafetyFault("device", f"move did not complete within {timeout:.1f} s: " + ", ".join(late),
                              device=moves[0].actuator, t_s=self.rig.clock.now())
        self._in_flight = False

    def _stall(self, short: list[Move]) -> None:
        """A drive that came to rest short of its target: a stall, reported as one."""
        m = short[0]
        pos = self.rig.actuators[m.actuator].state.position_mm
        info = self.info.actuators.get(m.actuator) if self.info is not None else None
        cap = f" ({info.max_force_n:g} N, [actuators.{m.actuator}] max_force_n)" \
            if info is not None and math.isfinite(info.max_force_n) else ""
        raise SafetyFault("stall", f"actuator {m.actuator} stalled at {pos:.3f} mm, "
                          f"{abs(m.position_mm - pos):.3f} mm short of its target {m.position_mm:.3f} mm: "
                          f"the axial load exceeds the drive's force capacity{cap}, or the screw is "
                          "jammed; motion stopped, reduce the load", device=m.actuator,
                          t_s=self.rig.clock.now())

    def _home(self, names) -> None:
        acts = {n: self.rig.actuators[n] for n in names}
        if not self.wait_until(lambda: all(a.state is not None for a in acts.values()), 2.0):
            silent = [n for n, a in acts.items() if a.state is None]
            raise SafetyFault("device", f"no status from actuator(s) {', '.join(silent)} within 2 s "
                              "(powered? on the configured bus and node?)", device=silent[0],
                              t_s=self.rig.clock.now())
        for a in acts.values():
            a.enable()
        if not self.wait_until(lambda: all(a.state.enabled for a in acts.values()), 2.0):
            bad = [n for n, a in acts.items() if not a.state.enabled]
            raise SafetyFault("device", f"actuator(s) {', '.join(bad)} did not enable within 2 s",
                              device=bad[0], t_s=self.rig.clock.now())
        clock = self.rig.clock
        t_home = clock.now()
        for a in acts.values():
            a.home()
        timeout = 2.0 + max((abs(a.state.position_mm - a.limits_mm[0]) / a.max_speed_mm_s * 3.0
                             for a in acts.values()), default=0.0) + 30.0
        # a drive homed by an earlier run still reports homed until it takes the HOME (which clears
        # act_homed, docs/firmware.md): the wait ends on a homed status only once the drive was seen
        # homing, or after HOME_TAKEN_S in which it would have been (a drive already at its switch)
        grace = t_home + HOME_TAKEN_S
        taken = dict.fromkeys(acts, False)

        def homed() -> bool:
            now = clock.now()
            for n, a in acts.items():
                st = a.state
                if st.t_s > t_home and (not st.homed or st.moving):
                    taken[n] = True
            return all((taken[n] or now >= grace) and a.state.t_s > t_home and a.state.homed
                       and not a.state.moving for n, a in acts.items())

        ok = self.wait_until(homed, timeout)
        if not ok:
            bad = [n for n in names if not acts[n].state.homed]
            raise SafetyFault("device", f"homing did not complete within {timeout:.0f} s: {', '.join(bad)}",
                              device=bad[0] if bad else None, t_s=self.rig.clock.now())

    def _reader(self, signal_name: str) -> Callable[[], float]:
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

    def _settle(self, step: WaitSettle) -> None:
        read = self._reader(step.signal)
        clock = self.rig.clock
        t_end = clock.now() + step.timeout_s
        period = min(0.01, step.window_s / 5)
        window: list[tuple[float, float]] = []
        while True:
            self.check()
            t = clock.now()
            window.append((t, read()))
            window = [(ti, v) for ti, v in window if ti >= t - step.window_s - 0.5 * period]
            vals = [v for _, v in window]
            spread = max(vals) - min(vals)
            if window[-1][0] - window[0][0] >= step.window_s - 0.5 * period and spread <= step.tolerance:
                self.event("settled", signal=step.signal, value=vals[-1])
                return
            if t >= t_end:
                self.event("settle_timeout", signal=step.signal, value=vals[-1], spread=spread)
                return
            self.rig.wait(period)

    def _capture(self, step: Capture) -> CaptureResult:
        readers = {s: self._reader(s) for s in step.signals}
        n = max(1, int(round(step.duration_s * step.rate_hz)))
        dt = 1.0 / step.rate_hz
        ts = np.empty(n)
        vals = {s: np.empty(n) for s in step.signals}
        bar = _tqdm(total=n, desc=f"capture {step.label}", unit="sample", leave=False,
                    disable=not self.progress or step.duration_s < LONG_STEP_S)
        try:
            for i in range(n):
                self.rig.wait(dt)
                if i % 25 == 0:
                    self.check()
                ts[i] = self.rig.clock.now()
                for s, r in readers.items():
                    vals[s][i] = r()
                bar.update(1)
        finally:
            bar.close()
        self.check()
        self.write(CaptureMessage.TOPIC, CaptureMessage(
            label=step.label, tags=dict(step.tags), signals=list(step.signals),
            t_s=ts.tolist(), values={s: v.tolist() for s, v in vals.items()},
            mean={s: float(np.mean(v)) for s, v in vals.items()},
            std={s: float(np.std(v)) for s, v in vals.items()},
        ).to_json())
        return CaptureResult(ts, vals)

    def _capture_image(self, step: CaptureImage) -> ImageResult:
        if self.rig.camera is None:
            raise ConfigError("CaptureImage: the bench has no camera")
        if self.measure_frame is None:
            raise ConfigError("CaptureImage: no marker measurement configured for the camera")
        results = []
        for _ in range(max(1, step.frames)):
            frame = self.rig.camera.grab()
            res = self.measure_frame(frame, step.plane_offset_mm)
            results.append(res)
            plane_mm = res.plane_mm.tolist()
            offset = res.plane_offset_mm if res.plane_offset_mm is not None else step.plane_offset_mm
            # the offset is recorded so a log can be re-measured from itself
            # (bench.analysis.vision_log.LogFrames)
            self.write(MarkersMessage.TOPIC, MarkersMessage(
                label=step.label, tags=dict(step.tags), frame_t_s=frame.t_s, plane_mm=plane_mm,
                robot_mm=res.robot_mm.tolist(), rejected=int(res.rejected),
                plane_offset_mm=None if offset is None else float(offset)).to_json())
            px = res.pixels
            if self.rec is not None and px is not None and len(px):
                pts = np.asarray(px, float).tolist()
                self.rec.write_annotations("/camera/markers", frame.t_s, pts,
                                           [str(k) for k in range(len(pts))], lines_px=pts)
                self.rec.write_shape("/shape/measured", frame.t_s, plane_mm, label=step.label)
        return results[-1]

    def _prompt(self, step: Prompt) -> None:
        if self.rig.sim is not None:
            if step.sim_action is not None:
                action, kwargs = step.sim_action
                self.rig.sim.operator(action, **dict(kwargs))
            self.event("prompt", message=step.message, automated=True,
                       action=None if step.sim_action is None else step.sim_action[0],
                       kwargs={} if step.sim_action is None else dict(step.sim_action[1]))
            return
        what: str | None = None
        how: dict[str, Any] = {}
        if step.sim_action is not None:
            what, how = step.sim_action[0], dict(step.sim_action[1])
        self._operator_step(step.message, lambda ch: ch.perform(what, how, text=step.message),
                            action=what, kwargs=how)

    def _operator_step(self, message: str, ask: Callable[[Any], Any], **data: Any) -> None:
        """A step done by hand on hardware: asked on the terminal when there is one, then done by the
        operator channel when the config has one (`rig.operator`, ``[operator] channel``: the served
        simulated bench, a lab's automation); without a terminal only the channel can do it."""
        channel = self.rig.operator
        if not self.interactive and channel is None:
            raise ConfigError(f"operator step {message!r} needs a person at the bench: run "
                              "interactively (a terminal on stdin), give the config an [operator] channel, "
                              "or use --sim")
        self.rig.stop_all("operator prompt")
        self.event("operator", text=message, waiting=True)  # live viewers see the prompt now
        if self.interactive:
            then = f" (then done by the operator channel {channel.address})" if channel is not None else ""
            try:
                answer = self.prompt_input(f"\n[operator] {message}{then} — press Enter when done, "
                                           "or type 'abort': ")
            except EOFError:
                answer = "abort"
            if answer.strip().lower().startswith("a"):
                self.abort_requested = True
                self.check()
        if channel is not None:
            try:
                ask(channel)
            except BenchError as exc:
                raise SafetyFault("operator", f"operator step {message!r}: {exc}", device="operator",
                                  t_s=self.rig.clock.now()) from None
            self.event("prompt", message=message, automated=not self.interactive, channel=channel.address,
                       **data)
            return
        self.event("prompt", message=message, automated=False)

    def _mount(self, fixture: str) -> None:
        if self.rig.sim is not None:
            self.rig.sim.mount(fixture)
            self.event("mount", fixture=fixture, automated=True)
            self.write("/truth", {"fixture": fixture, "truth": self.rig.sim.truth()})
        else:
            self._operator_step(f"mount the {fixture!r} fixture", lambda ch: ch.mount(fixture))
            automated = self.rig.operator is not None and not self.interactive
            self.event("mount", fixture=fixture, automated=automated)

    def _checkpoint(self, step: Checkpoint) -> None:
        self.event("checkpoint", label=step.label)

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
            self.abort_requested = True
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


#: after HOME, how long a drive may take to show it took the command (several status periods of a
#: drive reporting at 10 Hz or more): until then an old "homed" status does not end the homing
HOME_TAKEN_S = 0.5


# --------------------------------------------------------------------- the step registry
def register_step(step_type: type[Step]) -> Callable[[StepHandler], StepHandler]:
    """Decorator: ``@register_step(MyStep) def run_my_step(engine, step): ...`` runs every
    `MyStep` (and subclass) of every engine with that handler; what it returns is sent back
    into the plan. Handlers use the engine's public helpers: `wait`, `wait_until`, `check`,
    `event`, `write`, `rig`."""
    def deco(handler: StepHandler) -> StepHandler:
        STEP_HANDLERS[step_type] = handler
        return handler
    return deco


@register_step(Move)
def _run_move(engine: Engine, step: Move) -> None:
    engine._moves([step], step.wait)


@register_step(MoveMany)
def _run_move_many(engine: Engine, step: MoveMany) -> None:
    engine._moves(list(step.moves), step.wait)


@register_step(Home)
def _run_home(engine: Engine, step: Home) -> None:
    engine._home(step.actuators)


@register_step(Tare)
def _run_tare(engine: Engine, step: Tare) -> None:
    for s in step.sensors:
        sensor = engine.rig.tension if s == "tension" else engine.rig.loadcells[s]
        sensor.tare()
    engine.wait(0.05)


@register_step(Wait)
def _run_wait(engine: Engine, step: Wait) -> None:
    engine.wait(step.duration_s, label="wait")


@register_step(WaitSettle)
def _run_settle(engine: Engine, step: WaitSettle) -> None:
    engine._settle(step)


@register_step(Capture)
def _run_capture(engine: Engine, step: Capture) -> CaptureResult:
    return engine._capture(step)


@register_step(CaptureImage)
def _run_capture_image(engine: Engine, step: CaptureImage) -> ImageResult:
    return engine._capture_image(step)


@register_step(Mark)
def _run_mark(engine: Engine, step: Mark) -> None:
    engine.event(step.event, **dict(step.data))


@register_step(Prompt)
def _run_prompt(engine: Engine, step: Prompt) -> None:
    engine._prompt(step)


@register_step(Mount)
def _run_mount(engine: Engine, step: Mount) -> None:
    engine._mount(step.fixture)


@register_step(Checkpoint)
def _run_checkpoint(engine: Engine, step: Checkpoint) -> None:
    engine._checkpoint(step)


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


def _tqdm(*, leave: bool = True, **kw):
    """The run's bar: tqdm on a terminal, plain lines otherwise; a step's own bar only on a terminal."""
    from bench.running.progress import progress_bar

    return progress_bar(leave=leave, plain=leave, **kw)
