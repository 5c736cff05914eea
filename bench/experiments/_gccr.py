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

from bench.experiments._descriptor import FitModel, FitParameter, Params, param
from bench.running.actions import EngageSam, HangLoad
from bench.running.plan import CaptureImage, Mark, Move, MoveMany, Prompt, Wait
from common.errors import ConfigError

RODS = ("rod_1", "rod_2", "rod_3")
#: the scoring models of the GCCR experiments: 000 eq 8–21 or the distributed-weight elastica
MODELS = ("paper", "exact")


#: the lengths the paper measured (000 Table 3, Fig 12) on its 0.20–0.75 m prototype
PAPER_LENGTHS_M = (0.20, 0.35, 0.45, 0.60, 0.75)


def robot_lengths(robot) -> list[float]:
    """The paper's measured lengths (Table 3) placed on the robot's own length range: the same
    fractions of [length_min_m, length_max_m] as on the prototype's [0.20, 0.75] m (for the
    prototype: Table 3's lengths)."""
    r = robot["gccr"]
    lo, hi = PAPER_LENGTHS_M[0], PAPER_LENGTHS_M[-1]
    return [round(r["length_min_m"] + (L - lo) / (hi - lo) * (r["length_max_m"] - r["length_min_m"]), 6)
            for L in PAPER_LENGTHS_M]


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
    from bench.experiments._common import nan_to_big, truth_of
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

    truth_keys = {"ei_nm2": ("ei_nm2", "EI_nm2", "ei"), "mu": ("mu", "mu_sam", "sam_mu"),
                  "spring_k_n_m": ("spring_k_n_m", "k_s_n_m", "k_s")}
    x0 = np.array([float(base[k]) for k in names])
    return Problem(residuals, x0, np.where(x0 != 0, np.abs(x0), 1.0),
                   [truth_of(run.truth, *truth_keys.get(k, (k,))) for k in names],
                   {"conditions": len(conds), "conditions_used": used, "shape_model": shape_model,
                    "guided_end_mass_kg": tip_n / G})


FIT = FitModel("gccr", {"ei": FitParameter("gccr", "ei_nm2", 1e-3, 10.0),
                        "mu": FitParameter("gccr", "mu", 0.0, 2.0),
                        "ks": FitParameter("gccr", "spring_k_n_m", 0.0, 1e4)},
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


# ------------------------------------------------------------------ paper consistency (000)
# The computations behind docs/paper-consistency.md (tests/sim/test_plant_gccr.py recomputes
# the numbers quoted there). Rows whose published numbers contradict each other are marked
# `paper_consistent=False` in the experiments' measurement declarations.

G = 9.81
L_NORM = 0.75  # the Table 3/4 "%" normaliser (docs/errata.md#000-tables-3-and-4)
#: k_r (eq 22) without SAM at 0.75 m, 0.5 N: the minimum over every EI (kr_secant_minimum), N/m
KR_MIN_N_M = 3.14
#: ae_bound_mm(L, EE_d of the table, sam): the largest AE_d (mm) the table's EE_d allows
AE_BOUND_MM = {(0.20, True): 4.3, (0.35, True): 4.1, (0.45, True): 4.5, (0.60, True): 10.7,
               (0.75, True): 28.6, (0.75, False): 20.9}
DOC = "docs/paper-consistency.md"
#: Table 4: the base-axis tip error one tip needs (table4_horizontal_needed_mm) and the most a
#: cantilever allows (horizontal_bound_mm, with SAM / without), mm
HORIZ_NEEDED_MM, HORIZ_BOUND_MM = 16.9, {True: 3.6, False: 6.4}
EE_SAM_NOTE = (f"with EE_d 23 mm without SAM and CD_p − CD_e = 28 mm, a tip would be ≥ {HORIZ_NEEDED_MM} mm "
               f"off along the base axis; a cantilever's is ≤ {HORIZ_BOUND_MM[True]} mm ({DOC})")
KR_NOSAM_NOTE = f"1.77 N/m < {KR_MIN_N_M} N/m, the least k_r any EI gives with Ξ = 0.17 kg/m ({DOC})"
KR_SAM_NOTE = f"3.18 N/m = 1.796 × the impossible 1.77 N/m ({DOC})"


def ae_note(length_m: float, sam: bool, ae_m: float, ee_m: float) -> str | None:
    """The paper-inconsistency note of a printed AE_d, None when the table's EE_d allows it."""
    b = AE_BOUND_MM.get((round(length_m, 2), bool(sam)))
    if b is None or ae_m * 1000 <= b:
        return None
    return f"AE_d {ae_m * 1000:.0f} mm > {b} mm, the most any beam gives at EE_d {ee_m * 1000:.0f} mm ({DOC})"


def pct_note(abs_m: float, pct: float) -> str | None:
    """The paper-inconsistency note of a printed "%" that is neither the absolute error / 0.75 m
    nor / L, None when it is abs / 0.75 m within the print rounding."""
    if percent_matches(abs_m, pct, L_NORM):
        return None
    return f"{pct} % ≠ {abs_m} m / 0.75 m = {abs_m / L_NORM * 100:.2f} % ({DOC})"


def at_paper_condition(value: float, paper: float) -> bool:
    """The run is at the condition the paper measured (e.g. 0.75 m, 0.5 N) within 1e-9."""
    return abs(float(value) - float(paper)) < 1e-9


def add_paper_check(s, name: str, value: float, paper: float, tol_pct: float = 25.0) -> None:
    """``NAME_vs_paper`` = |value − paper| / |paper| in %, limited to `tol_pct` (marginal 2×), basis
    "paper": the experiment's verdict then compares with the published number, not only a sign."""
    from bench.analysis.score import Limit

    err = abs(value - paper) / abs(paper) * 100.0 if paper and np.isfinite(value) else float("nan")
    s.add(f"{name}_vs_paper", err, "%", Limit.at_most(tol_pct, 2 * tol_pct), basis="paper",
          doc=f"|{name} − paper {paper:.4g}| / paper (at the paper's condition)")


def paper_flags(note: str | None) -> dict:
    """Scores.add keywords marking a paper value inconsistent (`note` None: consistent)."""
    return {} if note is None else {"paper_consistent": False, "paper_note": note}


def kr_secant_nosam(ei_nm2: float, length_m: float = 0.75, xi_kg_per_m: float = 0.17,
                    load_n: float = 0.5) -> float:
    """k_r = F_cp/ΔX (000 eq 22) of a gravity-loaded cantilever (exact elastica, no SAM): ΔX the
    tip deflection along gravity from the unloaded to the loaded shape."""
    from models.elastica import solve_cantilever

    w = xi_kg_per_m * G
    a0 = -solve_cantilever(length_m, ei_nm2, weight_n_per_m=w).y_m[-1]
    a1 = -solve_cantilever(length_m, ei_nm2, weight_n_per_m=w, tip_force_n=(0.0, -load_n)).y_m[-1]
    return load_n / (a1 - a0)


def kr_secant_minimum(length_m: float = 0.75, xi_kg_per_m: float = 0.17,
                      load_n: float = 0.5) -> tuple[float, float]:
    """(k_min N/m, EI at the minimum N m²): the smallest secant stiffness any EI gives (a stiff beam
    has k = 3EI/L³, a soft one hangs along gravity and hardly moves further: k has a minimum)."""
    from scipy.optimize import minimize_scalar

    f = lambda x: kr_secant_nosam(math.exp(x), length_m, xi_kg_per_m, load_n)  # noqa: E731
    grid = np.linspace(math.log(0.02), math.log(20.0), 13)
    i = int(np.argmin([f(x) for x in grid]))
    r = minimize_scalar(f, bracket=(grid[max(i - 1, 0)], grid[i], grid[min(i + 1, len(grid) - 1)]),
                        options={"xtol": 1e-6})
    return float(r.fun), float(math.exp(r.x))


def percent_matches(abs_m: float, pct: float, norm_m: float, abs_step_m: float = 0.001,
                    pct_step: float = 0.01) -> bool:
    """True when a printed relative error `pct` (%) can be the printed absolute error `abs_m`
    over `norm_m`, given the print rounding (half a step of each)."""
    lo = (abs_m - abs_step_m / 2) / norm_m * 100
    hi = (abs_m + abs_step_m / 2) / norm_m * 100
    return lo - pct_step / 2 <= pct <= hi + pct_step / 2


def ae_bound_mm(length_m: float = 0.75, ee_mm: float = 21.0, sam: bool = True,
                ei_range: tuple[float, float] = (0.19, 0.46), m_max_nm: float = 0.6, n_ei: int = 12,
                n_m: int = 13) -> float:
    """The largest AE_d (mm, `models.metrics.shape_errors`) between the paper model's shape
    (`models.gccr.paper_shape`, nominal set) and any gravity-loaded cantilever (exact elastica,
    w = Ξg, EI in `ei_range` — the plausible 0.19–0.46 N m² of docs/errata.md#000-table-2 —, a resisting
    tip moment
    0–`m_max_nm`, with SAM; 0 without) whose tip lies within `ee_mm` of the model's tip: what an
    average error can be, given the tip error EE_d."""
    from models.elastica import solve_cantilever
    from models.gccr import load_gccr_params, paper_shape
    from models.metrics import shape_errors
    from models.params import PARAMS_DIR, read_toml

    raw, _ = read_toml(PARAMS_DIR / "gccr.toml")
    pred = paper_shape(length_m, load_gccr_params(raw), tip_load_n=0.0, sam=sam, n_points=101).points_m
    best = 0.0
    for ei in np.geomspace(*ei_range, n_ei):
        for m in np.linspace(0.0, m_max_nm, n_m) if sam else (0.0,):
            try:
                r = solve_cantilever(length_m, ei, weight_n_per_m=0.17 * G, tip_moment_nm=m, n_points=101)
            except ValueError:  # no equilibrium (the moment lifts the beam over): not a shape
                continue
            meas = np.column_stack([-np.asarray(r.y_m), np.asarray(r.x_m)])
            e = shape_errors(pred, meas, length_m)
            if e["EE_d"] * 1000 <= ee_mm:
                best = max(best, e["AE_d"] * 1000)
    return best


def table4_horizontal_needed_mm(ee_n: float = 23.0, ee_s: float = 21.0, cd_p: float = 97.0,
                                cd_e: float = 69.0) -> float:
    """Table 4 (mm): the tip errors along gravity obey Δa_n − Δa_s = CD_e − CD_p (Δa = measured −
    model sag). With |Δa_n| ≤ EE_n and |Δa_s| ≤ EE_s, the smallest horizontal (base-axis) tip
    error that one of the two tips must have so both EE_d are as printed: min over Δa_n of
    max(√(EE_n² − Δa_n²), √(EE_s² − Δa_s²))."""
    d = cd_e - cd_p
    x = np.linspace(-ee_n, ee_n, 20001)
    a_s = x - d
    ok = np.abs(a_s) <= ee_s
    h = np.maximum(np.sqrt(np.maximum(ee_n ** 2 - x ** 2, 0.0)),
                   np.sqrt(np.maximum(ee_s ** 2 - a_s ** 2, 0.0)))
    return float(np.min(h[ok])) if np.any(ok) else float("inf")


def horizontal_bound_mm(length_m: float = 0.75, ee_mm: float = 21.0, sam: bool = True,
                        ei_range: tuple[float, float] = (0.19, 0.46), m_max_nm: float = 0.6,
                        n_ei: int = 12, n_m: int = 13) -> float:
    """The largest tip error along the base axis (mm) between the paper model's tip and any
    cantilever of `ae_bound_mm`'s family whose tip lies within `ee_mm` of it: an inextensible
    beam's horizontal reach is set by its sag, to a few mm."""
    from models.elastica import solve_cantilever
    from models.gccr import load_gccr_params, paper_shape
    from models.params import PARAMS_DIR, read_toml

    raw, _ = read_toml(PARAMS_DIR / "gccr.toml")
    pred = paper_shape(length_m, load_gccr_params(raw), tip_load_n=0.0, sam=sam, n_points=101).points_m
    best = 0.0
    for ei in np.geomspace(*ei_range, n_ei):
        for m in np.linspace(0.0, m_max_nm, n_m) if sam else (0.0,):
            try:
                r = solve_cantilever(length_m, ei, weight_n_per_m=0.17 * G, tip_moment_nm=m, n_points=101)
            except ValueError:
                continue
            da, db = -r.y_m[-1] - pred[-1, 0], r.x_m[-1] - pred[-1, 1]
            if math.hypot(da, db) * 1000 <= ee_mm:
                best = max(best, abs(db) * 1000)
    return best
