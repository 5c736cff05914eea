"""`bench sim serve|fault|clear|status|events`: the simulated bench as a process of its own (docs/sitl.md)."""

from __future__ import annotations

import json
import sys

from common.errors import ConfigError


def register(sub) -> None:
    p = sub.add_parser(
        "sim", help="serve the simulated bench on real transports; inject faults into it",
        description="The simulated devices of a bench config in a process of their own, in real time, on "
                    "the config's own transports (CAN on an inter-process python-can interface, MAVLink "
                    "over UDP, the camera as MJPEG over HTTP), so `bench run NAME --config FILE` (no --sim: "
                    "the hardware path) runs against them. See docs/sitl.md.")
    ss = p.add_subparsers(dest="sim_command", metavar="SUBCOMMAND")

    s = ss.add_parser("serve", help="serve the simulated devices of a config until Ctrl-C / SIGTERM",
                      description="Serve the simulated devices of --config (e.g. drivers/bench.sitl.toml) on "
                                  "its buses, IMU connection and camera URL, paced to the wall clock; its "
                                  "[operator] channel answers operator steps and `bench sim fault`. Prints "
                                  "what "
                                  "it serves, then 'ready'; stops cleanly on Ctrl-C or SIGTERM.")
    s.add_argument("--config", required=True, metavar="FILE", help="the bench config to serve")
    s.add_argument("--seed", type=int, default=None, help="random seed (default: the config's [sim] seed)")
    s.add_argument("--speed", type=float, default=1.0,
                   help="simulated time per wall second (default 1.0: real time)")
    s.add_argument("--no-realtime", dest="realtime", action="store_false",
                   help="do not ask for real-time scheduling of the served devices' loop (default: asked "
                        "for, used where permitted)")
    s.set_defaults(func=serve)

    from bench.sitl.served import LINK_FAULTS, served_fault_kinds

    f = ss.add_parser("fault", help="inject a fault into the served bench",
                      description="Arm a fault on a running `bench sim serve`. Kinds: the simulated bench's "
                                  "(docs/faults.md: silent, drop, delay, overload, stuck, jam, host_drop, "
                                  "reboot, estop, ...) and the served links': "
                                  + "; ".join(f"{k}: {v}" for k, v in LINK_FAULTS.items()) + ".")
    f.add_argument("kind", choices=served_fault_kinds(), metavar="KIND", help="the fault kind")
    f.add_argument("--device", help="the device it hits (silent, overload, jam, ...)")
    f.add_argument("--bus", help="the bus it hits (link_cut, host_drop, ...; default every bus)")
    f.add_argument("--duration-s", type=float, dest="duration_s", help="how long it lasts (default: until "
                                                                       "`bench sim clear`)")
    f.add_argument("--count", type=int, help="how many frames / commands it hits")
    f.add_argument("--at-s", type=float, dest="at_s", help="start in S seconds (default now)")
    f.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="another option of the kind (e.g. --set force_n=50); repeatable")
    _control_arguments(f)
    f.set_defaults(func=fault)

    c = ss.add_parser("clear", help="end every fault armed on the served bench")
    _control_arguments(c)
    c.set_defaults(func=lambda args: _print(_request(args, {"op": "clear_faults"})))

    st = ss.add_parser("status", help="what the served bench serves, its counters and armed faults (JSON)")
    _control_arguments(st)
    st.set_defaults(func=lambda args: _print(_request(args, {"op": "status"})))

    ev = ss.add_parser("events", help="the served bench's events: watchdog stops, faults, mounts (JSON)")
    ev.add_argument("--since", type=int, default=0, help="from this event index (default 0)")
    _control_arguments(ev)
    ev.set_defaults(func=lambda args: _print(_request(args, {"op": "events", "since": args.since})))
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _control_arguments(p) -> None:
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--config", metavar="FILE", help="the served config (its [operator] channel)")
    g.add_argument("--control", metavar="HOST:PORT", help="the served bench's control channel")


def _address(args) -> tuple[str, int]:
    from drivers.config import load_config, parse_host_port

    if args.control:
        addr = parse_host_port(args.control)
        if addr is None:
            raise ConfigError(f"--control {args.control!r}: expected HOST:PORT")
        return addr
    cfg = load_config(args.config)
    if cfg.operator is None:
        raise ConfigError(f"{args.config}: no [operator] channel (the served bench's control channel)")
    return cfg.operator.host, cfg.operator.port


def _request(args, message: dict):
    from drivers.operator import request

    host, port = _address(args)
    return request(host, port, message, timeout_s=30.0)


def _print(result) -> int:
    print(json.dumps(result, indent=2, default=str))
    return 0


def _value(text: str):
    try:
        return json.loads(text)
    except ValueError:
        return text


def fault(args) -> int:
    message: dict = {"op": "fault", "kind": args.kind}
    for key in ("device", "bus", "duration_s", "count", "at_s"):
        v = getattr(args, key)
        if v is not None:
            message[key] = v
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE")
        message[key] = _value(value)
    return _print(_request(args, message))


def serve(args) -> int:
    from bench.sitl.served import ServedBench

    def say(text: str) -> None:
        print(text, flush=True)

    served = ServedBench(args.config, seed=args.seed, speed=args.speed, realtime=args.realtime, say=say)
    try:
        for line in served.describe():
            say(line)
        served.run(on_ready=lambda: say("ready"))
        say("stopped (stop request)")
    finally:
        served.close()
        loop = served.loop_stats
        buses = ", ".join(f"{n}: {b.stats.sent} sent, {b.stats.received} received"
                          for n, b in served.bridges.items())
        print(f"served {buses}; loop max {1000 * loop.max_behind_s:.1f} ms behind the wall clock",
              file=sys.stderr, flush=True)
    return 0
