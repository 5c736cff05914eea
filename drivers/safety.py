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
4. confirms the stop (`drivers.stop_confirm`): every tracked drive (`track_drive`, every protocol)
   must be seen at rest by a status newer than the STOP within its braking time; one that is not (or
   that reports nothing: silence is not a confirmation) escalates, one stage per braking time, through
   its protocol's stages (bench: STOP again, the ESTOP broadcast, the host HEARTBEAT off; CiA 402:
   QUICK STOP again, DISABLE VOLTAGE, NMT STOP, the host HEARTBEAT off), then the drive's own watchdog
   time is waited for. Each stage is recorded as a fault of kind "stop" (``/faults``, device
   ``stop:<stage>``); `confirming` says the round is still under way, `stop_confirmed` that every drive
   was seen at rest. The drives stay supervised: motion after the confirmation that the host did not
   command re-opens the escalation. `confirm_stop()` runs the same round after a STOP the caller sent
   (an abort).

A given (kind, device) trips once until `clear()`, so a sustained overload at
500 Hz is one fault, not a flood.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass

from common.errors import NoAnswer, SafetyFault, SafetyKind
from common.events import EventHub
from drivers.clock import Clock
from drivers.config import SafetyConfig
from drivers.stop_confirm import CONFIRM_MARGIN_S, Drive, Stage, StopRound

__all__ = ["CONFIRM_MARGIN_S", "Drive", "SafetySupervisor", "Stage"]

StopAll = Callable[[str, bool], list[tuple[str, BaseException]]]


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
        #: the confirmation of the latest STOP round (a trip's or `confirm_stop`'s); None: none yet
        self._round: StopRound | None = None
        hb = config.host_heartbeat_hz
        self._heartbeat_period_s = 1.0 / hb if hb > 0 else 0.0
        #: the escalation stages taken since the last clear() ("restop", ..., "heartbeat_off",
        #: "reopened", "unconfirmed"; drivers/stop_confirm.py)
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
        self._round = None
        self.escalations = []
        self.arm()

    # -- stop confirmation (drivers/stop_confirm.py)
    def track_drive(self, drive: Drive) -> None:
        """Confirm this drive's stop after every trip (see the module docstring)."""
        self._drives.append(drive)

    @property
    def confirming(self) -> bool:
        """A stop is still being confirmed (time must pass: pump or wait)."""
        r = self._round
        return r is not None and r.pending

    @property
    def stop_confirmed(self) -> bool:
        """Every drive was seen at rest after the latest STOP round (True when there was none)."""
        r = self._round
        return r is None or r.confirmed

    @property
    def unconfirmed(self) -> list[str]:
        """The drives not (yet) seen at rest after the latest STOP round."""
        return [] if self._round is None else self._round.unconfirmed

    @property
    def stop_t(self) -> float | None:
        """Bench time of the latest round's STOP (None: none yet)."""
        return None if self._round is None else self._round.t_stop

    @property
    def rest_t(self) -> float | None:
        """When every drive had been seen at rest after the latest STOP (None: not (yet) confirmed)."""
        return None if self._round is None else self._round.rest_t()

    @property
    def max_confirm_s(self) -> float:
        """An upper bound of the time the pending confirmation may still take (0: none pending)."""
        r = self._round
        return r.remaining_s(self.period_s) if r is not None and r.pending else 0.0

    def stop_report(self) -> dict:
        """The latest STOP round for the record: confirmed, the unconfirmed drives, the escalation
        stages, the STOP and rest times, and every drive's latest status (t_s, moving, velocity)."""
        drives = {}
        for d in self._drives:
            st = d.status()
            drives[d.name] = None if st is None else {"t_s": st[0], "moving": st[1], "velocity_mm_s": st[2]}
        return {"confirmed": self.stop_confirmed, "unconfirmed": self.unconfirmed,
                "escalations": list(self.escalations), "stop_t": self.stop_t, "rest_t": self.rest_t,
                "drives": drives}

    def confirm_stop(self) -> None:
        """Confirm the STOP the caller just sent to every drive (an abort): the same round as a trip's,
        escalation included; nothing when supervision is off or a round is already under way."""
        with self.lock:
            if self.enabled and self._drives and not self.confirming:
                self._begin(self.clock.now())

    def _begin(self, t: float) -> None:
        self._round = StopRound(self._drives, t, self._heartbeat_period_s, self._record_stage, self._quiet)

    def _record_stage(self, stage: str, message: str, t: float) -> None:
        self.escalations.append(stage)
        self._record("stop", message, f"stop:{stage}", t)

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
        r = self._round
        if r is not None and r.watching:
            with self.lock:
                r.check(t)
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
                    device=w.device, never_answered=last is None,
                )

    # -- trips
    def trip(self, kind: SafetyKind | str, message: str, *, device: str | None = None,
             never_answered: bool = False) -> SafetyFault | None:
        """Stop everything and record a fault; None when this (kind, device) already tripped.
        `never_answered`: the device was never heard from (a NoAnswer: exit 4, not a safety stop)."""
        with self.lock:
            return self._trip(kind, message, device, NoAnswer if never_answered else SafetyFault)

    def _trip(self, kind: SafetyKind | str, message: str, device: str | None,
              cls: type[SafetyFault] = SafetyFault) -> SafetyFault | None:
        key = (kind, device)
        if key in self._keys:
            return None
        self._keys.add(key)
        t = self.clock.now()
        fault = cls(kind, message, device=device, t_s=t)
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
        if self.enabled and self._drives and not self.confirming:
            self._begin(t)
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
