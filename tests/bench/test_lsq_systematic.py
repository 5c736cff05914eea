"""A shared measurement error (a tare offset) propagated through a fit (`bench.analysis.lsq.Systematic`),
checked against a Monte Carlo of the fit itself, and the friction fit's tare term (issue 21: μ missed
its simulated truth by 5σ because every tension reading shares the tare's offset error)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from bench.analysis.lsq import Systematic, solve

X = np.linspace(0.3, 1.2, 40)


@dataclass
class _Problem:
    y: np.ndarray
    systematics: tuple = ()
    x0: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.1]))
    x_scale: np.ndarray = field(default_factory=lambda: np.array([1.0, 1.0]))

    def residuals(self, p):
        # a nonlinear model without an offset term (as eq 45–46): a shared offset biases both parameters
        return p[0] / (1.0 - p[1] * X) ** 2 - self.y


def _data(rng, b):
    return 1.0 / (1.0 - 0.2 * X) ** 2 + b + 1e-4 * rng.standard_normal(X.size)


def test_a_shared_offset_is_covered_as_monte_carlo_says():
    sigma = 0.01
    rng = np.random.default_rng(7)
    fits = np.array([solve(_Problem(_data(rng, sigma * rng.standard_normal())), [0, -1], [10, 0.9]).x
                     for _ in range(300)])
    spread = fits.std(axis=0, ddof=1)
    tare = Systematic("offset", -np.ones(X.size), sigma)
    sol = solve(_Problem(_data(rng, 0.0), (tare,)), [0, -1], [10, 0.9])
    white = solve(_Problem(_data(rng, 0.0)), [0, -1], [10, 0.9])
    # without the term the fit is blind to the offset: its errors are 100× too small
    assert np.all(white.stderr < 0.05 * spread)
    # with it, the predicted error is the Monte Carlo spread (300 fits: ±~8 % sampling)
    assert sol.stderr == pytest.approx(spread, rel=0.15)
    assert np.all(sol.stderr_white == pytest.approx(white.stderr_white, rel=0.3))


def test_a_systematic_of_the_wrong_length_is_refused():
    p = _Problem(_data(np.random.default_rng(1), 0.0), (Systematic("offset", -np.ones(3), 0.01),))
    with pytest.raises(ValueError, match="offset.*3 entries for 40 residuals"):
        solve(p, [0, -1], [10, 0.9])


def test_the_friction_fit_carries_the_tension_tare(tmp_path):
    """A short friction run: the tare is recorded with its standard error, and the μ fit's error
    includes it (far above the white one: the friction residuals are white)."""
    from bench.analysis.fit import fit_log
    from bench.experiments._common import RunLog
    from bench.record import open_log
    from bench.running.runner import run_experiment

    over = ["heights_m=[0.09, 0.15, 0.21, 0.27]", "cycles=3"]
    out = run_experiment("friction", sim=True, seed=2, demo=True, out_dir=tmp_path, overrides=over,
                         print_fn=lambda *_: None)
    with open_log(out.log_path) as log:
        run = RunLog(log)
    tares = [e for e in run.events if e.get("kind") == "tare"]
    assert [(e["sensor"], e["samples"]) for e in tares] == [("tension", 100)]
    noise = run.truth["force_sensors"]["tension"]["noise_n"]
    u_tare = run.tare_stderr_n("tension")
    assert u_tare == pytest.approx(noise / 10, rel=0.3)   # σ/√100
    # a log of an older version (no tare event): the balance phases' noise / √100 stands in for it
    from bench.experiments.friction import tare_uncertainty_n

    run.events = [e for e in run.events if e.get("kind") != "tare"]
    u, how = tare_uncertainty_n(run)
    assert u == pytest.approx(noise / 10, rel=0.3) and "no tare event" in how
    r = fit_log(out.log_path, "notched", ["mu"])
    mu = r.params[0]
    assert r.extra["systematics"]["tension tare"]["u_n"] == u_tare
    assert mu.stderr > 3 * mu.stderr_white
    assert abs(mu.value - mu.truth) < 1.96 * mu.stderr
