"""Benchmark of the models' solve rates, single-threaded.

Cases (target solves/s on one core):

* notched static model (002 Algorithm 1), one force at a time   ≥ 20,000
* notched static model, batched (``solve_static_batch``)         ≥ 1,000,000
* GCCR paper shape (000 eq 8–21, with SAM, eq-21 circle)        ≥ 5,000
* exact elastica (GCCR: weight + end load + SAM moment), single  ≥ 500
* exact elastica, batched (``solve_cantilever_batch``)           ≥ 20,000
* notched batch of 10,000 forces against the per-force loop of the scalar kernel it must
  equal (``solve_static`` over the same forces, measured in the same run)   ≥ 5×

Each line prints the rate (solves per CPU second of this process, so that other load on
the machine does not count), the target, the ratio to the paper's 1,000 solves/s (002 Fig 13C),
PASS/FAIL, and the wall-clock rate for information. The inputs sweep the prototypes' ranges
(drive force 0.2–7 N; GCCR length 0.20–0.75 m, end load 0–0.5 N). For information, the
GCCR paper shape is also timed against a textbook implementation measured in the same run
(scipy ``quad`` + ``brentq`` on the same corrected equations), which also cross-checks the
numbers.

    python benchmarks/models.py [--seconds 2.0]

Exit status 1 when a case fails its target.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

# this file is named models.py: keep its directory off sys.path so `import models` is the package
_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [q for q in sys.path if os.path.abspath(q or os.curdir) != _HERE]

import numpy as np  # noqa: E402
from scipy.integrate import quad  # noqa: E402
from scipy.optimize import brentq  # noqa: E402

from models import elastica, gccr, notched  # noqa: E402

PAPER_RATE = 1000.0  # solves/s, 002 Fig 13C
BATCH_VS_LOOP = 5.0  # notched: a batch of 10k forces against solve_static per force (issue 22)


def _rate(fn, items, seconds: float) -> tuple[float, float]:
    """Solves per CPU second and per wall second of ``fn(item)`` over ``items`` (cycled) for
    about ``seconds`` of CPU time. The CPU-time rate is the single-thread cost; the wall rate
    also counts the time the process waited for the CPU on a busy machine."""
    fn(items[0])  # warm-up (imports, caches)
    n = 0
    c0, w0 = time.process_time(), time.perf_counter()
    while True:
        for it in items:
            fn(it)
        n += len(items)
        dc, dw = time.process_time() - c0, time.perf_counter() - w0
        if dc >= seconds or (dw >= 2.5 * seconds and dc > 0.2 * seconds):  # bounded on a busy machine
            return n / dc, n / dw


def _batch_rate(fn, batch, seconds: float) -> tuple[float, float]:
    fn(batch)
    n = 0
    c0, w0 = time.process_time(), time.perf_counter()
    while True:
        fn(batch)
        n += len(batch)
        dc, dw = time.process_time() - c0, time.perf_counter() - w0
        if dc >= seconds or (dw >= 2.5 * seconds and dc > 0.2 * seconds):
            return n / dc, n / dw


def _textbook_paper_tip(length_m: float, p: gccr.GccrParams) -> float:
    """The same corrected model, written the obvious way: brentq on θ_m with QUADPACK's
    algebraic-weight integrals (turning case only — the prototype's SAM case)."""
    P = 0.5 * p.weight_n_per_m * length_m
    lam = P * length_m**2 / p.ei_nm2
    m = gccr.sam_moment_nm(length_m, p) * length_m / p.ei_nm2
    sig = m * m / (2 * lam)

    def branch(ts, lo, f):
        def g(th):
            dd = 2 * math.cos(0.5 * (ts + th)) * math.sin(0.5 * (ts - th))
            return f(th) * math.sqrt((ts - th) / dd) if ts - th > 1e-14 else f(th) / math.sqrt(math.cos(ts))
        return quad(g, lo, ts, weight="alg", wvar=(0, -0.5))[0]

    def integrals(ts, f):
        th0 = math.asin(math.sin(ts) - sig)
        return branch(ts, 0.0, f) + branch(ts, th0, f)

    one = lambda th: 1.0  # noqa: E731
    ts = brentq(lambda t: integrals(t, one) / math.sqrt(2 * lam) - 1.0, math.asin(sig) + 1e-12, 1.5)
    return integrals(ts, math.sin) / integrals(ts, one) * length_m


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="time per case (default 2 s)")
    args = ap.parse_args(argv)
    T = args.seconds
    rng = np.random.default_rng(7)
    p = gccr.load_gccr_params()

    forces = list(rng.uniform(0.2, 7.0, 64))
    force_batch = rng.uniform(0.2, 7.0, 100_000)
    lengths = list(zip(rng.uniform(0.20, 0.75, 64), rng.uniform(0.0, 0.5, 64), strict=True))
    ex_L = rng.uniform(0.20, 0.75, 2000)
    ex_F = rng.uniform(0.0, 0.5, 2000)
    ex_M = gccr.sam_moment_nm(ex_L, p)
    w = p.weight_n_per_m

    def exact_single(i):
        return elastica.solve_cantilever(ex_L[i], p.ei_nm2, weight_n_per_m=w, tip_force_n=(0.0, -ex_F[i]),
                                         tip_moment_nm=ex_M[i], n_points=21)

    class _Batch:
        def __len__(self):
            return ex_L.size

    def exact_batch(_):
        return elastica.solve_cantilever_batch(ex_L, p.ei_nm2, weight_n_per_m=w,
                                               tip_force_n=np.column_stack([np.zeros_like(ex_F), -ex_F]),
                                               tip_moment_nm=ex_M, n_points=21)

    cases = [
        ("notched static, one at a time", 20_000,
         lambda: _rate(lambda f: notched.solve_static(f), forces, T)),
        ("notched static, batched (100k)", 1_000_000,
         lambda: _batch_rate(lambda b: notched.solve_static_batch(b), force_batch, T)),
        ("GCCR paper shape (SAM, 101 pts)", 5_000,
         lambda: _rate(lambda a: gccr.paper_shape(a[0], p, tip_load_n=a[1]), lengths, T)),
        ("exact elastica, single", 500,
         lambda: _rate(exact_single, list(range(64)), T)),
        ("exact elastica, batched (2000)", 20_000,
         lambda: _batch_rate(exact_batch, _Batch(), T)),
    ]
    print(f"models benchmark (single thread, {T:g} CPU-s per case; rate = solves per CPU second, "
          f"ratio = rate / paper's {PAPER_RATE:,.0f}/s; wall = solves per elapsed second)")
    failed = 0
    for name, target, run in cases:
        rate, wall = run()
        ok = rate >= target
        failed += not ok
        print(f"  {name:34s} {rate:12,.0f} /s   target {target:>9,} /s   "
              f"x{rate / PAPER_RATE:8.1f} paper   {'PASS' if ok else 'FAIL'}   (wall {wall:,.0f} /s)")

    # in-run baseline for the notched batch: the plain per-force loop over the same 10k forces
    tenk = force_batch[:10_000]
    batch10k = _batch_rate(lambda b: notched.solve_static_batch(b), tenk, T)[0]
    loop10k = _batch_rate(lambda b: [notched.solve_static(float(f)) for f in b], tenk, T)[0]
    ratio = batch10k / loop10k
    ok = ratio >= BATCH_VS_LOOP
    failed += not ok
    print(f"  notched batch (10k) vs per-force loop: {batch10k:,.0f} vs {loop10k:,.0f} /s (x{ratio:.1f},"
          f" target x{BATCH_VS_LOOP:g})   {'PASS' if ok else 'FAIL'}")

    # in-run baseline for the GCCR paper model: the textbook quad + brentq implementation
    Ls = [0.45, 0.6, 0.75]
    fast = [gccr.paper_shape(L, p).a_m for L in Ls]
    slow = [_textbook_paper_tip(L, p) for L in Ls]
    agree = max(abs(a - b) for a, b in zip(fast, slow, strict=True))
    base = _rate(lambda L: _textbook_paper_tip(L, p), Ls, min(T, 1.0))[0]
    mine = _rate(lambda L: gccr.paper_shape(L, p), Ls, min(T, 1.0))[0]
    print(f"  GCCR paper tip vs textbook quad+brentq: {mine:,.0f} vs {base:,.0f} /s (x{mine / base:.1f}),"
          f" tips agree to {agree:.1e} m")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
