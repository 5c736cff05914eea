"""`bench sweep NAME --param k=START:STOP:N ... --sim --out DIR`: many simulated runs of one experiment."""

from __future__ import annotations

import sys
from pathlib import Path

from bench import experiments
from bench.backends.modes import add_bench_arguments, bench_mode


def register(sub) -> None:
    from bench.campaigns.catalog import add_catalog_arg
    from bench.campaigns.executor import add_executor_args
    from bench.record.identity import add_identity_args

    p = sub.add_parser(
        "sweep", help="run one experiment over a grid / Latin hypercube of parameters on the simulated bench",
        description="Run experiment NAME on the simulated bench for every point of a grid of parameters "
                    "(or --samples N Latin-hypercube points) and every seed: experiment parameters and "
                    "plant.FIELD, a truth field of the simulated plant (e.g. plant.mu, plant.ei_nm2, "
                    "plant.spring_k_n_per_m of the GCCR and of the spring rig). Every run is "
                    "recorded to DIR/pNNNN-sSEED/NAME.mcap, scored and catalogued as it finishes; "
                    "DIR/sweep.md tabulates the headline measurements and DIR/plots/ plots each against "
                    "each swept parameter. Interrupted (Ctrl-C)? The same command again resumes: runs "
                    "already catalogued with the same parameters and seed are skipped.")
    p.add_argument("name", metavar="NAME", help=f"the experiment ({', '.join(experiments.names())})")
    p.add_argument("--param", action="append", default=[], metavar="KEY=START:STOP:N",
                   help="a swept parameter (repeatable; KEY=VALUE holds it fixed)")
    p.add_argument("--samples", type=int, metavar="N",
                   help="N Latin-hypercube points over the [START, STOP] boxes instead of the grid")
    p.add_argument("--seeds", type=int, default=1, metavar="N", help="runs per point, seeds SEED..SEED+N-1")
    # the simulated bench only (--sim implied; --seed: the first seed and the Latin hypercube's)
    add_bench_arguments(p, modes=("sim",), default="sim", exclude=("--fixture", "--sim-preset"))
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (logs, sweep.md, plots/)")
    p.add_argument("--demo-params", action="store_true", help="start from the shortened `bench demo` set")
    p.add_argument("--name", dest="sweep_name", metavar="LABEL",
                   help="the sweep's name in the catalogue (default: the name of DIR)")
    p.add_argument("--no-resume", action="store_true", help="run every point, even those catalogued")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_identity_args(p)
    add_catalog_arg(p)
    add_executor_args(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from bench.campaigns.executor import dask_address
    from bench.campaigns.sweep import parse_axis, plan_sweep, run_sweep, write_summary
    from bench.record.identity import identity_from_args
    from bench.record.outputs import check_output_dir
    from common.errors import RunAborted

    bench_mode(args)   # the simulated bench only
    args.seed = 1 if args.seed is None else args.seed
    check_output_dir(args.out, "--out directory", create=False)   # before anything is planned or said
    axes = [parse_axis(t) for t in args.param]
    tasks = plan_sweep(args.name, axes, seeds=args.seeds, seed=args.seed, samples=args.samples,
                       out_dir=args.out, demo=args.demo_params, sweep_name=args.sweep_name,
                       identity=identity_from_args(args, source="sweep"), config=args.config)
    where = dask_address(args.dask)
    print(f"sweep of {args.name}: {len(tasks)} run(s) → {args.out}/", flush=True)
    try:
        st = run_sweep(tasks, args.catalog, jobs=args.jobs, dask=where, progress=not args.no_progress
                       and sys.stderr.isatty(), resume=not args.no_resume)
    except (KeyboardInterrupt, RunAborted):   # Ctrl-C (--jobs 1: the point's run aborted by it)
        print("bench sweep: interrupted; the finished runs are catalogued: run the same command again to "
              "resume", file=sys.stderr)
        raise
    summ = write_summary(args.out, tasks, args.catalog)
    from bench.analysis.terminal import for_terminal

    print(for_terminal(summ["markdown"]))
    done = (f"nothing to run: all {st['skipped']} run(s) already catalogued" if not st["ok"] + st["failed"]
            else f"{st['ok']} run(s) done on {st['where']}, {st['skipped']} already catalogued (skipped), "
                 f"{st['failed']} failed")
    print(f"{done}; summary {Path(args.out) / 'sweep.md'}, {len(summ['plots'])} plot(s)")
    if st["failed"]:
        from bench.campaigns.catalog import Catalog

        with Catalog(args.catalog) as cat:
            keys = {t["key"] for t in tasks}
            for f in cat.failures("sweep"):
                if f["key"] in keys:
                    print(f"bench sweep: failed twice: {f['label']}: {f['error']}", file=sys.stderr)
            complete = {r["point_key"] for r in cat.by_point_keys(keys) if r.get("outcome") == "complete"}
            for r in cat.by_point_keys(keys):   # runs that ended early: their log is kept and catalogued
                if r.get("outcome") != "complete" and r["point_key"] not in complete:
                    point = (r.get("identity") or {}).get("sweep", {}).get("index")
                    print(f"bench sweep: point {point} seed {r.get('seed')}: {r['outcome']}: "
                          f"{r.get('outcome_detail')} (log {r['log_path']})", file=sys.stderr)
        return 1
    return 0
