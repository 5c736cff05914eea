"""The run's subscribers and documents on its one event stream (`common.events`).

The run's bus is the rig's hub (`rig.hub`): the runner makes it before the rig opens (subscribers
such as the catalogue are on it from the start), the rig holds its events from before its first
frame until the recorder subscribes with ``startup=True``; the engine, its step handlers and the
runner publish on it too. What a run wires onto it:

* the recorder — `attach_recorder(bus, rec, subscribe=)`: every event into the log; its failure is published
  as a ``recorder_failed`` event (no back-channel from the recorder into the engine);
* the safety subscriber — `attach_safety(bus, rig)`: on ``recorder_failed`` the rig's safety trips
  ("recorder"): every actuator stops on the failure itself and the run ends in that safety stop;
* the live view's pacing and server (`bench.live.session`), the progress bar
  (`bench.running.progress.RunProgress`), the catalogue (`bench.campaigns.catalog.Cataloguer`).

Documents of the runner (bluesky's start/stop documents): `RunStart` when the log is open and the
engine about to start, `RunStop` when the run has ended in any way (complete, aborted, a safety
stop, an error; also before the rig opened), after the scores are written.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from common.errors import RecordingError, SafetyKind
from common.events import RECORDER_FAILED, RUN_START, RUN_STOP, EventHub, RigEvent, Subscriber

if TYPE_CHECKING:
    from bench.record.recorder import Recorder

__all__ = ["RECORDER_FAILED", "RUN_START", "RUN_STOP", "RunStart", "RunStop", "attach_recorder",
           "attach_safety", "record_rig"]


@dataclass(frozen=True)
class RunStart:
    """A run is about to start: its experiment, resolved parameters, log and metadata."""

    name: str
    params: dict
    log_path: Path
    metadata: dict = field(default_factory=dict)


@dataclass(frozen=True)
class RunStop:
    """A run has ended. `outcome`: the runner's `Outcome` (log, scores, preflight; scores None
    unless the run completed and was scored); `error`: what ended it otherwise (None: complete);
    `started`: the engine had started the plan (False: it ended before anything moved)."""

    name: str
    outcome: Any
    error: BaseException | None = None
    started: bool = False

    @property
    def complete(self) -> bool:
        return self.error is None and getattr(self.outcome, "scores", None) is not None


def attach_recorder(bus: EventHub, rec: Recorder, *, subscribe: Callable[[Subscriber], Callable[[], None]]
                    | None = None) -> Callable[[], None]:
    """Subscribe `rec` to the bus (through `subscribe`, e.g. ``partial(rig.subscribe, startup=True)``:
    first the events the rig held since it started opening) and publish its failure (full disk, I/O
    error) as a ``recorder_failed`` event, from the thread that hit it. Returns the function that
    unsubscribes it."""
    def failed(err: RecordingError) -> None:
        bus.emit(RECORDER_FAILED, "", rec.last_t_s, err)

    rec.on_error = failed
    return (subscribe or bus.subscribe)(rec.on_event)


def attach_safety(bus: EventHub, rig: Any) -> Callable[[], None]:
    """The safety subscriber: a ``recorder_failed`` event trips the rig's safety ("recorder")."""
    def on_event(ev: RigEvent) -> None:
        if ev.kind != RECORDER_FAILED:
            return
        try:
            fault = rig.safety.trip(SafetyKind.RECORDER, f"recording failed: {ev.payload}", device="recorder")
        except Exception as exc:  # noqa: BLE001 - the run faults on the recorder error anyway
            _say(f"warning: stopping after the recorder failure failed: {exc}")
            return
        t = getattr(fault, "t_s", None)
        when = f" at {t:.3f} s" if t is not None else ""
        _say(f"recording failed{when}: STOP sent to every actuator ({ev.payload})")

    return bus.subscribe(on_event)


def record_rig(rig: Any, rec: Recorder) -> Callable[[], None]:
    """A recorder on a rig's run (scripts, tests): on `rig.hub`, with the safety subscriber.
    Returns the function that detaches both."""
    off = [attach_safety(rig.hub, rig), attach_recorder(rig.hub, rec)]

    def detach() -> None:
        for f in off:
            f()

    return detach


def _say(msg: str) -> None:
    print(f"bench: {msg}", file=sys.stderr, flush=True)

