"""friction — paper 002 §5.1, eq 44–48, Fig 10–11.

At each of the 13 rig heights H_i (cable angle α_i from eq 44,
`models.notched.rig_angles`) the actuator pulls the cable (loading: the weight
rises, friction opposes the pull, tension F1), rests (balance), releases
(unloading: tension F2) and rests again, `cycles` times. Per angle:
f = (F1 − F2)/2 (eq 48, `models.notched.friction_force`) and μ from the loading
force by eq 47 (`models.notched.friction_coefficient`, α1 = α2 = α_i), both
averaged over the cycles; Fig 11: μ and f vs angle.
"""

from __future__ import annotations

import numpy as np

from bench.analysis.score import Limit, Scores
from bench.experiments._common import RunLog, linear_fit, rel_error_pct, truth_value
from bench.running.plan import Capture, Checkpoint, Home, Mark, Move, Prompt, Tare, Wait
from common.errors import ConfigError

NAME = "friction"
FIXTURE = "friction"
TITLE = "Cable friction coefficient vs angle (002 §5.1, Fig 11)"
PAPER = "002"
HEADLINE = ["mu_mean", "mu_slope", "f_slope"]  # for summary tables
ACT = "friction"
TENSION = "tension"
G = 9.81


def validate(p: dict) -> None:
    for key, ok, rule in (("cycles", p["cycles"] >= 1, ">= 1"), ("stroke_mm", p["stroke_mm"] > 0, "> 0"),
                          ("mass_kg", p["mass_kg"] > 0, "> 0")):
        if not ok:
            raise ConfigError(f"friction: parameter {key!r} must be {rule}, got {p[key]!r}")
    if not 0 < p["middle"] <= 1:
        raise ConfigError("friction: middle must be in (0, 1]")
    import dataclasses

    from models.notched import load_notched_params, rig_angles

    rig = load_notched_params().friction_rig
    try:
        rig_angles(dataclasses.replace(rig, heights_m=tuple(p["heights_m"])))
    except ValueError as exc:
        raise ConfigError(f"friction: heights_m {p['heights_m']} do not fit the rig geometry of "
                          f"models/params/notched.toml [friction_rig]: {exc}") from None


def plan(p: dict, info):
    W = p["mass_kg"] * G
    x0, x1 = p["start_mm"], p["start_mm"] + p["stroke_mm"]
    t_slide = p["stroke_mm"] / p["speed_mm_s"]
    yield Mark("experiment", name=NAME, mass_kg=p["mass_kg"])
    yield Home((ACT,))
    yield Tare((TENSION,))
    yield Prompt(f"hang the {p['mass_kg']:g} kg weight on the cable",
                 sim_action=("hang_weight", {"mass_kg": p["mass_kg"]}), expected_loads_n={TENSION: 3 * W})
    for i, h in enumerate(p["heights_m"]):
        yield Prompt(f"set the rig height H = {h * 1000:g} mm (angle {i + 1} of {len(p['heights_m'])})",
                     sim_action=("set_height", {"height_m": float(h)}))
        yield Move(ACT, x0, p["speed_mm_s"])
        yield Wait(p["settle_s"])
        for c in range(p["cycles"]):
            tags = {"angle": i, "height_m": float(h), "cycle": c}
            yield Move(ACT, x1, p["speed_mm_s"], wait=False, expected_loads_n={TENSION: 3 * W})
            yield Capture((TENSION,), t_slide, p["rate_hz"], label="loading", tags=tags)
            yield Move(ACT, x1, p["speed_mm_s"])
            yield Capture((TENSION,), p["balance_s"], p["rate_hz"], label="balance_up", tags=tags)
            yield Move(ACT, x0, p["speed_mm_s"], wait=False)
            yield Capture((TENSION,), t_slide, p["rate_hz"], label="unloading", tags=tags)
            yield Move(ACT, x0, p["speed_mm_s"])
            yield Capture((TENSION,), p["balance_s"], p["rate_hz"], label="balance_down", tags=tags)
        yield Checkpoint(f"angle {i}")


def rig_alphas(run) -> np.ndarray:
    from models.notched import FrictionRigParams, rig_angles
    from models.params import load_params

    raw = dict(run.model_params("notched").get("friction_rig") or {})
    if not raw:
        raise ConfigError("friction: the log's notched parameter set has no [friction_rig] geometry")
    raw["heights_m"] = list(run.params["heights_m"])
    return np.asarray(rig_angles(load_params(raw, FrictionRigParams)).alpha_rad)


def forces(run) -> tuple[np.ndarray, np.ndarray]:
    """(F1, F2) per angle: the cycle-averaged medians of the loading and unloading slides."""
    p = run.params
    F1, F2 = [], []
    for i in range(len(p["heights_m"])):
        f1 = [c.median(TENSION, p["middle"]) for c in run.captures_with("loading", angle=i)]
        f2 = [c.median(TENSION, p["middle"]) for c in run.captures_with("unloading", angle=i)]
        F1.append(np.mean(f1) if f1 else np.nan)
        F2.append(np.mean(f2) if f2 else np.nan)
    return np.array(F1), np.array(F2)


def _mu(F, W, a):
    from models.notched import friction_coefficient

    try:
        return float(friction_coefficient(F, W, a, a))
    except ValueError:
        return float("nan")


def truth_mu(truth: dict, alphas: np.ndarray, heights) -> np.ndarray | None:
    """The plant's true μ at each angle, if it records one (a list per height, or a law)."""
    v = truth_value(truth, "mu_by_height", "mu_at_heights", "mu_per_angle")
    if isinstance(v, (list, tuple)) and len(v) == len(alphas):
        return np.asarray(v, float)
    m0 = truth_value(truth, "mu0", "mu_0", "mu")
    slope = truth_value(truth, "mu_slope_per_rad", "dmu_dalpha", default=0.0)
    a0 = truth_value(truth, "alpha0_rad", "alpha_ref_rad", default=0.0)
    if m0 is None:
        return None
    return float(m0) + float(slope) * (alphas - float(a0))


def analyse(log, params_override: dict | None = None) -> Scores:
    from models.notched import friction_force

    run = RunLog(log, params_override)
    p = run.params
    W = p["mass_kg"] * G
    alpha = rig_alphas(run)
    F1, F2 = forces(run)
    f = friction_force(F1, F2)
    mu = np.array([_mu(F, W, a) for F, a in zip(F1, alpha)])
    mu_un = np.array([_mu(F, W, a) for F, a in zip(F2, alpha)])
    s = Scores(NAME)
    deg = np.degrees(alpha)
    mu_true = truth_mu(run.truth, alpha, p["heights_m"])
    tol = p["mu_tolerance"]
    for i, a in enumerate(deg):
        s.add(f"mu@{a:.1f}deg", mu[i], "", doc=f"eq 47 from the loading force F1 = {F1[i]:.4g} N")
        s.add(f"f@{a:.1f}deg", f[i], "N", doc="friction force (F1 − F2)/2, eq 48")
        if mu_true is not None:
            s.add(f"mu_error@{a:.1f}deg", abs(mu[i] - mu_true[i]), "", Limit.at_most(tol, 2 * tol),
                  basis="truth", doc=f"|μ − plant truth {mu_true[i]:.4g}|")
    fit_mu = linear_fit(deg, mu)
    fit_f = linear_fit(deg, f)
    s.add("mu_mean", float(np.nanmean(mu)), "", doc="μ averaged over the angles (notched.toml reading 0.15)",
          paper=0.15)
    s.add("mu_slope", fit_mu["slope"], "1/deg", Limit.at_least(0.0), basis="paper",
          doc="dμ/dα: the paper finds μ rising with the angle (002 Fig 11B)")
    s.add("f_slope", fit_f["slope"], "N/deg", Limit.at_least(0.0), basis="paper",
          doc="df/dα: the paper finds the friction force rising with the angle (002 Fig 11A)")
    mu_un_mean = float(np.nanmean(mu_un))
    s.add("mu_unloading_mean", mu_un_mean, "", doc="μ from the unloading force F2 (check)")
    s.add("mu_loading_vs_unloading", rel_error_pct(mu_un_mean, float(np.nanmean(mu))), "%",
          Limit.at_most(10.0, 20.0), basis="model",
          doc="|μ(F2) − μ(F1)| / μ(F1): eq 45–46 explain the loading and the unloading force with one μ")
    valid = np.isfinite(mu) & (mu > 0) & (mu < 1)
    s.add("mu_valid_fraction", float(np.mean(valid)) if len(mu) else float("nan"), "",
          Limit.at_least(1.0, 0.9), basis="sanity",
          doc="share of the angles whose eq-47 μ is a physical coefficient (finite, 0 < μ < 1)")
    s.fits = {"friction": {"mu_vs_angle": fit_mu, "f_vs_angle": fit_f}}
    s.truth = run.truth
    s.series = {"alpha_deg": deg.tolist(), "mu": mu.tolist(), "mu_unloading": mu_un.tolist(),
                "f_n": f.tolist(), "F1_n": F1.tolist(), "F2_n": F2.tolist(), "weight_n": W,
                "mu_truth": None if mu_true is None else mu_true.tolist()}
    return s


def fit_problem(run, model: str, keys, *, shape_model: str = "exact"):
    """bench fit --model notched --params mu[,mu_slope] on a friction log: μ(α) = μ + s·(α − ᾱ)
    (ᾱ the mean angle) fitted to the loading forces through eq 45–46:
    F1 = mg / k(α)², k = (1 − μ tan(α/2)) / (1 + μ tan(α/2)). Without mu_slope the slope s is
    the regression of the per-angle eq-47 values (the data's own trend), so μ is μ at ᾱ."""
    from bench.analysis.fit import Problem
    from models.notched import tension_ratio

    names = [k for _, k, _, _ in keys]
    if model != "notched" or "mu" not in names or not set(names) <= {"mu", "mu_slope_per_rad"}:
        raise ConfigError("bench fit: a friction log fits `--model notched --params mu[,mu_slope]`")
    W = run.params["mass_kg"] * G
    alpha = rig_alphas(run)
    F1, _ = forces(run)
    ok = np.isfinite(F1)
    a_ref = float(np.mean(alpha[ok]))
    mu_i = np.array([_mu(F, W, a) for F, a in zip(F1, alpha)])
    good = ok & np.isfinite(mu_i)
    slope0 = linear_fit(alpha[good], mu_i[good])["slope"] if good.sum() >= 3 else 0.0
    slope0 = float(slope0) if np.isfinite(slope0) else 0.0

    def residuals(x):
        q = dict(zip(names, map(float, x)))
        mu = q["mu"] + q.get("mu_slope_per_rad", slope0) * (alpha[ok] - a_ref)
        k = np.array([tension_ratio(a, max(m, 0.0), "forward") for a, m in zip(alpha[ok], mu)], float)
        return W / (k * k) - F1[ok]

    mu0 = float(run.model_params("notched")["mu"])
    mu_true = truth_mu(run.truth, alpha, run.params["heights_m"])
    t_mu = float(np.interp(a_ref, alpha, mu_true)) if mu_true is not None else None
    t_slope = truth_value(run.truth, "mu_slope_per_rad")
    truth = {"mu": t_mu, "mu_slope_per_rad": None if t_slope is None else float(t_slope)}
    x0 = np.array([mu0 if n == "mu" else slope0 for n in names])
    return Problem(residuals, x0, np.full(len(names), 0.1), [truth[n] for n in names],
                   {"mu_at_angle_deg": float(np.degrees(a_ref)), "slope_fixed_per_rad": None
                    if "mu_slope_per_rad" in names else slope0})
