"""Fit uncertainties that cover the truth on the simulated bench (issue 21).

`bench.analysis.fit` reports block standard errors (a model-discrepancy term from the residuals'
correlation and the block sandwich, never below s²·(JᵀJ)⁻¹): over seeds of two plants — the GCCR (EI
from one shape with and one without the SAM at 0.75 m: the model-form error of a frictionless
elastica against a friction-stiffened robot) and the spring rig (k_s) — the plant's truth must lie
inside value ± 1.96 stderr in ≥ 90 % of the fits. The white s²·(JᵀJ)⁻¹ errors miss it on the GCCR
(the test says so, so it fails if the block errors silently fall back to them).

The friction rig (μ, 10 short seeded runs) too: its error is the tension tare's, a systematic every
force shares, which only the fit's `Systematic` term covers (the white errors do not).

Bounded for CI: a GCCR demo run costs ~10–20 s, so CI runs 3 GCCR seeds, 10 spring and 10 friction seeds;
`benchmarks/fit_coverage.py` runs the full check (every demo fit — EI from three experiments, μ and
dμ/dα, the cylinder's stiffness and backlash, k_s — over 10 seeds each).
"""

from __future__ import annotations

import numpy as np
import pytest

from bench.analysis.fit import fit_log
from bench.running.runner import run_experiment

SEEDS = {"gccr": range(1, 4), "spring": range(1, 11), "friction": range(1, 11)}
Z95 = 1.96
#: (experiment, parameter overrides, fit model, fit parameters): a small, cheap run per plant
CASES = {
    "gccr": ("sam-effect", [], "gccr", ["ei"]),
    "spring": ("spring-calibration", [], "spring", ["ks"]),
    # μ at the mean angle from 4 angles × 3 cycles: its error is the tension tare's, which every force
    # shares (the fit's Systematic term)
    "friction": ("friction", ["heights_m=[0.09, 0.15, 0.21, 0.27]", "cycles=3"], "notched", ["mu"]),
}


def fit_z(tmp_path, case, seed):
    """(z with the block stderr, z with the white stderr) of one simulated run's fit."""
    name, over, model, params = CASES[case]
    out = run_experiment(name, sim=True, seed=seed, demo=True, out_dir=tmp_path / f"{case}-{seed}",
                         overrides=over, print_fn=lambda *_: None)
    r = fit_log(out.log_path, model, params)
    assert r.success
    p = r.params[0]
    assert p.truth is not None
    return abs(p.value - p.truth) / p.stderr, abs(p.value - p.truth) / p.stderr_white


@pytest.fixture(scope="module")
def zs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("coverage")
    return {case: np.array([fit_z(tmp, case, s) for s in SEEDS[case]]) for case in CASES}


@pytest.mark.parametrize("case", list(CASES))
def test_95pct_intervals_cover_the_truth_in_90pct_of_fits(zs, case):
    z = zs[case][:, 0]
    covered = float(np.mean(z <= Z95))
    assert covered >= 0.9, (f"{case}: truth inside the 95 % interval in {covered:.0%} of fits "
                            f"(z = {np.round(z, 2)})")


def test_white_errors_would_not_cover_the_gccr_fit(zs):
    """The s²·(JᵀJ)⁻¹ errors alone are overconfident on the GCCR (model-form error): the block errors
    are what makes the coverage hold."""
    assert float(np.mean(zs["gccr"][:, 1] <= Z95)) < 0.9


def test_white_errors_would_not_cover_the_friction_fit(zs):
    """The tare's offset moves every residual alike: without its systematic term the μ errors are
    overconfident."""
    assert float(np.mean(zs["friction"][:, 1] <= Z95)) < 0.9
