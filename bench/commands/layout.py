"""`bench layout --config FILE -o layout.json`: the Foxglove / Lichtblick layout of a bench config."""

from __future__ import annotations

from pathlib import Path

from common.errors import ConfigError, OutputError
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
                   help="output (default layout.json)")
    p.set_defaults(func=run)


def run(args) -> int:
    from bench.record.layout import layout_for, layout_json, panel_ids
    from drivers.config import load_config, load_sim_config

    if args.config is not None and not Path(args.config).is_file():
        raise ConfigError(f"bench config {args.config} not found")
    cfg = load_config(args.config) if args.config else load_sim_config()
    out = Path(args.output)
    if out.is_dir():
        raise ConfigError(f"-o {out}: is a directory; give a file name, e.g. {out / 'layout.json'}")
    if not out.parent.is_dir():
        raise ConfigError(f"-o {out}: the directory {out.parent} does not exist")
    try:
        write_bytes_atomic(out, layout_json(cfg))
    except OutputError as exc:
        raise ConfigError(f"-o {out}: {exc}") from None
    panels = panel_ids(layout_for(cfg)["layout"])
    print(f"{out}: {len(panels)} panels ({', '.join(panels)})")
    return 0
