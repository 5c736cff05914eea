"""`bench jog`: move one actuator by hand (jog at a velocity for a duration, or go to a position)."""

from __future__ import annotations

from bench.backends.compose import add_bench_arguments, open_bench_from_args
from common.errors import ConfigError, LimitError, NoAnswer
from drivers.actuator import ActuatorState
from drivers.cli_args import number, positive


def register(sub) -> None:
    p = sub.add_parser(
        "jog", help="jog an actuator or move it to a position",
        description="Move one actuator by hand: `--velocity-mm-s V --duration-s D` jogs (sign = direction) "
                    "then stops; `--to POSITION_MM` moves there (needs homing: add --home). The soft "
                    "travel and speed limits of the config are checked before anything moves; any error "
                    "or Ctrl-C stops the actuator.")
    p.add_argument("name", help="actuator name from the config (e.g. rod_1)")
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--velocity-mm-s", type=number, metavar="V", help="jog velocity (mm/s, signed)")
    mode.add_argument("--to", type=number, metavar="POSITION_MM", help="target position (mm from home)")
    p.add_argument("--duration-s", type=positive, metavar="D", help="jog duration (s), with --velocity-mm-s")
    p.add_argument("--speed-mm-s", type=positive, metavar="S",
                   help="speed of a --to move (default: half the actuator's max speed)")
    p.add_argument("--home", action="store_true", help="home the actuator first")
    p.add_argument("--timeout-s", type=positive, default=None, metavar="T",
                   help="give up (and stop) after T s (default: from the move's length)")
    add_bench_arguments(p, modes=("hardware", "sim"))
    p.set_defaults(func=run)


def _state(a) -> ActuatorState:
    """The drive's latest status (every use follows the wait for its first one)."""
    if a.state is None:
        raise LimitError(f"actuator {a.name!r}: no status from the drive")
    return a.state


def run(args) -> int:
    if args.velocity_mm_s is not None and args.duration_s is None:
        raise ConfigError("--velocity-mm-s needs --duration-s")
    if args.to is not None and args.duration_s is not None:
        raise ConfigError("--duration-s only applies to --velocity-mm-s")
    rig = open_bench_from_args(args)
    try:
        if args.name not in rig.actuators:
            raise ConfigError(f"no actuator {args.name!r}; configured: {', '.join(rig.actuators)}")
        a = rig.actuators[args.name]
        if args.to is not None:  # refuse a bad target before anything moves (also before homing)
            a.check_move(args.to, args.speed_mm_s or a.max_speed_mm_s / 2)
            if a.config.require_homed and not args.home and rig.wait_until(lambda: a.state is not None, 2.0) \
                    and not _state(a).homed:
                raise LimitError(f"actuator {a.name!r} is not homed: add --home (`bench jog {a.name} --home "
                                 f"--to {args.to:g}`), or set [actuators.{a.name}] require_homed = false")
        elif abs(args.velocity_mm_s) > a.max_speed_mm_s:
            a.jog(args.velocity_mm_s)  # raises the LimitError
        try:
            if not rig.wait_until(lambda: a.state is not None, 2.0):
                raise NoAnswer("device", f"actuator {a.name!r}: no status within 2 s (node {a.node} on bus "
                               f"{a.bus!r}): check its power, the bus and the node id", device=a.name)
            if not _state(a).enabled:
                a.enable()
                rig.wait_until(lambda: _state(a).enabled and _state(a).t_s > a.last_command_t, 1.0)
            if args.home:
                a.home()
                lo, hi = a.limits_mm
                budget = args.timeout_s or (hi - lo) / a.config.home_speed_mm_s * 2 + 5
                if not rig.wait_until(lambda: _state(a).homed and a.idle(), budget):
                    raise LimitError(f"actuator {a.name!r}: homing did not finish within {budget:.3g} s")
                print(f"{a.name}: homed")
            if args.velocity_mm_s is not None:
                a.jog(args.velocity_mm_s)
                rig.wait(args.duration_s)
                at_limit = not a.jogging  # the driver stopped the jog at a soft travel limit
                a.stop(reason="bench jog: duration elapsed")
                rig.wait_until(a.idle, args.timeout_s or 5.0)
                lo, hi = a.limits_mm
                note = f" (stopped at the soft travel limits [{lo:g}, {hi:g}] mm)" if at_limit else ""
                print(f"{a.name}: {_state(a).position_mm:.3f} mm after jogging at "
                      f"{args.velocity_mm_s:g} mm/s for {args.duration_s:g} s{note}")
            else:
                speed = args.speed_mm_s or a.max_speed_mm_s / 2
                a.move_to(args.to, speed)
                budget = args.timeout_s or a.estimate_move_s(args.to, speed) * 1.5 + 2.0
                if not rig.wait_until(a.at_target, budget):
                    raise LimitError(f"actuator {a.name!r}: not at {args.to:g} mm within {budget:.1f} s "
                                     f"(at {_state(a).position_mm:.3f} mm)")
                print(f"{a.name}: at {_state(a).position_mm:.3f} mm")
        except BaseException:
            try:
                a.stop(reason="bench jog: error or interrupt")
            except Exception:  # noqa: BLE001 - the original error matters
                pass
            raise
    finally:
        rig.close()
    return 0
