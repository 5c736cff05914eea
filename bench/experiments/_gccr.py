"""Plan pieces and log helpers shared by the GCCR experiments (paper 000).

The GCCR rig: the three rod actuators rod_1..rod_3 set the robot length
(rod position = L − L0, straight: all three equal), the tip load is hung by
the operator (simulation: ``hang_load``), the SAM is engaged/disengaged by the
operator (``sam``), and the shape is measured by the camera from the marker
dots (robot frame: x along the base axis, y up). The model frame of
`models.gccr` is (a, b) = (sag along gravity, position along the base axis).
"""

from __future__ import annotations

import math

import numpy as np

from bench.analysis.predictions import robot_lengths  # noqa: F401 - the experiments read g.robot_lengths
from bench.experiments._descriptor import FitModel, FitParameter, Params, param
from bench.running.actions import EngageSam, HangLoad
from bench.running.plan import CaptureImage, Mark, Move, MoveMany, Prompt, Wait
from common.errors import ConfigError

RODS = ("rod_1", "rod_2", "rod_3")
#: the scoring models of the GCCR experiments: 000 eq 8–21 or the distributed-weight elastica
MODELS = ("paper", "exact")


def norm_length_m(run) -> float:
    """The "%" normaliser of Table 3/4 (docs/errata.md#000-tables-3-and-4): the robot's longest
    length (0.75 m on the paper's prototype), from the log's robot description."""
    return float(run.model_params("gccr").get("length_max_m", 0.75))


def paper_robot_run(run) -> bool:
    """The run's GCCR (the robot description the log recorded, not a re-scoring's fitted values) is
    the paper's prototype: its numbers may be set beside the paper's."""
    return is_paper_robot({"gccr": run.model_params_raw.get("gccr") or {}})


def paper_of(run, value):
    """`value` (a paper's number) when the run's robot is the paper's prototype, else None."""
    return value if paper_robot_run(run) else None


def is_paper_robot(robot) -> bool:
    """The bench's GCCR is the paper's prototype (every value of models/params/gccr.toml): only
    then are its measurements compared with the paper's published numbers."""
    from models.robot import is_prototype

    return is_prototype(robot, "gccr")


class GccrRigParams(Params):
    """The parameters every GCCR experiment has: the rig's motion and its camera measurement.
    Those of the robot itself come from the bench's robot description ([robot.gccr]) unless given."""

    l0_m: float = param(min=0.0, min_exclusive=True, doc="minimum length (rods at 0 mm)",
                        robot="gccr.length_min_m")
    rod_speed_mm_s: float = param(doc="rod actuator speed")
    settle_s: float = param(doc="wait after each change before measuring")
    frames: int = param(doc="camera frames averaged per shape")
    marker_offset_mm: float = param(doc="marker dots on the robot's surface: its radius toward the camera",
                                    robot=lambda r: r["gccr"]["outer_diameter_m"] * 500.0)
    guided_end_mass_kg: float = param(min=0.0, doc="weighed guided end (end plate, rod/cable ends): "
                                                   "the fits add its weight", robot="gccr.guided_end_mass_kg")
    position_uncertainty_mm: float = param(0.2, min=0.0, doc="standard uncertainty of one camera-measured "
                                           "position (the camera's calibration; on the simulated bench it "
                                           "covers the spread over seeds): the run's uncertainty of every "
                                           "shape figure")


def check_lengths(name: str, lengths, p) -> None:
    """Every length at least the minimum length L0."""
    for L in lengths:
        if not p["l0_m"] <= L:
            raise ConfigError(f"{name}: length {L} m is below the minimum length l0_m = {p['l0_m']} m")


def set_length(length_m: float, p: dict):
    """Move the three rods together to length `length_m` (straight robot)."""
    pos = (length_m - p["l0_m"]) * 1000.0
    yield MoveMany(tuple(Move(r, pos, p["rod_speed_mm_s"]) for r in RODS))
    yield Mark("length", length_m=length_m)


def hang(load_n: float):
    """The operator hangs `load_n` (total) on the tip."""
    yield Prompt(HangLoad(load_n))
    yield Mark("tip_load", load_n=float(load_n))


def sam(engaged: bool):
    """The operator engages (or disengages) the SAM."""
    yield Prompt(EngageSam(engaged))
    yield Mark("sam", engaged=bool(engaged))


def shape(p: dict, label: str, **tags):
    """Let the robot settle, then measure its shape."""
    yield Wait(p["settle_s"])
    yield CaptureImage(label=label, tags=tags, plane_offset_mm=p["marker_offset_mm"], frames=p["frames"])


def ab_m(robot_mm: np.ndarray) -> np.ndarray:
    """Robot-frame points (mm, x along the base axis, y up) → model (a, b) in m."""
    r = np.asarray(robot_mm, float).reshape(-1, 2)
    return np.column_stack([-r[:, 1], r[:, 0]]) / 1000.0


def measured_shape(recs, include_base: bool = True) -> np.ndarray:
    """Mean (a, b) shape (m) of one or more frames of the same condition, base → tip.

    Frames with a different marker count than the first are left out; the clamped
    base (0, 0) is prepended when `include_base` (it is a known point of the robot).
    """
    if not recs:
        return np.zeros((0, 2))
    n = len(recs[0].robot_mm)
    pts = np.mean([ab_m(r.robot_mm) for r in recs if len(r.robot_mm) == n], axis=0)
    if include_base and len(pts) and np.hypot(*pts[0]) > 1e-4:
        pts = np.vstack([[0.0, 0.0], pts])
    return pts


def measured_centreline(recs, n: int = 101, include_base: bool = True) -> np.ndarray:
    """The measured centreline of a condition, (a, b) m, `n` points base → tip.

    The ordered marker points of `measured_shape` (mean over the frames, robot frame, base
    prepended when `include_base`) make a `vision.Centerline` (cubic spline by chord length,
    not-a-knot; linear for 2–3 points) resampled at `n` equally spaced parameters. This — not
    the chord polyline through the markers — is the measured shape the GCCR experiments
    compare with the models (`models.metrics.shape_errors`): between markers the beam is
    smooth, and chords cut inside every bend. Empty (0, 2) when fewer than 2 points.
    """
    from vision.centerline import Centerline

    pts = measured_shape(recs, include_base)
    if len(pts) < 2:
        return np.zeros((0, 2))
    robot_mm = np.column_stack([pts[:, 1], -pts[:, 0]]) * 1000.0  # (a, b) m → robot (x, y) mm
    return ab_m(Centerline(robot_mm).resample(n))


def model_shapes(run) -> dict[float, np.ndarray]:
    """{frame t_s: the scoring model's shape (robot-frame mm, base → tip)} for every measured frame
    tagged with a condition (length_m, sam, load_n): `models.gccr.paper_shape` (or `exact_shape`
    for ``model = "exact"``), as the analysis scores it — for annotated videos."""
    from models.gccr import exact_shape, paper_shape

    params = gccr_params(run)
    fn = exact_shape if run.params.get("model", "paper") == "exact" else paper_shape
    out, cache = {}, {}
    for r in run.markers:
        t = r.tags
        if not {"length_m", "sam", "load_n"} <= set(t):
            continue
        key = (float(t["length_m"]), bool(t["sam"]), float(t["load_n"]))
        if key not in cache:
            try:
                ab = fn(key[0], params, tip_load_n=key[2], sam=key[1], n_points=41).points_m
            except ValueError:
                continue
            cache[key] = np.column_stack([ab[:, 1], -ab[:, 0]]) * 1000.0  # (a, b) m → robot (x, y) mm
        out[r.frame_t_s] = cache[key]
    return out


def gccr_params(run, **replace):
    from models.gccr import load_gccr_params

    raw = run.model_params("gccr")
    raw.update(replace)
    return load_gccr_params(raw)


def tip_sag_m(recs) -> float:
    s = measured_shape(recs, include_base=False)
    return float(s[-1, 0]) if len(s) else float("nan")


def conditions(run) -> list[tuple[float, bool, float, np.ndarray]]:
    """Every measured condition of a GCCR log: (length_m, sam, load_n, mean shape (a, b) m)."""
    groups: dict[tuple, list] = {}
    for r in run.markers:
        t = r.tags
        if {"length_m", "sam", "load_n"} <= set(t):
            key = (r.label, tuple(sorted((k, v) for k, v in t.items())))
            groups.setdefault(key, []).append(r)
    out = []
    for (_, items), recs in groups.items():
        t = dict(items)
        shp = measured_shape(recs)
        if len(shp) >= 3:
            out.append((float(t["length_m"]), bool(t["sam"]), float(t["load_n"]), shp))
    return out


def paired_residuals_mm(pred_ab: np.ndarray, meas_ab: np.ndarray, length_m: float) -> np.ndarray:
    """Measured points minus the model curve at the same arc length (the measured polyline's arc
    length scaled to the robot length, base → tip), flattened, in mm."""
    d = np.r_[0.0, np.cumsum(np.hypot(*np.diff(meas_ab, axis=0).T))]
    s = d / d[-1] * length_m if d[-1] > 0 else d
    sp = np.linspace(0.0, length_m, len(pred_ab))
    a = np.interp(s, sp, pred_ab[:, 0])
    b = np.interp(s, sp, pred_ab[:, 1])
    return (np.column_stack([a, b]) - meas_ab).ravel() * 1000.0


def fit_problem(run, keys, *, shape_model: str = "exact"):
    """bench fit --model gccr: the measured shapes vs `models.gccr.exact_shape` (or paper_shape)."""
    from bench.experiments._common import nan_to_big
    from bench.experiments._descriptor import Problem
    from models.gccr import exact_shape, paper_shape

    fn = exact_shape if shape_model == "exact" else paper_shape
    conds = conditions(run)
    if not conds:
        raise ConfigError("bench fit: the log has no measured GCCR shapes")
    base = run.model_params("gccr")
    names = [k for _, k, _, _ in keys]
    # the guided end (end plate, rod and cable terminations) is a weighed property of the rig, not
    # of the paper's model: the fit adds its weight to the end load (logs without it: none)
    tip_n = float(run.params.get("guided_end_mass_kg", 0.0)) * G
    used = "all"
    if "mu" not in names and any(not c[1] for c in conds):
        # the SAM's stick-slip friction is not in the model: fit EI to the SAM-free shapes
        conds = [c for c in conds if not c[1]]
        used = "SAM disengaged only"

    def residuals(x):
        from models.gccr import load_gccr_params

        raw = dict(base)
        raw.update(dict(zip(names, map(float, x))))
        try:
            params = load_gccr_params(raw)
        except ValueError:
            return np.full(sum(2 * len(c[3]) for c in conds), 1e3)
        out = []
        for L, sam_on, load, meas in conds:
            try:
                pred = fn(L, params, tip_load_n=load + tip_n, sam=sam_on, n_points=101).points_m
                out.append(paired_residuals_mm(pred, meas, L))
            except ValueError:
                out.append(np.full(2 * len(meas), 1e3))
        return nan_to_big(np.concatenate(out))

    x0 = np.array([float(base[k]) for k in names])
    # the plant's truth has the model parameter set's spelling (one spelling per quantity)
    return Problem(residuals, x0, np.where(x0 != 0, np.abs(x0), 1.0), [run.plant_truth(k) for k in names],
                   {"conditions": len(conds), "conditions_used": used, "shape_model": shape_model,
                    "guided_end_mass_kg": tip_n / G})


FIT = FitModel("gccr", {"ei": FitParameter("gccr", "ei_nm2", 1e-3, 10.0),
                        "mu": FitParameter("gccr", "mu", 0.0, 2.0),
                        "ks": FitParameter("gccr", "spring_k_n_per_m", 0.0, 1e4)},
               fit_problem, doc="the measured shapes vs the exact elastica (or --shape-model paper)")


# ------------------------------------------------------------------ plots and tables (000)
#: the two SAM states of the paper-000 plots: series key, colour, legend text
SAM_STYLES = (("sam", "C0", "with SAM"), ("nosam", "C3", "without SAM"))


def ab_mm(points) -> tuple[np.ndarray, np.ndarray]:
    """(x along the base axis, y up) in mm from model (a, b) points in m."""
    p = np.asarray(points, float).reshape(-1, 2)
    return p[:, 1] * 1000, -p[:, 0] * 1000


def fmt(v) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    return f"{v:.4g}" if isinstance(v, (int, float)) else str(v)


def paper_table(s: dict, title: str, suffixes: list[tuple[str, str]]) -> list[str]:
    """Table 3/4 of paper 000 rebuilt from a scores dict: per length (and SAM state), paper / this run."""
    ms = {m["name"]: m for m in s["measurements"]}
    cols = [("EE_d", "mm"), ("EE_L075", "%"), ("AE_d", "mm"), ("AE_L075", "%")]
    out = [f"{title} (paper / this run; % of 0.75 m as in the paper, docs/errata.md#000-tables-3-and-4)", "",
           "| length | state | EE_d (mm) | EE_L (%) | AE_d (mm) | AE_L (%) |", "|---|---|---|---|---|---|"]
    tags = sorted({k.split("@", 1)[1] for k in ms if k.startswith("EE_d@")})
    for suf, state in suffixes:
        for tag in tags:
            if suf and not tag.endswith(suf) or not suf and "_" in tag:
                continue
            cells = []
            for c, _ in cols:
                m = ms.get(f"{c}@{tag}")
                cells.append("—" if m is None else f"{fmt(m.get('paper'))} / {fmt(m['value'])}")
            out.append(f"| {tag.split('m', 1)[0]} m | {state} | " + " | ".join(cells) + " |")
    return out


# ------------------------------------------------------------------ readings of 000 and uncertainties
# The computations behind docs/paper-consistency.md and docs/errata.md#000-stiffness
# (tests/sim/test_plant_gccr.py recomputes the numbers quoted there). The readings name what a
# comparison with the paper assumes where 000's text is ambiguous; the paper is called
# inconsistent only where its own numbers contradict each other (AE_L_MAX_NOTE).

G = 9.81
L_NORM = 0.75  # the Table 3/4 "%" normaliser (docs/errata.md#000-tables-3-and-4)
DOC = "docs/paper-consistency.md"

#: eq 22's ΔX under the two readings (models.gccr.DX_READINGS), as the report names them
READING_TOTAL = ("ΔX = the total tip deflection of the loaded robot (eq 22 reading 'total', the one under "
                 "which 000 is self-consistent: its nominal EI gives 1.71–1.89 N/m without SAM)")
READING_INCREMENT = ("ΔX = the increment due to the load (eq 22 reading 'increment': then no EI reaches "
                     "000's 1.77 N/m, every gravity-loaded beam gives ≥ 3.14 N/m)")
PROTOCOL_FIG12 = "Fig 12 protocol: 0.5 N carried from Sta.(0.5 N, 0.2 m) while the robot grows"
PROTOCOL_FIG13 = "Fig 13 protocol: grown unloaded to 0.75 m, then loaded 0 → 0.5 N"
PROTOCOL_BENCH = "bench protocol: grown unloaded, loaded and unloaded at each length"
#: the shape-error metrics (000 §5.2 does not say how the camera was registered to the robot)
METRIC_IDEAL = "ideal registration (the bench's own camera–robot registration)"
METRIC_OFFSET = ("rigid registration offset {o} mm (along the base axis, up) added to the measured shape: "
                 "000's setup offset, read from Table 3 at 0.20 m")
#: why a published number is no evidence on the simulated bench (docs/paper-consistency.md#calibration)
BC_TIP_MASS = "the plant's guided-end mass (7 g) is tuned so its no-SAM tip is where Table 4 has it"
BC_CD_E = "the plant's rod–disk friction share η is tuned to Table 4's CD_e"
BC_GAPS = ("the plant's contact readings (μ_s/μ, ε_p, ε_p2, share_2, f_res) are tuned to Fig 13's "
           "hysteresis gaps")
BC_OFFSET = "the registration offset of this metric is read from this row"
#: the one genuine contradiction a report row of 000 meets (docs/paper-consistency.md#1)
AE_L_MAX_NOTE = ("the maximum error ratio is 5.65 % in the abstract, 5.57 % (5.56 %) in Tables 3 (4) and "
                 f"6.82 % in the conclusion ({DOC})")


def pct_note(abs_m: float, pct: float) -> str:
    """The note of a Table 3/4 "%" cell: compared through its absolute value (abs / 0.75 m), and,
    when the printed "%" is not that within the print rounding, the misprint."""
    want = abs_m / L_NORM * 100
    if percent_matches(abs_m, pct, L_NORM):
        return f"compared as {abs_m * 1000:g} mm / 0.75 m = {want:.2f} % (printed {pct} %)"
    return (f"misprint: printed {pct} %, but {abs_m * 1000:g} mm / 0.75 m = {want:.2f} %; compared "
            f"through the absolute value")


def at_paper_condition(value: float, paper: float) -> bool:
    """The run is at the condition the paper measured (e.g. 0.75 m, 0.5 N) within 1e-9."""
    return abs(float(value) - float(paper)) < 1e-9


def kr_secant_nosam(ei_nm2: float, length_m: float = 0.75, xi_kg_per_m: float = 0.17,
                    load_n: float = 0.5, reading: str = "increment", tip_mass_kg: float = 0.0) -> float:
    """k_r = F_cp/ΔX (000 eq 22) of a gravity-loaded cantilever (exact elastica, no SAM), ΔX under
    `reading`: "increment" (from the unloaded to the loaded shape) or "total" (the loaded
    robot's tip deflection below the base axis)."""
    from models.elastica import solve_cantilever

    w, tip = xi_kg_per_m * G, tip_mass_kg * G
    a1 = -solve_cantilever(length_m, ei_nm2, weight_n_per_m=w, tip_force_n=(0.0, -load_n - tip)).y_m[-1]
    if reading == "total":
        return load_n / a1
    a0 = -solve_cantilever(length_m, ei_nm2, weight_n_per_m=w, tip_force_n=(0.0, -tip)).y_m[-1]
    return load_n / (a1 - a0)


def kr_secant_minimum(length_m: float = 0.75, xi_kg_per_m: float = 0.17,
                      load_n: float = 0.5) -> tuple[float, float]:
    """(k_min N/m, EI at the minimum N m²) under the increment reading: the smallest secant stiffness
    any EI gives (a stiff beam has k = 3EI/L³, a soft one hangs along gravity and hardly moves
    further: k has a minimum)."""
    from scipy.optimize import minimize_scalar

    f = lambda x: kr_secant_nosam(math.exp(x), length_m, xi_kg_per_m, load_n)  # noqa: E731
    grid = np.linspace(math.log(0.02), math.log(20.0), 13)
    i = int(np.argmin([f(x) for x in grid]))
    r = minimize_scalar(f, bracket=(grid[max(i - 1, 0)], grid[i], grid[min(i + 1, len(grid) - 1)]),
                        options={"xtol": 1e-6})
    return float(r.fun), float(math.exp(r.x))


def ei_for_total_kr(k_n_m: float = 1.77, length_m: float = 0.75, tip_mass_kg: float = 0.0,
                    model: str = "exact") -> float:
    """The EI (N m²) whose k_r under the total reading is `k_n_m` at `length_m`, 0.5 N, no SAM:
    the exact elastica (with a guided end of `tip_mass_kg`) or 000's own model (P = ΞgL/2 + F)."""
    import dataclasses

    from scipy.optimize import brentq

    from models.gccr import kr_of_reading, load_gccr_params

    base = load_gccr_params()

    def k(ei: float) -> float:
        if model == "exact":
            return kr_secant_nosam(ei, length_m, reading="total", tip_mass_kg=tip_mass_kg)
        return kr_of_reading(length_m, dataclasses.replace(base, ei_nm2=ei), reading="total", model="paper",
                             sam=False, extra_tip_load_n=tip_mass_kg * G)

    return float(brentq(lambda ei: k(ei) - k_n_m, 0.05, 5.0, xtol=1e-6))


def percent_matches(abs_m: float, pct: float, norm_m: float, abs_step_m: float = 0.001,
                    pct_step: float = 0.01) -> bool:
    """True when a printed relative error `pct` (%) can be the printed absolute error `abs_m`
    over `norm_m`, given the print rounding (half a step of each)."""
    lo = (abs_m - abs_step_m / 2) / norm_m * 100
    hi = (abs_m + abs_step_m / 2) / norm_m * 100
    return lo - pct_step / 2 <= pct <= hi + pct_step / 2


def table4_common_offset_mm(ee_n: float = 23.0, ee_s: float = 21.0, cd_p: float = 97.0, cd_e: float = 69.0,
                            db_s: float = 0.0, db_n: float = 0.0) -> tuple[float, float]:
    """Table 4 with a common registration offset o along the base axis (mm): the tip errors along
    gravity obey Δa_n − Δa_s = CD_e − CD_p (Δa = measured − model sag, the offset cancels), the
    base-axis errors are db + o (db: the beams' own base-axis tip errors). Returns (o, Δa_s):
    the smallest |o| ≥ 0 for which both printed EE_d hold exactly, and the SAM tip's sag error
    then (o = 0 is possible only when the beams themselves are ≥ 16.9 mm off along the base axis)."""
    from scipy.optimize import brentq

    d = cd_e - cd_p

    def mismatch(o: float) -> float:
        # Δa_s from |e_s| = EE_s (the larger root), then |e_n| − EE_n
        bs, bn = db_s + o, db_n + o
        if bs * bs > ee_s * ee_s:
            return float("nan")
        a_s = math.sqrt(ee_s * ee_s - bs * bs)
        return math.hypot(a_s + d, bn) - ee_n

    grid = np.linspace(0.0, ee_s, 2101)
    vals = np.array([mismatch(o) for o in grid])
    both = np.isfinite(vals[:-1]) & np.isfinite(vals[1:])
    sign = np.where(both & (np.sign(vals[:-1]) != np.sign(vals[1:])))[0]
    if not len(sign):
        return float("nan"), float("nan")
    i = int(sign[0])
    o = float(brentq(mismatch, grid[i], grid[i + 1], xtol=1e-9))
    return o, math.sqrt(ee_s ** 2 - (db_s + o) ** 2)


# ------------------------------------------------------------------ uncertainty of camera-measured figures
def u_difference(u_pos_mm: float) -> float:
    """Standard uncertainty (mm) of the difference of two camera-measured positions."""
    return math.sqrt(2.0) * u_pos_mm


def u_ratio(k: float, dx_mm: float, u_dx_mm: float) -> float:
    """Standard uncertainty of k = F/ΔX from that of ΔX (the load is a weighed mass: exact)."""
    return abs(k) * u_dx_mm / abs(dx_mm) if dx_mm else float("nan")


def u_enhancement_pct(k1: float, u1: float, k2: float, u2: float) -> float:
    """Standard uncertainty (percentage points) of (k1/k2 − 1)·100."""
    if not (k1 and k2):
        return float("nan")
    return abs(k1 / k2) * math.hypot(u1 / k1, u2 / k2) * 100.0
