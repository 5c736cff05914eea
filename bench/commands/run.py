"""`bench run NAME`: one experiment on the simulated bench or the bench of a config."""

from __future__ import annotations

import sys

from bench import experiments
from bench.backends.modes import add_bench_arguments, bench_mode


def register(sub) -> None:
    names = ", ".join(experiments.names())
    p = sub.add_parser(
        "run", help="run one experiment and score it",
        description="Run one experiment (plan → engine → MCAP log → analysis of the closed log → scores). "
                    f"Experiments: {names}; or an experiment file, path/to/my_experiment.py (docs/api.md). "
                    "Writes DIR/NAME.mcap and DIR/NAME.scores.json (DIR: --out, or a "
                    "new time-stamped directory logs/<UTC time>-NAME/ for every run). A DIR that already "
                    "holds run NAME is refused unless --force; with --force the new run replaces the old "
                    f"files only when it completes.")
    p.add_argument("name", metavar="NAME|FILE", help=f"the experiment ({names}), or an experiment file")
    # --sim, --config FILE (hardware), --sim --config FILE (its devices simulated): docs/contracts.md
    add_bench_arguments(p, modes=("hardware", "sim"), exclude=("--fixture",))  # the experiment mounts its own
    p.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                   help="override an experiment parameter (TOML value; repeatable)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output directory (default: a new directory logs/<UTC time>-NAME/)")
    p.add_argument("--force", action="store_true",
                   help="replace the run NAME that DIR already holds (once the new run completes)")
    p.add_argument("--dry-run", action="store_true",
                   help="list every step with its setpoints, check the limits, estimate the duration; "
                        "nothing moves")
    p.add_argument("--demo-params", action="store_true",
                   help="use the shortened parameter set of `bench demo`")
    p.add_argument("--non-interactive", action="store_true",
                   help="never read stdin: on hardware, operator steps stop the run before any motion")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    from bench.live.cli import add_live_arguments

    add_live_arguments(p)
    _runs_args(p)
    p.set_defaults(func=run)


def _runs_args(p) -> None:
    """Issue 12: run identity (--operator, --specimen, --tag) and --catalog."""
    from bench.campaigns.catalog import add_catalog_arg
    from bench.record.identity import add_identity_args

    add_identity_args(p)
    add_catalog_arg(p)


def run(args) -> int:
    from bench.campaigns.catalog import Cataloguer, catalogue_runs, run_logs
    from bench.live.cli import open_live
    from bench.record.identity import identity_from_args
    from bench.record.outputs import run_dir, set_aside_run
    from bench.running.runner import run_experiment

    exp = experiments.get(args.name)  # an unknown name is refused before any directory is chosen
    name = exp.name
    sim = bench_mode(args).name == "sim"   # no bench given: an error naming the choices, nothing opened
    out_dir, replacing, staging = None, False, None
    if not args.dry_run:
        out_dir, replacing, aside = run_dir(args.out, name, force=args.force)
        for log, moved_to, was in aside:   # an unfinished run never blocks a rerun, and is kept
            print(f"bench run: the earlier run in {out_dir}/ did not complete ({was.text()}); its files "
                  f"are kept in {moved_to}/", file=sys.stderr)
            catalogue_runs([moved_to / log.name], args.catalog)   # same uid, its new path
        if replacing:  # the finished run stays until the new one completes
            staging = out_dir / f".{name}.incomplete"
            if staging.exists():   # an earlier unfinished --force rerun: kept, in plain view
                kept = set_aside_run(staging, out_dir, name)
                print(f"bench run: an earlier unfinished --force rerun is kept in {kept}/", file=sys.stderr)
                catalogue_runs(run_logs(kept), args.catalog)
    target = staging or out_dir
    created = target is not None and not target.exists()
    live = None if args.dry_run else open_live(args)
    try:
        # --seed, else the config's [sim] seed, else 1 (the runner reads the config)
        out = run_experiment(experiments.ref_of(exp), sim=sim, config=args.config, seed=args.seed,
                             overrides=args.param,
                             out_dir=target if target is not None else "logs", dry_run=args.dry_run,
                             demo=args.demo_params,
                             progress=not args.no_progress,  # plain lines when stderr is not a terminal
                             interactive=False if args.non_interactive else None,
                             recorder_factory=live.factory if live else None,
                             identity=identity_from_args(args), sim_preset=args.sim_preset,
                             # the catalogue subscribes to the run: it adds the run with its outcome
                             # once its files sit where they stay (a completed --force rerun promoted
                             # out of the staging directory, the run it replaced forgotten first)
                             subscribers=[*(live.subscribers if live else []), Cataloguer(
                                 args.catalog, replaces=out_dir / f"{name}.mcap"
                                 if staging is not None and out_dir is not None else None)],
                             promote_to=out_dir if staging is not None else None)
    except BaseException:
        assert target is not None or args.dry_run   # a log it left is catalogued (the Cataloguer)
        if created and target is not None and target.is_dir() and not any(target.iterdir()):
            target.rmdir()  # nothing was recorded: leave no empty directory behind
        elif staging is not None and staging.exists():
            print(f"bench run: the unfinished run's files are in {staging}/; the finished run in "
                  f"{out_dir}/ is untouched", file=sys.stderr)
        if created and target is not None and args.out is None and target.parent.is_dir() \
                and not any(target.parent.iterdir()):
            target.parent.rmdir()
        raise
    finally:
        if live:
            live.close()
    if args.dry_run:
        return 0
    s = out.scores
    assert s is not None
    print(f"{name}: {s.verdict}  ({out.log_path}, {out.scores_path})")
    for m in s.measurements:
        lim = f"  [{m.limit.text(m.unit)}]" if m.limit else ""
        print(f"  {m.name:<28} {m.value:>12.5g} {m.unit:<6} {m.verdict:<8}{lim}")
    return 0 if s.verdict != "fail" else 1

