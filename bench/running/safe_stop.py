"""What the engine does around the steps for safety: the devices' answer before the first step, and
the safe state after an abort, a trip or an error (STOP every actuator, keep recording until the
safety layer has confirmed the stop, then the optional park moves).

Functions of the rig and the engine's ``event(name, **fields)`` (the run's ``/events``), so the
engine stays the loop, its signals and pause/abort (docs/contracts.md "Steps").
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Mapping
from typing import Any

from common.errors import NoAnswer

__all__ = ["DEVICE_ANSWER_S", "confirm_stop", "devices_answer", "safe_state"]

#: where devices answer in their own time (hardware), every device the plan uses must have answered
#: within this before the first step
DEVICE_ANSWER_S = 2.0

Event = Callable[..., None]


def devices_answer(rig: Any, used: set[str] | None, wait_until: Callable[[Callable[[], bool], float], bool],
                   timeout_s: float = DEVICE_ANSWER_S) -> None:
    """Where devices answer in their own time (hardware; the backend's `check_devices_answer`),
    before the first step (and so before any operator prompt): every actuator the plan uses (`used`;
    None: every actuator) has sent a status, or the run faults naming the silent ones (a silent bus,
    a drive without power). Force sensors are checked by their own data watch and by `Tare`."""
    if not rig.capabilities.check_devices_answer:
        return
    names = used if used is not None else set(rig.actuators)
    acts = rig.actuators
    devices = [(f"actuator {n!r}", acts[n]) for n in sorted(names) if n in acts]
    if not devices or wait_until(lambda: all(d.state is not None for _, d in devices), timeout_s):
        return
    silent = [what for what, d in devices if d.state is None]
    raise NoAnswer("device", f"no answer within {timeout_s:g} s from {', '.join(silent)} (before "
                      "anything moved or was asked): check the power, the bus (interface, channel, "
                      "bitrate) and the node ids; `bench devices --config FILE` lists them",
                      device=None, t_s=rig.clock.now())


def safe_state(rig: Any, reason: str, event: Event, *, park: Mapping[str, float] | None = None) -> None:
    """STOP every actuator and confirm it (drivers/stop_confirm.py: the escalation included), then
    the park moves (`park`: actuator → mm) if given and nothing faulted."""
    try:
        rig.stop_all(reason)
    except Exception as exc:  # pragma: no cover - best effort on a broken rig
        _say(f"warning: stop_all failed: {exc}")
    confirm_stop(rig, event)
    if park and not rig.faults:
        try:
            for name, pos in park.items():
                act = rig.actuators[name]
                act.move_to(pos, act.max_speed_mm_s)

            def parked() -> bool:
                states = [(rig.actuators[n].state, p) for n, p in park.items()]
                return all(st is not None and not st.moving and abs(st.position_mm - p) <= 0.05
                           for st, p in states)

            if not rig.wait_until(parked, 60.0):
                _say("warning: parking did not complete within 60 s")
        except Exception as exc:
            _say(f"warning: parking failed: {exc}")
            rig.stop_all("park failed")


def confirm_stop(rig: Any, event: Event, limit_s: float = 10.0) -> None:
    """Let time pass (and keep recording) until the safety layer has seen every drive at rest after
    the STOP, or has gone through its escalation and the drives' watchdog time (drivers/stop_confirm.py;
    at most the escalation's own bound, at least `limit_s`); then record the drives' final state
    (``stop_confirmed`` / ``stop_escalated``)."""
    safety = rig.safety
    clock = rig.clock
    t0 = clock.now()
    try:
        safety.confirm_stop()   # an abort's STOP (a trip's is being confirmed already)
        end = t0 + max(limit_s, safety.max_confirm_s + 1.0)
        while safety.confirming and clock.now() < end:
            if not (rig.threaded or clock.virtual):
                rig.pump()      # a rig without threads is serviced by its caller
            clock.sleep(0.01)
    except Exception as exc:  # noqa: BLE001 - best effort on a broken rig
        _say(f"warning: confirming the stop failed: {exc}")
    report = {**safety.stop_report(), "waited_s": clock.now() - t0}
    if report["escalations"]:
        state = "confirmed at rest" if report["confirmed"] else "NOT confirmed: check the drives"
        _say(f"the stop was not confirmed within the braking time, escalated: "
             f"{', '.join(report['escalations'])} ({state})")
        event("stop_escalated", **report)
    else:
        event("stop_confirmed", **report)


def _say(msg: str) -> None:
    print(f"bench: {msg}", file=sys.stderr, flush=True)
