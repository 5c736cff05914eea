"""The full fit-coverage check (issue 21): do the fits' 95 % intervals cover the simulated truth?

Every demo fit (EI from sam-effect, hysteresis and stiffness on the GCCR plant; μ and dμ/dα on the
friction rig; the series stiffness and the backlash on the cylinder rig; k_s on the spring rig), each on
``--seeds`` simulated demo logs. Prints per fit the coverage of value ± 1.96·stderr with the block
standard errors `bench fit` reports and, as the same-run baseline, with the white s²·(JᵀJ)⁻¹ ones
(``stderr_white``), the largest |z| of each, and the ratio of the two coverages.
tests/bench/test_fit_coverage.py runs a bounded part of it in CI (3 GCCR seeds, 10 spring seeds, 10 short
friction runs).

    .venv/bin/python benchmarks/fit_coverage.py [--seeds 10] [--only sam-effect,friction]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

# benchmarks/*.py are named like the packages: keep this directory off sys.path
HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != str(HERE)]

FITS = {
    "sam-effect": ("gccr", ["ei"]),
    "hysteresis": ("gccr", ["ei"]),
    "stiffness": ("gccr", ["ei"]),
    "friction": ("notched", ["mu", "mu_slope"]),
    "cylinder-stiffness": ("cylinder", ["stiffness", "backlash"]),
    "spring-calibration": ("spring", ["ks"]),
}
Z95 = 1.96


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--only", default="", help="comma-separated experiments (default: all)")
    a = ap.parse_args(argv)
    from bench.analysis.fit import fit_log
    from bench.running.runner import run_experiment

    names = [n for n in FITS if not a.only or n in a.only.split(",")]
    t0 = time.perf_counter()
    rows = {}
    with tempfile.TemporaryDirectory(prefix="fit-coverage-") as tmp:
        for name in names:
            model, params = FITS[name]
            for seed in range(1, a.seeds + 1):
                out = run_experiment(name, sim=True, seed=seed, demo=True,
                                     out_dir=Path(tmp) / f"{name}-{seed}", print_fn=lambda *_: None)
                r = fit_log(out.log_path, model, params)
                for p in r.params:
                    if p.truth is None:
                        continue
                    err = abs(p.value - p.truth)
                    white = p.stderr_white or p.stderr
                    rows.setdefault((name, p.name), []).append((err / p.stderr, err / white))
                said = [f"{p.name} = {p.value:.6g} ± {p.stderr:.2g} "
                        f"(white ± {p.stderr_white or float('nan'):.2g}, truth {p.truth})" for p in r.params]
                print(f"{name} seed {seed}: " + ", ".join(said), flush=True)
    print(f"\nfit coverage of the 95 % interval over {a.seeds} seeds ({time.perf_counter() - t0:.0f} s)")
    print(f"{'experiment':20s} {'param':10s} {'block':>6s} {'white':>6s} {'max|z| block':>13s} "
          f"{'max|z| white':>13s}")
    total_b = total_w = n = 0
    for (name, par), zs in rows.items():
        cb = sum(zb <= Z95 for zb, _ in zs) / len(zs)
        cw = sum(zw <= Z95 for _, zw in zs) / len(zs)
        total_b, total_w, n = total_b + cb * len(zs), total_w + cw * len(zs), n + len(zs)
        print(f"{name:20s} {par:10s} {cb:6.0%} {cw:6.0%} {max(z for z, _ in zs):13.2f} "
              f"{max(z for _, z in zs):13.2f}")
    if n:
        print(f"all fits: block {total_b / n:.0%}, white {total_w / n:.0%} "
              f"(ratio {total_b / max(total_w, 1e-9):.2f}×)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
