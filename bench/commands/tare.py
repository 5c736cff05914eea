"""`bench tare`: zero a load cell or the tension sensor."""

from __future__ import annotations

from bench.backends.compose import add_bench_arguments, open_bench_from_args
from common.errors import ConfigError, NoAnswer


def register(sub) -> None:
    p = sub.add_parser(
        "tare", help="tare a load cell or the tension sensor",
        description="Zero a force sensor: the mean of the next N samples becomes the host-side tare "
                    "(--device first sends FORCE_CMD TARE to the sensor). Prints the tare and the "
                    "reading after it. The host tare lasts while the rig is open; use --device to keep "
                    "the zero in the sensor.")
    p.add_argument("name", help="load cell name from the config (e.g. tip) or the tension sensor's name")
    p.add_argument("--samples", type=int, default=200, metavar="N", help="samples to average (default 200)")
    p.add_argument("--device", action="store_true", help="also tare in the sensor (FORCE_CMD TARE)")
    add_bench_arguments(p, modes=("hardware", "sim"))
    p.set_defaults(func=run)


def run(args) -> int:
    if args.samples < 1:
        raise ConfigError(f"--samples must be >= 1, got {args.samples}")
    rig = open_bench_from_args(args)
    try:
        sensors = rig.force_sensors
        if args.name not in sensors:
            raise ConfigError(f"no force sensor {args.name!r}; configured: {', '.join(sensors)}")
        s = sensors[args.name]
        if not rig.wait_until(lambda: s.state is not None, 2.0) or s.state is None:
            raise NoAnswer("device", f"{s.describe_short()}: no data within 2 s: check its power, the bus "
                           "and the node id", device=args.name)
        before = s.state.raw_n
        tare = s.tare(args.samples, device=args.device)
        rig.wait(0.05)
        print(f"{s.name}: tare {tare:+.5f} N (reading before {before:+.5f} N, after {s.force_n:+.5f} N)")
        if not args.device:
            table = "[tension]" if s.kind == "tension" else f"[loadcells.{s.name}]"
            print(f"  host tare only, forgotten on exit: keep it with --device, or set "
                  f"offset_n = {s.offset_n - tare:.6g} in {table} of the bench config")
    finally:
        rig.close()
    return 0
