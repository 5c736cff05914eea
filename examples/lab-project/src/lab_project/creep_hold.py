"""creep-hold: stretch a spring fast, hold it, and fit the force's relaxation constant τ.

The "spring" actuator stretches the specimen (a tension spring, a polymer strip...) hooked to the
"spring_cell" load cell to `position_mm` at full speed, then holds still for `hold_s` while the force is
sampled. A viscoelastic specimen relaxes as a standard linear solid: after the stretch

    F(t) = F∞ + ΔF · exp(−(t − t0) / τ)

The analysis fits F∞, ΔF and τ by least squares (scipy.optimize.curve_fit) to the hold's samples;
τ's standard error comes from the fit's covariance. Scores: τ, the relaxed share ΔF/(F∞ + ΔF),
the fit quality, whether a relaxation is there at all (ΔF against its standard error) and, on the
simulated bench, τ against the plant's true τ in standard errors.
"""

from __future__ import annotations

import numpy as np

from bench.api import (
    Capture,
    ConfigError,
    Experiment,
    FitModel,
    FitParameter,
    Home,
    Limit,
    Move,
    Params,
    Problem,
    RunLog,
    Scores,
    Tare,
    Wait,
    param,
    pyplot,
    save,
)

NAME = "creep-hold"
ACTUATOR, FORCE = "spring", "loadcell.spring_cell"


class CreepParams(Params):
    position_mm: float = param(min=0.0, doc="the stretch: actuator position of the hold")
    speed_mm_s: float = param(10.0, doc="stretching speed (fast against τ)")
    settle_s: float = param(0.2, min=0.0, doc="after the stretch, before the hold is sampled")
    hold_s: float = param(min=1.0, doc="how long the force is sampled (minutes: several τ)")
    rate_hz: float = param(5.0, doc="sampling rate of the hold")
    min_relaxation_sigma: float = param(5.0, min=0.0, unit="",
                                        doc="ΔF must exceed this many standard errors to count as relaxation")


def validate(p: CreepParams) -> None:
    if p.hold_s * p.rate_hz < 10:
        raise ConfigError(f"{NAME}: hold_s × rate_hz = {p.hold_s * p.rate_hz:g} samples; the fit needs >= 10")


def plan(p: CreepParams, info):
    yield Home((ACTUATOR,))
    yield Tare(("spring_cell",))   # the load cell zeroed
    yield Move(ACTUATOR, p.position_mm, p.speed_mm_s)
    yield Wait(p.settle_s)
    yield Capture((FORCE,), p.hold_s, p.rate_hz, label="hold", tags={"position_mm": p.position_mm})
    yield Move(ACTUATOR, 0.0, p.speed_mm_s)


def relaxation(t, f_inf, d_f, tau):
    return f_inf + d_f * np.exp(-t / tau)


def fit_hold(run: RunLog) -> dict:
    """The least-squares fit of the hold: values, standard errors, residual rms, R²."""
    from scipy.optimize import curve_fit

    caps = run.captures_with("hold")
    if not caps:
        raise ConfigError(f"{NAME}: the log has no hold capture")
    c = caps[-1]
    t = c.t - c.t[0]
    f = c.values[FORCE]
    ok = np.isfinite(f)
    t, f = t[ok], f[ok]
    guess = (float(f[-1]), float(f[0] - f[-1]), max(float(t[-1]) / 5.0, 1e-3))
    try:
        (f_inf, d_f, tau), cov = curve_fit(relaxation, t, f, p0=guess, maxfev=10000,
                                           bounds=([-np.inf, -np.inf, 1e-3], [np.inf, np.inf, 1e6]))
        err = np.sqrt(np.clip(np.diag(cov), 0, None))
    except (RuntimeError, ValueError):   # no exponential in the data
        f_inf, d_f, tau, err = float(np.mean(f)), 0.0, float("nan"), np.full(3, np.nan)
    res = f - relaxation(t, f_inf, d_f, tau) if np.isfinite(tau) else f - np.mean(f)
    ss = float(np.sum((f - np.mean(f)) ** 2))
    r2 = 1.0 - float(np.sum(res ** 2)) / ss if ss > 0 else 0.0
    return {"t_s": t, "f_n": f, "f_inf_n": float(f_inf), "d_f_n": float(d_f), "tau_s": float(tau),
            "f_inf_err": float(err[0]), "d_f_err": float(err[1]), "tau_err": float(err[2]),
            "rms_n": float(np.sqrt(np.mean(res ** 2))), "r2": r2}


def analyse(run: RunLog) -> Scores:
    p = run.params
    fit = fit_hold(run)
    s = Scores(NAME)
    sigma = abs(fit["d_f_n"]) / fit["d_f_err"] if fit["d_f_err"] > 0 else float("nan")
    s.add("relaxation_sigma", sigma, "", Limit.at_least(p.min_relaxation_sigma), basis="sanity",
          doc="ΔF / its standard error: the hold shows a relaxation at all")
    s.add("tau_s", fit["tau_s"], "s", doc=f"relaxation time constant τ ± {fit['tau_err']:.3g} s (1σ)")
    s.add("tau_stderr_s", fit["tau_err"], "s", doc="standard error of τ (the fit's covariance)")
    total = fit["f_inf_n"] + fit["d_f_n"]
    s.add("relaxed_fraction", fit["d_f_n"] / total if total else float("nan"), "",
          doc="ΔF / (F∞ + ΔF): the share of the force that relaxes")
    s.add("force_end_n", fit["f_inf_n"], "N", doc="F∞, the relaxed force")
    s.add("r2", fit["r2"], "", Limit.at_least(0.99, 0.95), basis="sanity", doc="R² of the exponential fit")
    tau_true = run.plant_truth("relax_tau_s")   # the simulated plant's; none on hardware
    if tau_true is not None and float(tau_true) > 0:
        z = abs(fit["tau_s"] - float(tau_true)) / fit["tau_err"] if fit["tau_err"] > 0 else float("nan")
        s.add("tau_vs_truth_sigma", z, "", Limit.at_most(3.0, 4.0), basis="truth",
              doc=f"|τ − plant truth {float(tau_true):g} s| in standard errors of τ")
    s.fits = {"creep": {"tau_s": {"value": fit["tau_s"], "stderr": fit["tau_err"], "truth": tau_true}}}
    s.truth = run.truth
    s.series = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in fit.items()}
    return s


def plot(series: dict, out_dir, stem: str) -> list[str]:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.8))
    t, f = np.asarray(series["t_s"]), np.asarray(series["f_n"])
    ax.plot(t, f, ".", ms=3, label="force")
    if np.isfinite(series["tau_s"]):
        ax.plot(t, relaxation(t, series["f_inf_n"], series["d_f_n"], series["tau_s"]), "-",
                label=f"fit τ = {series['tau_s']:.1f} ± {series['tau_err']:.1f} s")
    ax.set_xlabel("time of the hold (s)")
    ax.set_ylabel("force (N)")
    ax.set_title("Creep hold: force relaxation")
    ax.legend()
    return [save(fig, out_dir, stem + ".png")]


def fit_problem(run: RunLog, keys, *, shape_model: str = "exact") -> Problem:
    """`bench fit LOG --model creep --params tau`: τ with F∞ and ΔF profiled out (linear in them)."""
    fit = fit_hold(run)
    t, f = np.asarray(fit["t_s"]), np.asarray(fit["f_n"])

    def residuals(v):
        e = np.exp(-t / max(float(v[0]), 1e-6))
        a = np.column_stack([np.ones_like(t), e])
        coef, *_ = np.linalg.lstsq(a, f, rcond=None)
        return a @ coef - f

    tau0 = fit["tau_s"] if np.isfinite(fit["tau_s"]) else float(t[-1]) / 5
    return Problem(residuals, np.array([tau0]), np.array([tau0]), [run.plant_truth("relax_tau_s")])


EXPERIMENT = Experiment(
    name=NAME, title="Creep hold: the force relaxation constant of a stretched specimen",
    fixture="spring", params=CreepParams, plan=plan, analyse=analyse, validate=validate,
    headline=("tau_s", "relaxed_fraction", "relaxation_sigma"), park={ACTUATOR: 0.0}, plots=(plot,),
    fits=(FitModel("creep", {"tau": FitParameter("creep", "relax_tau_s", 1e-3, 1e5)}, fit_problem,
                   doc="τ of the hold's relaxation"),))
