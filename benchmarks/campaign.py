"""Benchmark of many runs: a sweep of a short experiment and re-scoring its logs, with 1 and
2 workers on the local process pool and on a Dask LocalCluster, measured in the same run.

* sweep: `--runs` simulated spring calibrations (3 points, short settles) over the plant's spring
  constant, each recorded, scored and catalogued (`bench.campaigns.sweep.run_sweep`);
* re-score: `--logs` logs (the sweep's, repeated as copies when there are fewer) through
  `bench.campaigns.campaign.replay_logs` (analysis of the closed log, scores file, catalogue);
* overhead: `--noop` empty tasks through each executor: the per-task cost of the executor itself.

Prints throughput (tasks/s) per executor and worker count, the scaling ratio 2 workers / 1 worker
(goal >= 1.7 on 2 cores), and the Dask overhead per task minus the local pool's. The machine's load
average is printed too: on a shared machine the ratios are what to compare.

    .venv/bin/python benchmarks/campaign.py [--runs 200] [--logs 200] [--noop 400] [--one-blas-thread]

Measured here: the local pool's workers inherit OpenBLAS's thread pool (2 threads each on 2 cores),
which halves a run's throughput; with --one-blas-thread (what Dask's nanny sets for its workers)
a run is ~1.8x faster and the pool scales x1.76 from 1 to 2 workers.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

# benchmarks/*.py are named like the packages: keep this directory off sys.path
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != os.path.dirname(os.path.abspath(__file__))]

SHORT = ["points=3", "settle_s=0.05", "capture_s=0.1"]


def executors(workers: int):
    """(label, kwargs for run_tasks / run_sweep / replay_logs) for the local pool, then Dask (a
    LocalCluster started before the clock: a cluster is already running when a user gives --dask)."""
    yield f"local pool x{workers}", {"jobs": workers, "inline": False}
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None, silence_logs=40)
    client = Client(cluster)
    # workers import the project before the clock starts
    client.run(lambda: __import__("bench.campaigns.sweep"))
    try:
        yield f"dask x{workers}", {"client": client}
    finally:
        client.close()
        cluster.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=200, help="simulated runs of the sweep (default 200)")
    ap.add_argument("--logs", type=int, default=200, help="logs to re-score (default 200)")
    ap.add_argument("--noop", type=int, default=400, help="empty tasks for the overhead (default 400)")
    ap.add_argument("--one-blas-thread", action="store_true",
                    help="OMP/OPENBLAS/MKL_NUM_THREADS=1 for this process and its workers (Dask sets it "
                         "for its workers): one busy thread per worker")
    args = ap.parse_args()
    if args.one_blas_thread:   # before numpy is imported
        os.environ.update({k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")})

    from bench.campaigns.campaign import replay_logs
    from bench.campaigns.executor import noop, run_tasks
    from bench.campaigns.sweep import parse_axis, plan_sweep, run_sweep

    tmp = Path(tempfile.mkdtemp(prefix="bench-campaign-"))
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} cores")
    axes = [parse_axis(f"plant.spring_k_n_per_m=40:48:{args.runs}"), *(parse_axis(s) for s in SHORT)]
    rows = []
    logs: list[Path] = []
    try:
        for workers in (1, 2):
            gen = executors(workers)
            for label, kw in gen:
                d = tmp / label.replace(" ", "_")
                tasks = plan_sweep("spring-calibration", axes, out_dir=d / "sweep", demo=True)
                t0 = time.perf_counter()
                st = run_sweep(tasks, d / "cat.sqlite", progress=False, resume=False, **kw)
                t_sweep = time.perf_counter() - t0
                if not logs:
                    made = sorted((d / "sweep").rglob("*.mcap"))
                    src = tmp / "logs"
                    src.mkdir()
                    for i in range(args.logs):
                        shutil.copy(made[i % len(made)], src / f"r{i:04d}.mcap")
                    logs = sorted(src.glob("*.mcap"))
                t0 = time.perf_counter()
                replay_logs(logs, d / "replay", catalog=d / "cat.sqlite", progress=False, **kw)
                t_rescore = time.perf_counter() - t0
                t0 = time.perf_counter()
                run_tasks(noop, [{"i": i} for i in range(args.noop)], on_result=lambda t, r: None,
                          progress=False, **kw)
                t_noop = time.perf_counter() - t0
                rows.append({"label": label, "workers": workers, "sweep_s": t_sweep, "rescore_s": t_rescore,
                             "noop_s": t_noop, "failed": st["failed"]})
                print(f"{label:<14} sweep {args.runs / t_sweep:6.2f} runs/s  re-score "
                      f"{args.logs / t_rescore:7.1f} logs/s  no-op {1e3 * t_noop / args.noop:6.2f} ms/task"
                      f"  (failed {st['failed']})",
                      flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    by = {r["label"]: r for r in rows}
    print()
    print("| executor | sweep runs/s | re-score logs/s | per-task overhead (no-op) |")
    print("|---|---|---|---|")
    for r in rows:
        print(f"| {r['label']} | {args.runs / r['sweep_s']:.2f} | {args.logs / r['rescore_s']:.1f} | "
              f"{1e3 * r['noop_s'] / args.noop:.2f} ms |")
    print()
    for kind in ("local pool", "dask"):
        one, two = by[f"{kind} x1"], by[f"{kind} x2"]
        print(f"{kind:<10} scaling 2/1 workers: sweep x{one['sweep_s'] / two['sweep_s']:.2f}, "
              f"re-score x{one['rescore_s'] / two['rescore_s']:.2f} (goal >= 1.7)")
    for w in (1, 2):
        lp, dk = by[f"local pool x{w}"], by[f"dask x{w}"]
        print(f"dask overhead per task vs the local pool, {w} worker(s): no-op "
              f"{1e3 * (dk['noop_s'] - lp['noop_s']) / args.noop:+.2f} ms, sweep "
              f"{1e3 * (dk['sweep_s'] - lp['sweep_s']) / args.runs:+.1f} ms, re-score "
              f"{1e3 * (dk['rescore_s'] - lp['rescore_s']) / args.logs:+.1f} ms")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0 if not any(r["failed"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
