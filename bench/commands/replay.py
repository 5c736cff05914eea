"""`bench replay LOG...`: re-run the analysis of recorded runs from their logs alone."""

from __future__ import annotations

import sys
from pathlib import Path

EXIT_CODES = ("Exit status (as `bench run`): 0 every verdict pass or marginal, 1 a verdict fail, 2 a log "
              "that cannot be replayed (unreadable, damaged, not a bench run) or bad arguments.")


def register(sub) -> None:
    p = sub.add_parser(
        "replay", help="re-score recorded runs from their logs",
        description="Re-run each log's analysis from the log alone. With the recorded parameters the "
                    "scores equal the live NAME.scores.json (except generated_at); with --params they "
                    f"are re-scored. A directory: every *.mcap in it, in parallel processes. {EXIT_CODES}")
    p.add_argument("logs", nargs="+", metavar="LOG", help="MCAP log(s) or directories of logs")
    p.add_argument("--params", metavar="FILE",
                   help="TOML of model parameter overrides, tables [gccr] / [notched] / [arm] "
                        "(e.g. written by `bench fit`)")
    p.add_argument("--out", metavar="DIR", help="output directory (default: replay/ next to the first log)")
    p.add_argument("--experiment", metavar="NAME|FILE",
                   help="the logs' experiment, when a log's own record does not find it (an experiment file "
                        "moved, or another lab's experiment)")
    p.add_argument("--jobs", type=int, default=2, help="parallel processes for many logs (default 2)")
    from bench.campaigns.catalog import add_catalog_arg
    from bench.campaigns.executor import add_executor_args

    add_executor_args(p)   # --dask ADDRESS
    add_catalog_arg(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from bench.analysis.replaying import collect_logs, load_override, summary_table
    from bench.campaigns.campaign import replay_logs
    from bench.campaigns.executor import dask_address
    from bench.record.outputs import check_output_dir
    from common.files import write_text_atomic

    logs = collect_logs(args.logs)
    override = load_override(args.params) if args.params else None
    out = Path(args.out) if args.out else logs[0].parent / "replay"
    check_output_dir(out, "--out directory", create=False)  # before any log is replayed
    results = replay_logs(logs, out, override, jobs=args.jobs, dask=dask_address(args.dask),
                          catalog=args.catalog, progress=sys.stderr.isatty(), experiment=args.experiment)
    scored = [r for r in results if r.get("scores")]
    table = summary_table(scored)
    write_text_atomic(out / "summary.md", table + "\n")
    print(table)
    failed = [r for r in results if r.get("error")]
    for r in failed:
        err = r["error"]
        # a RecordingError already names its log: do not say it twice
        print(f"bench replay: error: {err if r['log'] in err else r['log'] + ': ' + err}", file=sys.stderr)
    print(f"scores in {out}/")
    if failed:
        return 2
    return 1 if any(r["scores"]["verdict"] == "fail" for r in scored) else 0
