"""`bench replay LOG...`: re-run the analysis of recorded runs from their logs alone."""

from __future__ import annotations

import sys
from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser(
        "replay", help="re-score recorded runs from their logs",
        description="Re-run each log's analysis from the log alone. With the recorded parameters the "
                    "scores equal the live NAME.scores.json (except generated_at); with --params they "
                    "are re-scored. A directory: every *.mcap in it, in parallel processes.")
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
    from bench.record.outputs import add_force_arg

    add_force_arg(p, "replace the scores an earlier replay wrote into --out DIR")
    p.set_defaults(func=run)


def run(args) -> int:
    from bench.analysis.replaying import collect_logs, load_override, replay_outputs, summary_table
    from bench.campaigns.campaign import replay_logs
    from bench.campaigns.executor import dask_address
    from bench.record.outputs import check_output_dir, refuse_existing
    from common.files import write_text_atomic

    logs = collect_logs(args.logs)
    override = load_override(args.params) if args.params else None
    out = Path(args.out) if args.out else logs[0].parent / "replay"
    check_output_dir(out, "--out directory", create=False)  # before any log is replayed
    refuse_existing(replay_outputs(logs, out), "--out file", force=args.force)
    results = replay_logs(logs, out, override, jobs=args.jobs, dask=dask_address(args.dask),
                          catalog=args.catalog, progress=sys.stderr.isatty(), experiment=args.experiment)
    scored = [r for r in results if r.get("scores")]
    failed = [r for r in results if r.get("error")]
    if scored:   # a log that cannot be replayed writes nothing; the others' scores are kept
        table = summary_table(scored)
        write_text_atomic(out / "summary.md", table + "\n")
        print(table)
    for r in failed:
        err = r["error"]
        # an error of a log's own already names it: do not say it twice
        print(f"bench replay: error: {err if r['log'] in err else r['log'] + ': ' + err}", file=sys.stderr)
    for r in scored:
        if r["scores"].get("partial"):
            print(f"bench replay: {r['log']}: scored from partial data ({r['scores']['partial']}): the "
                  "verdict is at best marginal", file=sys.stderr)
    if scored:
        print(f"scores in {out}/" + (f" ({len(failed)} log(s) not replayed, nothing written for them)"
                                     if failed else ""))
    if failed:
        return 2
    return 1 if any(r["scores"]["verdict"] == "fail" for r in scored) else 0
