"""A scripted host on the hardware path, for the served-bench fault tests (run as a script, never
imported by pytest).

    python host_child.py CONFIG LOG

Opens the rig of CONFIG as `bench run` does on hardware (`open_bench(mode="hardware")`: receive
threads, the wall clock, the config's python-can interface), records everything to LOG, mounts
the spring fixture through the operator channel and homes the spring actuator, prints ``READY``,
then obeys one command per stdin line, answering with one line:

* ``move X V``      → move the spring actuator to X mm at V mm/s; ``MOVING``
* ``wait_fault S [DEVICE]`` → wait up to S s for a trip (and, with DEVICE, for a fault of that device
  too); ``FAULT kind device | kind device ...`` or ``NOFAULT``
* ``wait_rest S``   → wait up to S s until the spring actuator is at rest; ``REST position fault``
* ``clear``         → clear the faults (RESET_FAULT to the drives), re-home; ``CLEARED``. After an
  escalation that turned the host heartbeat off (it stays off until the rig is reopened,
  docs/faults.md "After a trip") the rig is closed and opened again first: ``CLEARED reopened``
* ``quit``          → close the log and exit 0
"""

import sys
import time

from bench.backends.compose import open_bench
from bench.record import Recorder
from common.errors import SafetyFault


def main() -> int:
    config, log = sys.argv[1], sys.argv[2]
    rig = open_bench(config, mode="hardware")
    rec = Recorder(log, metadata={"test": "sitl host child"})
    rig.subscribe(rec.on_event, startup=True)
    act = rig.actuators["spring"]
    try:
        rig.operator.mount("spring")
        home(rig, act)
        print("READY", flush=True)
        for line in sys.stdin:
            cmd, *args = line.split()
            if cmd == "move":
                t = rig.clock.now()
                act.move_to(float(args[0]), float(args[1]))
                moving = rig.wait_until(lambda t=t, a=act: a.state.t_s > t and a.state.moving, 2.0)
                print("MOVING" if moving else "NOT MOVING", flush=True)
            elif cmd == "wait_fault":
                try:
                    rig.wait_until(lambda r=rig: bool(r.faults), float(args[0]))
                except SafetyFault:
                    pass
                if rig.faults:  # the faults that follow the first one (the drives' own reports)
                    end, n = time.monotonic() + float(args[0]), 0
                    want = args[1] if len(args) > 1 else None
                    while time.monotonic() < end and (len(rig.faults) != n or want is not None and not any(
                            f.device == want for f in rig.faults)):
                        n = len(rig.faults)
                        rig_wait(rig, 0.5)
                    print("FAULT " + " | ".join(f"{f.kind} {f.device}" for f in rig.faults), flush=True)
                else:
                    print("NOFAULT", flush=True)
            elif cmd == "wait_rest":
                rig_wait(rig, 0.0)
                end = rig.clock.now() + float(args[0])
                while act.state.moving and rig.clock.now() < end:
                    rig_wait(rig, 0.05)
                print(f"REST {act.state.position_mm:.3f} {act.state.fault}", flush=True)
            elif cmd == "clear":
                reopened = not rig.host_heartbeat.running
                if reopened:
                    rig.close()
                    rig = open_bench(config, mode="hardware")
                    rig.subscribe(rec.on_event, startup=True)
                    act = rig.actuators["spring"]
                rig.clear_faults()
                rig_wait(rig, 0.3)
                for a in rig.actuators.values():  # an ESTOP broadcast latched a fault in every drive
                    if a.state is not None and a.state.fault and a is not act:
                        a.reset_fault()
                home(rig, act)
                print("CLEARED reopened" if reopened else "CLEARED", flush=True)
            elif cmd == "quit":
                break
    finally:
        rec.close()
        rig.close()
    return 0


def rig_wait(rig, s: float) -> None:
    """Let time pass whether or not the safety layer has tripped (the receive threads go on)."""
    try:
        rig.wait(s)
    except SafetyFault:
        time.sleep(s)


def home(rig, act) -> None:
    try:
        rig.wait_until(lambda: act.state is not None, 5.0)
    except SafetyFault:  # the drive still reports a fault of an earlier session (COMMAND_TIMEOUT ...)
        pass
    if act.state.fault:
        act.reset_fault()
        time.sleep(0.5)
        rig.clear_faults()
    act.enable()
    rig.wait_until(lambda: act.state.enabled, 2.0)
    t = rig.clock.now()
    act.home()
    # as the engine does: a "homed" status from before the HOME does not count (the drive clears
    # homed when it takes the command)
    rig.wait_until(lambda: act.state.t_s > t and (act.state.moving or not act.state.homed), 2.0)
    rig.wait_until(lambda: act.state.homed and not act.state.moving, 30.0)


if __name__ == "__main__":
    raise SystemExit(main())
