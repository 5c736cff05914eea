"""`bench dbc`: write a DBC with one message per configured node, for third-party DBC tools."""

from __future__ import annotations

import sys
from pathlib import Path

from bench.backends.modes import add_bench_arguments, bench_config
from common.errors import ConfigError
from common.files import write_text_atomic
from drivers.protocol import node_database, node_dbc_text


def register(sub) -> None:
    p = sub.add_parser(
        "dbc", help="write a DBC with one message per configured node (for SavvyCAN, cantools, Foxglove, …)",
        description="drivers/bench.dbc defines template messages (ACT_STATUS at 0x280; a device's frames "
                    "carry 0x280 + its node id), which DBC tools cannot resolve: they decode no frame of a "
                    "real log. This writes a DBC with every template copied once per configured device at "
                    "its concrete id (ACT_STATUS_rod_1 at 0x281, HEARTBEAT_actuator_rod_1 at 0x701, …), "
                    "plus ESTOP and the host's heartbeat. A CANopen node (protocol cia402 / canopen-ai) "
                    "is described by its PDOs as its driver maps them from its EDS (TPDO1_actuator_rod_1: "
                    "statusword, position_mm, current_a, …, scaled to mm, mm/s, A and N), its one-byte "
                    "heartbeat and its EMCY, never by bench.dbc's ids. Every recorded log attaches the same "
                    "description as bench-nodes.dbc, for the devices its run used (a run simulates only "
                    "those: fewer messages than the whole config) and from the mapping the nodes were "
                    "given as read back.")
    add_bench_arguments(p, modes=("hardware", "sim"), exclude=("--seed", "--fixture", "--sim-preset"))
    p.add_argument("-o", "--output", metavar="FILE", required=True,
                   help="the DBC to write (e.g. bench-nodes.dbc)")
    p.add_argument("--bus", metavar="NAME",
                   help="only the devices of this bus (needed when two buses reuse node ids)")
    from bench.record.outputs import add_force_arg

    add_force_arg(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from bench.record.outputs import check_output_file

    out = Path(args.output)
    if out.suffix.lower() != ".dbc":
        raise ConfigError(f"-o {out}: the output must be a .dbc file")
    check_output_file(out, "-o DBC file", force=args.force)
    cfg = bench_config(args)
    text = node_dbc_text(cfg, bus=args.bus)
    write_text_atomic(out, text)   # a finished file or none: never a half-written DBC
    n = len(node_database(cfg, bus=args.bus).messages)
    print(f"wrote {out}: {n} messages for {cfg.name!r}"
          + (f" (bus {args.bus})" if args.bus else ""), file=sys.stderr)
    return 0
