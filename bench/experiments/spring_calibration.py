"""spring-calibration — paper 000 §5.1: tension-spring force vs extension → k_s.

The "spring" actuator stretches the SAM's tension spring hooked to the
"spring_cell" load cell, in steps up and back down; at each step the force and the
actuator position are sampled. k_s is the least-squares slope of force vs
extension (both branches, slack points left out), scored against the model's
k_s (`models/params/gccr.toml` spring_k_n_per_m, Table 2: 43.8 N/m). On the simulated bench the spring's
nominal rate is the paper's 43.8 N/m (with a seeded 2 % spread): the comparisons with the paper and
the model then compare the plant with its own input ("by construction"); they are evidence only
with a real spring.
"""

from __future__ import annotations

import numpy as np

from bench.analysis.score import Limit, Scores
from bench.experiments._common import RunLog, linear_fit, rel_error_pct
from bench.experiments._descriptor import Experiment, FitModel, FitParameter, Params, Published, param
from bench.running.plan import Capture, Checkpoint, Home, Mark, Move, Tare, Wait
from common.errors import ConfigError

NAME = "spring-calibration"
PAPER_K_S = 43.8  # N/m, Table 2
BC_KS = "the simulated spring's nominal rate is the paper's 43.8 N/m (2 % seeded spread)"

ACT = "actuator.spring.position_mm"
CELL = "spring_cell"
FORCE = f"loadcell.{CELL}"


class SpringParams(Params):
    extension_max_mm: float = param(doc="largest extension of the spring (from the actuator's home)")
    extension_min_mm: float = param(min=0.0, doc="first point (clear of any slack at home)")
    points: int = param(min=3, doc="points per branch (loading, then unloading)")
    cycles: int = param(min=1, doc="loading/unloading cycles")
    speed_mm_s: float = param(doc="stretching speed")
    settle_s: float = param(doc="wait after each move")
    capture_s: float = param(doc="sampling window per point")
    rate_hz: float = param(doc="sampling rate")
    min_force_n: float = param(doc="points below this force are left out of the fit (slack spring)")
    tolerance_pct: float = param(min=0.0, doc="|k_s − model k_s| / model k_s: pass band (marginal twice)")


def validate(p: SpringParams) -> None:
    if not 0 <= p["extension_min_mm"] < p["extension_max_mm"]:
        raise ConfigError("spring-calibration: need 0 <= extension_min_mm < extension_max_mm")


def plan(p: dict, info):
    xs = np.linspace(p["extension_min_mm"], p["extension_max_mm"], p["points"])
    k_nominal = float((info.robot or {}).get("gccr", {}).get("spring_k_n_per_m", PAPER_K_S))  # robot k_s
    yield Mark("experiment", name=NAME, points=int(p["points"]))
    yield Home(("spring",))
    yield Tare((CELL,))
    for cycle in range(p["cycles"]):
        for branch, seq in (("loading", xs), ("unloading", xs[::-1])):
            for x in seq:
                yield Move("spring", float(x), p["speed_mm_s"],
                           expected_loads_n={CELL: k_nominal * 2 * x / 1000.0})
                yield Wait(p["settle_s"])
                yield Capture((FORCE, ACT), p["capture_s"], p["rate_hz"], label="point",
                              tags={"cycle": cycle, "branch": branch, "target_mm": float(x)})
            yield Checkpoint(f"cycle {cycle} {branch}")
    yield Move("spring", float(p["extension_min_mm"]), p["speed_mm_s"])


def analyse(run: RunLog) -> Scores:
    p = run.params
    gccr = run.model_params("gccr")
    k_model = float(gccr["spring_k_n_per_m"])
    pts = run.captures_with("point")
    x_m = np.array([c.mean[ACT] for c in pts]) / 1000.0
    f_n = np.array([c.mean[FORCE] for c in pts])
    branch = [c.tags["branch"] for c in pts]
    use = f_n > p["min_force_n"]
    fit = linear_fit(x_m[use], f_n[use])
    k = fit["slope"]
    s = Scores(NAME)
    tol = p["tolerance_pct"]
    bc = BC_KS if run.plant_truth("k_nominal_n_per_m") is not None else ""
    s.add("k_s", k, "N/m", Limit.within(k_model, k_model * tol / 100, k_model * 2 * tol / 100),
          basis="paper", doc="spring stiffness, slope of force vs extension (both branches)",
          u_run=fit["slope_stderr"], u_note="run: the linear fit's standard error", by_construction=bc)
    s.add("k_s_stderr", fit["slope_stderr"], "N/m", doc="standard error of k_s")
    s.add("k_s_vs_model", rel_error_pct(k, k_model), "%", Limit.at_most(tol, 2 * tol), basis="paper",
          doc=f"|k_s − model k_s| / model k_s (model {k_model:g} N/m)", by_construction=bc)
    s.add("r2", fit["r2"], "", Limit.at_least(0.999, 0.99), basis="sanity", doc="R² of the linear fit")
    s.add("preload", fit["intercept"], "N", doc="force at zero extension (after tare at home)")
    up = np.array([b == "loading" for b in branch])
    down = {(c.tags["cycle"], c.tags["target_mm"]): c.mean[FORCE] for c in pts
            if c.tags["branch"] == "unloading"}
    gaps = [abs(c.mean[FORCE] - down[(c.tags["cycle"], c.tags["target_mm"])]) for c in pts
            if c.tags["branch"] == "loading" and (c.tags["cycle"], c.tags["target_mm"]) in down]
    s.add("hysteresis", max(gaps) if gaps else float("nan"), "N",
          doc="largest force gap between loading and unloading at the same extension")
    k_true = run.plant_truth("spring_k_n_per_m")
    if k_true is not None:
        s.add("k_s_vs_truth", rel_error_pct(k, float(k_true)), "%", Limit.at_most(1.0, 2.0), basis="truth",
              doc="|k_s − plant truth| / truth (simulated bench)")
    s.fits = {"spring": {"spring_k_n_per_m": {"value": k, "stderr": fit["slope_stderr"], "truth": k_true},
                         "preload_n": {"value": fit["intercept"], "stderr": fit["intercept_stderr"]}}}
    s.truth = run.truth
    s.series = {"extension_mm": (x_m * 1000).tolist(), "force_n": f_n.tolist(),
                "loading": up.tolist(), "fit": fit, "k_model": k_model}
    return s


def fit_problem(run, keys, *, shape_model: str = "exact"):
    """bench fit --model spring --params ks: force = k_s · extension + preload (preload profiled out)."""
    from bench.experiments._descriptor import Problem

    pts = run.captures_with("point")
    x = np.array([c.mean[ACT] for c in pts]) / 1000.0
    f = np.array([c.mean[FORCE] for c in pts])
    use = f > run.params["min_force_n"]
    x, f = x[use], f[use]

    def residuals(v):
        k = float(v[0])
        pre = float(np.mean(f - k * x))  # the least-squares preload for this k
        return (k * x + pre) - f

    k0 = float(run.model_params("gccr")["spring_k_n_per_m"])
    return Problem(residuals, np.array([k0]), np.array([max(k0, 1.0)]),
                   [run.plant_truth("spring_k_n_per_m")])


def plot(series: dict, d, stem: str) -> list[str]:
    """Force vs extension, both branches, the fit and the model's k_s."""
    from bench.analysis.plotting import pyplot, save

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 4))
    x = np.asarray(series["extension_mm"], float)
    f = np.asarray(series["force_n"], float)
    up = np.asarray(series["loading"], bool)
    ax.plot(x[up], f[up], "o", label="loading")
    ax.plot(x[~up], f[~up], "s", mfc="none", label="unloading")
    fit = series["fit"]
    xx = np.linspace(0, max(x.max(), 1), 50)
    ax.plot(xx, fit["slope"] * xx / 1000 + fit["intercept"], "-",
            label=f"fit k_s = {fit['slope']:.2f} N/m")
    ax.plot(xx, series["k_model"] * xx / 1000 + fit["intercept"], "--",
            label=f"model {series['k_model']:g} N/m")
    ax.set_xlabel("extension (mm)")
    ax.set_ylabel("force (N)")
    ax.set_title("Tension spring calibration (000 §5.1)")
    ax.legend()
    return [save(fig, d, stem + ".png")]


FIT = FitModel("spring", {"ks": FitParameter("gccr", "spring_k_n_per_m", 0.0, 1e5)}, fit_problem,
               doc="k_s: force vs extension")

EXPERIMENT = Experiment(
    name=NAME, title="Tension-spring calibration (000 §5.1)", paper="000", fixture="spring",
    params=SpringParams, plan=plan, analyse=analyse, validate=validate,
    headline=("k_s", "k_s_vs_model", "k_s_vs_truth"),
    park={"spring": 0.0},  # after an abort: slacken the spring
    plots=(plot,), fits=(FIT,), demo_fit=("spring", ("ks",)),
    published={"k_s": Published(PAPER_K_S, "000 Table 2", 0.05, by_construction=BC_KS,
                                reading="the slope of force vs extension, both branches, slack points "
                                        "left out")})
