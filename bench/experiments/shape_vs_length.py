"""shape-vs-length — paper 000 §5.2, Table 3, Fig 9–10.

At each length of Table 3 (SAM engaged, no end load) the camera measures the
marker dots; the measured shape is compared with the paper's static model
(`models.gccr.paper_shape`, eq 8–21 corrected) by `models.metrics.shape_errors`:
EE_d (tip error), AE_d (mean error along the arc), and both normalisations of
the "%" columns (docs/errata.md#000-tables-3-and-4: Table 3 divides by 0.75 m, the text by each L).

Two metrics, named in every row (000 §5.2 does not say how the camera was registered to the
robot): the *ideal* one (the bench's own registration) and the *offset* one (``_reg``: the
measured shape shifted by a rigid registration offset, `registration_offset_mm`, 000's setup
offset as read from Table 3 at 0.20 m, where its EE_d = 13 mm while the model sags ≈ 1 mm).
Every shape figure carries the run's standard uncertainty from the camera's
(`position_uncertainty_mm`); the comparison with Table 3 is the descriptor's ``published`` table.

The measured shape is the vision centreline (`_gccr.measured_centreline`):
the ordered markers (base point included) interpolated smoothly by arc length and
resampled like the model, not the chord polyline through the markers — chords cut
inside the bend and bias AE_d with the marker spacing. The plot series keep the
marker points ("measured") beside the centreline ("measured_centreline").
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bench.analysis.score import Limit, Scores
from bench.experiments import _gccr as g
from bench.experiments._common import RunLog
from bench.experiments._descriptor import Experiment, Published, param
from bench.running.plan import Capture, Checkpoint, Home, Mark

NAME = "shape-vs-length"
#: Table 3: length → (EE_d m, EE_L %, AE_d m, AE_L %), "%" normalised by 0.75 m
#: (docs/errata.md#000-tables-3-and-4)
TABLE3 = {0.20: (0.013, 1.44, 0.011, 1.53), 0.35: (0.010, 1.17, 0.009, 1.22),
          0.45: (0.009, 1.23, 0.014, 1.81), 0.60: (0.017, 2.29, 0.029, 3.87),
          0.75: (0.021, 2.71, 0.042, 5.57)}
L_NORM = 0.75  # the paper's prototype's longest length: Table 3's "%" normaliser (the published rows)


class ShapeParams(g.GccrRigParams):
    lengths_m: list[float] = param(doc="robot lengths (Table 3; default: Table 3's on the robot's length "
                                       "range)", robot=g.robot_lengths)
    exact_with_guided_end: bool = param(doc='model = "exact": add the guided end\'s weight to the end load')
    sam: bool = param(doc="SAM engaged (Table 3: with SAM)")
    model: str = param(choices=g.MODELS, doc="scoring model: paper (eq 8–21) or exact (elastica)")
    ae_limit_pct: float = param(min=0.0, doc="AE_L pass band (marginal +2)")
    ee_limit_pct: float = param(min=0.0, doc="EE_L pass band (marginal +2)")
    imu: bool = param(doc="also read the tip angle from the tip IMU (MAVLink) at each length")
    registration_offset_mm: list[float] = param([12.0, 0.0], doc="the offset metric's rigid camera–robot "
                                                "registration offset (along the base axis, up), mm")


def validate(p: ShapeParams) -> None:
    g.check_lengths(NAME, p["lengths_m"], p)


def plan(p: dict, info):
    yield Mark("experiment", name=NAME)
    yield Home(g.RODS)
    yield from g.sam(p["sam"])
    yield from g.hang(0.0)
    for L in p["lengths_m"]:
        yield from g.set_length(L, p)
        yield from g.shape(p, "shape", length_m=L, sam=p["sam"], load_n=0.0)
        if p["imu"]:
            yield Capture(("imu.pitch",), 0.2, 50.0, label="imu", tags={"length_m": L})
        yield Checkpoint(f"L={L}")
    yield from g.set_length(p["l0_m"], p)


def score_shapes(s: Scores, run: RunLog, lengths, sam: bool, model: str, suffix: str = "",
                 ae_lim: float = 6.0, ee_lim: float = 3.0) -> dict:
    """Add EE/AE measurements for each length (ideal and offset metric, with the run's
    uncertainty); returns the plot series."""
    from models.gccr import exact_shape, paper_shape
    from models.metrics import shape_errors

    params = g.gccr_params(run)
    shape_fn = paper_shape if model == "paper" else exact_shape
    # optionally the exact elastica carries the weighed guided end (the rig's physics); the
    # paper's model is always scored as published (000 eq 8–21: its P_s lumps weight at the tip)
    with_end = model == "exact" and run.params.get("exact_with_guided_end", False)
    tip_n = float(run.params.get("guided_end_mass_kg", 0.0)) * g.G if with_end else 0.0
    u = float(run.params.get("position_uncertainty_mm", 0.0))
    off_mm = [float(x) for x in run.params.get("registration_offset_mm", [0.0, 0.0])]
    off_ab = np.array([-off_mm[1], off_mm[0]]) / 1000.0  # (along the base axis, up) → model (a, b)
    unote = f"run: camera position ±{u:g} mm (position_uncertainty_mm)"
    reg = g.METRIC_OFFSET.format(o=f"({off_mm[0]:g}, {off_mm[1]:g})")
    l_norm = g.norm_length_m(run)   # Table 3's "%" normaliser: the robot's longest length
    series: dict[str, list] = {"lengths_m": [], "measured": [], "measured_centreline": [], "predicted": [],
                               "errors": []}
    for L in lengths:
        recs = run.markers_with("shape", length_m=L, sam=sam)
        meas = g.measured_shape(recs)
        pred = shape_fn(L, params, tip_load_n=tip_n, sam=sam, n_points=101).points_m
        centre = g.measured_centreline(recs, n=len(pred))
        ok = len(centre) >= 2
        e = shape_errors(pred, centre, L, n=len(pred)) if ok else {}
        er = shape_errors(pred, centre + off_ab, L, n=len(pred)) if ok else {}
        tag = f"{L:.2f}m{suffix}"
        ee_d, ae_d = float(e.get("EE_d", np.nan)), float(e.get("AE_d", np.nan))
        kw: dict[str, Any] = {"u_run": u, "u_note": unote}
        s.add(f"EE_d@{tag}", ee_d * 1000, "mm", doc="tip error |tip_measured − tip_model|",
              reading=g.METRIC_IDEAL, **kw)
        s.add(f"EE_d_reg@{tag}", float(er.get("EE_d", np.nan)) * 1000, "mm",
              doc="tip error with the rigid registration offset", reading=reg, **kw)
        s.add(f"EE_L@{tag}", ee_d / L * 100, "%", Limit.at_most(ee_lim, ee_lim + 2), basis="model",
              doc="EE_d / L")
        s.add(f"EE_L075@{tag}", ee_d / l_norm * 100, "%", Limit.at_most(ee_lim, ee_lim + 2), basis="model",
              doc=f"EE_d / {l_norm:g} m (Table 3's normalisation)", u_run=u / l_norm / 10, u_note=unote,
              reading=g.METRIC_IDEAL)
        s.add(f"AE_d@{tag}", ae_d * 1000, "mm", doc="mean distance between the curves, paired by arc length",
              reading=g.METRIC_IDEAL, **kw)
        s.add(f"AE_d_reg@{tag}", float(er.get("AE_d", np.nan)) * 1000, "mm",
              doc="mean distance with the rigid registration offset", reading=reg, **kw)
        s.add(f"AE_L@{tag}", ae_d / L * 100, "%", Limit.at_most(ae_lim, ae_lim + 2), basis="model",
              doc="AE_d / L")
        s.add(f"AE_L075@{tag}", ae_d / l_norm * 100, "%", Limit.at_most(ae_lim, ae_lim + 2), basis="model",
              doc=f"AE_d / {l_norm:g} m (Table 3's normalisation)", u_run=u / l_norm / 10, u_note=unote,
              reading=g.METRIC_IDEAL)
        series["lengths_m"].append(L)
        series["measured"].append(meas.tolist())
        series["measured_centreline"].append(centre.tolist())
        series["predicted"].append(np.asarray(pred).tolist())
        series["errors"].append({"EE_d": ee_d, "AE_d": ae_d, "EE_d_reg": float(er.get("EE_d", np.nan)),
                                 "AE_d_reg": float(er.get("AE_d", np.nan))})
    return series


def published_rows(table: dict, suffix: str = "", where: str = "000 Table 3",
                   by_construction: dict | None = None,
                   condition: dict | None = None) -> dict[str, Published]:
    """The descriptor's published rows of a Table 3/4 block: per length EE_d, AE_d under both
    metrics and the "%" columns through their absolute values (docs/errata.md#000-tables-3-and-4).
    `by_construction`: {measurement name: why} for the simulated bench; `condition`: the run's
    parameters the rows need (the paper's own model scores the shapes: model = "paper")."""
    bc = by_construction or {}
    cond = {"model": "paper", **(condition or {})}
    out: dict[str, Published] = {}
    mm = 0.5  # the absolute errors are printed to 1 mm
    for L, (ee, eel, ae, ael) in table.items():
        tag = f"{L:.2f}m{suffix}"
        for name, v in ((f"EE_d@{tag}", ee), (f"EE_d_reg@{tag}", ee), (f"AE_d@{tag}", ae),
                        (f"AE_d_reg@{tag}", ae)):
            out[name] = Published(v * 1000, where, mm, by_construction=bc.get(name, ""), condition=cond)
        for name, v, pct in ((f"EE_L075@{tag}", ee, eel), (f"AE_L075@{tag}", ae, ael)):
            out[name] = Published(v / L_NORM * 100, where, mm / 1000 / L_NORM * 100, note=g.pct_note(v, pct),
                                  by_construction=bc.get(name.replace("_L075", "_d"), ""), condition=cond)
    return out


def analyse(run: RunLog) -> Scores:
    p = run.params
    s = Scores(NAME)
    series = score_shapes(s, run, p["lengths_m"], p["sam"], p["model"], ae_lim=p["ae_limit_pct"],
                          ee_lim=p["ee_limit_pct"])
    ae = [e["AE_d"] / L for e, L in zip(series["errors"], series["lengths_m"])]
    lim = p["ae_limit_pct"]
    s.add("AE_L_max", float(np.nanmax(ae)) * 100, "%", Limit.at_most(lim, lim + 2), basis="model",
          doc="largest AE_d / L over the lengths (paper: within 5.65 %)")
    if p["imu"]:
        from models.gccr import exact_shape, paper_shape

        params = g.gccr_params(run)
        fn = paper_shape if p["model"] == "paper" else exact_shape
        for L, meas in zip(series["lengths_m"], series["measured"]):
            caps = run.captures_with("imu", length_m=L)
            imu = -np.degrees(np.nanmedian(caps[-1].values["imu.pitch"])) if caps else float("nan")
            model = np.degrees(fn(L, params, sam=p["sam"], n_points=2).theta0_rad)
            m = np.asarray(meas)
            cam = np.degrees(np.arctan2(m[-1, 0] - m[-2, 0], m[-1, 1] - m[-2, 1])) if len(m) >= 2 else np.nan
            tag = f"{L:.2f}m"
            s.add(f"tip_angle_imu@{tag}", imu, "deg", doc="tip angle below the base axis, tip IMU (MAVLink)")
            s.add(f"tip_angle_camera@{tag}", cam, "deg", doc="from the last two markers (a chord)")
            s.add(f"tip_angle_imu_vs_camera@{tag}", abs(imu - cam), "deg", Limit.at_most(1.0, 2.0),
                  basis="sanity", doc="the two measurement systems agree")
            s.add(f"tip_angle_model@{tag}", model, "deg", doc=f"θ0 of the {p['model']} model")
    s.truth = run.truth
    s.series = {**series, "model": p["model"], "sam": p["sam"]}
    return s


def plot(series: dict, d, stem: str) -> list[str]:
    """000 Fig 9 (predicted and measured shapes) and Fig 10 (errors vs length, with Table 3)."""
    from bench.analysis.plotting import pyplot, save

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8.5, 4.2))
    for i, L in enumerate(series["lengths_m"]):
        c = f"C{i}"
        ax.plot(*g.ab_mm(series["predicted"][i]), "-", color=c, label=f"model L={L:.2f} m")
        ax.plot(*g.ab_mm(series["measured"][i]), "o", color=c, ms=4, mfc="none",
                label=f"measured L={L:.2f} m")
        if series.get("measured_centreline"):  # the curve scored (older series: markers only)
            ax.plot(*g.ab_mm(series["measured_centreline"][i]), ":", color=c, lw=1)
    # a 0.75 m robot sags ~0.1 m: drawn to scale it is a line; the sag is drawn k times larger (said
    # on the axis), so that the shapes and their errors can be seen
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    k = max(1, round(0.4 * (x1 - x0) / max(y1 - y0, 1e-9)))
    ax.set_aspect(k)
    ax.set_xlabel("x along the base axis (mm)")
    ax.set_ylabel("y up (mm)" + (f", drawn ×{k}" if k > 1 else ""))
    ax.set_title(f"Predicted ({series.get('model', 'paper')} model) and measured shapes (000 Fig 9)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)  # no curve hidden
    files = [save(fig, d, stem + "-fig9.png")]
    L = np.asarray(series["lengths_m"])
    ee = np.array([e["EE_d"] for e in series["errors"]])
    ae = np.array([e["AE_d"] for e in series["errors"]])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.8))
    a1.plot(L, ee * 1000, "o-", color="C0", label="EE_d")
    a1.plot(L, ae * 1000, "s-", color="C1", label="AE_d")
    tl = np.array(sorted(TABLE3))
    a1.plot(tl, [TABLE3[x][0] * 1000 for x in tl], "o", color="C0", mfc="none", ms=8, ls=":",
            label="EE_d paper (Table 3)")
    a1.plot(tl, [TABLE3[x][2] * 1000 for x in tl], "s", color="C1", mfc="none", ms=8, ls=":",
            label="AE_d paper (Table 3)")
    a1.set_xlabel("robot length (m)")
    a1.set_ylabel("error (mm)")
    a1.set_title("(a) absolute errors")
    a1.legend(fontsize=7)
    a2.plot(L, ee / L * 100, "o-", label="EE_L (÷L)")
    a2.plot(L, ae / L * 100, "s-", label="AE_L (÷L)")
    a2.plot(L, ee / 0.75 * 100, "o--", label="EE_L (÷0.75 m)")
    a2.plot(L, ae / 0.75 * 100, "s--", label="AE_L (÷0.75 m)")
    a2.plot(tl, [TABLE3[x][1] for x in tl], "o", color="k", mfc="none", ms=8, ls=":",
            label="EE_L paper (Table 3)")
    a2.plot(tl, [TABLE3[x][3] for x in tl], "s", color="k", mfc="none", ms=8, ls=":",
            label="AE_L paper (Table 3)")
    a2.set_xlabel("robot length (m)")
    a2.set_ylabel("relative error (%)")
    a2.set_title("(b) relative errors")
    a2.legend(fontsize=7)
    files.append(save(fig, d, stem + "-fig10.png"))
    return files


def table3(s: dict) -> list[str]:
    return g.paper_table(s, "Table 3", [("", "with SAM")])


#: Table 3 as the report compares it: both metrics; the "%" columns through their absolute values; the
#: 0.20 m row sets the offset metric's offset; the abstract's 5.65 % contradicts the paper's tables
PUBLISHED = {**published_rows(TABLE3, "", "000 Table 3", {"EE_d_reg@0.20m": g.BC_OFFSET}, {"sam": True}),
             "AE_L_max": Published(5.65, "000 abstract", 0.005, inconsistent=g.AE_L_MAX_NOTE,
                                   reading="the largest AE_d / L over the lengths, ideal registration")}

EXPERIMENT = Experiment(
    name=NAME, title="Shape vs length with SAM, no end load (000 §5.2, Table 3, Fig 9–10)", paper="000",
    fixture="gccr", params=ShapeParams, plan=plan, analyse=analyse, validate=validate,
    headline=("AE_L_max", "EE_L@0.75m", "AE_L@0.75m"), plots=(plot,), tables=(table3,), fits=(g.FIT,),
    published=PUBLISHED, model_shapes=g.model_shapes)
