"""`bench fit LOG --model M --params a,b`: fit model parameters to a recorded run."""

from __future__ import annotations

import json
import sys
from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser(
        "fit", help="least-squares fit of model parameters to a log, with uncertainties",
        description="Fit model parameters to the measured data of a log (scipy least_squares; standard "
                    "errors from the covariance), compare with the plant truth of simulated runs, and "
                    "re-score the log with the fitted set. A parameter the data do not identify (at a "
                    "bound, a huge or NaN standard error, strongly correlated, or a flat cost) is "
                    "reported as such and the exit code is 1. The models and their parameters are the "
                    "log's experiment's (`bench experiments NAME` lists them).")
    p.add_argument("log", metavar="LOG", nargs="+",
                   help="MCAP log of a `bench run` (several: fitted in parallel, see --jobs / --dask)")
    p.add_argument("--model", required=True,
                   help="the model to fit (one of the log's experiment's fit models)")
    p.add_argument("--experiment", metavar="NAME|FILE",
                   help="the log's experiment, when the log's own record does not find it (an experiment "
                        "file moved, or another lab's experiment)")
    p.add_argument("--params", required=True, metavar="A,B", help="comma-separated parameter names")
    p.add_argument("--shape-model", choices=("exact", "paper"), default="exact",
                   help="GCCR shape model of the fit (default exact: the distributed-weight elastica)")
    p.add_argument("--out", metavar="DIR", help="write NAME.fit.json, NAME.fit.toml (a --params file for "
                                                "`bench replay`) and the re-scored NAME.scores.json here")
    from bench.campaigns.catalog import add_catalog_arg
    from bench.campaigns.executor import add_executor_args

    add_executor_args(p)   # --jobs, --dask for many logs
    add_catalog_arg(p)
    from bench.record.outputs import add_force_arg

    add_force_arg(p, "replace the files a fit wrote into --out DIR before")
    p.set_defaults(func=run)


def run(args) -> int:
    from bench.analysis.fit import fit_log, rescore
    from bench.record.outputs import check_output_dir, refuse_existing
    from common.files import write_text_atomic

    if args.out:   # before the fit runs
        check_output_dir(args.out, "--out directory", create=False)
        refuse_existing(_fit_outputs(args), "--out file", force=args.force)
    if len(args.log) > 1:   # many logs on the local pool / Dask
        from bench.campaigns.campaign import fit_many_cli

        return fit_many_cli(args)
    args.log = args.log[0]
    names = [n.strip() for n in args.params.split(",") if n.strip()]
    res = fit_log(args.log, args.model, names, shape_model=args.shape_model, experiment=args.experiment)
    print(f"fit of {args.model} to {args.log} ({res.experiment}): {res.n_residuals} residuals, "
          f"rms {res.rms:.4g}, {res.status}")
    for p in res.params:
        t = ""
        if p.truth is not None:
            err = f"{100 * (p.value - p.truth) / p.truth:+.2f} %" if p.truth else f"{p.value - p.truth:+.3g}"
            t = f"   truth {p.truth:.6g} (error {err})"
        print(f"  {p.name:<10} {p.table}.{p.key} = {p.value:.6g} ± {p.stderr:.2g}"
              f"   (start {p.initial:.6g}){t}")
    from bench.campaigns.campaign import catalogue_fit

    catalogue_fit(args.log, args.model, res.as_dict(), args.catalog)   # fits in the catalogue
    scores = rescore(args.log, res, experiment=args.experiment) if res.override() else None
    if scores is not None:
        print(f"re-scored with the fitted set: {scores.verdict}")
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        stem = res.experiment
        write_text_atomic(out / f"{stem}.fit.json", json.dumps(res.as_dict(), indent=2) + "\n")
        write_text_atomic(out / f"{stem}.fit.toml", res.toml())
        if scores is not None:
            scores.fits[args.model] = res.as_dict()
            scores.write(out)
        print(f"wrote {out}/{stem}.fit.json, {stem}.fit.toml" + (", re-scored scores" if scores else ""))
    if not res.identifiable:
        print(f"bench fit: the log does not identify {', '.join(p.name for p in res.params)}: "
              + "; ".join(res.problems), file=sys.stderr)
    return 0 if res.success and res.identifiable else 1


def _fit_outputs(args) -> list[Path]:
    """The files `bench fit --out DIR` would write: fits.json for many logs, else NAME.fit.json,
    NAME.fit.toml and NAME.scores.json (NAME: the log's experiment)."""
    from bench.record import open_log

    out = Path(args.out)
    if len(args.log) > 1:
        return [out / "fits.json"]
    try:
        with open_log(args.log[0]) as log:
            name = (log.metadata.get("experiment") or {}).get("name")
    except Exception:  # noqa: BLE001 - the fit itself names an unreadable log
        return []
    if not isinstance(name, str):
        return []
    return [out / f"{name}.fit.json", out / f"{name}.fit.toml", out / f"{name}.scores.json"]
