"""`bench experiments [NAME|FILE]`: the registered experiments, or one experiment's descriptor."""

from __future__ import annotations

import json


def register(sub) -> None:
    p = sub.add_parser(
        "experiments", help="list the experiments (built-in, installed, or a file) and their parameters",
        description="Without an argument: every registered experiment (the built-ins, then those of "
                    "installed packages' `continuum_bench.experiments` entry points) with its source, "
                    "fixture and title. With NAME or FILE: its parameter schema (type, unit, range, "
                    "default, demo value, doc), headline measurements, fit models, plots and tables "
                    "(docs/api.md).")
    p.add_argument("name", nargs="?", metavar="NAME|FILE",
                   help="one experiment (a name or an experiment file)")
    p.add_argument("--config", metavar="FILE",
                   help="with NAME: the values its robot-bound parameters take on this bench config's robot "
                        "([robot]; default: the papers' prototypes)")
    p.set_defaults(func=run)


def run(args) -> int:
    from bench import experiments
    from common.errors import BenchError

    if args.name is None:
        rows = []
        for n in experiments.names():
            try:
                e = experiments.get(n)
                src = e.source.kind if e.source else "?"
                rows.append((n, src, e.fixture or "any", e.paper or "—", e.title))
            except BenchError as exc:   # an installed experiment that does not load: say why
                rows.append((n, "error", "", "", str(exc)))
        w = max(len(r[0]) for r in rows) if rows else 10
        print(f"{'experiment':<{w}}  {'source':<11}  {'fixture':<9}  {'paper':<5}  title")
        for r in rows:
            print(f"{r[0]:<{w}}  {r[1]:<11}  {r[2]:<9}  {r[3]:<5}  {r[4]}")
        return 0
    e = experiments.get(args.name)
    print(f"{e.name}: {e.title}")
    print(f"  source   {e.source.kind} {e.source.ref}" if e.source else "  source   ?")
    print(f"  values   {e.toml_path or '(the TOML string of the file, or the schema defaults)'}")
    print(f"  fixture  {e.fixture or 'any'};  paper {e.paper or 'none'}")
    print("  parameters:")
    specs = e.params.schema()
    from drivers.config import load_config

    # the robot-bound values on the config's robot (default: the papers' prototypes)
    robot = e.params.from_robot({}, load_config(args.config).robot_tables() if args.config else None)
    w = max((len(s.name) for s in specs), default=4)
    for s in specs:
        default = e.defaults.get(s.name, s.default)
        demo = e.demo.get(s.name)
        shown = "—" if default is _missing() else json.dumps(default)
        if s.robot and s.name not in e.defaults:   # from the bench's robot description
            shown = f"robot: {json.dumps(robot[s.name])}"
            if s.robot != "robot":
                shown += f" ({s.robot})"
        line = f"    {s.name:<{w}}  {s.type:<11} {s.unit or '-':<5} {shown}"
        if demo is not None:
            line += f"  (demo {json.dumps(demo)})"
        if s.range_text():
            line += f"  [{s.range_text()}]"
        if s.doc:
            line += f"  {s.doc}"
        print(line)
    if e.headline:
        print(f"  headline {', '.join(e.headline)}")
    for fm in e.fits:
        pars = ", ".join(f"{k} ({p.table}.{p.key})" for k, p in fm.params.items())
        print(f"  fit      --model {fm.name} --params {pars}" + (f": {fm.doc}" if fm.doc else ""))
    if e.plots or e.tables:
        print(f"  report   {len(e.plots)} plot function(s), {len(e.tables)} table(s)")
    return 0


def _missing():
    import dataclasses

    return dataclasses.MISSING
