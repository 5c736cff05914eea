"""Rig events: what subscribers (the recorder, live views) receive from the device layer.

`RigEvent(kind, topic, t_s, payload)`, kind ∈ {"can", "state", "imu", "image",
"command", "fault"} (docs/contracts.md "Rig"). Topics:

* ``/can/<bus>/rx``, ``/can/<bus>/tx``     payload `can.Message`
* ``/actuators/<name>/state``              payload dict (`ActuatorState.as_dict()`)
* ``/loadcells/<name>``, ``/tension``      payload dict (`ForceState.as_dict()`)
* ``/imu/attitude``, ``/imu/raw``          payload dict
* ``/camera/image``                        payload `drivers.camera.Frame`
* ``/camera/info``                         payload dict (kind "state": a GenICam camera's frame id,
                                           timestamps, exposure, gain, trigger; drivers/genicam.py)
* ``/commands``                            payload dict(device, command, setpoints, t_s)
* ``/faults``                              payload `SafetyFault.as_dict()`

On hardware, callbacks run on the receive threads, serialised by one lock (never
two callbacks at once); in simulation they run on the virtual clock's thread.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

KINDS = ("can", "state", "imu", "image", "command", "fault")


class RigEvent(NamedTuple):
    kind: str
    topic: str
    t_s: float
    payload: Any


Subscriber = Callable[[RigEvent], None]


class EventHub:
    """Fan-out of RigEvents to subscribers; a raising subscriber is reported, never fatal to the caller.

    `subscribers` is a plain list so hot paths can test ``if hub.subscribers:``
    before building an event at all.
    """

    def __init__(self, lock=None) -> None:
        #: when set (hardware: the rig lock), callbacks never run concurrently
        self.lock = lock
        self.subscribers: list[Subscriber] = []
        #: called as on_error(callback, exception) when a subscriber raises
        self.on_error: Callable[[Subscriber, BaseException], None] | None = None
        self._in_error = False

    def subscribe(self, cb: Subscriber) -> Callable[[], None]:
        """Add `cb`; returns a function that removes it."""
        if not callable(cb):
            raise TypeError(f"subscribe: {cb!r} is not callable")
        # copy on write: an emit in progress keeps iterating over the list it started with
        self.subscribers = [*self.subscribers, cb]

        def unsubscribe() -> None:
            subs = list(self.subscribers)
            if cb in subs:
                subs.remove(cb)
                self.subscribers = subs

        return unsubscribe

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
