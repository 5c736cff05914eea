"""Plan pieces and log helpers shared by the GCCR experiments (paper 000).

The GCCR rig: the three rod actuators rod_1..rod_3 set the robot length
(rod position = L − L0, straight: all three equal), the tip load is hung by
the operator (simulation: ``hang_load``), the SAM is engaged/disengaged by the
operator (``sam``), and the shape is measured by the camera from the marker
dots (robot frame: x along the base axis, y up). The model frame of
`models.gccr` is (a, b) = (sag along gravity, position along the base axis).
"""

from __future__ import annotations

import numpy as np

from bench.errors import ConfigError
from bench.plan import CaptureImage, Mark, Move, MoveMany, Prompt, Wait

RODS = ("rod_1", "rod_2", "rod_3")


def check_lengths(name: str, lengths, p: dict) -> None:
    """Lengths ≥ L0, and the scoring model (if the experiment has one) "paper" or "exact"."""
    for L in lengths:
        if not p["l0_m"] <= L:
            raise ConfigError(f"{name}: length {L} m is below the minimum length l0_m = {p['l0_m']} m")
    if p.get("model", "paper") not in ("paper", "exact"):
        raise ConfigError(f"{name}: parameter 'model' must be \"paper\" or \"exact\", got {p['model']!r}")
    if p.get("frames", 1) < 1 or p.get("settle_s", 0.0) < 0:
        raise ConfigError(f"{name}: frames must be >= 1 and settle_s >= 0")


def set_length(length_m: float, p: dict):
    """Move the three rods together to length `length_m` (straight robot)."""
    pos = (length_m - p["l0_m"]) * 1000.0
    yield MoveMany(tuple(Move(r, pos, p["rod_speed_mm_s"]) for r in RODS))
    yield Mark("length", length_m=length_m)


def hang(load_n: float):
    """The operator hangs `load_n` (total) on the tip."""
    yield Prompt(f"hang a total of {load_n:g} N on the robot tip",
                 sim_action=("hang_load", {"load_n": float(load_n)}))
    yield Mark("tip_load", load_n=float(load_n))


def sam(engaged: bool):
    yield Prompt(("engage" if engaged else "disengage") + " the stiffness adjustment mechanism (SAM)",
                 sim_action=("sam", {"engaged": bool(engaged)}))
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
    """The measured centreline of a condition (issue 4), (a, b) m, `n` points base → tip.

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


def fit_problem(run, model: str, keys, *, shape_model: str = "exact"):
    """bench fit --model gccr: the measured shapes vs `models.gccr.exact_shape` (or paper_shape)."""
    from bench.errors import ConfigError
    from bench.fit import Problem, nan_to_big, truth_of

    if model != "gccr":
        raise ConfigError(f"bench fit: a {run.name!r} log fits model 'gccr', not {model!r}")
    from models.gccr import exact_shape, paper_shape

    fn = exact_shape if shape_model == "exact" else paper_shape
    conds = conditions(run)
    if not conds:
        raise ConfigError("bench fit: the log has no measured GCCR shapes")
    base = run.model_params("gccr")
    names = [k for _, k, _, _ in keys]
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
                pred = fn(L, params, tip_load_n=load, sam=sam_on, n_points=101).points_m
                out.append(paired_residuals_mm(pred, meas, L))
            except ValueError:
                out.append(np.full(2 * len(meas), 1e3))
        return nan_to_big(np.concatenate(out))

    truth_keys = {"ei_nm2": ("ei_nm2", "EI_nm2", "ei"), "mu": ("mu", "mu_sam", "sam_mu"),
                  "spring_k_n_m": ("spring_k_n_m", "k_s_n_m", "k_s")}
    x0 = np.array([float(base[k]) for k in names])
    return Problem(residuals, x0, np.where(x0 != 0, np.abs(x0), 1.0),
                   [truth_of(run.truth, *truth_keys.get(k, (k,))) for k in names],
                   {"conditions": len(conds), "conditions_used": used, "shape_model": shape_model})
