"""`bench demo`: the main job on the simulated bench."""

from __future__ import annotations

import datetime as dt
import sys
import time
from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("demo", help="run the demo campaign on the simulated bench",
                       description="Print the models' predictions for the three prototypes, then run all "
                                   "eight experiments on the simulated bench: logs/demo-<time>/ gets one "
                                   "MCAP + scores per experiment, report.md, the plots and scores.json. "
                                   "Then it calibrates, then scores: fitted-params.toml from the demo's own "
                                   "fits, every log re-scored with it into fitted/NAME.scores.json.")
    p.add_argument("--out", help="output directory (default logs/demo-<time>)")
    p.add_argument("--seed", type=int, default=1, help="random seed of the simulated bench")
    p.add_argument("--jobs", type=int, default=2, help="parallel processes (default 2)")
    p.set_defaults(func=run)


def _predictions() -> str:
    """The model predictions preamble (bench/predictions.py), if available."""
    try:
        import bench.predictions as pred
    except ImportError:
        return ""
    for attr in ("predictions_text", "render", "text", "report"):
        fn = getattr(pred, attr, None)
        if callable(fn):
            return str(fn())
    return ""


def run(args) -> int:
    from bench.calibrate import RULE, close_loop, summary_text
    from bench.campaign import demo_params_text, fits_text, run_campaign, run_fits
    from bench.replaying import summary_table
    from bench.report import write_report

    t0 = time.perf_counter()
    pre = _predictions()
    if pre:
        print(pre)
        print()
    stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    out = Path(args.out) if args.out else Path("logs") / f"demo-{stamp}"
    print(f"running the eight experiments on the simulated bench (seed {args.seed}) → {out}/", flush=True)
    results = run_campaign(out, seed=args.seed, jobs=args.jobs, progress=sys.stderr.isatty())
    fits = run_fits(out, results)
    fits_md = fits_text(fits)
    ok = [r for r in results if "scores" in r]
    try:
        loop = close_loop(out, results, fits, jobs=args.jobs)  # calibrate, then score
    except Exception as exc:  # the nominal scores and the report must survive a re-score bug
        print(f"bench demo: the re-score with the fitted parameters failed: {type(exc).__name__}: {exc}",
              file=sys.stderr)
        loop = None
    preamble = demo_params_text(results) + "\n\n" + fits_md
    if loop is not None:
        cal = (f"Verdicts with the nominal parameter sets (models/params/*.toml; the live "
               f"`NAME.scores.json`) and with the set fitted from this demo's logs (`{loop['path'].name}`, "
               f"rule: {RULE}; the re-scores are `fitted/NAME.scores.json`).")
        summary = summary_text(ok, loop)
        report = write_report(out, title="continuum-bench demo report", preamble=preamble,
                              summary=cal + "\n\n" + summary_text(ok, loop, links=True))
    else:
        summary = summary_table(ok)
        report = write_report(out, title="continuum-bench demo report", preamble=preamble)
    print()
    print(summary)
    for r in results:
        if "error" in r:
            print(f"bench demo: {r['name']} did not run: {r['error']}", file=sys.stderr)
    bad = [r for r in (loop or {}).get("results", []) if "error" in r]
    for r in bad:
        print(f"bench demo: {r['log']} not re-scored with the fitted parameters: {r['error']}",
              file=sys.stderr)
    print()
    print(fits_md.split("\n", 4)[-1])
    if loop is not None:
        print(f"\nfitted parameters: {loop['path']}")
    print(f"report: {report}")
    print(f"demo finished in {time.perf_counter() - t0:.0f} s")
    return 0 if len(ok) == len(results) and loop is not None and not bad else 2
