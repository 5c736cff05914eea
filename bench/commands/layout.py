"""`bench layout --config FILE -o layout.json`: the Foxglove / Lichtblick layout of a bench config."""

from __future__ import annotations

from bench.backends.modes import add_bench_arguments, bench_config
from common.files import write_bytes_atomic


def register(sub) -> None:
    p = sub.add_parser(
        "layout", help="write the Foxglove/Lichtblick layout of a bench config",
        description="Write the layout (Foxglove 'Import layout', Lichtblick 'Import from file') with panels "
                    "for exactly the devices of the config: camera image with marker overlay, "
                    "forces, actuator positions, IMU attitude, measured shape, events and commands. Every "
                    "log carries the layout of its own devices (attachment layout.json). See docs/live.md.")
    add_bench_arguments(p, modes=("hardware", "sim"), default="sim",   # default: the simulated bench's
                        exclude=("--seed", "--fixture", "--sim-preset"))
    p.add_argument("-o", "--output", metavar="FILE", default="layout.json",
                   help="output (default layout.json); an existing file is refused unless --force")
    from bench.record.outputs import add_force_arg

    add_force_arg(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from bench.record.layout import layout_for, layout_json, panel_ids
    from bench.record.outputs import check_output_file

    out = check_output_file(args.output, "-o layout file", force=args.force)
    cfg = bench_config(args)
    write_bytes_atomic(out, layout_json(cfg))
    panels = panel_ids(layout_for(cfg)["layout"])
    print(f"{out}: {len(panels)} panels ({', '.join(panels)})")
    return 0
