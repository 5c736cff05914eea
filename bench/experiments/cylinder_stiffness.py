"""cylinder-stiffness — paper 004 eq 13: stiffness and backlash of a lead-screw cylinder.

The cylinder actuator first searches the contact with the load cell, then
advances in small steps up to the maximum force (loading) and back (unloading),
the force and the actuator position sampled at each step. Every step is checked
against ``max_force_n`` before it is taken, with the force it will reach (the chain
is never stiffer than the load-cell fixture in it). The loading and
unloading branches are fitted linearly between two fractions of the maximum
force: the slope is the axial stiffness seen from the drive (N/µm), the
horizontal offset between the branches the backlash (µm).

The load cell's fixture is in series with the cylinder and far more compliant than it (a
2 N/µm pad against ≈ 500 N/µm), so the chain's slope says almost nothing about the cylinder. The
fixture is calibrated out (`fixture_calibration`): with "reference" (the default) a reference
cylinder of certified stiffness (`reference_stiffness_n_per_um` ± `reference_uncertainty_pct`) is
measured first in the same fixture, giving the fixture's compliance 1/K_chain,ref − 1/K_ref; with
"given" the fixture's stiffness measured separately (`fixture_stiffness_n_per_um` ±
`fixture_uncertainty_pct`) is used. The cylinder alone, 1/(1/K − 1/K_fixture), with its
propagated uncertainty, is scored against 004 eq 13 (`models.stiffness`): it passes while its
deviation can be within `tolerance_pct`, and the measurement must resolve the cylinder to that
tolerance (``stiffness_cylinder_resolution``). On the simulated bench the plant *is* eq 13 with the
model's values, so the pass is by construction there — a cylinder 30 % softer than the model fails
(tests/bench/test_cylinder_softer.py).
"""

from __future__ import annotations

import numpy as np

from bench.analysis.score import COVERAGE_K, Limit, Scores
from bench.experiments._common import RunLog, linear_fit, rel_error_pct
from bench.experiments._descriptor import Experiment, FitModel, FitParameter, Params, param
from bench.running.actions import MountSpecimen
from bench.running.plan import Capture, Checkpoint, Home, Mark, Move, Prompt, Tare, Wait
from common.errors import ConfigError

NAME = "cylinder-stiffness"
BC_MODEL = "the simulated cylinder is 004 eq 13 with the model's own values"
ACT = "cylinder"
CELL = "cylinder_cell"
FORCE = f"loadcell.{CELL}"
POS = "actuator.cylinder.position_mm"
#: 004 eq 13 given values (N/µm): K_R, K_N, K_B of the small and the big arm cylinder
GIVEN = {"small": (1416.0, 2210.0, 2650.0), "big": (1556.0, 2470.0, 3000.0)}


class CylinderParams(Params):
    start_mm: float = param(doc="first position of the contact search")
    search_step_mm: float = param(min=0.0, min_exclusive=True, doc="contact search step")
    contact_n: float = param(doc="force that marks contact")
    step_um: float = param(min=0.0, min_exclusive=True, doc="displacement step of the load–deflection curve")
    max_force_n: float = param(doc="loading stops before this force (checked before each step)")
    max_points: int = param(min=3, doc="points per branch at most")
    speed_mm_s: float = param()
    settle_s: float = param()
    capture_s: float = param()
    rate_hz: float = param()
    fit_lo: float = param(min=0.0, max=1.0, unit="",
                          doc="the stiffness is fitted above this fraction of the max force")
    fit_hi: float = param(min=0.0, max=1.0, unit="", doc="... and below this one")
    arm: str = param(choices=tuple(GIVEN), doc="which cylinder of 004 eq 13 ([small_cylinder] of arm.toml)")
    fixture_stiffness_n_per_um: float = param(min=0.0, min_exclusive=True,
                                              doc="load-cell fixture pad in series with the cylinder (its "
                                                  "separate calibration, for fixture_calibration = given; "
                                                  "default: the bench's robot description, [robot.arm])",
                                              robot="arm.fixture_stiffness_n_per_um")
    fixture_calibration: str = param("reference", choices=("reference", "given"),
                                     doc="reference: measure a reference cylinder in the same fixture first; "
                                         "given: use fixture_stiffness_n_per_um")
    fixture_uncertainty_pct: float = param(1.0, min=0.0, doc="1σ of fixture_stiffness_n_per_um (given)")
    reference_stiffness_n_per_um: float = param(500.0, min=0.0, min_exclusive=True,
                                                doc="the reference cylinder's certified stiffness")
    reference_uncertainty_pct: float = param(2.0, min=0.0, doc="1σ of that certificate")
    tolerance_pct: float = param(min=0.0, doc="|K − model| / model: pass band (marginal twice)")


def validate(p: CylinderParams) -> None:
    if not 0 < p["contact_n"] < p["max_force_n"]:
        raise ConfigError(f"cylinder-stiffness: need 0 < contact_n < max_force_n, got contact_n = "
                          f"{p['contact_n']!r}, max_force_n = {p['max_force_n']!r}")
    rise = p["fixture_stiffness_n_per_um"] * p["step_um"]
    if rise >= 0.25 * (p["max_force_n"] - p["contact_n"]):
        k_fix = p["fixture_stiffness_n_per_um"]
        raise ConfigError(f"cylinder-stiffness: a step of step_um = {p['step_um']:g} µm may raise the "
                          f"force by {rise:g} N (fixture_stiffness_n_per_um = {k_fix:g}): too coarse for "
                          "a loading branch up to max_force_n; use smaller steps")
    if not 0 <= p["fit_lo"] < p["fit_hi"] <= 1:
        raise ConfigError("cylinder-stiffness: need 0 <= fit_lo < fit_hi <= 1")


def plan(p: dict, info):
    yield Mark("experiment", name=NAME)
    yield Home((ACT,))
    yield Tare((CELL,))
    if p["fixture_calibration"] == "reference":
        yield Prompt(MountSpecimen("reference", f"the reference cylinder (certified "
                                                f"{p['reference_stiffness_n_per_um']:g} N/µm)"))
        yield from load_deflection(p, info, "reference")
        yield Prompt(MountSpecimen("test", "the cylinder under test"))
    yield from load_deflection(p, info, "point")


def load_deflection(p: dict, info, label: str):
    """Contact search, the loading branch up to max_force_n (checked before each step) and the unloading
    branch, captured under `label` (tags branch, k); the drive retracts at the end."""
    lo, hi = info.actuators[ACT].limits_mm if ACT in info.actuators else (0.0, 20.0)
    cap = p["max_force_n"]

    def point(x, lab, **tags):
        yield Move(ACT, x, p["speed_mm_s"], expected_loads_n={CELL: cap}, drive_force_n=cap)
        yield Wait(p["settle_s"])
        r = yield Capture((FORCE, POS), p["capture_s"], p["rate_hz"], label=lab, tags=tags)
        return r.mean(FORCE)

    # the chain (cylinder in series with the load-cell fixture) is never stiffer than the fixture:
    # a step of d mm raises the force by at most k_bound·d, also when the contact comes mid-step
    k_bound = 1000.0 * p["fixture_stiffness_n_per_um"]

    def step_within_limit(f, step):
        """The step (mm), shortened so that the force after it stays below the limit."""
        return min(step, 0.9 * max(cap - f, 0.0) / k_bound)

    x = p["start_mm"]
    f = yield from point(x, "search")
    step = step_within_limit(f, p["search_step_mm"])
    while f < p["contact_n"] and x + step <= hi and step > 0:
        x += step
        f = yield from point(x, "search")
        step = step_within_limit(f, p["search_step_mm"])
    dx = p["step_um"] / 1000.0
    x = max(lo, x - 2 * p["search_step_mm"])  # back off, then approach forward in fine steps
    f = yield from point(x, "search")
    while f < p["contact_n"] and x + dx <= hi and f + k_bound * dx <= cap:
        x += dx
        f = yield from point(x, "approach")
    yield Checkpoint(f"contact ({label})")
    seen = [(x, f)]
    for k in range(p["max_points"]):
        # the force limit is checked BEFORE each step, with the force the next step will reach
        if x + dx > hi or predicted_force_n(seen, dx, k_bound) > cap:
            break
        x += dx
        f = yield from point(x, label, branch="loading", k=k)
        seen.append((x, f))
        if f >= cap:
            break
    yield Checkpoint(f"loaded ({label})")
    for k in range(2 * p["max_points"]):  # back down until the force is gone (past the backlash)
        if x - dx < lo:
            break
        x -= dx
        f = yield from point(x, label, branch="unloading", k=k)
        if f < 0.5 * p["contact_n"]:
            break
    yield Move(ACT, lo, p["speed_mm_s"])


#: the predicted next force assumes the curve may stiffen this much over one step
STIFFENING = 1.1


def predicted_force_n(seen: list[tuple[float, float]], dx_mm: float, k_bound_n_per_mm: float) -> float:
    """The force after one more step of `dx_mm` on the loading branch: the last force plus the
    steepest slope of the last three steps (× `STIFFENING`), at most the chain's stiffness bound
    (the fixture's); the bound itself before two points."""
    slopes = [(f1 - f0) / (x1 - x0) for (x0, f0), (x1, f1) in zip(seen[-4:], seen[-3:]) if x1 != x0]
    k = min(k_bound_n_per_mm, STIFFENING * max(slopes)) if slopes else k_bound_n_per_mm
    return seen[-1][1] + max(k, 0.0) * dx_mm


def branches(run, label: str = "point"):
    """(x_mm, F_n) of the loading and of the unloading branch (`label`: "reference" for the fixture
    calibration's)."""
    out = {}
    for b in ("loading", "unloading"):
        caps = run.captures_with(label, branch=b)
        out[b] = (np.array([c.mean[POS] for c in caps]), np.array([c.mean[FORCE] for c in caps]))
    return out


def model_stiffness_n_per_um(run, x_contact_mm: float) -> tuple[float, float, dict]:
    """(model of the measured chain, model of the cylinder alone, terms), N/µm.

    The cylinder is 004 eq 13 with the recorded arm parameter set ([small_cylinder] or
    [big_cylinder]): K_R, K_N, K_B and the screw term K_S = E π d_r² / (4 L_free) with
    L_free = L_free,min + the nut's travel from home at contact (the bench's home is the
    retracted cylinder). The bench measures it in series with the load-cell fixture
    (`fixture_stiffness_n_per_um`, calibrated separately).
    """
    from models.params import load_params
    from models.stiffness import CylinderParams, screw_stiffness_n_per_m, series_stiffness

    p = run.params
    table = f"{p['arm']}_cylinder"
    arm = run.model_params("arm")
    if table not in arm:
        raise ConfigError(f"cylinder-stiffness: the log's arm parameter set has no [{table}]")
    cyl = load_params(arm[table], CylinderParams)
    free = cyl.screw_free_length_at_min_m + max(x_contact_mm, 0.0) / 1000.0
    ks = screw_stiffness_n_per_m(free, cyl.screw_modulus_pa, cyl.screw_root_diameter_m) / 1e6
    terms = {"K_R": cyl.rod_stiffness_n_per_um, "K_N": cyl.nut_stiffness_n_per_um, "K_S": ks,
             "K_B": cyl.bearing_stiffness_n_per_um}
    k_cyl = float(series_stiffness(*terms.values()))
    k_meas = float(series_stiffness(k_cyl, p["fixture_stiffness_n_per_um"]))
    return k_meas, k_cyl, {**terms, "K_fixture": p["fixture_stiffness_n_per_um"]}


def backlash_truth_um(run) -> float | None:
    """Simulated runs: the nut play of the plant plus the drive's own lost motion (the drive
    position is what the bench reads)."""
    b = run.plant_truth("backlash_um")
    act_bl = (run.truth.get("actuators") or {}).get(ACT, {}).get("backlash_mm")
    if b is not None and act_bl is not None:
        return float(b) + 1000.0 * float(act_bl)
    return None if b is None else float(b)


def branch_fits(run, label: str = "point") -> dict:
    """The linear fits of one load–deflection (`label`): loading and unloading slopes between fit_lo and
    fit_hi of the largest force, the backlash (µm) between them, and the branches."""
    p = run.params
    br = branches(run, label)
    xl, fl = br["loading"]
    xu, fu = br["unloading"]
    if len(fl) < 3 or len(fu) < 3:
        raise ConfigError(f"cylinder-stiffness: too few points on the {label} branches (contact not found?)")
    fmax = float(np.max(fl))
    lo_f, hi_f = p["fit_lo"] * fmax, p["fit_hi"] * fmax
    sel_l = (fl >= lo_f) & (fl <= hi_f)
    sel_u = (fu >= lo_f) & (fu <= hi_f)
    fit_l = linear_fit(xl[sel_l] * 1000, fl[sel_l])  # N per µm
    fit_u = linear_fit(xu[sel_u] * 1000, fu[sel_u])
    x0_l = -fit_l["intercept"] / fit_l["slope"]
    x0_u = -fit_u["intercept"] / fit_u["slope"]
    return {"loading": fit_l, "unloading": fit_u, "backlash_um": x0_l - x0_u, "contact_um": x0_l,
            "fmax": fmax, "xl": xl, "fl": fl, "xu": xu, "fu": fu}


def fixture_compliance(run, p) -> tuple[float, float, str]:
    """(1/K_fixture µm/N, its standard uncertainty, how it was obtained)."""
    if p["fixture_calibration"] == "reference":
        ref = branch_fits(run, "reference")
        k, uk = ref["loading"]["slope"], ref["loading"]["slope_stderr"]
        kr, ukr = p["reference_stiffness_n_per_um"], p["reference_stiffness_n_per_um"] * p[
            "reference_uncertainty_pct"] / 100
        c = 1.0 / k - 1.0 / kr
        u = float(np.hypot(uk / k ** 2, ukr / kr ** 2))
        return c, u, (f"reference cylinder ({kr:g} ± {ukr:g} N/µm certified) measured at "
                      f"{k:.5g} ± {uk:.2g} N/µm in the fixture")
    kf = p["fixture_stiffness_n_per_um"]
    ukf = kf * p["fixture_uncertainty_pct"] / 100
    return 1.0 / kf, ukf / kf ** 2, f"fixture measured separately: {kf:g} ± {ukf:.2g} N/µm"


def analyse(run: RunLog) -> Scores:
    p = run.params
    bf = branch_fits(run, "point")
    fit_l, fit_u, backlash, fmax = bf["loading"], bf["unloading"], bf["backlash_um"], bf["fmax"]
    k, uk = fit_l["slope"], fit_l["slope_stderr"]
    k_model, k_cyl_model, terms = model_stiffness_n_per_um(run, bf["contact_um"] / 1000.0)
    c_fix, u_c_fix, how = fixture_compliance(run, p)
    c_cyl = 1.0 / k - c_fix if k > 0 else float("nan")
    u_c_cyl = float(np.hypot(uk / k ** 2, u_c_fix)) if k > 0 else float("nan")
    k_cyl = 1.0 / c_cyl if c_cyl > 0 else float("nan")
    u_k_cyl = k_cyl ** 2 * u_c_cyl if np.isfinite(k_cyl) else float("nan")
    tol = p["tolerance_pct"]
    u_rel = u_k_cyl / k_cyl_model * 100 if np.isfinite(u_k_cyl) else float("nan")
    bc = BC_MODEL if run.plant_truth("k_nut_n_per_um") is not None else ""
    s = Scores(NAME)
    s.add("stiffness", k, "N/µm", doc="loading-branch slope of force vs drive position (the cylinder and the "
                                      "fixture in series)", u_run=uk, u_note="run: the linear fit's "
                                                                             "standard error")
    s.add("stiffness_unloading", fit_u["slope"], "N/µm", doc="unloading-branch slope")
    s.add("stiffness_model", k_model, "N/µm", doc="004 eq 13 in series with the fixture parameter: "
                                                  "" + ", ".join(
        f"{n}={v:.4g}" for n, v in terms.items()))
    s.add("stiffness_vs_model", rel_error_pct(k, k_model), "%",
          doc="|K − model| / model of the chain: dominated by the fixture, it says little about the cylinder")
    s.add("fixture_stiffness", 1.0 / c_fix if c_fix > 0 else float("nan"), "N/µm", doc=how,
          u_run=u_c_fix / c_fix ** 2 if c_fix > 0 else None, u_note=f"run: {how}")
    s.add("stiffness_cylinder", k_cyl, "N/µm", doc="the cylinder alone, 1/(1/K − 1/K_fixture)",
          u_run=u_k_cyl, u_note=f"run: the slope's standard error and the fixture's ({how})")
    s.add("stiffness_cylinder_model", k_cyl_model, "N/µm",
          doc="004 eq 13: 1/K = 1/K_R + 1/K_N + 1/K_S + 1/K_B")
    s.add("stiffness_cylinder_vs_model", rel_error_pct(k_cyl, k_cyl_model), "%",
          Limit.at_most(tol + COVERAGE_K * u_rel, 2 * tol + COVERAGE_K * u_rel) if np.isfinite(u_rel) else
          Limit.at_most(tol, 2 * tol), basis="model", by_construction=bc,
          doc=f"|K_cylinder − eq 13| / eq 13: passes while it can be within {tol:g} % (+ {COVERAGE_K:g}σ "
              "of the "
              "measurement)")
    s.add("stiffness_cylinder_resolution", COVERAGE_K * u_rel, "%", Limit.at_most(tol, 2 * tol),
          basis="sanity",
          doc=f"{COVERAGE_K:g}σ of K_cylinder / eq 13: the bench must resolve the cylinder to the "
              "tolerance (a "
              "fixture that dominates the chain cannot)")
    s.add("backlash", backlash, "µm", doc="offset of the loading and unloading branches at equal force")
    s.add("r2_loading", fit_l["r2"], "", Limit.at_least(0.99, 0.95), basis="sanity",
          doc="R² of the loading fit")
    s.add("max_force", fmax, "N", doc="largest force reached")
    k_true = run.plant_truth("stiffness_n_per_um")
    kc_true = run.plant_truth("cylinder_stiffness_n_per_um")
    b_true = backlash_truth_um(run)
    if k_true is not None:
        s.add("stiffness_vs_truth", rel_error_pct(k, float(k_true)), "%", Limit.at_most(2.0, 5.0),
              basis="truth", doc=f"|K − plant truth {float(k_true):.4g}| / truth")
    if kc_true is not None and np.isfinite(u_k_cyl):
        z = abs(k_cyl - float(kc_true)) / u_k_cyl
        s.add("stiffness_cylinder_vs_truth", z, "σ", Limit.at_most(COVERAGE_K, COVERAGE_K + 1), basis="truth",
              doc=f"|K_cylinder − plant truth {float(kc_true):.4g}| / its standard uncertainty: the fixture "
                  "calibration recovers the cylinder")
    if b_true is not None:
        s.add("backlash_error", abs(backlash - float(b_true)), "µm", Limit.at_most(2.0, 5.0), basis="truth",
              doc=f"|backlash − truth {float(b_true):.4g} µm| (nut play + drive lost motion)")
    s.fits = {"cylinder": {"stiffness_n_per_um": {"value": k, "stderr": uk, "truth": k_true},
                           "cylinder_stiffness_n_per_um": {"value": k_cyl, "stderr": u_k_cyl,
                                                           "truth": kc_true},
                           "backlash_um": {"value": backlash, "truth": b_true}}}
    s.truth = run.truth
    s.series = {"loading": {"x_mm": bf["xl"].tolist(), "f_n": bf["fl"].tolist()},
                "unloading": {"x_mm": bf["xu"].tolist(), "f_n": bf["fu"].tolist()},
                "fit_loading": fit_l, "fit_unloading": fit_u, "k_model": k_model, "backlash_um": backlash,
                "k_cylinder": k_cyl, "u_k_cylinder": u_k_cyl, "k_cylinder_model": k_cyl_model}
    if p["fixture_calibration"] == "reference":
        ref = branch_fits(run, "reference")
        s.series["reference"] = {"x_mm": ref["xl"].tolist(), "f_n": ref["fl"].tolist(), "fit": ref["loading"]}
    return s


def fit_problem(run, keys, *, shape_model: str = "exact"):
    """bench fit --model cylinder --params stiffness,backlash: both branches at once,
    F = K·(x − x0) loading and F = K·(x − x0 + b) unloading (x0 profiled out)."""
    from bench.experiments._descriptor import Problem

    names = [k for _, k, _, _ in keys]
    p = run.params
    br = branches(run)
    xl, fl = br["loading"]
    xu, fu = br["unloading"]
    fmax = float(np.max(fl))
    sl = (fl >= p["fit_lo"] * fmax) & (fl <= p["fit_hi"] * fmax)
    su = (fu >= p["fit_lo"] * fmax) & (fu <= p["fit_hi"] * fmax)
    x_um = np.r_[xl[sl], xu[su]] * 1000
    f = np.r_[fl[sl], fu[su]]
    unl = np.r_[np.zeros(sl.sum()), np.ones(su.sum())]
    k0 = linear_fit(xl[sl] * 1000, fl[sl])["slope"]
    start = {"stiffness_n_per_um": k0 if np.isfinite(k0) else 1.0, "backlash_um": 10.0}
    fixed = dict(start)

    def residuals(v):
        q = {**fixed, **dict(zip(names, map(float, v)))}
        u = x_um + unl * q["backlash_um"]
        x0 = np.mean(u - f / q["stiffness_n_per_um"])
        return q["stiffness_n_per_um"] * (u - x0) - f

    x0v = np.array([start[n] for n in names])
    truth = {"stiffness_n_per_um": run.plant_truth("stiffness_n_per_um"),
             "backlash_um": backlash_truth_um(run)}
    return Problem(residuals, x0v, np.maximum(np.abs(x0v), 1.0), [truth[n] for n in names])


def plot(series: dict, d, stem: str) -> list[str]:
    """004: the load–deflection branches with the loading fit."""
    from bench.analysis.plotting import pyplot, save

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for key, m in (("loading", "o"), ("unloading", "s")):
        s = series[key]
        ax.plot(np.asarray(s["x_mm"]) * 1000, s["f_n"], m, mfc="none" if key == "unloading" else None,
                label=key)
    fl = series["fit_loading"]
    x = np.asarray(series["loading"]["x_mm"]) * 1000
    if len(x) and np.isfinite(fl["slope"]):
        ax.plot(x, fl["slope"] * x + fl["intercept"], "-",
                label=f"fit K = {fl['slope']:.4g} N/µm (chain model {series['k_model']:.4g})")
    ref = series.get("reference")
    if ref:
        ax.plot(np.asarray(ref["x_mm"]) * 1000, ref["f_n"], "^", ms=3, color="0.5",
                label=f"reference cylinder: {ref['fit']['slope']:.4g} N/µm")
    kc, ukc = series.get("k_cylinder"), series.get("u_k_cylinder")
    cyl = "" if kc is None or ukc is None else (f"; cylinder alone {kc:.3g} ± {2 * ukc:.2g} N/µm (eq 13: "
                                 f"{series.get('k_cylinder_model', float('nan')):.3g})")
    ax.set_xlabel("drive position (µm)")
    ax.set_ylabel("force (N)")
    ax.set_title(f"Cylinder load–deflection, backlash {series['backlash_um']:.1f} µm{cyl} (004)", fontsize=8)
    ax.legend(fontsize=8)
    return [save(fig, d, stem + ".png")]


FIT = FitModel("cylinder", {"stiffness": FitParameter("cylinder", "stiffness_n_per_um", 1e-4, 1e4),
                            "backlash": FitParameter("cylinder", "backlash_um", 0.0, 1e4)},
               fit_problem, doc="the force–displacement branches")

EXPERIMENT = Experiment(
    name=NAME, title="Lead-screw cylinder stiffness and backlash (004 eq 13)", paper="004",
    fixture="cylinder", params=CylinderParams, plan=plan, analyse=analyse, validate=validate,
    headline=("stiffness_cylinder", "stiffness_cylinder_vs_model", "stiffness_cylinder_resolution",
              "backlash"),
    park={"cylinder": 0.0},  # after an abort: retract off the load cell
    plots=(plot,), fits=(FIT,), demo_fit=("cylinder", ("stiffness", "backlash")))
