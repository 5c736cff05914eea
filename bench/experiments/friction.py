"""friction — paper 002 §5.1, eq 44–48, Fig 10–11.

At each of the 13 rig heights H_i (cable angle α_i from eq 44,
`models.notched.rig_angles`) the actuator pulls the cable (loading: the weight
rises, friction opposes the pull, tension F1), rests (balance), releases
(unloading: tension F2) and rests again, `cycles` times. Per angle:
f = (F1 − F2)/2 (eq 48, `models.notched.friction_force`) and μ from the loading
force by eq 47 (`models.notched.friction_coefficient`, α1 = α2 = α_i), both
averaged over the cycles; Fig 11: μ and f vs angle. Each μ carries the run's uncertainty from the
cycle-to-cycle scatter of its loading force and from the tension tare's standard error, an offset every
force shares (`tare_uncertainty_n`; the μ fit propagates it as a `bench.analysis.lsq.Systematic`). On
the simulated bench the rig's true μ law is an input (μ₀ = the paper's 0.15, rising with the angle): the
mean μ and the rising slope are "by construction" there, evidence only on a real rig.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bench.analysis.score import Limit, Scores
from bench.experiments._common import RunLog, linear_fit, rel_error_pct
from bench.experiments._descriptor import Experiment, FitModel, FitParameter, Params, Published, param
from bench.running.actions import HangWeight, SetHeight
from bench.running.plan import Capture, Checkpoint, Home, Mark, Move, Prompt, Tare, Wait
from bench.running.steps.sensing import TARE_SAMPLES
from common.errors import ConfigError

NAME = "friction"
#: why the simulated rig's μ figures are no evidence (docs/paper-consistency.md#calibration)
BC_MU = "the simulated rig's true μ is set to the paper's 0.15 (at α₀ = 0.5 rad)"
BC_SLOPE = "the simulated rig's true μ rises with the angle by construction (its mu_slope_per_rad)"
ACT = "friction"
TENSION = "tension"
G = 9.81


class FrictionParams(Params):
    heights_m: list[float] = param(min=0.0, min_exclusive=True, doc="rig heights H_i (eq 44)")
    cycles: int = param(min=1, doc="loading/unloading cycles per angle")
    mass_kg: float = param(min=0.0, min_exclusive=True, doc="the hanging weight m")
    start_mm: float = param(doc="actuator position at the start of each cycle")
    stroke_mm: float = param(min=0.0, min_exclusive=True, doc="cable pulled per loading phase")
    speed_mm_s: float = param(doc="pulling speed")
    balance_s: float = param(doc="balance phases (actuator still)")
    settle_s: float = param(doc="after setting a new angle")
    rate_hz: float = param(doc="tension sampling")
    middle: float = param(min=0.0, min_exclusive=True, max=1.0, unit="",
                          doc="central fraction of each sliding phase used for F1/F2")
    mu_tolerance: float = param(min=0.0, unit="", doc="|μ − plant truth| pass band (simulation)")


def validate(p: FrictionParams) -> None:
    import dataclasses

    from models.notched import load_notched_params, rig_angles

    rig = load_notched_params().friction_rig
    try:
        rig_angles(dataclasses.replace(rig, heights_m=tuple(p["heights_m"])))
    except ValueError as exc:
        raise ConfigError(f"friction: heights_m {p['heights_m']} do not fit the rig geometry of "
                          f"models/params/notched.toml [friction_rig]: {exc}") from None


def plan(p: Any, info):
    W = p["mass_kg"] * G
    x0, x1 = p["start_mm"], p["start_mm"] + p["stroke_mm"]
    t_slide = p["stroke_mm"] / p["speed_mm_s"]
    yield Mark("experiment", name=NAME, mass_kg=p["mass_kg"])
    yield Home((ACT,))
    yield Tare((TENSION,))
    yield Prompt(HangWeight(p.mass_kg), expected_loads_n={TENSION: 3 * W})
    for i, h in enumerate(p.heights_m):
        yield Prompt(SetHeight(h, note=f"angle {i + 1} of {len(p.heights_m)}"))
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


def forces(run, with_uncertainty: bool = False):
    """(F1, F2) per angle: the cycle-averaged medians of the loading and unloading slides; with
    `with_uncertainty` also u(F1): the standard error of that mean over the cycles (NaN for one)."""
    p = run.params
    F1, F2, U1 = [], [], []
    for i in range(len(p["heights_m"])):
        f1 = [c.median(TENSION, p["middle"]) for c in run.captures_with("loading", angle=i)]
        f2 = [c.median(TENSION, p["middle"]) for c in run.captures_with("unloading", angle=i)]
        F1.append(np.mean(f1) if f1 else np.nan)
        F2.append(np.mean(f2) if f2 else np.nan)
        U1.append(np.std(f1, ddof=1) / np.sqrt(len(f1)) if len(f1) > 1 else np.nan)
    if with_uncertainty:
        return np.array(F1), np.array(F2), np.array(U1)
    return np.array(F1), np.array(F2)


def tare_uncertainty_n(run) -> tuple[float, str]:
    """u(tare) of the tension sensor, N, and where it comes from: every F1 and F2 shares the tare's
    offset error, a systematic of the absolute forces eq 47 reads. The log's ``tare`` event; for a log
    without one (an older version), the sensor's noise in the balance phases (static: the cable sticks)
    over √(the tare's samples)."""
    u = run.tare_stderr_n(TENSION)
    if u is not None:
        return u, "its tare event"
    stds = [c.std[TENSION] for c in run.captures if c.label in ("balance_up", "balance_down")
            and np.isfinite(c.std.get(TENSION, np.nan))]
    if not stds:
        return 0.0, "no tare uncertainty (no tare event, no balance phase)"
    return (float(np.sqrt(np.mean(np.square(stds))) / np.sqrt(TARE_SAMPLES)),
            f"the balance phases' noise / √{TARE_SAMPLES}: no tare event in the log")


def _mu(F, W, a):
    from models.notched import friction_coefficient

    try:
        return float(friction_coefficient(F, W, a, a))
    except ValueError:
        return float("nan")


def truth_mu(run: RunLog, alphas: np.ndarray) -> np.ndarray | None:
    """The plant's true μ at each angle (its law μ0 + dμ/dα (α − α0)); None: not simulated."""
    m0 = run.plant_truth("mu0")
    if m0 is None:
        return None
    slope, a0 = run.plant_truth("mu_slope_per_rad") or 0.0, run.plant_truth("alpha0_rad") or 0.0
    return m0 + slope * (alphas - a0)


def analyse(run: RunLog) -> Scores:
    from models.notched import friction_force

    p = run.params
    W = p["mass_kg"] * G
    alpha = rig_alphas(run)
    F1, F2, U1 = forces(run, with_uncertainty=True)
    f = friction_force(F1, F2)
    mu = np.array([_mu(F, W, a) for F, a in zip(F1, alpha)])
    # u(μ_i) from u(F1_i) and the tare's u(b) (shared by every angle) through eq 47 (a central difference)
    u_tare, tare_how = tare_uncertainty_n(run)
    dmu = np.array([(_mu(F + 1e-4, W, a) - _mu(F - 1e-4, W, a)) / 2e-4 for F, a in zip(F1, alpha)])
    u_mu = np.abs(dmu) * np.hypot(U1, u_tare)
    sim_law = run.plant_truth("mu_slope_per_rad") is not None
    unote = (f"run: the cycle-to-cycle scatter of the loading force F1 and the tension tare's u = "
             f"{u_tare:.2g} N ({tare_how})")
    mu_un = np.array([_mu(F, W, a) for F, a in zip(F2, alpha)])
    s = Scores(NAME)
    deg = np.degrees(alpha)
    mu_true = truth_mu(run, alpha)
    tol = p["mu_tolerance"]
    for i, a in enumerate(deg):
        s.add(f"mu@{a:.1f}deg", mu[i], "", doc=f"eq 47 from the loading force F1 = {F1[i]:.4g} N",
              u_run=float(u_mu[i]), u_note=unote)
        s.add(f"f@{a:.1f}deg", f[i], "N", doc="friction force (F1 − F2)/2, eq 48")
        if mu_true is not None:
            s.add(f"mu_error@{a:.1f}deg", abs(mu[i] - mu_true[i]), "", Limit.at_most(tol, 2 * tol),
                  basis="truth", doc=f"|μ − plant truth {mu_true[i]:.4g}|")
    fit_mu = linear_fit(deg, mu)
    fit_f = linear_fit(deg, f)
    ok = np.isfinite(u_mu)
    # the mean's u: the angles' own scatter averages down, the shared tare does not
    u_mean = (float(np.hypot(np.sqrt(np.sum((dmu[ok] * U1[ok]) ** 2)) / ok.sum(), np.mean(dmu[ok]) * u_tare))
              if ok.any() else None)
    s.add("mu_mean", float(np.nanmean(mu)), "", doc="μ averaged over the angles (notched.toml reading 0.15)",
          u_run=u_mean, u_note=unote,
          reading="the mean of the per-angle eq-47 values over the rig's 13 angles")
    bc = BC_SLOPE if sim_law else ""
    s.add("mu_slope", fit_mu["slope"], "1/deg", Limit.at_least(0.0), basis="paper",
          doc="dμ/dα: the paper finds μ rising with the angle (002 Fig 11B)", u_run=fit_mu["slope_stderr"],
          u_note="run: the linear fit's standard error", by_construction=bc)
    s.add("f_slope", fit_f["slope"], "N/deg", Limit.at_least(0.0), basis="paper",
          doc="df/dα: the paper finds the friction force rising with the angle (002 Fig 11A; it rises for "
              "any "
              "constant μ > 0 too: the normal force grows with the angle)", u_run=fit_f["slope_stderr"],
          u_note="run: the linear fit's standard error")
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


def fit_problem(run, keys, *, shape_model: str = "exact"):
    """bench fit --model notched --params mu[,mu_slope] on a friction log: μ(α) = μ + s·(α − ᾱ)
    (ᾱ the mean angle) fitted to the loading forces through eq 45–46:
    F1 = mg / k(α)², k = (1 − μ tan(α/2)) / (1 + μ tan(α/2)). Without mu_slope the slope s is
    the regression of the per-angle eq-47 values (the data's own trend), so μ is μ at ᾱ."""
    from bench.analysis.lsq import Systematic
    from bench.experiments._descriptor import Problem
    from models.notched import tension_ratio

    names = [k for _, k, _, _ in keys]
    if "mu" not in names:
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
    mu_true = truth_mu(run, alpha)
    t_mu = float(np.interp(a_ref, alpha, mu_true)) if mu_true is not None else None
    t_slope = run.plant_truth("mu_slope_per_rad")
    truth = {"mu": t_mu, "mu_slope_per_rad": None if t_slope is None else float(t_slope)}
    x0 = np.array([mu0 if n == "mu" else slope0 for n in names])
    # the tare's offset b is in every F1: r = model − F1 moves by −b
    u_tare, tare_how = tare_uncertainty_n(run)
    tare = Systematic("tension tare", -np.ones(int(ok.sum())), u_tare)
    return Problem(residuals, x0, np.full(len(names), 0.1), [truth[n] for n in names],
                   {"mu_at_angle_deg": float(np.degrees(a_ref)), "slope_fixed_per_rad": None
                    if "mu_slope_per_rad" in names else slope0,
                    "systematics": {"tension tare": {"u_n": u_tare, "from": tare_how}}},
                   systematics=(tare,))


def plot(series: dict, d, stem: str) -> list[str]:
    """002 Fig 11: μ and the friction force against the cable angle."""
    from bench.analysis.plotting import pyplot, save

    plt = pyplot()
    a = np.asarray(series["alpha_deg"], float)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.8))
    a1.plot(a, np.asarray(series["mu"], float), "o-", label="μ (eq 47, loading)")
    a1.plot(a, np.asarray(series["mu_unloading"], float), "s", mfc="none", label="μ (unloading)")
    if series.get("mu_truth"):
        a1.plot(a, np.asarray(series["mu_truth"], float), "k--", label="plant truth")
    a1.set_xlabel("cable angle α (deg)")
    a1.set_ylabel("friction coefficient μ")
    a1.legend(fontsize=8)
    a2.plot(a, np.asarray(series["f_n"], float), "o-")
    a2.set_xlabel("cable angle α (deg)")
    a2.set_ylabel("friction force f (N)")
    fig.suptitle("Friction coefficient and force vs angle (002 Fig 11)")
    return [save(fig, d, stem + "-fig11.png")]


FIT = FitModel("notched", {"mu": FitParameter("notched", "mu", 0.0, 1.0),
                           "mu_slope": FitParameter("friction", "mu_slope_per_rad", -2.0, 2.0)},
               fit_problem, doc="μ (and dμ/dα) of eq 45–47 fitted to the measured loading forces")

PUBLISHED = {"mu_mean": Published(0.15, "002 §5.1 (Fig 11B, read from the "
                                        "figure)", 0.005, by_construction=BC_MU)}

EXPERIMENT = Experiment(
    name=NAME, title="Cable friction coefficient vs angle (002 §5.1, Fig 11)", paper="002",
    fixture="friction", params=FrictionParams, plan=plan, analyse=analyse, validate=validate,
    headline=("mu_mean", "mu_slope", "f_slope"), plots=(plot,), fits=(FIT,),
    demo_fit=("notched", ("mu", "mu_slope")), published=PUBLISHED)
