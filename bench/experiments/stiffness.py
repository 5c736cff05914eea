"""stiffness — paper 000 §5.4, Fig 12.

k_r = F_cp/ΔX (eq 22) against length, with and without the SAM, under two protocols and both
readings of ΔX (docs/errata.md#000-stiffness):

* ``fig12`` — 000's own protocol: the end load F_cp is hung at Sta.(F_cp, L0) and carried while
  the robot grows, the tip measured at each length (pass "carried"); a second pass grows the
  robot unloaded (pass "grown") for the increment. This is the protocol the paper comparison
  uses (``k_r_total_fig12@…``, ``enhancement_total_fig12@…``);
* ``bench`` — the bench's own: grown unloaded, the load hung and removed at each length
  (``k_r@…``, ``enhancement@…``, and the model comparison ``k_r_vs_model@…``).

Readings of ΔX: "increment" (the deflection due to the load: loaded − unloaded, or carried −
grown) and "total" (the loaded robot's tip deflection below the base axis) — ``k_r_…`` and
``k_r_total_…``. 000 is self-consistent under the total reading (its 1.77 N/m without SAM is
what its nominal EI gives; under the increment reading no EI gives it), so the paper's numbers
(3.18 / 1.77 N/m, +79.6 %, quoted for 0.75 m) are compared under it — and the friction of the
SAM makes the two protocols differ: that difference is the point of running both. Every figure
carries the run's uncertainty from the camera's (`position_uncertainty_mm`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bench.analysis.score import Limit, Scores
from bench.experiments import _gccr as g
from bench.experiments._common import RunLog, linear_fit, rel_error_pct
from bench.experiments._descriptor import Experiment, Published, param
from bench.running.plan import Checkpoint, Home, Mark

NAME = "stiffness"
K_SAM, K_NOSAM, ENH = 3.18, 1.77, 79.6
PROTOCOLS = ("fig12", "bench")


class StiffnessParams(g.GccrRigParams):
    paper_checks: bool = param(doc="at the paper's condition (0.75 m): also compare with the published "
                                   "numbers (default: only when the robot is the paper's prototype)",
                               robot=g.is_paper_robot)
    lengths_m: list[float] = param(doc="robot lengths (Fig 12; default: Table 3's on the robot's length "
                                       "range)", robot=g.robot_lengths)
    load_n: float = param(min=0.0, min_exclusive=True, doc="end load F_cp")
    protocols: list[str] = param(["fig12", "bench"], choices=PROTOCOLS,
                                 doc="fig12: the load carried from L0 while growing (000's); bench: loaded "
                                     "at "
                                     "each length")
    model: str = param(choices=g.MODELS, doc="model k_r for comparison: paper or exact")
    model_tolerance_pct: float = param(min=0.0,
                                       doc="|k_r − model| / model without SAM: pass band (marginal twice)")


def validate(p: StiffnessParams) -> None:
    g.check_lengths(NAME, p["lengths_m"], p)


def _reset(p: dict, engaged: bool):
    """Unloaded, at L0, the SAM set afresh (disengaged, then engaged if asked): a clean start."""
    yield from g.hang(0.0)
    yield from g.set_length(p["l0_m"], p)
    yield from g.sam(False)
    if engaged:
        yield from g.sam(True)


def plan(p: dict, info):
    yield Mark("experiment", name=NAME, load_n=p["load_n"])
    yield Home(g.RODS)
    for engaged in (True, False):
        if "bench" in p["protocols"]:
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
        if "fig12" in p["protocols"]:
            yield from _reset(p, engaged)   # pass "grown": the unloaded robot at each length
            for L in p["lengths_m"]:
                yield from g.set_length(L, p)
                yield from g.shape(p, "grown", length_m=L, sam=engaged, load_n=0.0)
            yield from _reset(p, engaged)   # pass "carried": Sta.(F_cp, L0), then growing with it
            yield from g.hang(p["load_n"])
            for L in p["lengths_m"]:
                yield from g.set_length(L, p)
                yield from g.shape(p, "carried", length_m=L, sam=engaged, load_n=p["load_n"])
            yield Checkpoint(f"fig12 sam={engaged}")
    yield from g.hang(0.0)
    yield from g.set_length(p["l0_m"], p)
    yield from g.sam(True)


def _model_kr(L, params, load, sam, model, reading="increment"):
    from models.gccr import kr_of_reading

    return kr_of_reading(L, params, tip_load_n=load, reading=reading, model=model, sam=sam)


def _kr(F: float, dx_m: float) -> float:
    return F / dx_m if dx_m > 0 else float("nan")


def _add_kr(s: Scores, name: str, F: float, dx_m: float, u_dx_mm: float, reading: str, unote: str) -> float:
    k = _kr(F, dx_m)
    s.add(name, k, "N/m", doc="F_cp / ΔX (eq 22)", u_run=g.u_ratio(k, dx_m * 1000, u_dx_mm), u_note=unote,
          reading=reading)
    return k


def _add_enh(s: Scores, name: str, ks: float, kn: float, u_pos: float, dx: tuple[float, float],
             u_dx: float, reading: str, unote: str, limit: bool = False) -> None:
    enh = (ks / kn - 1) * 100 if kn > 0 else float("nan")
    u = g.u_enhancement_pct(ks, g.u_ratio(ks, dx[0] * 1000, u_dx), kn, g.u_ratio(kn, dx[1] * 1000, u_dx))
    lim: dict[str, Any] = {"limit": Limit.at_least(0.0), "basis": "paper"} if limit else {}
    s.add(name, enh, "%", doc="k_r with SAM / without − 1 at the longest length (the SAM must stiffen)",
          u_run=u, u_note=unote, reading=reading, **lim)


def analyse(run: RunLog) -> Scores:
    p = run.params
    F = p["load_n"]
    params = g.gccr_params(run)
    s = Scores(NAME)
    u = float(p["position_uncertainty_mm"])
    unote = f"run: camera position ±{u:g} mm (position_uncertainty_mm)"
    series: dict = {"lengths_m": list(p["lengths_m"]), "load_n": F, "protocols": list(p["protocols"])}
    L_last = p["lengths_m"][-1]
    inc_b = f"{g.READING_INCREMENT}; {g.PROTOCOL_BENCH}"
    tot_b = f"{g.READING_TOTAL}; {g.PROTOCOL_BENCH}"
    if "bench" in p["protocols"]:
        kr, kt, last = {}, {}, {}
        for engaged, key in ((True, "sam"), (False, "nosam")):
            dx, ks, km, kts = [], [], [], []
            for L in p["lengths_m"]:
                a0 = g.tip_sag_m(run.markers_with("unloaded", length_m=L, sam=engaged))
                a1 = g.tip_sag_m(run.markers_with("loaded", length_m=L, sam=engaged))
                d = a1 - a0
                k_model = _model_kr(L, params, F, engaged, p["model"])
                s.add(f"dX@{L:.2f}m_{key}", d * 1000, "mm", doc=f"tip deflection under {F:g} N",
                      u_run=g.u_difference(u), u_note=unote, reading=inc_b)
                k = _add_kr(s, f"k_r@{L:.2f}m_{key}", F, d, g.u_difference(u), inc_b, unote)
                k_t = _add_kr(s, f"k_r_total@{L:.2f}m_{key}", F, a1, u, tot_b, unote)
                lim = None
                if not engaged:
                    t = p["model_tolerance_pct"]
                    lim = Limit.at_most(t, 2 * t)
                s.add(f"k_r_vs_model@{L:.2f}m_{key}", rel_error_pct(k, k_model), "%", lim,
                      basis=None if lim is None else "model",
                      doc=f"|k_r − model k_r| / model k_r (model {k_model:.3g} N/m, increment reading)")
                dx.append(d)
                ks.append(k)
                km.append(k_model)
                kts.append(k_t)
                last[key] = (d, a1)
            fit_dx = linear_fit(p["lengths_m"], np.array(dx) * 1000)
            s.add(f"dX_slope_{key}", fit_dx["slope"], "mm/m", doc="slope of the linear fit of ΔX vs L (Fig "
                                                                  "12a)")
            kr[key], kt[key] = ks, kts
            series[key] = {"dx_m": dx, "k_r": ks, "k_model": km, "k_r_total": kts, "fit_dx_mm": fit_dx}
        _add_enh(s, f"enhancement@{L_last:.2f}m", kr["sam"][-1], kr["nosam"][-1], u,
                 (last["sam"][0], last["nosam"][0]), g.u_difference(u), inc_b, unote, limit=True)
        _add_enh(s, f"enhancement_total@{L_last:.2f}m", kt["sam"][-1], kt["nosam"][-1], u,
                 (last["sam"][1], last["nosam"][1]), u, tot_b, unote)
    if "fig12" in p["protocols"]:
        inc12 = f"{g.READING_INCREMENT}; {g.PROTOCOL_FIG12}"
        tot12 = f"{g.READING_TOTAL}; {g.PROTOCOL_FIG12}"
        kr, kt, last = {}, {}, {}
        for engaged, key in ((True, "sam"), (False, "nosam")):
            ks, kts, dxs, totals = [], [], [], []
            for L in p["lengths_m"]:
                a0 = g.tip_sag_m(run.markers_with("grown", length_m=L, sam=engaged))
                a1 = g.tip_sag_m(run.markers_with("carried", length_m=L, sam=engaged))
                s.add(f"dX_total_fig12@{L:.2f}m_{key}", a1 * 1000, "mm",
                      doc=f"tip deflection carrying {F:g} N from L0 (Fig "
                          "12a)", u_run=u, u_note=unote, reading=tot12)
                kts.append(_add_kr(s, f"k_r_total_fig12@{L:.2f}m_{key}", F, a1, u, tot12, unote))
                ks.append(_add_kr(s, f"k_r_fig12@{L:.2f}m_{key}", F, a1 - a0, g.u_difference(u), inc12,
                                  unote))
                dxs.append(a1 - a0)
                totals.append(a1)
                last[key] = (a1 - a0, a1)
            kr[key], kt[key] = ks, kts
            series[f"fig12_{key}"] = {"dx_m": dxs, "total_m": totals, "k_r": ks, "k_r_total": kts}
        _add_enh(s, f"enhancement_fig12@{L_last:.2f}m", kr["sam"][-1], kr["nosam"][-1], u,
                 (last["sam"][0], last["nosam"][0]), g.u_difference(u), inc12, unote)
        _add_enh(s, f"enhancement_total_fig12@{L_last:.2f}m", kt["sam"][-1], kt["nosam"][-1], u,
                 (last["sam"][1], last["nosam"][1]), u, tot12, unote, limit="bench" not in p["protocols"])
    s.truth = run.truth
    s.series = series
    return s


def plot(series: dict, d, stem: str) -> list[str]:
    """000 Fig 12: tip deflection and k_r against length, with and without the SAM — the Fig 12
    protocol under the total reading (filled) and the bench protocol under the increment (open)."""
    from bench.analysis.plotting import pyplot, save

    plt = pyplot()
    L = np.asarray(series["lengths_m"])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    for key, c, lab in g.SAM_STYLES:
        f12 = series.get(f"fig12_{key}")
        if f12:
            tot = np.asarray(f12["total_m"], float) * 1000
            a1.plot(L, tot, "o-", color=c, label=f"{lab}: carried 0.5 N, total (Fig 12)")
            a2.plot(L, np.asarray(f12["k_r_total"], float), "o-", color=c, label=f"{lab}: Fig 12, total")
            a2.plot(L, np.asarray(f12["k_r"], float), "^:", color=c, mfc="none", label=f"{lab}: Fig 12, "
                                                                                       "increment")
        s = series.get(key)
        if s:
            dx = np.asarray(s["dx_m"], float) * 1000
            a1.plot(L, dx, "s--", color=c, mfc="none", label=f"{lab}: loaded at each L, increment")
            a2.plot(L, np.asarray(s["k_r"], float), "s--", color=c, mfc="none", label=f"{lab}: bench, "
                                                                                      "increment")
            a2.plot(L, np.asarray(s["k_model"], float), "-", color=c, lw=0.8, alpha=0.6,
                    label=f"model {lab} (increment)")
    a1.set_xlabel("robot length (m)")
    a1.set_ylabel(f"tip deflection ΔX under {series['load_n']:g} N (mm)")
    a1.set_title("(a) deflection vs length")
    a1.legend(fontsize=6)
    a2.set_xlabel("robot length (m)")
    a2.set_ylabel("k_r = F_cp / ΔX (N/m)")
    a2.set_yscale("log")
    a2.set_title("(b) stiffness vs length (000 Fig 12)")
    a2.legend(fontsize=6)
    fig.tight_layout()
    return [save(fig, d, stem + "-fig12.png")]


_WHERE = "000 §5.4 (the 0.75 m values, quoted with Fig 13)"
_AT = {"load_n": 0.5}
#: the paper's 0.75 m numbers under the Fig 12 protocol, both readings (the total one is 000's own)
PUBLISHED = {
    "k_r_total_fig12@0.75m_sam": Published(K_SAM, _WHERE, 0.005, condition=_AT),
    "k_r_total_fig12@0.75m_nosam": Published(K_NOSAM, _WHERE, 0.005, condition=_AT),
    "enhancement_total_fig12@0.75m": Published(ENH, _WHERE, 0.05, condition=_AT),
    "k_r_fig12@0.75m_sam": Published(K_SAM, _WHERE, 0.005, condition=_AT),
    "k_r_fig12@0.75m_nosam": Published(K_NOSAM, _WHERE, 0.005, condition=_AT),
    "enhancement_fig12@0.75m": Published(ENH, _WHERE, 0.05, condition=_AT),
}

EXPERIMENT = Experiment(
    name=NAME, title="Stiffness vs length with and without SAM (000 §5.4, Fig 12)", paper="000",
    fixture="gccr", params=StiffnessParams, plan=plan, analyse=analyse, validate=validate,
    headline=("k_r_total_fig12@0.75m_sam", "k_r_total_fig12@0.75m_nosam", "enhancement_total_fig12@*",
              "enhancement@*"), plots=(plot,), fits=(g.FIT,), demo_fit=("gccr", ("ei",)), published=PUBLISHED)
