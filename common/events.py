"""The run's one event stream: every event of a run, from every layer, to every subscriber.

As bluesky's documents go to callbacks, the rig's device events, the engine's and the runner's
records go through one `EventHub` (a drivers `Rig` emits into the hub it was given, so the hub can
exist — and be subscribed to — before the rig opens its first bus) to the subscribers: the
recorder, the live view, progress, the catalogue, the safety subscriber. An event is
``RigEvent(kind, topic, t_s, payload)``:

=================  ==================================  =============================================
kind               topic                               payload
=================  ==================================  =============================================
``can``            ``/can/<bus>/rx``, ``/can/<bus>/tx``  `can.Message` (the rig)
``state``          ``/actuators/<name>/state``,         dict (`ActuatorState` / `ForceState`)
                   ``/loadcells/<name>``, ``/tension``
``imu``            ``/imu/attitude``, ``/imu/raw``       dict
``image``          ``/camera/image``                    `drivers.camera.Frame`
``state``          ``/camera/info``                     dict (a GenICam camera's frame id, timestamps,
                                                        exposure, gain, trigger; drivers/genicam.py)
``command``        ``/commands``                        dict(device, command, setpoints, t_s)
``fault``          ``/faults``                          `SafetyFault.as_dict()`
``message``        any bench topic (``/events``,        a JSON-safe dict (the engine, its step
                   ``/capture``, ``/markers``, ...)     handlers, the runner's notes)
``annotations``    e.g. ``/camera/markers``             list of annotation groups (image overlays)
``run_start``      ``""``                               `bench.running.events.RunStart` (the runner)
``run_stop``       ``""``                               `bench.running.events.RunStop` (the runner)
``recorder_failed`` ``""``                              the `RecordingError` (the safety subscriber
                                                        stops the motion on it)
=================  ==================================  =============================================

On hardware, callbacks run on the receive threads and the engine's, serialised by one lock (the
rig's: never two callbacks at once); in simulation they run on the virtual clock's thread.
A raising subscriber is reported to `on_error` (the Rig trips its safety: nothing runs
unrecorded), never to the emitter.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import nullcontext
from typing import Any, NamedTuple

#: the device layer's kinds (the Rig's events)
KINDS = ("can", "state", "imu", "image", "command", "fault")
#: the bench's kinds: recorded messages and overlays, the run's start and stop, a failed recorder
MESSAGE, ANNOTATIONS = "message", "annotations"
RUN_START, RUN_STOP, RECORDER_FAILED = "run_start", "run_stop", "recorder_failed"
#: kinds that describe the run to its subscribers and are not themselves recorded
NOT_RECORDED = frozenset({RUN_START, RUN_STOP, RECORDER_FAILED})


class RigEvent(NamedTuple):
    kind: str
    topic: str
    t_s: float
    payload: Any


Subscriber = Callable[[RigEvent], None]


class EventHub:
    """Fan-out of events to subscribers; a raising subscriber is reported, never fatal to the caller.

    `subscribers` is a plain list so hot paths can test ``if hub.subscribers:`` before building an
    event at all. `hold()` keeps every event from then on (a backlog) until `release()`, so that a
    subscriber that can only start later (the recorder needs the opened rig's metadata) still gets
    everything from the first frame: ``subscribe(cb, backlog=True)``.
    """

    def __init__(self, lock=None) -> None:
        #: when set (hardware: the rig lock), callbacks never run concurrently
        self.lock = lock
        self.subscribers: list[Subscriber] = []
        #: called as on_error(callback, exception) when a subscriber raises
        self.on_error: Callable[[Subscriber, BaseException], None] | None = None
        self._in_error = False
        self._backlog: list[RigEvent] | None = None
        self._limit: int | None = None
        self._overflow = False

    def subscribe(self, cb: Subscriber, *, backlog: bool = False) -> Callable[[], None]:
        """Add `cb` (with `backlog`: first hand it every event held since `hold()`, in order);
        returns a function that removes it."""
        if not callable(cb):
            raise TypeError(f"subscribe: {cb!r} is not callable")
        with self.lock if self.lock is not None else nullcontext():
            for ev in self._backlog if backlog and self._backlog else ():
                self._deliver([cb], ev)
            # copy on write: an emit in progress keeps iterating over the list it started with
            self.subscribers = [*self.subscribers, cb]

        def unsubscribe() -> None:
            subs = list(self.subscribers)
            if cb in subs:
                subs.remove(cb)
                self.subscribers = subs

        return unsubscribe

    def hold(self, limit: int | None = None) -> None:
        """Keep every event from now on (also delivered as usual) for ``subscribe(backlog=True)``;
        at most `limit` of them (then keeping stops: `release` says so)."""
        if self._backlog is None:
            self._backlog = []
            self._limit = limit
            self._overflow = False
            self.subscribers = [*self.subscribers, self._keep]

    def release(self) -> bool:
        """Stop keeping events and drop the backlog; True when more came than the limit kept."""
        self._stop_keeping()
        self._backlog = None
        overflow, self._overflow = self._overflow, False
        return overflow

    def _stop_keeping(self) -> None:
        self.subscribers = [s for s in self.subscribers if s != self._keep]

    @property
    def holding(self) -> bool:
        return self._backlog is not None

    def _keep(self, ev: RigEvent) -> None:
        backlog = self._backlog
        if backlog is None:
            return
        if self._limit is None or len(backlog) < self._limit:
            backlog.append(ev)
        else:  # full: keep no more (a hub nobody takes the backlog of costs nothing from here on)
            self._overflow = True
            self._stop_keeping()

    def emit(self, kind: str, topic: str, t_s: float, payload: Any) -> None:
        subs = self.subscribers
        if not subs:
            return
        ev = RigEvent(kind, topic, t_s, payload)
        lock = self.lock
        if lock is None:
            self._deliver(subs, ev)
        else:
            with lock:
                self._deliver(subs, ev)

    def _deliver(self, subs: list[Subscriber], ev: RigEvent) -> None:
        for cb in subs:
            try:
                cb(ev)
            except Exception as exc:  # noqa: BLE001 - a subscriber must not kill a receive loop
                self._report(cb, exc)

    def _report(self, cb: Subscriber, exc: BaseException) -> None:
        if self._in_error or self.on_error is None:
            return
        self._in_error = True
        try:
            self.on_error(cb, exc)
        finally:
            self._in_error = False
