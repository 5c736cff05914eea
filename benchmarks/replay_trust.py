"""What a damaged log reports: hundreds of seeded mutants of one recorded run through `bench info`,
`bench replay` and `bench export` (issue 17, "Trust in what a run reports").

One short spring-calibration run on the simulated bench is recorded with small chunks; seeded
mutants of it (bit flips, truncation, garbage, bad length fields, huge chunk sizes, duplicated
chunks, inserted bytes: the mutator of tests/record/test_mutants.py) go through each command. Counted
per mutant: `info` calling it damaged, `replay` scoring it anyway (exit 0 or 1 with scores), writing
output on a failure, giving a plain pass, and `export` leaving files behind on an error.
``--baseline ROOT`` runs the same mutants on the code of another checkout (e.g. an export of main)
in a subprocess of the same run and prints both, with the ratio.

    .venv/bin/python benchmarks/replay_trust.py [--mutants 300] [--baseline /tmp/main-export]
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# benchmarks/*.py are named like the packages: keep this directory off sys.path
HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != str(HERE)]
ROOT = HERE.parent
SHORT = {"points": 4, "settle_s": 0.1, "capture_s": 0.1}
#: what a command may take on one mutant before it counts as a hang
HANG_S = 60


def _mutator():
    """(layout, mutate) of tests/record/test_mutants.py (one mutator for the test and the benchmark)."""
    sys.path.insert(0, str(ROOT / "tests" / "bench"))   # its fakerig import
    path = ROOT / "tests" / "record" / "test_mutants.py"
    spec = importlib.util.spec_from_file_location("test_mutants", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.layout, mod.mutate


def make_mutants(d: Path, n: int, seed: int) -> list[dict]:
    """Record the run, write `n` seeded mutants of it into `d` → [{"file", "kind"}]."""
    from bench.record import Recorder
    from bench.running.runner import run_experiment

    def small_chunks(path, metadata, attachments):
        return Recorder(path, metadata=metadata, attachments=attachments, chunk_size=3000, flush_thread=False)

    run_experiment("spring-calibration", sim=True, seed=1, out_dir=d / "run", overrides=SHORT, progress=False,
                   recorder_factory=small_chunks)
    data = (d / "run" / "spring-calibration.mcap").read_bytes()
    layout, mutate = _mutator()
    offsets, chunks = layout(data)
    rnd = random.Random(seed)
    out = []
    while len(out) < n:
        kind, m = mutate(data, rnd, offsets, chunks)
        if m == data:
            continue
        f = d / f"m{len(out):04d}.mcap"
        f.write_bytes(m)
        out.append({"file": str(f), "kind": kind})
    return out


class _Hang(Exception):
    pass


def _cli(argv) -> tuple[int | str, str]:
    """`bench ARGV` in this process → (exit code, or 'hang' / 'traceback', output)."""
    from bench.cli import main

    def alarm(signum, frame):
        raise _Hang

    old = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(HANG_S)
    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
            rc: int | str = main(argv)
    except _Hang:
        rc = "hang"
    except BaseException as exc:  # noqa: BLE001 - a traceback is what is counted
        rc, _ = "traceback", out.write(f"{type(exc).__name__}: {exc}")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    text = out.getvalue()
    return ("traceback" if "Traceback" in text else rc), text


def worker(mutants: list[dict], work: Path) -> dict:
    """Every mutant through info, replay and export on the code this process imports → counts."""
    c = {k: 0 for k in ("mutants", "info_damaged", "replay_scored", "replay_wrote_on_error", "replay_pass",
                        "replay_refused", "export_half_written", "tracebacks", "hangs")}
    t0 = time.perf_counter()
    for i, m in enumerate(mutants):
        c["mutants"] += 1
        rcs = []
        rc, _ = _cli(["info", m["file"]])
        rcs.append(rc)
        c["info_damaged"] += rc in (1, 2)
        out = work / f"p{i}"
        rc, _ = _cli(["replay", m["file"], "--out", str(out), "--jobs", "1"])
        rcs.append(rc)
        scores = [json.loads(f.read_text()) for f in out.glob("*.scores.json")] if out.is_dir() else []
        if rc in (0, 1) and scores:
            c["replay_scored"] += 1
            c["replay_pass"] += any(s.get("verdict") == "pass" and not s.get("partial") for s in scores)
        elif rc == 2:
            c["replay_refused"] += 1
            c["replay_wrote_on_error"] += out.exists()
        can, csv = work / f"e{i}.blf", work / f"c{i}"
        rc, _ = _cli(["export", m["file"], "--can", str(can), "--csv", str(csv)])
        rcs.append(rc)
        c["export_half_written"] += rc not in (0, "hang") and (can.exists() or csv.exists())
        c["tracebacks"] += rcs.count("traceback")
        c["hangs"] += rcs.count("hang")
    c["seconds"] = round(time.perf_counter() - t0, 1)
    return c


def run_on(code: Path, mutants_file: Path, work: Path) -> dict:
    """`worker` in a subprocess importing the packages of the checkout `code`."""
    env = {**os.environ, "PYTHONPATH": str(code)}
    res = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--worker", str(mutants_file),
                          "--work", str(work)], cwd=code, env=env, capture_output=True, text=True)
    if res.returncode != 0:
        raise SystemExit(f"the worker on {code} failed:\n{res.stderr[-3000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


ROWS = [("info calls it damaged (exit 1/2)", "info_damaged"),
        ("replay scores it (exit 0/1 with scores)", "replay_scored"),
        ("  of which a plain pass (not marked partial)", "replay_pass"),
        ("replay refuses it (exit 2)", "replay_refused"),
        ("  of which left output behind", "replay_wrote_on_error"),
        ("export failed and left files behind", "export_half_written"),
        ("tracebacks", "tracebacks"), ("hangs (> 60 s)", "hangs")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mutants", type=int, default=300)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--baseline", metavar="ROOT",
                    help="another checkout (e.g. an export of main) to run the same mutants on")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--work", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.worker:
        print(json.dumps(worker(json.loads(Path(a.worker).read_text()), Path(a.work))))
        return
    with tempfile.TemporaryDirectory(prefix="replay-trust-") as tmp:
        d = Path(tmp)
        os.environ["BENCH_CATALOG"] = str(d / "catalog.sqlite")   # never the user's catalogue
        mutants = make_mutants(d, a.mutants, a.seed)
        kinds: dict[str, int] = {}
        for m in mutants:
            kinds[m["kind"]] = kinds.get(m["kind"], 0) + 1
        mf = d / "mutants.json"
        mf.write_text(json.dumps(mutants))
        print(f"{len(mutants)} mutants of one spring-calibration log (seed {a.seed}): "
              + ", ".join(f"{k} {v}" for k, v in sorted(kinds.items())))
        (d / "this").mkdir()
        results = {"this checkout": run_on(ROOT, mf, d / "this")}
        if a.baseline:
            (d / "base").mkdir()
            results["baseline"] = run_on(Path(a.baseline).resolve(), mf, d / "base")
    names = list(results)
    print(f"{'':48}" + "".join(f"{n:>16}" for n in names))
    for label, key in ROWS:
        print(f"{label:48}" + "".join(f"{results[n][key]:>16}" for n in names))
    print(f"{'seconds':48}" + "".join(f"{results[n]['seconds']:>16}" for n in names))
    if a.baseline:
        bad = {n: results[n]["replay_scored"] + results[n]["export_half_written"] + results[n]["tracebacks"]
               + results[n]["hangs"] + results[n]["replay_wrote_on_error"] for n in names}
        print(f"untrustworthy outcomes (scored, half-written, left behind, traceback, hang): this checkout "
              f"{bad['this checkout']}, baseline {bad['baseline']} (ratio "
              f"{bad['this checkout'] / bad['baseline'] if bad['baseline'] else float('nan'):.3f})")


if __name__ == "__main__":
    main()
