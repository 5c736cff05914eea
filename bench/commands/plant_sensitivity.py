"""`bench plant-sensitivity NAME…`: the simulated plant's sensitivity table of an experiment."""

from __future__ import annotations

import json


def register(sub) -> None:
    p = sub.add_parser(
        "plant-sensitivity", help="the simulated plant's uncertainty: each compared figure vs each tuned "
                                  "reading",
        description="Run an experiment's plan on its simulated plant alone (noise free, no bus, no camera) "
                    "with "
                    "the plant's default truth and with each tuned reading (the plant's READINGS) at "
                    "±STEP, and "
                    "print every figure the experiment compares with the paper and its headline; the plant's "
                    "standard uncertainty of a figure is the root-sum-square of the half changes. --write "
                    "stores the table beside the experiment (NAME.sensitivity.json), which the scorer uses "
                    "for "
                    "logs of that plant. Minutes of CPU per GCCR experiment.")
    p.add_argument("names", metavar="NAME", nargs="+", help="experiments with a simulated plant that has "
                                                            "READINGS")
    p.add_argument("--step", type=float, default=0.3, help="relative change of each reading (default 0.3)")
    p.add_argument("--jobs", type=int, default=1, help="processes for the plant runs (default 1)")
    p.add_argument("--write", action="store_true", help="write NAME.sensitivity.json beside the experiment")
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from bench import experiments
    from bench.campaigns.sensitivity import compute, markdown
    from common.errors import ConfigError
    from common.files import write_text_atomic

    if not 0 < args.step < 1:
        raise ConfigError(f"--step must be in (0, 1), got {args.step}")
    for name in args.names:
        exp = experiments.get(name)
        if exp.source is None or exp.source.kind != "builtin" or exp.toml_path is None:
            raise ConfigError(f"bench plant-sensitivity: {name!r} is not a built-in experiment with a TOML")
        table = compute(exp, step=args.step, jobs=args.jobs, progress=lambda m: print(m, flush=True))
        print("\n".join(markdown(table)))
        if args.write:
            path = Path(exp.toml_path).with_name(Path(exp.toml_path).stem + ".sensitivity.json")
            write_text_atomic(path, json.dumps(table, indent=1, sort_keys=True, allow_nan=False) + "\n")
            print(f"wrote {path}")
    return 0
