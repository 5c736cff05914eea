"""hysteresis — paper 000 Fig 13 (and the 3.18 / 1.77 N/m, +79.6 % of §5.4).

At 0.75 m, grown unloaded (Sta.(0 N, 0.75 m)), the end load is raised from 0 to F_max and back
in equal steps, the tip sag measured at each; ΔX(F) = sag(F) − sag(0 at the start). With and
without the SAM: the largest gap between the loading and unloading branches at equal load and
the loop area (`models.metrics.hysteresis`; paper: 26.3 mm with SAM, 5.2 mm without), and k_r
under both readings of eq 22 (docs/errata.md#000-stiffness): "total" ``k_r_total_…`` = F_max /
the loaded tip's deflection (the reading under which 000 is self-consistent, and the one its
numbers are compared with) and "increment" ``k_r_…`` = the loading branch's linear slope above
0.1 N (`models.metrics.linear_stiffness`; "an approximate linear stiffness ... when the end load
is bigger than 0.1 N"). On the simulated bench the gaps are the plant's calibration targets (by
construction); the stiffness figures are its predictions. Every figure carries the run's
uncertainty from the camera's (`position_uncertainty_mm`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bench.analysis.score import Limit, Scores
from bench.experiments import _gccr as g
from bench.experiments._common import RunLog
from bench.experiments._descriptor import Experiment, Published, param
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
    u = float(p["position_uncertainty_mm"])
    unote = f"run: camera position ±{u:g} mm (position_uncertainty_mm)"
    inc = (f"{g.READING_INCREMENT}: the loading branch's slope above {p['min_fit_load_n']:g} N; "
           f"{g.PROTOCOL_FIG13}")
    tot = f"{g.READING_TOTAL}; {g.PROTOCOL_FIG13}"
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
        sel = lu >= p["min_fit_load_n"]
        sxx = float(np.sum((lu[sel] - lu[sel].mean()) ** 2)) if sel.sum() >= 2 else 0.0
        # slope of ΔX vs F: each sag ±u (the common start sag moves no slope); k = 1 / slope
        u_k = k * k * (u / 1000.0) / np.sqrt(sxx) if sxx > 0 and np.isfinite(k) else float("nan")
        k_tot = float(lu[-1] / sag[n_up - 1]) if sag[n_up - 1] > 0 else float("nan")
        u_tot = g.u_ratio(k_tot, sag[n_up - 1] * 1000, u)
        s.add(f"max_hysteresis_{key}", float(h["max_gap"]) * 1000, "mm",
              doc="largest deflection gap between the branches at equal load", u_run=g.u_difference(u),
              u_note=unote, reading=g.PROTOCOL_FIG13)
        s.add(f"loop_area_{key}", float(h["loop_area"]) * 1000, "N·mm",
              doc="area of the load–deflection loop")
        s.add(f"k_r_{key}", float(k), "N/m", doc=f"loading-branch slope above {p['min_fit_load_n']:g} N",
              u_run=float(u_k), u_note=unote, reading=inc)
        s.add(f"k_r_total_{key}", k_tot, "N/m", doc="F_max / the loaded tip's deflection below the base axis",
              u_run=u_tot, u_note=unote, reading=tot)
        s.add(f"k_r_r2_{key}", float(r2), "", doc="R² of that fit")
        k_sec = float(lu[-1] / du[-1]) if du[-1] > 0 else float("nan")
        s.add(f"k_r_secant_{key}", k_sec, "N/m", doc="F_max / ΔX(F_max) on the loading branch (eq 22)",
              u_run=g.u_ratio(k_sec, du[-1] * 1000, g.u_difference(u)), u_note=unote)
        res[key] = (h, (k, u_k), (k_sec, g.u_ratio(k_sec, du[-1] * 1000, g.u_difference(u))), (k_tot, u_tot))
        series[key] = {"load_n": f.tolist(), "dx_m": dx.tolist(), "up": up.tolist(), "sag_m": sag.tolist(),
                       "k": float(k), "intercept": float(icpt), "k_total": k_tot}
    gs, gn = res["sam"][0]["max_gap"], res["nosam"][0]["max_gap"]
    ratio = float(gs / gn) if gn > 0 else float("nan")
    u_gap = g.u_difference(u) / 1000.0
    s.add("hysteresis_ratio", ratio, "", Limit.at_least(1.0), basis="paper",
          doc="max hysteresis with SAM / without (paper 26.3/5.2 = 5.1: the SAM's friction adds hysteresis)",
          u_run=abs(ratio) * float(np.hypot(u_gap / gs, u_gap / gn)) if gs > 0 and gn > 0 else float("nan"),
          u_note=unote)
    for name, i, reading, lim in (("enhancement", 1, inc, True), ("enhancement_secant", 2, "", False),
                                  ("enhancement_total", 3, tot, False)):
        (ks, us), (kn, un) = res["sam"][i], res["nosam"][i]
        lim_kw: dict[str, Any] = {"limit": Limit.at_least(0.0), "basis": "paper"} if lim else {}
        s.add(name, (ks / kn - 1) * 100 if kn > 0 else float("nan"), "%",
              doc=f"k_r with SAM / without − 1 ({reading or 'secant F_max / ΔX(F_max)'})",
              u_run=g.u_enhancement_pct(ks, us, kn, un), u_note=unote, reading=reading, **lim_kw)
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


_FIG13 = {"length_m": 0.75, "load_max_n": 0.5}
_WHERE = "000 §5.4, Fig 13"
#: Fig 13's numbers: the gaps are the simulated plant's calibration targets; k_r and the gain are compared
#: under both readings, with a verdict under the total one (000's self-consistent reading)
PUBLISHED = {
    "max_hysteresis_sam": Published(GAP["sam"], _WHERE, 0.05, by_construction=g.BC_GAPS, condition=_FIG13,
                                    check=True),
    "max_hysteresis_nosam": Published(GAP["nosam"], _WHERE, 0.05, by_construction=g.BC_GAPS, condition=_FIG13,
                                      check=True),
    "hysteresis_ratio": Published(GAP["sam"] / GAP["nosam"], _WHERE,
                                  GAP["sam"] / GAP["nosam"] * (0.05 / GAP["sam"] + 0.05 / GAP["nosam"]),
                                  by_construction=g.BC_GAPS, condition=_FIG13, check=True,
                                  reading=f"the two gaps' ratio; {g.PROTOCOL_FIG13}"),
    "k_r_total_sam": Published(K["sam"], _WHERE, 0.005, condition=_FIG13, check=True),
    "k_r_total_nosam": Published(K["nosam"], _WHERE, 0.005, condition=_FIG13, check=True),
    "enhancement_total": Published(79.6, _WHERE, 0.05, condition=_FIG13, check=True),
    "k_r_sam": Published(K["sam"], _WHERE, 0.005, condition=_FIG13),
    "k_r_nosam": Published(K["nosam"], _WHERE, 0.005, condition=_FIG13),
    "enhancement": Published(79.6, _WHERE, 0.05, condition=_FIG13),
}

EXPERIMENT = Experiment(
    name=NAME, title="Load–deflection hysteresis at 0.75 m (000 Fig 13)", paper="000", fixture="gccr",
    params=HysteresisParams, plan=plan, analyse=analyse, validate=validate,
    headline=("max_hysteresis_sam", "max_hysteresis_nosam", "k_r_total_sam", "k_r_total_nosam",
              "enhancement_total", "enhancement"),
    plots=(plot,), fits=(g.FIT,), demo_fit=("gccr", ("ei",)), published=PUBLISHED)
