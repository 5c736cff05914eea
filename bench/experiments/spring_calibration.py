"""spring-calibration — paper 000 §5.1: tension-spring force vs extension → k_s.

The "spring" actuator stretches the SAM's tension spring hooked to the
"spring" load cell, in steps up and back down; at each step the force and the
actuator position are sampled. k_s is the least-squares slope of force vs
extension (both branches, slack points left out), scored against the model's
k_s (`models/params/gccr.toml` spring_k_n_m, Table 2: 43.8 N/m).
"""

from __future__ import annotations

import numpy as np

from bench.analysis.score import Limit, Scores
from bench.experiments._common import RunLog, linear_fit, rel_error_pct, truth_value
from bench.running.plan import Capture, Checkpoint, Home, Mark, Move, Tare, Wait
from common.errors import ConfigError

NAME = "spring-calibration"
FIXTURE = "spring"
TITLE = "Tension-spring calibration (000 §5.1)"
PAPER = "000"
HEADLINE = ["k_s", "k_s_vs_model", "k_s_vs_truth"]  # for summary tables
PARK = {"spring": 0.0}  # after an abort: slacken the spring
PAPER_K_S = 43.8  # N/m, Table 2

ACT = "actuator.spring.position_mm"
FORCE = "loadcell.spring"


def validate(p: dict) -> None:
    if not 0 <= p["extension_min_mm"] < p["extension_max_mm"]:
        raise ConfigError("spring-calibration: need 0 <= extension_min_mm < extension_max_mm")
    if p["points"] < 3 or p["cycles"] < 1:
        raise ConfigError("spring-calibration: points must be >= 3 and cycles >= 1")


def plan(p: dict, info):
    xs = np.linspace(p["extension_min_mm"], p["extension_max_mm"], p["points"])
    k_nominal = 43.8
    yield Mark("experiment", name=NAME, points=int(p["points"]))
    yield Home(("spring",))
    yield Tare(("spring",))
    for cycle in range(p["cycles"]):
        for branch, seq in (("loading", xs), ("unloading", xs[::-1])):
            for x in seq:
                yield Move("spring", float(x), p["speed_mm_s"],
                           expected_loads_n={"spring": k_nominal * 2 * x / 1000.0})
                yield Wait(p["settle_s"])
                yield Capture((FORCE, ACT), p["capture_s"], p["rate_hz"], label="point",
                              tags={"cycle": cycle, "branch": branch, "target_mm": float(x)})
            yield Checkpoint(f"cycle {cycle} {branch}")
    yield Move("spring", float(p["extension_min_mm"]), p["speed_mm_s"])


def analyse(log, params_override: dict | None = None) -> Scores:
    run = RunLog(log, params_override)
    p = run.params
    gccr = run.model_params("gccr")
    k_model = float(gccr["spring_k_n_m"])
    pts = run.captures_with("point")
    x_m = np.array([c.mean[ACT] for c in pts]) / 1000.0
    f_n = np.array([c.mean[FORCE] for c in pts])
    branch = [c.tags["branch"] for c in pts]
    use = f_n > p["min_force_n"]
    fit = linear_fit(x_m[use], f_n[use])
    k = fit["slope"]
    s = Scores(NAME)
    tol = p["tolerance_pct"]
    s.add("k_s", k, "N/m", Limit.within(k_model, k_model * tol / 100, k_model * 2 * tol / 100),
          basis="paper", doc="spring stiffness, slope of force vs extension (both branches)", paper=PAPER_K_S)
    s.add("k_s_stderr", fit["slope_stderr"], "N/m", doc="standard error of k_s")
    s.add("k_s_vs_model", rel_error_pct(k, k_model), "%", Limit.at_most(tol, 2 * tol), basis="paper",
          doc=f"|k_s − model k_s| / model k_s (model {k_model:g} N/m)")
    s.add("r2", fit["r2"], "", Limit.at_least(0.999, 0.99), basis="sanity", doc="R² of the linear fit")
    s.add("preload", fit["intercept"], "N", doc="force at zero extension (after tare at home)")
    up = np.array([b == "loading" for b in branch])
    down = {(c.tags["cycle"], c.tags["target_mm"]): c.mean[FORCE] for c in pts
            if c.tags["branch"] == "unloading"}
    gaps = [abs(c.mean[FORCE] - down[(c.tags["cycle"], c.tags["target_mm"])]) for c in pts
            if c.tags["branch"] == "loading" and (c.tags["cycle"], c.tags["target_mm"]) in down]
    s.add("hysteresis", max(gaps) if gaps else float("nan"), "N",
          doc="largest force gap between loading and unloading at the same extension")
    k_true = truth_value(run.truth, "k_n_per_m", "k_s_n_m", "spring_k_n_m", "k_n_m")
    if k_true is not None:
        s.add("k_s_vs_truth", rel_error_pct(k, float(k_true)), "%", Limit.at_most(1.0, 2.0), basis="truth",
              doc="|k_s − plant truth| / truth (simulated bench)")
    s.fits = {"spring": {"k_s_n_m": {"value": k, "stderr": fit["slope_stderr"], "truth": k_true},
                         "preload_n": {"value": fit["intercept"], "stderr": fit["intercept_stderr"]}}}
    s.truth = run.truth
    s.series = {"extension_mm": (x_m * 1000).tolist(), "force_n": f_n.tolist(),
                "loading": up.tolist(), "fit": fit, "k_model": k_model}
    return s


def fit_problem(run, model: str, keys, *, shape_model: str = "exact"):
    """bench fit --model spring --params ks: force = k_s · extension + preload (preload profiled out)."""
    from bench.analysis.fit import Problem, truth_of

    if model != "spring":
        raise ConfigError(f"bench fit: a {NAME!r} log fits model 'spring', not {model!r}")
    pts = run.captures_with("point")
    x = np.array([c.mean[ACT] for c in pts]) / 1000.0
    f = np.array([c.mean[FORCE] for c in pts])
    use = f > run.params["min_force_n"]
    x, f = x[use], f[use]

    def residuals(v):
        k = float(v[0])
        pre = float(np.mean(f - k * x))  # the least-squares preload for this k
        return (k * x + pre) - f

    k0 = float(run.model_params("gccr")["spring_k_n_m"])
    return Problem(residuals, np.array([k0]), np.array([max(k0, 1.0)]),
                   [truth_of(run.truth, "k_n_per_m", "k_s_n_m", "spring_k_n_m", "k_n_m")])
