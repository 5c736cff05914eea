"""`bench demo`: the main job on the simulated bench."""

from __future__ import annotations

import datetime as dt
import sys
import time
from pathlib import Path

from bench.backends.modes import add_bench_arguments, bench_mode

#: part 2 of the demo: calibrate-then-score on this sim preset (drivers/sim/presets.py), with the
#: experiments whose TOML has a [calibration_demo] table of parameter overrides
DEFAULT_CALIBRATION_PRESET = "miscalibrated"


def register(sub) -> None:
    p = sub.add_parser("demo", help="run the demo campaign on the simulated bench",
                       description="Print the models' predictions for the three prototypes, then run all "
                                   "eight experiments on the simulated bench: logs/demo-<time>/ gets one "
                                   "MCAP + scores per experiment, report.md, the plots and scores.json. "
                                   "Then it calibrates, then scores: fitted-params.toml from the demo's own "
                                   "fits, every log re-scored with it into fitted/NAME.scores.json. "
                                   "Part 2 runs the GCCR experiments on a miscalibrated sim preset "
                                   "(DIR/miscalibrated/) and calibrates, then scores, them the same way. "
                                   "demo.json keeps the run info (wall and virtual times), so "
                                   "`bench report DIR` writes the same report.md again from DIR's files.")
    p.add_argument("--out", help="output directory (default logs/demo-<time>); a DIR holding a demo is "
                                 "refused unless --force")
    p.add_argument("--force", action="store_true",
                   help="replace the demo that --out DIR holds, once the new demo completes (until then "
                        "it runs in a hidden directory beside DIR, and DIR is untouched)")
    p.add_argument("--jobs", type=int, default=2, help="parallel processes (default 2)")
    from bench.live.cli import add_live_arguments

    add_live_arguments(p)  # with --live the experiments run one after the other, in this process
    # the simulated bench only (--sim implied): --config FILE simulates FILE's devices in both parts,
    # e.g. drivers/bench.cia402.sim.toml (every device on CANopen)
    add_bench_arguments(p, modes=("sim",), default="sim", exclude=("--fixture", "--sim-preset"))
    from bench.campaigns.catalog import add_catalog_arg
    from bench.record.identity import add_identity_args

    add_catalog_arg(p)
    add_identity_args(p)
    p.add_argument("--calibration-preset", default=DEFAULT_CALIBRATION_PRESET, metavar="NAME",
                   help=f"sim preset of part 2, calibrate-then-score on a miscalibrated plant (default "
                        f"{DEFAULT_CALIBRATION_PRESET}; 'none' skips part 2; drivers/sim/presets.py); part 2 "
                        "runs the experiments whose TOML has a [calibration_demo] table")
    p.set_defaults(func=run)


def _calibration_part(out: Path, args) -> bool:
    """Part 2: the GCCR experiments on the sim preset `args.calibration_preset` (true EI 0.30 vs
    the nominal 0.4565), their fits, calibrate-then-score, written as a demo directory of its
    own, DIR/<preset>/ (its report.md; DIR/report.md shows its verdicts as a labelled part). It
    simulates the devices of part 1's config (``--config``) on the same protocol. True when it
    completed."""
    from bench import experiments
    from bench.analysis.calibrate import close_loop
    from bench.analysis.demo_report import write_demo_info, write_demo_report
    from bench.campaigns.campaign import run_campaign, run_fits
    from bench.campaigns.executor import internal_error

    preset = args.calibration_preset
    sub = out / preset
    overrides = {n: dict(e.calibration_demo) for n in experiments.names()
                 if (e := experiments.get(n)).calibration_demo is not None}
    print(f"part 2: calibrate, then score, on the sim preset {preset!r} → {sub}/", flush=True)
    # the same devices as part 1 (--config, e.g. every device on CANopen), on the preset's plant
    res = run_campaign(sub, seed=args.seed, jobs=args.jobs, progress=sys.stderr.isatty(),
                       names=list(overrides), sim_preset=preset, overrides=overrides, config=args.config)
    fits = run_fits(sub, res)
    cal_error, loop = None, None
    try:
        loop = close_loop(sub, res, fits, jobs=args.jobs)
    except Exception as exc:  # part 1's report must survive a bug here
        cal_error = internal_error(exc)
        print(f"bench demo: part 2's re-score failed: {cal_error}", file=sys.stderr)
    write_demo_info(sub, res, loop, seed=args.seed, calibration_error=cal_error, sim_preset=preset)
    write_demo_report(sub)
    return loop is not None and all("scores" in r for r in res)


def held_demo(out: Path) -> list[Path]:
    """What of a demo (finished or interrupted) DIR holds: its demo.json / fits and its run logs."""
    from bench.analysis.demo_report import DEMO_FILE, FITS_FILE, PARAMS_FILE
    from bench.campaigns.catalog import run_logs

    files = [out / f for f in (DEMO_FILE, FITS_FILE, PARAMS_FILE) if (out / f).is_file()]
    return files + run_logs(out)


def run(args) -> int:
    from bench.campaigns.campaign import catalogue_campaign
    from bench.campaigns.catalog import forget_logs
    from bench.record.outputs import OutputError, check_output_dir, replace_dir, staging_dir

    bench_mode(args)   # the demo runs on the simulated bench only
    args.seed = 1 if args.seed is None else args.seed
    if args.calibration_preset != "none":
        from drivers.sim.presets import preset

        preset(args.calibration_preset)  # an unknown name: a clear error before anything runs
    stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    out = Path(args.out) if args.out else Path("logs") / f"demo-{stamp}"
    # before any work or output: a one-line error, exit 2
    check_output_dir(out, "--out directory", create=False)
    held = held_demo(out)
    if held and not args.force:
        raise OutputError(f"{out} already holds a demo ({', '.join(p.name for p in held[:3])}"
                          f"{', ...' if len(held) > 3 else ''}); use --force to replace it (the old files "
                          "are replaced only when the new demo completes), or choose another --out DIR")
    staging = staging_dir(out) if held else None
    if staging is not None:
        check_output_dir(out.parent if str(out.parent) else Path("."), "directory of --out", create=False)
    work = staging or out
    try:
        complete, parts = _run_demo(work, args)
    except BaseException:
        # every run that left a log is catalogued with its outcome (finished, cut short)
        catalogue_campaign(work, args.catalog)
        if staging is not None and staging.exists():
            print(f"bench demo: the unfinished demo's files are in {staging}/; the demo in {out}/ is "
                  "untouched", file=sys.stderr)
        raise
    final = work
    if staging is not None:
        if complete:
            forget_logs([p for p in held if p.suffix == ".mcap"], args.catalog,
                        why="replaced by `bench demo --force`")
            replace_dir(staging, out)
            final = out
        else:
            print(f"bench demo: the new demo did not complete: its files are in {staging}/; the demo in "
                  f"{out}/ is untouched", file=sys.stderr)
    catalogue_campaign(final, args.catalog)   # every run of part 1 and part 2, and the demo's fits
    return _report(final, parts, args)


def _run_demo(out: Path, args) -> tuple[bool, dict]:
    """Part 1 (the eight experiments, their fits, calibrate-then-score) and part 2 into `out`;
    (complete: every run scored and re-scored, what `_report` prints)."""
    from bench.analysis.calibrate import close_loop
    from bench.analysis.demo_report import write_demo_info, write_demo_report
    from bench.analysis.predictions import predictions_text
    from bench.campaigns.campaign import run_campaign, run_fits
    from bench.campaigns.executor import internal_error
    from bench.live.cli import open_live
    from bench.record.identity import identity_from_args

    t0 = time.perf_counter()
    live = open_live(args)   # a bad --live address: an error before anything is printed or run
    # the model predictions preamble (bench/analysis/predictions.py), of the config's robot
    from drivers.config import load_config

    robot = load_config(args.config).robot_tables() if args.config else None
    pre = predictions_text(robot)
    if pre:
        print(pre)
        print()
    print(f"running the eight experiments on the simulated bench (seed {args.seed}) → {out}/", flush=True)
    try:
        kw = {"recorder_factory": live.factory, "subscribers": live.subscribers} if live else {}
        if args.config:
            kw["config"] = args.config  # e.g. every device on CANopen
        results = run_campaign(out, seed=args.seed, jobs=args.jobs, progress=True,  # plain lines off a tty
                               # catalogued once the files sit where they stay (catalogue_campaign)
                               identity=identity_from_args(args, source="demo"), catalog=False, **kw)
    finally:
        if live:
            live.close()
    fits = run_fits(out, results)
    cal_error = None
    try:
        loop = close_loop(out, results, fits, jobs=args.jobs)  # calibrate, then score
    except Exception as exc:  # the nominal scores and the report must survive a re-score bug
        cal_error = internal_error(exc)
        print(f"bench demo: the re-score with the fitted parameters failed: {cal_error}", file=sys.stderr)
        loop = None
    part2_ok = _calibration_part(out, args) if args.calibration_preset != "none" else True
    # the report is built from the files just written, exactly as `bench report DIR` builds it again
    write_demo_info(out, results, loop, seed=args.seed, calibration_error=cal_error)
    write_demo_report(out)
    bad = [r for r in (loop or {}).get("results", []) if "error" in r]
    ran = all("scores" in r for r in results)
    return (ran and part2_ok), {"results": results, "loop": loop, "bad": bad, "fits": fits,
                                 "ok": ran and loop is not None and not bad and part2_ok, "t0": t0}


def _report(out: Path, parts: dict, args) -> int:
    """The demo's printout, from the files in `out` (where they stay)."""
    from bench.analysis.demo_report import fits_text, load_demo
    from bench.analysis.replaying import summary_table
    from bench.analysis.terminal import for_terminal

    results, loop, bad = parts["results"], parts["loop"], parts["bad"]
    demo = load_demo(out)
    print()
    print(for_terminal(demo.summary() if demo.loop is not None else summary_table(demo.ok)))
    for r in results:
        if "error" in r:
            print(f"bench demo: {r['name']} did not run: {r['error']}", file=sys.stderr)
    for r in bad:
        print(f"bench demo: {r['log']} not re-scored with the fitted parameters: {r['error']}",
              file=sys.stderr)
    print()
    print(for_terminal(fits_text(parts["fits"]).split("\n", 4)[-1]))
    if args.calibration_preset != "none":
        p2 = load_demo(out / args.calibration_preset)
        if p2.loop is not None:
            print(f"\npart 2, sim preset {args.calibration_preset!r}:\n" + for_terminal(p2.summary()))
    if loop is not None:
        print(f"\nfitted parameters: {out / 'fitted-params.toml'}")
    print(f"report: {out / 'report.md'}")
    print(f"demo finished in {time.perf_counter() - parts['t0']:.0f} s")
    from bench.exit_codes import NO, OK

    return OK if parts["ok"] else NO
