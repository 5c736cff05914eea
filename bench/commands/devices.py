"""`bench devices`: every configured device with its state, like a tiny `cantools monitor`."""

from __future__ import annotations

import json
import sys

from bench.backends.compose import add_bench_arguments, open_bench_from_args
from bench.exit_codes import NO_ANSWER, OK, SAFETY_STOP, USAGE
from common.errors import SafetyFault
from drivers.cli_args import positive
from drivers.config import camera_calibration_problem
from drivers.device_protocols import describe_row


def register(sub) -> None:
    p = sub.add_parser(
        "devices", help="list every configured device with its state",
        description="Open the bench (--config FILE: hardware; --sim; --replay LOG: the traffic a log "
                    "recorded), listen for a moment and list every "
                    "configured device: name, kind, bus, node, state, last value, age, heartbeat and "
                    "error counters, then the counters of every bus. --reset-faults: a drive that still "
                    "reports a latched fault (an ESTOP, a watchdog stop of an earlier run) gets its fault "
                    "reset, once the cause is fixed.")
    add_bench_arguments(p, modes=("hardware", "sim", "replay"))
    p.add_argument("--listen-s", type=positive, default=0.5, metavar="S",
                   help="how long to listen before listing (default 0.5 s)")
    p.add_argument("--json", action="store_true", help="print one JSON document instead of a table")
    p.add_argument("--reset-faults", action="store_true",
                   help="reset the latched fault of every drive that reports one (RESET_FAULT; CiA 402: "
                        "FAULT RESET), then listen again and list; fix the cause first")
    p.set_defaults(func=run)


def reset_faults(rig, listen_s: float) -> SafetyFault | None:
    """The fault reset of every drive that reports a latched fault, then `listen_s` more of listening
    with the safety layer cleared: the fault that remains (None: every drive is clear). The statuses
    the drives sent before they took the reset still carry the fault: the safety layer is cleared
    until each drive reported without it (at most 2 s)."""
    latched = [a for a in rig.actuators.values() if a.state is not None and a.state.fault]
    rig.clear_faults()
    t = rig.clock.now()
    for act in latched:
        print(f"{act.name}: reports fault {act.fault_name}: fault reset", file=sys.stderr)
        act.reset_fault()
    if not latched:
        print("no drive reports a fault", file=sys.stderr)
    for _ in range(100):
        if all(a.state.t_s > t and not a.state.fault for a in latched) or rig.clock.now() > t + 2.0:
            break
        try:
            rig.wait(0.02)
        except SafetyFault:
            rig.clear_faults()
    rig.clear_faults()
    try:
        rig.wait(listen_s)
    except SafetyFault as exc:
        return exc
    return None


def _fmt_age(age):
    if age is None:
        return "never"
    return f"{age * 1000:.0f} ms" if age < 10 else f"{age:.0f} s"


def run(args) -> int:
    rig = open_bench_from_args(args)
    try:
        fault: SafetyFault | None = None
        try:
            rig.wait(args.listen_s)
        except SafetyFault as exc:
            fault = exc
        if args.reset_faults:
            fault = reset_faults(rig, args.listen_s)
        rows = rig.devices()
        buses = rig.bus_stats()
        faults = [f.as_dict() for f in rig.faults]
    finally:
        rig.close(stop=fault is not None)
    # devices that send (a camera is read on demand: it has no age until a frame is grabbed)
    talking = [r for r in rows if r["kind"] != "camera"]
    silent = [r["name"] for r in talking if r["age_s"] is None]
    problems = []
    if talking and len(silent) == len(talking):
        problems.append(f"no device answered within {args.listen_s:g} s: check the power, the bus "
                        "(interface, channel, bitrate, termination) and the node ids of the config")
    elif silent:
        problems.append(f"no answer within {args.listen_s:g} s from: {', '.join(silent)}")
    cal = camera_calibration_problem(rig.config)
    if cal:
        problems.append(cal)
    if args.json:
        print(json.dumps({"devices": rows, "buses": buses, "faults": faults, "problems": problems},
                         indent=2, default=str))
    else:
        print(render_table(rows, buses, faults))
        for p in problems:
            print(f"PROBLEM: {p}")
    if cal:
        return USAGE          # the config names a file that is not there
    if fault is not None:
        return SAFETY_STOP    # the safety layer tripped while listening
    return NO_ANSWER if silent else OK


def render_table(rows, buses, faults) -> str:
    head = ("NAME", "KIND", "BUS", "NODE", "STATE", "VALUE", "AGE", "RATE", "HEARTBEAT", "FRAMES", "ERRORS")
    lines = []
    for r in rows:
        hb = r.get("heartbeat") or "-"
        if r.get("heartbeat_age_s") is not None:
            hb = f"{hb} ({_fmt_age(r['heartbeat_age_s'])})"
        errors = str(r.get("protocol_errors", 0))
        extra = [f"{k} {r[k]}" for k in ("dropped", "duplicates") if r.get(k)]
        if extra:
            errors += " (" + ", ".join(extra) + ")"
        node = "-" if r["node"] is None else str(r["node"])
        rate = "-" if r.get("rate_hz") is None else f"{r['rate_hz']:.0f} Hz"
        lines.append((r["name"], r["kind"], str(r["bus"]), node, r["state"], r["value"] or "-",
                      _fmt_age(r["age_s"]), rate, hb, str(r.get("frames", 0)), errors))
    widths = [max(len(h), *(len(row[i]) for row in lines)) if lines else len(h) for i, h in enumerate(head)]
    out = ["  ".join(h.ljust(w) for h, w in zip(head, widths))]
    out += ["  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in lines]
    if not rows:
        out.append("(no devices configured: add [actuators.*], [loadcells.*], [tension], [imu] or [camera])")
    for r in rows:  # the protocol's own line (CANopen: NMT and 402 state, identity, EDS)
        line = describe_row(r)
        if line:
            out.append(line)
    for r in rows:
        if r.get("last_problem"):
            out.append(f"  {r['name']}: last problem: {r['last_problem']}")
    for name, st in buses.items():
        out.append(f"bus {name}: rx {st['rx']}  tx {st['tx']}  unknown {st['unknown']}  "
                   f"ignored {st['ignored']}  "
                   f"protocol errors {st['protocol_errors']}  error frames {st['error_frames']}  "
                   f"send errors {st['send_errors']}  recv errors {st['recv_errors']}")
    for f in faults:
        out.append(f"FAULT {f['kind']}: {f['message']}")
    return "\n".join(out)
