"""`bench layout --config FILE -o layout.json`: the Foxglove / Lichtblick layout of a bench config."""

from __future__ import annotations

from pathlib import Path

from common.errors import ConfigError
from common.files import write_bytes_atomic


def register(sub) -> None:
    p = sub.add_parser(
        "layout", help="write the Foxglove/Lichtblick layout of a bench config",
        description="Write the layout (Foxglove 'Import layout', Lichtblick 'Import from file') with panels "
                    "for exactly the devices of the config: camera image with marker overlay, "
                    "forces, actuator positions, IMU attitude, measured shape, events and commands. Every "
                    "log carries the layout of its own devices (attachment layout.json). See docs/live.md.")
    p.add_argument("--config", metavar="FILE", help="bench config (TOML; default the simulated bench)")
    p.add_argument("-o", "--output", metavar="FILE", default="layout.json",
                   help="output (default layout.json); an existing file is refused unless --force")
    from bench.record.outputs import add_force_arg

    add_force_arg(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from bench.record.layout import layout_for, layout_json, panel_ids
    from bench.record.outputs import check_output_file
    from drivers.config import load_config, load_sim_config

    if args.config is not None and not Path(args.config).is_file():
        raise ConfigError(f"bench config {args.config} not found")
    out = check_output_file(args.output, "-o layout file", force=args.force)
    cfg = load_config(args.config) if args.config else load_sim_config()
    write_bytes_atomic(out, layout_json(cfg))
    panels = panel_ids(layout_for(cfg)["layout"])
    print(f"{out}: {len(panels)} panels ({', '.join(panels)})")
    return 0
