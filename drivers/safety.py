"""The safety supervisor of the device layer.

Trips on: overload of a load cell / the tension sensor, a stuck force sensor
(raw counts frozen, `stuck`), a lost heartbeat
(configurable timeout, measured on the bench clock), an ESTOP frame, a device
fault code, a bus error (send or receive), a raising event subscriber, a stalled host
(`host_stalled`: the bench process did not run for longer than the heartbeat timeout), and
operator/limit faults raised by the engine. A trip:

1. sends STOP to every actuator at once (``overload_action = "disable"``: STOP
   then DISABLE for overloads); a STOP that cannot be sent is itself a fault;
2. marks the run faulted: `faults` (the first one is why the run stopped), the
   `tripped` event (hardware waits wake up), and `Rig.wait` raises it;
3. emits a "fault" RigEvent on ``/faults`` (the recorder records it);
4. confirms the stop: every tracked drive (`track_drive`) whose status, newer than the STOP,
   still says it moves after its braking time (|v|/a + two status periods + `CONFIRM_MARGIN_S`)
   escalates, one stage per braking time: STOP again to the drives still moving, then the
   ESTOP broadcast on their buses, then the host stops its HEARTBEAT so the drives' own
   watchdogs act (COMMAND_TIMEOUT). Each stage is recorded as a fault of kind "stop"
   (``/faults``); `stop_confirmed` says when every reporting drive was seen at rest. A drive
   that reports nothing is not escalated on: its own status watch trips ("status lost").

A given (kind, device) trips once until `clear()`, so a sustained overload at
500 Hz is one fault, not a flood.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass

from common.errors import SafetyFault, SafetyKind
from drivers.clock import Clock
from drivers.config import SafetyConfig
from drivers.events import EventHub

StopAll = Callable[[str, bool], list[tuple[str, BaseException]]]

#: added to every drive's braking time before its stop is judged (bus latency, scheduling)
CONFIRM_MARGIN_S = 0.1
#: the escalation stages after a trip whose stop is not confirmed
ESCALATION = ("restop", "estop", "heartbeat_off")


@dataclass
class Drive:
    """What the stop confirmation knows of one drive (registered by the actuator driver).

    status() -> (t_s, moving, velocity_mm_s) of the latest status, or None before the first;
    braking_s(v) -> the time the drive needs to come to rest from v; stop(reason); estop(reason):
    the ESTOP broadcast on the drive's bus; silence_host(): stop the host's HEARTBEAT."""

    name: str
    bus: str
    status: Callable[[], tuple[float, bool, float] | None]
    braking_s: Callable[[float], float]
    stop: Callable[[str], None]
    estop: Callable[[str], None]
    silence_host: Callable[[], None]


@dataclass
class _Watch:
    device: str
    what: str
    timeout_s: float
    last_seen: Callable[[], float | None]
    hint: str
    kind: SafetyKind | str
    lost: str


class SafetySupervisor:
    def __init__(self, config: SafetyConfig, clock: Clock, hub: EventHub, stop_all: StopAll,
                 lock: threading.RLock | None = None):
        self.config = config
        self.lock = lock if lock is not None else threading.RLock()
        self.clock = clock
        self.hub = hub
        self._stop_all = stop_all
        self.faults: list[SafetyFault] = []
        #: every fault since the rig opened, including cleared ones
        self.history: list[SafetyFault] = []
        self.tripped = threading.Event()
        self._keys: set[tuple[str, str | None]] = set()
        self._watches: list[_Watch] = []
        self._armed_t = clock.now()
        self._next_check = -math.inf
        self.period_s = config.check_period_s
        self.enabled = True
        self._stopping = False
        self._drives: list[Drive] = []
        #: the stop of the latest trip: (time of the STOP, next deadline, next stage index) or None
        self._confirm: tuple[float, float, int] | None = None
        #: True once every reporting drive was seen at rest after the latest trip's STOP
        self.stop_confirmed = True
        #: the escalation stages taken since the last clear() ("restop", "estop", "heartbeat_off")
        self.escalations: list[str] = []

    # -- state
    @property
    def faulted(self) -> bool:
        return bool(self.faults)

    @property
    def first(self) -> SafetyFault | None:
        return self.faults[0] if self.faults else None

    def raise_if_faulted(self) -> None:
        if self.faults:
            raise self.faults[0]

    def clear(self) -> None:
        """Forget the active faults (e.g. after the operator fixed the cause); restarts the watches.
        A host HEARTBEAT silenced by an escalation stays off until the rig is reopened."""
        self.faults = []
        self._keys.clear()
        self.tripped.clear()
        self._confirm = None
        self.stop_confirmed = True
        self.escalations = []
        self.arm()

    # -- stop confirmation
    def track_drive(self, drive: Drive) -> None:
        """Confirm this drive's stop after every trip (see the module docstring)."""
        self._drives.append(drive)

    @property
    def confirming(self) -> bool:
        """A trip's stop is still being confirmed (time must pass: pump or wait)."""
        return self._confirm is not None

    def _braking_deadline(self, t: float) -> float:
        worst = 0.0
        for d in self._drives:
            st = d.status()
            if st is not None:
                worst = max(worst, d.braking_s(abs(st[2])))
        return t + worst + CONFIRM_MARGIN_S

    def _still_moving(self, t_stop: float) -> list[Drive]:
        out = []
        for d in self._drives:
            st = d.status()
            if st is not None and st[0] > t_stop and st[1]:
                out.append(d)
        return out

    def _unconfirmed(self, t_stop: float) -> bool:
        """Some reporting drive has not yet been seen at rest after the STOP."""
        for d in self._drives:
            st = d.status()
            if st is not None and (st[0] <= t_stop or st[1]):
                return True
        return False

    def _check_stop(self, t: float) -> None:
        t_stop, deadline, stage = self._confirm  # type: ignore[misc]
        if not self._unconfirmed(t_stop):
            self._confirm = None
            self.stop_confirmed = True
            return
        if t < deadline:
            return
        moving = self._still_moving(t_stop)
        if not moving:  # not moving, only no fresh status yet: the status watch handles silence
            self._confirm = (t_stop, self._braking_deadline(t), stage)
            return
        names = ", ".join(f"{d.name} ({d.status()[2]:+.2f} mm/s)" for d in moving)  # type: ignore[index]
        action = ESCALATION[stage]
        if action == "restop":
            what = "STOP sent again"
            for d in moving:
                self._quiet(d.stop, "safety: stop not confirmed, STOP again")
        elif action == "estop":
            what = "ESTOP broadcast on " + ", ".join(sorted({d.bus for d in moving}))
            for bus in sorted({d.bus for d in moving}):
                drive = next(d for d in moving if d.bus == bus)
                self._quiet(drive.estop, "safety: stop not confirmed")
        else:
            what = "host HEARTBEAT stopped: the drives' own watchdogs stop them (COMMAND_TIMEOUT)"
            if self._drives:
                self._quiet(self._drives[0].silence_host)
        self.escalations.append(action)
        self._record("stop", f"drive(s) {names} still moving {t - t_stop:.2f} s after the STOP "
                     f"(braking time exceeded): {what}", f"stop:{action}", t)
        if stage + 1 < len(ESCALATION):
            self._confirm = (t, self._braking_deadline(t), stage + 1)
        else:
            self._confirm = None  # nothing left to send; the watchdogs act

    def _quiet(self, fn: Callable[..., None], *args: str) -> None:
        try:
            fn(*args)
        except Exception:  # noqa: BLE001 - the escalation goes on; a failing send is itself a trip
            pass

    def _record(self, kind: SafetyKind | str, message: str, device: str, t: float) -> None:
        fault = SafetyFault(kind, message, device=device, t_s=t)
        self.faults.append(fault)
        self.history.append(fault)
        self.hub.emit("fault", "/faults", t, fault.as_dict())

    # -- watches
    def watch(self, device: str, what: str, timeout_s: float, last_seen: Callable[[], float | None],
              hint: str = "check power, wiring and the node id in the config", *,
              kind: SafetyKind | str = SafetyKind.HEARTBEAT, lost: str = "heartbeat lost") -> None:
        """Trip `kind` when `last_seen()` (bench-clock s, None = never) is older than timeout_s."""
        self._watches.append(_Watch(device, what, float(timeout_s), last_seen, hint, kind, lost))

    def arm(self, t_s: float | None = None) -> None:
        """Start (or restart) heartbeat supervision: devices never heard of count from now."""
        self._armed_t = self.clock.now() if t_s is None else t_s
        self._next_check = -math.inf

    def check(self, now: float | None = None) -> None:
        """Run the heartbeat checks if a check period has passed (cheap to call on every pump)."""
        t = self.clock.now() if now is None else now
        if t < self._next_check or not self.enabled:
            return
        self._next_check = t + self.period_s
        if self._confirm is not None:
            with self.lock:
                if self._confirm is not None:
                    self._check_stop(t)
        armed = self._armed_t
        for w in self._watches:
            last = w.last_seen()
            ref = armed if last is None or last < armed else last
            age = t - ref
            if age > w.timeout_s:
                seen = "never heard from" if last is None else f"silent for {t - last:.3f} s"
                self.trip(
                    w.kind,
                    f"{w.what}: {w.lost} ({seen}; timeout {w.timeout_s:g} s); {w.hint}",
                    device=w.device,
                )

    # -- trips
    def trip(self, kind: SafetyKind | str, message: str, *, device: str | None = None) -> SafetyFault | None:
        """Stop everything and record a fault; None when this (kind, device) already tripped."""
        with self.lock:
            return self._trip(kind, message, device)

    def _trip(self, kind: SafetyKind | str, message: str, device: str | None) -> SafetyFault | None:
        key = (kind, device)
        if key in self._keys:
            return None
        self._keys.add(key)
        t = self.clock.now()
        fault = SafetyFault(kind, message, device=device, t_s=t)
        self.faults.append(fault)
        self.history.append(fault)
        self.tripped.set()
        if self._stopping:  # a STOP round is already under way (nested trip from a failing send)
            self.hub.emit("fault", "/faults", t, fault.as_dict())
            return fault
        disable = kind == "overload" and self.config.overload_action == "disable"
        self._stopping = True
        try:
            failures = self._stop_all(f"safety: {kind}" + (f" ({device})" if device else ""), disable)
        finally:
            self._stopping = False
        if self.enabled and self._drives and self._confirm is None:
            self.stop_confirmed = False
            self._confirm = (t, self._braking_deadline(t), 0)
        self.hub.emit("fault", "/faults", t, fault.as_dict())
        for name, exc in failures:
            self._stopping = True
            try:
                self.trip("bus", f"STOP to actuator {name} could not be sent: {exc}", device=f"stop:{name}")
            finally:
                self._stopping = False
        return fault

    def overload(self, device: str, what: str, force_n: float, limit_n: float, flagged: bool) -> None:
        if flagged and not abs(force_n) > limit_n:
            detail = f"the sensor reports overload (reading {force_n:.3f} N)"
        else:
            detail = f"|{force_n:.3f}| N exceeds the overload threshold {limit_n:g} N"
        self.trip("overload", f"{what}: overload: {detail}; motion stopped, remove the load", device=device)

    def stuck(self, device: str, what: str, counts: int, duration_s: float, samples: int,
              timeout_s: float) -> None:
        """A force sensor whose raw counts stayed bit-identical for `duration_s` (> `timeout_s`)."""
        self.trip("device", f"{what}: reading stuck: raw counts {counts} bit-identical for "
                  f"{duration_s:.3f} s ({samples} samples; stuck_timeout_s {timeout_s:g} s) — a live "
                  "bridge amplifier always shows a few counts of noise; check the amplifier, its supply "
                  "and the sensor cable",
                  device=device)

    def host_stalled(self, gap_s: float, limit_s: float) -> None:
        """The host itself did not run for `gap_s` (its supervisor found the gap): motion stops, the
        fault says so, and the devices' heartbeats count again from now — what they sent during the
        stall is still being received, their silence was the host's."""
        self.trip("host", f"the bench process did not run for {gap_s:.2f} s (more than the heartbeat "
                  f"timeout {limit_s:g} s: stopped, suspended or starved of CPU); its own HEARTBEAT stopped "
                  "meanwhile, so the drives' watchdogs stopped any motion (COMMAND_TIMEOUT); motion "
                  "stopped", device="host")
        self.arm()

    def host_behind(self, bus: str, lag_s: float, limit_s: float) -> None:
        """The host handles the frames of `bus` `lag_s` after they arrived (most of the heartbeat timeout
        `limit_s`): it is too slow for its bus (starved of CPU, or the bus too busy for it), so what it
        knows of the devices is that old; motion stops before the watches blame the devices."""
        self.trip("host", f"the bench process handles the frames of bus {bus!r} {lag_s:.2f} s after they "
                  f"arrived (the heartbeat timeout is {limit_s:g} s): it is too slow for the bus "
                  "(CPU starved, or more frames than it can decode); what it knows of the devices is that "
                  "old; motion stopped", device=f"host:{bus}")

    def estop(self, bus: str, source: int) -> None:
        self.trip("estop", f"e-stop pressed (ESTOP frame from node {source} on bus {bus!r}); "
                  "release it and clear the fault to continue", device=f"estop:{bus}")

    def device_fault(self, device: str, what: str, detail: str) -> None:
        self.trip("device", f"{what}: {detail}", device=device)

    def bus_error(self, bus: str, direction: str, exc: BaseException) -> None:
        self.trip("bus", f"CAN bus {bus!r}: {direction} failed: {type(exc).__name__}: {exc}", device=bus)
