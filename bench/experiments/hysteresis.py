"""hysteresis — paper 000 Fig 13 (and the 3.18 / 1.77 N/m of §5.4).

At 0.75 m the end load is raised from 0 to F_max and back in equal steps, the
tip sag measured at each; ΔX(F) = sag(F) − sag(0 at the start). With and
without the SAM: the largest gap between the loading and unloading branches
at equal load and the loop area (`models.metrics.hysteresis`; paper: 26.3 mm
with SAM, 5.2 mm without), and the loading branch's linear stiffness above
0.1 N (`models.metrics.linear_stiffness`; paper: 3.18 vs 1.77 N/m).
"""

from __future__ import annotations

import numpy as np

from bench.analysis.score import Limit, Scores
from bench.experiments import _gccr as g
from bench.experiments._common import RunLog
from bench.experiments._descriptor import Experiment, param
from bench.running.plan import Checkpoint, Home, Mark

NAME = "hysteresis"
GAP = {"sam": 26.3, "nosam": 5.2}  # mm
K = {"sam": 3.18, "nosam": 1.77}  # N/m


class HysteresisParams(g.GccrRigParams):
    paper_checks: bool = param(doc="at the paper's condition (0.75 m): also compare with the published "
                                   "numbers (default: only when the robot is the paper's prototype)",
                               robot=g.is_paper_robot)
    length_m: float = param(doc="the robot length of Fig 13 (default: the robot's longest)",
                            robot="gccr.length_max_m")
    load_max_n: float = param(min=0.0, min_exclusive=True, doc="largest end load")
    load_steps: int = param(doc="steps from 0 to load_max_n (and back)")
    min_fit_load_n: float = param(min=0.0, doc="the linear stiffness is fitted above this load (000 §5.4)")


def validate(p: HysteresisParams) -> None:
    g.check_lengths(NAME, [p["length_m"]], p)


def loads(p: dict) -> list[tuple[str, float]]:
    up = np.linspace(0.0, p["load_max_n"], p["load_steps"] + 1)
    return [("up", float(f)) for f in up] + [("down", float(f)) for f in up[-2::-1]]


def plan(p: dict, info):
    yield Mark("experiment", name=NAME)
    yield Home(g.RODS)
    for engaged in (True, False):
        yield from g.hang(0.0)
        yield from g.set_length(p["l0_m"], p)
        yield from g.sam(engaged)
        yield from g.set_length(p["length_m"], p)
        for i, (branch, f) in enumerate(loads(p)):
            yield from g.hang(f)
            yield from g.shape(p, "load", length_m=p["length_m"], sam=engaged, load_n=f, branch=branch,
                               index=i)
        yield Checkpoint(f"sam={engaged}")
    yield from g.hang(0.0)
    yield from g.set_length(p["l0_m"], p)
    yield from g.sam(True)


def analyse(run: RunLog) -> Scores:
    from models.metrics import hysteresis, linear_stiffness

    p = run.params
    s = Scores(NAME)
    series = {}
    res: dict[str, tuple] = {}
    steps = loads(p)
    for engaged, key in ((True, "sam"), (False, "nosam")):
        sag = np.array([g.tip_sag_m(run.markers_with("load", sam=engaged, index=i))
                        for i in range(len(steps))])
        dx = sag - sag[0]
        f = np.array([fl for _, fl in steps])
        up = np.array([b == "up" for b, _ in steps])
        n_up = int(up.sum())
        # the loading branch ends at F_max; the unloading branch starts there
        lu, du = f[:n_up], dx[:n_up]
        ld, dd = f[n_up - 1:], dx[n_up - 1:]
        h = hysteresis(lu, du, ld[::-1], dd[::-1])
        try:
            k, icpt, r2 = linear_stiffness(lu, du, min_load=p["min_fit_load_n"])
        except ValueError:  # fewer than 3 loads above min_fit_load_n
            k = icpt = r2 = float("nan")
        res[key] = (h, k)
        s.add(f"max_hysteresis_{key}", float(h["max_gap"]) * 1000, "mm",
              doc="largest deflection gap between the branches at equal load",
              paper=g.paper_of(run, GAP[key]))
        s.add(f"loop_area_{key}", float(h["loop_area"]) * 1000, "N·mm",
              doc="area of the load–deflection loop")
        s.add(f"k_r_{key}", float(k), "N/m", doc=f"loading-branch slope above {p['min_fit_load_n']:g} N",
              paper=g.paper_of(run, K[key]), **g.paper_flags(g.KR_SAM_NOTE if engaged else g.KR_NOSAM_NOTE))
        s.add(f"k_r_r2_{key}", float(r2), "", doc="R² of that fit")
        k_sec = float(lu[-1] / du[-1]) if du[-1] > 0 else float("nan")
        s.add(f"k_r_secant_{key}", k_sec, "N/m", doc="F_max / ΔX(F_max) on the loading branch (eq 22)")
        res[key] = (h, k, k_sec)
        series[key] = {"load_n": f.tolist(), "dx_m": dx.tolist(), "up": up.tolist(),
                       "k": float(k), "intercept": float(icpt)}
    gs, gn = res["sam"][0]["max_gap"], res["nosam"][0]["max_gap"]
    s.add("hysteresis_ratio", float(gs / gn) if gn > 0 else float("nan"), "", Limit.at_least(1.0),
          basis="paper",
          doc="max hysteresis with SAM / without (paper 26.3/5.2 = 5.1: the SAM's friction adds hysteresis)",
          paper=g.paper_of(run, GAP["sam"] / GAP["nosam"]))
    ks, kn = res["sam"][1], res["nosam"][1]
    s.add("enhancement", (ks / kn - 1) * 100 if kn > 0 else float("nan"), "%", Limit.at_least(0.0),
          basis="paper",
          doc="loading-branch slope with SAM / without − 1 (000 §5.4: the SAM must stiffen)",
          paper=g.paper_of(run, 79.6))
    if p["paper_checks"] and g.at_paper_condition(p["length_m"], 0.75) \
            and g.at_paper_condition(p["load_max_n"], 0.5):
        # Fig 13's own condition: compare with the published loops where they are consistent (the
        # k_r values are not: docs/paper-consistency.md); the ratio and the enhancement are
        for key in ("sam", "nosam"):
            g.add_paper_check(s, f"max_hysteresis_{key}", float(res[key][0]["max_gap"]) * 1000, GAP[key])
        g.add_paper_check(s, "hysteresis_ratio", float(gs / gn) if gn > 0 else float("nan"),
                          GAP["sam"] / GAP["nosam"])
        g.add_paper_check(s, "enhancement", (ks / kn - 1) * 100 if kn > 0 else float("nan"), 79.6)
    ks2, kn2 = res["sam"][2], res["nosam"][2]
    s.add("enhancement_secant", (ks2 / kn2 - 1) * 100 if kn2 > 0 else float("nan"), "%",
          doc="secant k_r (eq 22) with SAM / without − 1")
    s.truth = run.truth
    s.series = series
    return s


def plot(series: dict, d, stem: str) -> list[str]:
    """000 Fig 13: the loading and unloading branches with and without the SAM."""
    from bench.analysis.plotting import pyplot, save

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for key, c, lab in g.SAM_STYLES:
        s = series[key]
        f = np.asarray(s["load_n"], float)
        dx = np.asarray(s["dx_m"], float) * 1000
        up = np.asarray(s["up"], bool)
        n_up = int(up.sum())
        ax.plot(f[:n_up], dx[:n_up], "o-", color=c, label=f"{lab} loading (k_r = {s['k']:.2f} N/m)")
        ax.plot(f[n_up - 1:], dx[n_up - 1:], "s--", color=c, mfc="none", label=f"{lab} unloading")
    ax.set_xlabel("end load F_cp (N)")
    ax.set_ylabel("tip deflection ΔX (mm)")
    ax.set_title("Loading / unloading at 0.75 m (000 Fig 13)")
    ax.legend(fontsize=7)
    return [save(fig, d, stem + "-fig13.png")]


EXPERIMENT = Experiment(
    name=NAME, title="Load–deflection hysteresis at 0.75 m (000 Fig 13)", paper="000", fixture="gccr",
    params=HysteresisParams, plan=plan, analyse=analyse, validate=validate,
    headline=("max_hysteresis_sam", "max_hysteresis_nosam", "k_r_sam", "k_r_nosam", "enhancement"),
    plots=(plot,), fits=(g.FIT,), demo_fit=("gccr", ("ei",)))
