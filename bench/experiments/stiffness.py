"""stiffness — paper 000 §5.4, Fig 12.

At each length, with and without the SAM: the tip sag is measured unloaded
and with the end load F_cp; ΔX = sag(F_cp) − sag(0) and k_r = F_cp/ΔX (eq 22).
Linear fits of ΔX against length (Fig 12a), k_r against length (Fig 12b), the SAM's enhancement
k_sam/k_nosam − 1 at the longest length (paper, at 0.75 m: 3.18 vs 1.77 N/m,
79.6 %), and k_r without SAM against the static model's k_r (the model has no
friction, so it cannot predict the SAM's stiffening — see docs/errata.md#000-stiffness).
"""

from __future__ import annotations

import numpy as np

from bench.analysis.score import Limit, Scores
from bench.experiments import _gccr as g
from bench.experiments._common import RunLog, linear_fit, rel_error_pct
from bench.experiments._descriptor import Experiment, param
from bench.running.plan import Checkpoint, Home, Mark

NAME = "stiffness"
K_SAM, K_NOSAM, ENH = 3.18, 1.77, 79.6


class StiffnessParams(g.GccrRigParams):
    paper_checks: bool = param(doc="at the paper's condition (0.75 m): also compare with the published "
                                   "numbers (default: only when the robot is the paper's prototype)",
                               robot=g.is_paper_robot)
    lengths_m: list[float] = param(doc="robot lengths (Fig 12; default: Table 3's on the robot's length "
                                       "range)", robot=g.robot_lengths)
    load_n: float = param(min=0.0, min_exclusive=True, doc="end load F_cp")
    model: str = param(choices=g.MODELS, doc="model k_r for comparison: paper or exact")
    model_tolerance_pct: float = param(min=0.0,
                                       doc="|k_r − model| / model without SAM: pass band (marginal twice)")


def validate(p: StiffnessParams) -> None:
    g.check_lengths(NAME, p["lengths_m"], p)


def plan(p: dict, info):
    yield Mark("experiment", name=NAME, load_n=p["load_n"])
    yield Home(g.RODS)
    for engaged in (True, False):
        yield from g.hang(0.0)
        yield from g.set_length(p["l0_m"], p)
        yield from g.sam(engaged)
        for L in p["lengths_m"]:
            yield from g.hang(0.0)
            yield from g.set_length(L, p)
            yield from g.shape(p, "unloaded", length_m=L, sam=engaged, load_n=0.0)
            yield from g.hang(p["load_n"])
            yield from g.shape(p, "loaded", length_m=L, sam=engaged, load_n=p["load_n"])
            yield Checkpoint(f"L={L} sam={engaged}")
    yield from g.hang(0.0)
    yield from g.set_length(p["l0_m"], p)
    yield from g.sam(True)


def _model_kr(L, params, load, sam, model):
    from models.gccr import exact_shape, paper_shape

    f = paper_shape if model == "paper" else exact_shape
    a0 = f(L, params, tip_load_n=0.0, sam=sam, n_points=2).a_m
    a1 = f(L, params, tip_load_n=load, sam=sam, n_points=2).a_m
    return load / (a1 - a0)


def analyse(run: RunLog) -> Scores:
    p = run.params
    F = p["load_n"]
    params = g.gccr_params(run)
    s = Scores(NAME)
    series = {"lengths_m": list(p["lengths_m"]), "load_n": F}
    kr = {}
    for engaged, key in ((True, "sam"), (False, "nosam")):
        dx, ks, km = [], [], []
        for L in p["lengths_m"]:
            a0 = g.tip_sag_m(run.markers_with("unloaded", length_m=L, sam=engaged))
            a1 = g.tip_sag_m(run.markers_with("loaded", length_m=L, sam=engaged))
            d = a1 - a0
            k = F / d if d > 0 else float("nan")
            k_model = _model_kr(L, params, F, engaged, p["model"])
            dx.append(d)
            ks.append(k)
            km.append(k_model)
            s.add(f"dX@{L:.2f}m_{key}", d * 1000, "mm", doc=f"tip deflection under {F:g} N")
            lim = None
            if not engaged:
                t = p["model_tolerance_pct"]
                lim = Limit.at_most(t, 2 * t)
            at_075 = abs(L - 0.75) < 1e-9 and g.paper_robot_run(run)
            s.add(f"k_r@{L:.2f}m_{key}", k, "N/m", doc="F_cp / ΔX (eq 22)",
                  paper=(K_SAM if engaged else K_NOSAM) if at_075 else None,
                  **g.paper_flags((g.KR_SAM_NOTE if engaged else g.KR_NOSAM_NOTE) if at_075 else None))
            s.add(f"k_r_vs_model@{L:.2f}m_{key}", rel_error_pct(k, k_model), "%", lim,
                  basis=None if lim is None else "model",
                  doc=f"|k_r − model k_r| / model k_r (model {k_model:.3g} N/m)")
        fit_dx = linear_fit(p["lengths_m"], np.array(dx) * 1000)
        s.add(f"dX_slope_{key}", fit_dx["slope"], "mm/m", doc="slope of the linear fit of ΔX vs L (Fig 12a)")
        kr[key] = ks
        series[key] = {"dx_m": dx, "k_r": ks, "k_model": km, "fit_dx_mm": fit_dx}
    k_sam, k_nosam = kr["sam"][-1], kr["nosam"][-1]
    enh = (k_sam / k_nosam - 1) * 100 if k_nosam > 0 else float("nan")
    L_last = p["lengths_m"][-1]
    s.add(f"enhancement@{L_last:.2f}m", enh, "%", Limit.at_least(0.0), basis="paper",
          doc="k_r with SAM / without − 1 at the longest length (the SAM must stiffen)",
          paper=g.paper_of(run, ENH))
    if p["paper_checks"] and g.at_paper_condition(L_last, 0.75):  # Fig 12 at 0.75 m: vs the paper
        g.add_paper_check(s, f"enhancement@{L_last:.2f}m", enh, ENH)
    s.truth = run.truth
    s.series = series
    return s


def plot(series: dict, d, stem: str) -> list[str]:
    """000 Fig 12: tip deflection and k_r against length, with and without the SAM."""
    from bench.analysis.plotting import pyplot, save

    plt = pyplot()
    L = np.asarray(series["lengths_m"])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.8))
    for key, c, lab in g.SAM_STYLES:
        s = series[key]
        dx = np.asarray(s["dx_m"], float) * 1000
        a1.plot(L, dx, "o", color=c, label=lab)
        ok = np.isfinite(dx) & (L > 0)
        if ok.sum() >= 2:  # a cantilever's tip deflection under a tip load grows as L³ (F L³ / 3EI)
            c3 = float(np.sum(dx[ok] * L[ok] ** 3) / np.sum(L[ok] ** 6))
            ll = np.linspace(0.0, float(L.max()), 60)
            a1.plot(ll, c3 * ll ** 3, "-", color=c, lw=1, label=f"fit ΔX = c·L³ ({lab})")
        k = np.asarray(s["k_r"], float)
        a2.plot(L, k, "o", color=c, label=f"measured {lab}")
        a2.plot(L, np.asarray(s["k_model"], float), "--", color=c, label=f"model {lab}")
    a1.set_xlabel("robot length (m)")
    a1.set_ylabel(f"tip deflection ΔX under {series['load_n']:g} N (mm)")
    a1.set_title("(a) deflection vs length")
    a1.legend(fontsize=8)
    a2.set_xlabel("robot length (m)")
    a2.set_ylabel("k_r = F_cp / ΔX (N/m)")
    a2.set_yscale("log")
    a2.set_title("(b) stiffness vs length (000 Fig 12)")
    a2.legend(fontsize=7)
    return [save(fig, d, stem + "-fig12.png")]


EXPERIMENT = Experiment(
    name=NAME, title="Stiffness vs length with and without SAM (000 §5.4, Fig 12)", paper="000",
    fixture="gccr", params=StiffnessParams, plan=plan, analyse=analyse, validate=validate,
    headline=("k_r@0.75m_sam", "k_r@0.75m_nosam", "enhancement@*"), plots=(plot,), fits=(g.FIT,),
    demo_fit=("gccr", ("ei",)))
