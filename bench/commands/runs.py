"""`bench runs ...`: the run catalogue — list, show, compare, export, index."""

from __future__ import annotations

import json
import sys
from pathlib import Path


def _filters(p) -> None:
    p.add_argument("--experiment", metavar="NAME|FILE",
                   help="only runs of this experiment (a name, or an experiment file: its experiment's name)")
    p.add_argument("--since", metavar="DATE",
                   help="only runs started at or after DATE (YYYY-MM-DD or ISO time, UTC)")
    p.add_argument("--where", action="append", default=[], metavar="KEY=VALUE",
                   help="tag=value, or operator/specimen/station/seed/sim/source/sweep/verdict=value, or "
                        "param.NAME=value / plant.NAME=value (repeatable: all must hold)")
    p.add_argument("--verdict", choices=("pass", "marginal", "fail"), help="only runs with this verdict")
    p.add_argument("--sweep", metavar="NAME", help="only the runs of this sweep")


def _catalog_args(q) -> None:
    """--catalog FILE, and --config FILE for the station's catalogue ([bench] catalog of the config)."""
    from bench.campaigns.catalog import add_catalog_arg

    add_catalog_arg(q)
    q.add_argument("--config", metavar="FILE",
                   help="a bench config whose [bench] catalog names the station's catalogue")


def register(sub) -> None:
    from bench.campaigns.executor import add_executor_args

    p = sub.add_parser("runs", help="the run catalogue: list, show, compare, export, index",
                       description="Query the SQLite catalogue of runs: --catalog FILE, else "
                                   "$BENCH_CATALOG, else the station's ([bench] catalog of --config "
                                   "FILE), else the per-user ~/.local/share/continuum-bench/catalog.sqlite. "
                                   "`bench run`, `demo`, `replay` and `sweep` add every run that left a log, "
                                   "with its outcome; `bench runs index DIR` rebuilds it from the logs.")
    rs = p.add_subparsers(dest="runs_command", metavar="ACTION")
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])

    q = rs.add_parser("list", help="list runs (filters combine)", description="List the catalogued runs, "
                      "oldest first; a run whose log is no longer at its path is flagged LOG MISSING.")
    _filters(q)
    q.add_argument("--json", action="store_true", help="print the runs as JSON (with measurements)")
    _catalog_args(q)
    q.set_defaults(func=cmd_list)

    q = rs.add_parser("show", help="one run: identity, parameters, measurements, fits, log",
                      description="Everything the catalogue holds about one run (uid or a unique prefix).")
    q.add_argument("uid", metavar="UID")
    q.add_argument("--json", action="store_true", help="print as JSON")
    _catalog_args(q)
    q.set_defaults(func=cmd_show)

    q = rs.add_parser("compare", help="measurements of several runs side by side",
                      description="One row per measurement, one column per run (value and verdict).")
    q.add_argument("uids", nargs="+", metavar="UID")
    q.add_argument("--json", action="store_true", help="print as JSON")
    _catalog_args(q)
    q.set_defaults(func=cmd_compare)

    q = rs.add_parser("export", help="one row per measurement to CSV or Parquet",
                      description="Export the (filtered) runs, one row per measurement with the run's "
                                  "identity, parameters (param.*), sweep point (point.*) and tags (tag.*): "
                                  "ready for pandas. Parquet needs the optional pyarrow.")
    fmt = q.add_mutually_exclusive_group(required=True)
    fmt.add_argument("--csv", metavar="FILE", help="write CSV")
    fmt.add_argument("--parquet", metavar="FILE", help="write Parquet (needs pyarrow)")
    _filters(q)
    _catalog_args(q)
    from bench.record.outputs import add_force_arg

    add_force_arg(q)
    q.set_defaults(func=cmd_export)

    q = rs.add_parser("index", help="(re)build the catalogue from MCAP logs",
                      description="Score and catalogue every *.mcap under DIR... from the logs alone (their "
                                  "identity records keep the uids). Runs whose log is no longer at its path "
                                  "are reported: moved (found elsewhere: path updated) or missing (kept).")
    q.add_argument("dirs", nargs="+", metavar="DIR", help="directories (searched recursively) or logs")
    _catalog_args(q)
    add_executor_args(q)
    q.add_argument("--no-progress", action="store_true", help="no progress bar")
    q.set_defaults(func=cmd_index)


def _query(args, measurements: bool = True):
    from bench.campaigns.catalog import Catalog

    experiment = args.experiment
    if experiment is not None:
        from bench import experiments

        if experiments.is_file_ref(experiment):  # a file: the runs of the experiment it defines
            experiment = experiments.load_file(experiment).name
    with Catalog(args.catalog, create=False) as cat:
        return cat.query(experiment=experiment, since=args.since, where=args.where, verdict=args.verdict,
                         sweep=args.sweep, measurements=measurements)


def _exists(r) -> bool:
    return bool(r.get("log_path")) and Path(r["log_path"]).exists()


def _log_flag(r) -> str:
    if _exists(r):
        return ""
    if not r.get("log_path"):
        return f"  NO LOG ({r.get('integrity') or 'deleted'})"
    return f"  LOG MISSING ({r['log_path']})"


def cmd_list(args) -> int:
    runs = _query(args, measurements=args.json)
    if args.json:
        print(json.dumps([{**r, "log_exists": _exists(r)} for r in runs], indent=1))
        return 0
    if not runs:
        print("no runs match")
        return 0
    print(f"{'uid':<8}  {'started (UTC)':<19}  {'experiment':<20} {'outcome':<15} {'verdict':<8} "
          f"{'operator':<10} {'specimen':<10} tags / log")
    for r in runs:
        tags = " ".join(f"{k}={v}" for k, v in r["tags"].items())
        where = f"sweep {r['sweep']}" if r.get("sweep") else ""
        print(f"{r['uid'][:8]}  {(r['started_utc'] or '')[:19]:<19}  {r['experiment']:<20} "
              f"{r.get('outcome') or '—':<15} {r['verdict'] or '—':<8} {(r['operator'] or '—')[:10]:<10} "
              f"{(r['specimen'] or '—')[:10]:<10} {' '.join(x for x in (tags, where) if x)}{_log_flag(r)}")
    missing = sum(1 for r in runs if not _exists(r))
    print(f"{len(runs)} run(s)" + (f"; {missing} with the log missing (moved? `bench runs index DIR` "
                                   "finds them again)" if missing else ""))
    return 0


def cmd_show(args) -> int:
    from bench.campaigns.catalog import Catalog

    with Catalog(args.catalog, create=False) as cat:
        r = cat.get(args.uid)
    r["log_exists"] = _exists(r)
    if args.json:
        print(json.dumps(r, indent=1))
        return 0
    ident = r.get("identity") or {}
    print(f"run {r['uid']}  ({r['experiment']}, {_run_state(r)})")
    for k in ("started_utc", "ended_utc", "operator", "specimen", "station", "seed", "sim", "git_commit",
              "source", "sweep"):
        if r.get(k) is not None:
            print(f"  {k:<12} {r[k]}")
    if r["tags"]:
        print("  tags         " + ", ".join(f"{k}={v}" for k, v in r["tags"].items()))
    if r.get("point"):
        print("  sweep point  " + ", ".join(f"{k}={v}" for k, v in r["point"].items()))
    print(f"  params       {json.dumps(r['params'])}")
    if ident.get("versions"):
        print("  versions     " + ", ".join(f"{k} {v}" for k, v in ident["versions"].items()))
    print(f"  outcome      {r.get('outcome') or '—'}"
          + (f": {r['outcome_detail']}" if r.get("outcome_detail") else ""))
    print(f"  integrity    {r['integrity']}")
    if r.get("log_path"):
        print(f"  log          {r['log_path']} ({(r['log_size'] or 0) / 1e6:.2f} MB)"
              + ("" if r["log_exists"] else "  LOG MISSING"))
    if r.get("score_params"):
        print(f"  scored with  {json.dumps(r['score_params'])}")
    print("  measurements:" + ("" if r["measurements"] else " none (the run did not complete: not scored)"))
    for m in r["measurements"]:
        v = "nan" if m["value"] is None else f"{m['value']:.6g}"
        print(f"    {m['name']:<28} {v:>12} {m['unit'] or '':<6} {m['verdict']}")
    if r.get("fits"):   # whole, as JSON (indented: one parameter a line)
        print("  fits:")
        for line in json.dumps(r["fits"], indent=2, sort_keys=True).splitlines():
            print(f"    {line}")
    return 0


def _run_state(r) -> str:
    """`complete, verdict pass` / `safety stop, not scored`."""
    outcome = r.get("outcome") or "complete"
    return f"{outcome}, verdict {r['verdict']}" if r.get("verdict") else f"{outcome}, not scored"


def cmd_compare(args) -> int:
    from bench.campaigns.catalog import Catalog

    with Catalog(args.catalog, create=False) as cat:
        runs = [cat.get(u) for u in args.uids]
    names: list[str] = []
    units: dict[str, str] = {}
    for r in runs:
        for m in r["measurements"]:
            if m["name"] not in names:
                names.append(m["name"])
                units[m["name"]] = m["unit"] or ""
    table = {n: [next(({"value": m["value"], "verdict": m["verdict"]} for m in r["measurements"]
                       if m["name"] == n), None) for r in runs] for n in names}
    if args.json:
        print(json.dumps({"runs": [r["uid"] for r in runs], "experiments": [r["experiment"] for r in runs],
                          "measurements": [{"name": n, "unit": units[n], "runs": table[n]} for n in names]},
                         indent=1))
        return 0
    w = max([len(n) for n in names] + [11])
    print(f"{'measurement':<{w}} {'unit':<6} " + " ".join(f"{r['uid'][:8]:>20}" for r in runs))
    print(f"{'experiment':<{w}} {'':<6} " + " ".join(f"{r['experiment'][:20]:>20}" for r in runs))
    print(f"{'verdict':<{w}} {'':<6} " + " ".join(f"{r['verdict'] or '—':>20}" for r in runs))
    for n in names:
        cells = []
        for c in table[n]:
            if c is None:
                cells.append(f"{'—':>20}")
            else:
                v = "nan" if c["value"] is None else f"{c['value']:.6g}"
                cells.append(f"{v + ' ' + (c['verdict'] or ''):>20}")
        print(f"{n:<{w}} {units[n]:<6} " + " ".join(cells))
    return 0


def cmd_export(args) -> int:
    from bench.campaigns.catalog.export import write_csv, write_parquet
    from bench.record.outputs import check_output_file

    check_output_file(args.csv or args.parquet, "--csv file" if args.csv else "--parquet file",
                      force=args.force)
    runs = _query(args)
    if args.csv:
        n = write_csv(args.csv, runs)
        print(f"{n} measurement row(s) of {len(runs)} run(s) → {args.csv}")
    else:
        n = write_parquet(args.parquet, runs)
        print(f"{n} measurement row(s) of {len(runs)} run(s) → {args.parquet}")
    return 0


def cmd_index(args) -> int:
    from bench.campaigns.catalog import Catalog
    from bench.campaigns.catalog.index import index_logs
    from bench.campaigns.executor import dask_address

    with Catalog(args.catalog) as cat:
        rep = index_logs(cat, args.dirs, jobs=args.jobs, dask=dask_address(args.dask),
                         progress=not args.no_progress and sys.stderr.isatty())
        total = cat.count()
    print(f"indexed {rep['indexed']} log(s) into {cat.path} ({total} run(s) catalogued)")
    for uid, old, new in rep["moved"]:
        print(f"moved:   {uid}  {old} → {new}")
    for uid, path in rep["missing"]:
        print(f"missing: {uid}  {path} (log deleted or moved outside the indexed directories; kept)")
    for uid, first, other in rep["duplicates"]:
        print(f"duplicate: {uid}  {other} is a copy of {first} (not catalogued twice)")
    for log, err in rep["failed"]:
        print(f"bench runs index: error: {log}: {err}", file=sys.stderr)
    return 2 if rep["failed"] else 0
