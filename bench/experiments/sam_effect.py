"""sam-effect — paper 000 §5.3, Table 4 (and 000 Fig 11).

At 0.75 m, no end load, the robot is extended from L0 once with the SAM
engaged and once disengaged. Each shape is scored against the static model of
the same state; the compensation distance is the tip sag without SAM minus
with SAM: CD_p from the model (`models.gccr.compensation_distance_m`), CD_e
from the measurements (Table 4: 0.097 m [12.91 %] and 0.069 m [9.27 %]).
The measured shape scored is the vision centreline through the markers
(`shape_vs_length.score_shapes` → `_gccr.measured_centreline`); the tip sag is
the tip marker itself (the centreline passes through it).

Where the backend knows the truth (the simulated bench) the report adds a diagnostic
(`friction_diagnostic`, plot ``sam-effect-friction.png``): the plant's rod–disk friction and
sliding along the robot after growth, with and without the SAM — why the SAM holds back part of
the sag — from the truth snapshots the plan asks for (`RecordTruth`).
The comparison with Table 4 is the descriptor's ``published`` table (only beside the paper's
robot): both shape metrics (ideal, and a rigid registration offset, `shape_vs_length`), the "%"
columns through their absolute values, and on the simulated bench the rows the plant is tuned to
(CD_e, EE_d without SAM) marked "by construction" (docs/paper-consistency.md).
"""

from __future__ import annotations

import dataclasses
import math

from bench.analysis.score import Limit, Scores
from bench.experiments import _gccr as g
from bench.experiments._common import RunLog
from bench.experiments._descriptor import Experiment, Published, param
from bench.experiments.shape_vs_length import published_rows, score_shapes
from bench.running.plan import Checkpoint, Home, Mark, RecordTruth

NAME = "sam-effect"
L_NORM = 0.75  # the paper's prototype's longest length: Table 4's "%" normaliser (the published rows)
TABLE4 = {True: {0.75: (0.021, 2.71, 0.042, 5.56)}, False: {0.75: (0.023, 3.03, 0.051, 6.82)}}
CD_P, CD_E = 0.097, 0.069  # m
#: the plausible EI of 000's rods (docs/errata.md#000-table-2), N m²
EI_PLAUSIBLE = (0.19, 0.46)
READING_CD_E = ("the measured tip sag without SAM − with SAM at 0.75 m, each grown unloaded from L0 "
                "(000 §5.3), ideal registration (a common offset cancels)")
#: eq 4's two readings (docs/errata.md#000-eq-4): the scoring model's and the simulated plant's
READING_EQ4_PRINTED = ("eq 4 as printed, Δl_s = (L² − L0²)/3 in metres: F_c = 7.63 N at 0.75 m (the scoring "
                       "model's reading)")
READING_EQ4_CABLE = ("eq 4 as the built-in cable's length change (eq 23): F_c = 20.8 N at 0.75 m (the "
                     "simulated "
                     "plant's reading: 0.871 m of cable per m of growth, 21.2 N with its 5 mm pre-extension)")
CD_PL, CD_EL = 12.91, 9.27  # %


class SamEffectParams(g.GccrRigParams):
    paper_checks: bool = param(doc="at the paper's condition (0.75 m): also compare with the published "
                                   "numbers (default: only when the robot is the paper's prototype)",
                               robot=g.is_paper_robot)
    length_m: float = param(doc="the robot length of Table 4 (default: the robot's longest)",
                            robot="gccr.length_max_m")
    exact_with_guided_end: bool = param(doc='model = "exact": add the guided end\'s weight to the end load')
    model: str = param(choices=g.MODELS, doc="scoring model: paper (eq 8–21) or exact (elastica)")
    ae_limit_pct: float = param(min=0.0, doc="AE_L pass band (marginal +2)")
    ee_limit_pct: float = param(min=0.0, doc="EE_L pass band (marginal +2)")
    registration_offset_mm: list[float] = param([12.0, 0.0], doc="the offset metric's rigid camera–robot "
                                                "registration offset (along the base axis, up), mm")


def validate(p: SamEffectParams) -> None:
    g.check_lengths(NAME, [p["length_m"]], p)


def plan(p: dict, info):
    yield Mark("experiment", name=NAME)
    yield Home(g.RODS)
    yield from g.hang(0.0)
    for engaged in (True, False):
        yield from g.set_length(p["l0_m"], p)
        yield from g.sam(engaged)
        yield from g.set_length(p["length_m"], p)
        yield from g.shape(p, "shape", length_m=p["length_m"], sam=engaged, load_n=0.0)
        yield RecordTruth("after growth", {"length_m": p["length_m"], "sam": engaged})  # the diagnostic
        yield Checkpoint("sam" if engaged else "no sam")
    yield from g.set_length(p["l0_m"], p)
    yield from g.sam(True)


def analyse(run: RunLog) -> Scores:
    from models.gccr import compensation_distance_m, spring_force_n

    p = run.params
    L = p["length_m"]
    s = Scores(NAME)
    series = {}
    for engaged, suffix in ((True, "_sam"), (False, "_nosam")):
        series[suffix[1:]] = score_shapes(s, run, [L], engaged, p["model"], suffix=suffix,
                                          ae_lim=p["ae_limit_pct"], ee_lim=p["ee_limit_pct"])
    params = g.gccr_params(run)
    cd_p = compensation_distance_m(L, params, model=p["model"])
    sag_sam = g.tip_sag_m(run.markers_with("shape", length_m=L, sam=True))
    sag_nosam = g.tip_sag_m(run.markers_with("shape", length_m=L, sam=False))
    cd_e = sag_nosam - sag_sam
    l_norm = g.norm_length_m(run)   # Table 4's "%" normaliser: the robot's longest length
    u = g.u_difference(p["position_uncertainty_mm"])
    unote = f"run: camera position ±{p['position_uncertainty_mm']:g} mm (position_uncertainty_mm), two tips"
    # CD_p is the model's number: its uncertainty is the model's EI, a calibration parameter with the
    # plausible range 0.19–0.46 N m² (docs/errata.md#000-table-2), taken as uniform
    ei_lo, ei_hi = EI_PLAUSIBLE
    for dls, name, reading in (("printed", "CD_p", READING_EQ4_PRINTED),
                               ("cable", "CD_p_cable", READING_EQ4_CABLE)):
        q = dataclasses.replace(params, sam_dls=dls)
        v = compensation_distance_m(L, q, model=p["model"])
        ends = [compensation_distance_m(L, dataclasses.replace(q, ei_nm2=e), model=p["model"])
                for e in (ei_lo, ei_hi)]
        u_m = abs(ends[1] - ends[0]) / math.sqrt(12.0) * 1000
        note = f"model: EI uniform on the plausible {ei_lo:g}–{ei_hi:g} N m² ({p['model']} shape)"
        s.add(name, v * 1000, "mm", doc=f"model: tip sag without SAM − with SAM (eq 4 {dls})", u_run=u_m,
              u_note=note, reading=reading)
        if dls == "printed":
            s.add("CD_pL", v / l_norm * 100, "%", doc=f"CD_p / {l_norm:g} m", u_run=u_m / l_norm / 10,
                  u_note=note, reading=reading)
        s.add(f"spring_force_{dls}@{L:.2f}m", float(spring_force_n(L, q)), "N",
              doc=f"model SAM spring force F_c = k_s Δl_s, eq 4 {dls}")
    s.add("CD_e", cd_e * 1000, "mm", Limit.at_least(0.0), basis="sanity",
          doc="measured: tip sag without SAM − with SAM (the SAM must reduce the sag)", u_run=u, u_note=unote)
    s.add("CD_eL", cd_e / l_norm * 100, "%", doc=f"CD_e / {l_norm:g} m", u_run=u / l_norm / 10, u_note=unote)
    s.add("CD_e_minus_CD_p", (cd_e - cd_p) * 1000, "mm", doc="measured − predicted compensation")
    s.truth = run.truth
    s.series = {**series, "cd_p_m": cd_p, "cd_e_m": cd_e, "length_m": L}
    state = friction_diagnostic(run, L)
    if state:
        s.series["friction_state"] = state
    return s


def friction_diagnostic(run: RunLog, length_m: float) -> dict:
    """The plant's rod–disk friction along the robot when each shape was measured, with and without
    the SAM (why the SAM holds back part of the sag): the truth snapshots the plan asked the backend
    for (`RecordTruth` "after growth"; the simulated GCCR plant records its `friction_state`). {} when
    the backend had none (a real bench)."""
    out = {}
    for engaged, key in ((True, "sam"), (False, "nosam")):
        snaps = run.truth_snapshots("after growth", length_m=length_m, sam=engaged)
        diag = (snaps[-1].get("diagnostics") or {}) if snaps else {}
        if "friction_state" not in diag:
            return {}
        out[key] = {**diag["friction_state"], "tip_sag_m": diag["tip_sag_m"]}
    return out


#: per SAM state: marker, line style and marker size, so coinciding curves stay visible
SAM_MARKS = {"sam": ("o", "-", 7), "nosam": ("x", "--", 5)}


def plot(series: dict, d, stem: str) -> list[str]:
    """000 Fig 11: the shapes with and without the SAM (and, in simulation, the plant's friction)."""
    import numpy as np

    from bench.analysis.plotting import pyplot, save

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    meas = {}
    for key, c, lab in g.SAM_STYLES:
        s = series[key]
        mk, ls, ms = SAM_MARKS[key]
        ax.plot(*g.ab_mm(s["predicted"][0]), ls, color=c, lw=2.2 if key == "sam" else 1.2,
                label=f"model {lab}")
        meas[key] = np.column_stack(g.ab_mm(s["measured"][0]))
        ax.plot(*g.ab_mm(s["measured"][0]), mk, color=c, ms=ms, mfc="none", label=f"measured {lab}")
        if s.get("measured_centreline"):
            ax.plot(*g.ab_mm(s["measured_centreline"][0]), ":", color=c, lw=1)
    a, b = meas.get("sam"), meas.get("nosam")
    if a is not None and b is not None and a.shape == b.shape and len(a):
        gap = float(np.max(np.linalg.norm(a - b, axis=1)))
        if gap < 1.0:
            ax.text(0.02, 0.03, f"measured shapes coincide (largest gap {gap:.2f} mm)",
                    transform=ax.transAxes, fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel("x along the base axis (mm)")
    ax.set_ylabel("y up (mm)")
    ax.set_title(f"SAM effect at {series['length_m']:.2f} m: CD_p = {series['cd_p_m'] * 1000:.1f} mm, "
                 f"CD_e = {series['cd_e_m'] * 1000:.1f} mm (000 Fig 11)", fontsize=9)
    ax.legend(fontsize=8)
    files = [save(fig, d, stem + ".png")]
    if series.get("friction_state"):  # the simulated plant's rod–disk contacts
        files.append(plot_friction_state(series["friction_state"], d, stem))
    return files


def plot_friction_state(state: dict, d, stem: str) -> str:
    """Sliding and friction state along the robot after growth, with / without the SAM."""
    import numpy as np

    from bench.analysis.plotting import pyplot, save

    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
    for col, (key, _, lab) in enumerate(g.SAM_STYLES):
        st = state[key]
        s = np.asarray(st["s_m"]) * 1000
        for i, (c, rod) in enumerate(zip(("C0", "C1", "C2"), ("rod 1 (y = +r/2)", "rod 2 (y = −r)",
                                                               "rod 3 (y = +r/2)"))):
            axes[0, col].plot(s, st["utilisation"][i], color=c, ls="-" if i != 2 else "--", label=rod)
            axes[1, col].plot(s, st["slip_permille"][i], color=c, ls="-" if i != 2 else "--", label=rod)
        for y in (1.0, -1.0):
            axes[0, col].axhline(y, color="k", lw=0.6, ls=":")
        axes[0, col].axhline(st["static_ratio"], color="k", lw=0.6, ls="--")
        axes[0, col].axhline(-st["static_ratio"], color="k", lw=0.6, ls="--")
        mode = "disks ride on the rods" if st["rides"] else "rods slide through the disks"
        axes[0, col].set_title(f"{lab}: {mode}; tip sag {st['tip_sag_m'] * 1000:.1f} mm", fontsize=9)
        axes[0, col].set_ylabel("SAM friction / kinetic limit")
        axes[1, col].set_ylabel("slid strain of the rod (‰)")
        axes[1, col].set_xlabel("arc length from the base (mm)")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Simulated plant after growth: rod–disk friction (±1 kinetic, dashed: static limit) "
                 "and sliding along the robot", fontsize=9)
    return save(fig, d, stem + "-friction.png")


def table4(s: dict) -> list[str]:
    return g.paper_table(s, "Table 4", [("_sam", "with SAM"), ("_nosam", "no SAM")])


_AT_075 = {"length_m": 0.75}
#: Table 4 as the report compares it (see the module docstring)
PUBLISHED = {
    **published_rows(TABLE4[True], "_sam", "000 Table 4", condition=_AT_075),
    **published_rows(TABLE4[False], "_nosam", "000 Table 4", {"EE_d@0.75m_nosam": g.BC_TIP_MASS,
                                                             "EE_d_reg@0.75m_nosam": g.BC_TIP_MASS},
                     condition=_AT_075),
    "CD_p": Published(CD_P * 1000, "000 Table 4", 0.5, condition=_AT_075),
    "CD_p_cable": Published(CD_P * 1000, "000 Table 4", 0.5, condition=_AT_075),
    "CD_pL": Published(CD_P / L_NORM * 100, "000 Table 4", 0.5 / 7.5, note=g.pct_note(CD_P, CD_PL),
                       condition=_AT_075),
    "CD_e": Published(CD_E * 1000, "000 Table 4", 0.5, by_construction=g.BC_CD_E, condition=_AT_075,
                      check=True, reading=READING_CD_E),
    "CD_eL": Published(CD_E / L_NORM * 100, "000 Table 4", 0.5 / 7.5, note=g.pct_note(CD_E, CD_EL),
                       reading=READING_CD_E + ", over 0.75 m",
                       by_construction=g.BC_CD_E, condition=_AT_075),
}

EXPERIMENT = Experiment(
    name=NAME, title="Effect of the SAM at 0.75 m (000 §5.3, Table 4)", paper="000", fixture="gccr",
    params=SamEffectParams, plan=plan, analyse=analyse, validate=validate,
    headline=("CD_p", "CD_e", "AE_L@0.75m_sam", "AE_L@0.75m_nosam"), plots=(plot,), tables=(table4,),
    fits=(g.FIT,), demo_fit=("gccr", ("ei",)), published=PUBLISHED)
