"""The full stop-path fault campaign (bench/campaigns/stop_faults.py): hundreds of seeded runs.

Both protocols (bench, CiA 402) × 10 scenarios (clean, the trip's STOP lost once / twice, every command
and the ESTOP lost, half the commands lost, a window of delayed (reordered) commands, the MOVE before the
trip delayed past the STOP, duplicated commands, a silent drive, a cut link) × 5 trip causes (overload,
e-stop button, a load cell gone silent, SIGINT, SIGTERM) × seeds (trip time, speed, fault timing),
each through the engine and the recorder in virtual time. Prints runs, trips, failures by protocol,
check and scenario, the worst travel after a trip against its bound (braking distance + the watchdog's
travel) and the time from the trip to rest; ``--baseline ROOT`` runs the same campaign on the code of
another checkout (e.g. an export of main) in a subprocess of the same run and prints both, with the
ratio of failures.

    .venv/bin/python benchmarks/stop_campaign.py [--seeds 3] [--baseline /tmp/main-export] [-v]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import time
from pathlib import Path

# benchmarks/*.py are named like the packages: keep this directory off sys.path
HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != str(HERE)]
MODULE = HERE.parent / "bench" / "campaigns" / "stop_faults.py"


def load_campaign(code: str | None):
    """The campaign module of this checkout, running on the packages of `code` (None: this one)."""
    root = str(Path(code).resolve()) if code else str(HERE.parent)
    sys.path.insert(0, root)
    spec = importlib.util.spec_from_file_location("stop_faults", MODULE)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["stop_faults"] = mod   # dataclasses look their module up
    spec.loader.exec_module(mod)
    import bench

    if not str(Path(bench.__file__).resolve()).startswith(root):
        raise SystemExit(f"bench imported from {bench.__file__}, not from {root}")
    return mod


def measure(code: str | None, seeds: int, verbose: bool, protocols, scenarios, trips) -> dict:
    sf = load_campaign(code)
    todo = sf.runs(protocols or sf.PROTOCOLS, scenarios or sf.SCENARIOS, trips or sf.TRIPS, range(seeds))
    results = []
    walls: dict[str, list[float]] = {"clean": [], "faulted": []}
    t0 = time.perf_counter()
    for i, run in enumerate(todo):
        t = time.perf_counter()
        res = sf.run_one(run)
        walls["clean" if run.scenario == "clean" else "faulted"].append(time.perf_counter() - t)
        results.append(res)
        if verbose or not res.ok:
            print(f"[{i + 1}/{len(todo)}] {res.line()}", file=sys.stderr, flush=True)
    out = sf.summary(results)
    out["wall_s"] = time.perf_counter() - t0
    out["wall_s_per_clean_run"] = sum(walls["clean"]) / max(1, len(walls["clean"]))
    out["wall_s_per_faulted_run"] = sum(walls["faulted"]) / max(1, len(walls["faulted"]))
    return out


def show(title: str, s: dict) -> None:
    print(f"== {title}")
    n = s["runs_by_protocol"]
    print(f"runs {s['runs']} (bench {n['bench']}, CiA 402 {n['cia402']}), "
          f"trips {s['trips']}, escalated {s['escalated']}, restarted by a late command after the log "
          f"closed {s.get('restarted_after_close', 0)}")
    print(f"failed runs {s['failed']} (bench {s['failed_by_protocol']['bench']}, "
          f"CiA 402 {s['failed_by_protocol']['cia402']})")
    for k, n in sorted(s["failed_by_check"].items(), key=lambda kv: -kv[1]):
        print(f"  {n:4d} × {k}")
    bad = {k: n for k, n in s["failed_by_scenario"].items() if n}
    print(f"  by scenario: {bad or 'none'}")
    print(f"worst travel after a trip: {s['max_travel_mm']:.2f} mm = {s['max_travel_over_bound']:.2f} × "
          "its bound")
    print(f"trip → drive at rest (truth): median {s['rest_after_s_median']:.3f} s, "
          f"max {s['rest_after_s_max']:.3f} s")
    if "seen_at_rest_s_median" in s:
        print(f"trip → the host's log shows the drive at rest: median {s['seen_at_rest_s_median']:.3f} s, "
              f"max {s['seen_at_rest_s_max']:.3f} s")
    clean, faulted = s["wall_s_per_clean_run"], s["wall_s_per_faulted_run"]
    print(f"wall: {s['wall_s']:.1f} s; per clean run {clean:.3f} s (baseline), per faulted run "
          f"{faulted:.3f} s (× {faulted / clean:.2f})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=3,
                    help="seeds per (protocol, scenario, trip) (default 3: 300 runs)")
    ap.add_argument("--baseline", metavar="ROOT", help="also run the campaign on the code of this checkout")
    ap.add_argument("--code", metavar="ROOT", help=argparse.SUPPRESS)   # the baseline's subprocess
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--protocol", action="append", help="only this protocol (repeatable)")
    ap.add_argument("--scenario", action="append", help="only this scenario (repeatable)")
    ap.add_argument("--trip", action="append", help="only this trip cause (repeatable)")
    ap.add_argument("-v", "--verbose", action="store_true", help="one line per run on stderr")
    args = ap.parse_args(argv)
    if args.json:
        s = measure(args.code, args.seeds, args.verbose, args.protocol, args.scenario, args.trip)
        print(json.dumps(s))
        return 0
    base = None
    if args.baseline:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--json", "--code", args.baseline,
               "--seeds", str(args.seeds)]
        for flag in ("protocol", "scenario", "trip"):
            for v in getattr(args, flag) or ():
                cmd += [f"--{flag}", v]
        env = {**os.environ, "PYTHONPATH": args.baseline}
        proc = subprocess.run(cmd, cwd="/", env=env, capture_output=True, text=True)
        if proc.returncode:
            print(proc.stderr[-3000:], file=sys.stderr)
            return 1
        base = json.loads(proc.stdout.strip().splitlines()[-1])
    s = measure(None, args.seeds, args.verbose, args.protocol, args.scenario, args.trip)
    if base is not None:
        show(f"baseline ({args.baseline})", base)
    show("this checkout", s)
    if base is not None:
        print(f"failed runs: {base['failed']} → {s['failed']} "
              f"(× {s['failed'] / base['failed']:.3f} of the baseline)" if base["failed"] else
              f"failed runs: {base['failed']} → {s['failed']}")
    return 0 if s["failed"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
