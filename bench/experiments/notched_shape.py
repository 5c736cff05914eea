"""notched-shape — paper 002 §5.2, Fig 12–13.

For each drive force the drive actuator pulls the cable until the tension
sensor reads the target (monotonically, so the cable stays on the loading —
"forward" — branch; the *measured* force is what the models get). The camera
measures the feature points; they are compared with the static model
(`models.notched.solve_static`, Algorithm 1) and with the PCC assumption of the
same total bend (002 eq 33–37: every joint bends Θ/n), as feature-point RMSE
(`models.metrics.feature_point_rmse`; paper: 0.1629 mm, 0.247 % of 66 mm). 002 prints one RMSE for
the curves of 3, 5 and 7 N: the report compares it under two named readings, each curve's own RMSE
(``rmse_static@F``) and the RMSE over all their feature points (``rmse_static_all``). Every RMSE
carries the run's uncertainty from the camera's (`position_uncertainty_mm`); on the simulated bench
also the plant's (its true cable friction, a reading, ±30 %).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bench.analysis.score import Limit, Scores
from bench.experiments._common import RunLog
from bench.experiments._descriptor import Experiment, FitModel, FitParameter, Params, Published, param
from bench.running.plan import Capture, CaptureImage, Checkpoint, Home, Mark, Move, Tare, Wait
from common.errors import ConfigError

NAME = "notched-shape"
RMSE_MM, RMSE_PCT = 0.1629, 0.247
READING_EACH = "the RMSE of each force's curve (002 prints one RMSE for the 3, 5 and 7 N curves)"
READING_ALL = "the RMSE over the feature points of all the forces' curves"
DRIVE = "notched_drive"
TENSION = "tension"


class NotchedShapeParams(Params):
    forces_n: list[float] = param(min=0.0, min_exclusive=True, doc="drive forces (Fig 12B/13), increasing")
    force_tolerance_n: float = param(min=0.0, doc="the drive stops within this of the target")
    max_iterations: int = param(doc="force-seeking moves per target")
    start_mm: float = param(doc="drive position where the cable is slack")
    step_guess_mm_per_n: float = param(min=0.0, min_exclusive=True,
                                       doc="first guess of the cable compliance (drive mm per N)")
    drive_speed_mm_s: float = param()
    settle_s: float = param()
    capture_s: float = param(doc="tension sampling per move")
    frames: int = param(doc="camera frames averaged per shape")
    marker_offset_mm: float = param(doc="dots on the robot's surface: its outer radius",
                                    robot=lambda r: r["notched"]["outer_diameter_m"] * 500.0)
    rmse_limit_pct: float = param(min=0.0, doc="static-model RMSE / length: pass band (marginal twice)")
    position_uncertainty_mm: float = param(0.01, min=0.0, doc="standard uncertainty of one camera-measured "
                                           "feature point (on the simulated bench it covers the spread "
                                           "over seeds)")


def validate(p: NotchedShapeParams) -> None:
    if sorted(p["forces_n"]) != list(p["forces_n"]):
        raise ConfigError("notched-shape: forces_n must increase (the drive stays on the loading branch)")


def plan(p: dict, info):
    lo, hi = info.actuators[DRIVE].limits_mm if DRIVE in info.actuators else (0.0, 50.0)
    yield Mark("experiment", name=NAME)
    yield Home((DRIVE,))
    yield Tare((TENSION,))
    x = p["start_mm"]
    yield Move(DRIVE, x, p["drive_speed_mm_s"])
    force = 0.0
    comp = p["step_guess_mm_per_n"]
    step = 0.0
    for target in p["forces_n"]:
        for it in range(p["max_iterations"]):
            yield Wait(p["settle_s"])
            r = yield Capture((TENSION,), p["capture_s"], 200.0, label="seek",
                              tags={"target_n": target, "it": it})
            f_new = r.mean(TENSION)
            if it > 0 and f_new > force + 0.05:
                comp = float(np.clip(step / (f_new - force), 0.01, 10.0))
            force = f_new
            if abs(target - force) <= p["force_tolerance_n"] or force > target:
                break
            step = min(max((target - force) * comp * 0.9, 0.005), hi - x)
            if step <= 0:
                break
            x = min(x + step, hi)
            yield Move(DRIVE, x, p["drive_speed_mm_s"], expected_loads_n={TENSION: target})
        yield Capture((TENSION, f"actuator.{DRIVE}.position_mm"), p["capture_s"], 200.0, label="force",
                      tags={"target_n": target})
        yield CaptureImage(label="shape", tags={"target_n": target}, plane_offset_mm=p["marker_offset_mm"],
                           frames=p["frames"])
        yield Checkpoint(f"F={target}")
    yield Move(DRIVE, lo, p["drive_speed_mm_s"])


def model_points(points_m: np.ndarray, n_meas: int, n_joints: int) -> np.ndarray:
    """Model feature points (lateral, axial) m paired with `n_meas` measured markers:
    the disk centres (n+1), the disk faces (2n+2), or points equally spaced in arc length."""
    from models.metrics import resample_by_arc_length

    faces = np.asarray(points_m)[:, [0, 2]]
    if n_meas == 2 * n_joints + 2:
        return faces
    centres = 0.5 * (faces[0::2] + faces[1::2])
    if n_meas == n_joints + 1:
        return centres
    return resample_by_arc_length(faces, n_meas)


def measured_points(recs) -> np.ndarray:
    """Mean measured markers as (lateral, axial) m: axial = robot x, lateral = |robot y| side."""
    n = len(recs[0].robot_mm)
    r = np.mean([m.robot_mm for m in recs if len(m.robot_mm) == n], axis=0) / 1000.0
    sign = 1.0 if r[-1, 1] >= 0 else -1.0
    return np.column_stack([sign * r[:, 1], r[:, 0]])


def analyse(run: RunLog) -> Scores:
    from models.metrics import feature_point_rmse
    from models.notched import chain_frames, solve_static

    p = run.params
    params = load_notched_params_from(run)
    length = params.length_m
    s = Scores(NAME)
    series: dict[str, Any] = {"forces": []}
    ratios = []
    u = float(p["position_uncertainty_mm"])
    unote = f"run: camera position ±{u:g} mm (position_uncertainty_mm)"
    all_sq, n_all = 0.0, 0
    for target in p["forces_n"]:
        fcap = run.captures_with("force", target_n=target)
        recs = run.markers_with("shape", target_n=target)
        if not fcap or not recs:
            raise ConfigError(f"notched-shape: the log has no data for F = {target} N")
        F = fcap[-1].mean[TENSION]
        meas = measured_points(recs)
        st = solve_static(max(F, 0.0), params)
        pred = model_points(st.points_m, len(meas), params.n_joints)
        theta = st.tip_angle_rad / params.n_joints
        l = params.beam_length_m
        arc = (l * (1 - np.cos(theta)) / theta, l * np.sin(theta) / theta) if theta else (0.0, l)
        pcc_frames = chain_frames(np.full(params.n_joints, theta), np.tile(arc, (params.n_joints, 1)), params)
        pcc = model_points(pcc_frames[:, :3, 3], len(meas), params.n_joints)
        e_static = feature_point_rmse(pred, meas)
        e_pcc = feature_point_rmse(pcc, meas)
        lim = p["rmse_limit_pct"]
        s.add(f"F_measured@{target:g}N", F, "N", doc="drive force measured by the tension sensor")
        s.add(f"rmse_static@{target:g}N", e_static * 1000, "mm", doc="feature-point RMSE vs the static model",
              u_run=u, u_note=unote, reading=READING_EACH)
        s.add(f"rmse_static_pct@{target:g}N", e_static / length * 100, "%", Limit.at_most(lim, 2 * lim),
              basis="model", doc="RMSE / robot length", u_run=u / (length * 1000) * 100, u_note=unote,
              reading=READING_EACH)
        all_sq += float(np.sum((pred - meas) ** 2))
        n_all += len(meas)
        s.add(f"rmse_pcc@{target:g}N", e_pcc * 1000, "mm", doc="feature-point RMSE vs PCC of the same bend")
        s.add(f"tip_angle_model@{target:g}N", np.degrees(st.tip_angle_rad), "deg", doc="static model Σθ_i")
        ratios.append(e_static / e_pcc if e_pcc > 0 else np.nan)
        series["forces"].append({"target_n": target, "force_n": F, "measured": meas.tolist(),
                                 "static": pred.tolist(), "pcc": pcc.tolist(),
                                 "errors_static_mm": (np.linalg.norm(pred - meas, axis=1) * 1000).tolist()})
    rmse_all = float(np.sqrt(all_sq / n_all)) if n_all else float("nan")
    s.add("rmse_static_all", rmse_all * 1000, "mm", doc="feature-point RMSE over every force's points",
          u_run=u, u_note=unote, reading=READING_ALL)
    s.add("rmse_static_all_pct", rmse_all / length * 100, "%", doc="that over the robot length",
          u_run=u / (length * 1000) * 100, u_note=unote, reading=READING_ALL)
    s.add("rmse_static_over_pcc", float(np.nanmax(ratios)), "", Limit.at_most(1.0), basis="paper",
          doc="worst RMSE(static) / RMSE(PCC): the static model must beat PCC (Fig 13A)")
    s.truth = run.truth
    s.series = series
    return s


def load_notched_params_from(run):
    from models.notched import NotchedParams
    from models.params import load_params

    return load_params(run.model_params("notched"), NotchedParams)


def fit_problem(run, keys, *, shape_model: str = "exact"):
    """bench fit --model notched --params mu[,e]: the measured feature points vs Algorithm 1."""
    import dataclasses

    from bench.experiments._descriptor import Problem
    from models.notched import solve_static

    base = load_notched_params_from(run)
    names = [k for _, k, _, _ in keys]
    data = []
    for target in run.params["forces_n"]:
        fcap = run.captures_with("force", target_n=target)
        recs = run.markers_with("shape", target_n=target)
        if fcap and recs:
            data.append((max(fcap[-1].mean[TENSION], 0.0), measured_points(recs)))

    def residuals(x):
        q = dict(zip(names, map(float, x)))
        params = dataclasses.replace(base, **{k: v for k, v in q.items() if k != "mu"})
        out = []
        for F, meas in data:
            try:
                st = solve_static(F, params, mu=q.get("mu", params.mu))
                pred = model_points(st.points_m, len(meas), params.n_joints)
                out.append((pred - meas).ravel() * 1000.0)
            except ValueError:
                out.append(np.full(meas.size, 1e3))
        return np.concatenate(out)

    x0 = np.array([getattr(base, n) for n in names], float)
    truth = {"mu": run.plant_truth("mu"), "youngs_modulus_pa": run.plant_truth("youngs_modulus_pa")}
    return Problem(residuals, x0, np.where(x0 != 0, np.abs(x0), 1.0), [truth[n] for n in names])


def plot(series: dict, d, stem: str) -> list[str]:
    """002 Fig 13: the shapes (static model, PCC, measured) and the feature-point errors."""
    from bench.analysis.plotting import pyplot, save

    plt = pyplot()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(8.0, 4.6), gridspec_kw={"width_ratios": [0.7, 1.3]})
    for i, fr in enumerate(series["forces"]):
        c = f"C{i}"
        m = np.asarray(fr["measured"], float) * 1000
        st = np.asarray(fr["static"], float) * 1000
        pc = np.asarray(fr["pcc"], float) * 1000
        a1.plot(st[:, 0], st[:, 1], "-", color=c)
        a1.plot(pc[:, 0], pc[:, 1], ":", color=c)
        a1.plot(m[:, 0], m[:, 1], "o", color=c, mfc="none", ms=4)
        a2.plot(np.arange(len(fr["errors_static_mm"])), fr["errors_static_mm"], "o-", color=c,
                label=f"{fr['force_n']:.2f} N")
    a1.set_aspect("equal")
    a1.set_xlabel("lateral (mm)")
    a1.set_ylabel("axial (mm)")
    a1.set_title("(A) shapes", fontsize=9)
    from matplotlib.lines import Line2D

    styles = [Line2D([], [], color="0.3", ls="-", label="static model"),
              Line2D([], [], color="0.3", ls=":", label="PCC"),
              Line2D([], [], color="0.3", ls="none", marker="o", mfc="none", label="measured")]
    a1.legend(handles=styles, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), frameon=False)
    a2.set_xlabel("feature point (base → tip)")
    a2.set_ylabel("error vs static model (mm)")
    a2.set_title("(B) feature-point errors", fontsize=9)
    a2.legend(title="drive force (colours of A too)", title_fontsize=7, fontsize=7)
    fig.suptitle("Notched robot under drive forces (002 Fig 13)")
    return [save(fig, d, stem + "-fig13.png")]


FIT = FitModel("notched", {"mu": FitParameter("notched", "mu", 0.0, 1.0),
                           "e": FitParameter("notched", "youngs_modulus_pa", 1e7, 1e12)},
               fit_problem, doc="the feature points vs the static model (Algorithm 1)")

_WHERE = "002 §5.2 (Fig 13B)"
#: 002's one RMSE, under both readings; the "%" through the absolute value (0.1629 mm / 66 mm)
PUBLISHED = {
    **{f"rmse_static@{f:g}N": Published(RMSE_MM, _WHERE, 0.00005) for f in (3.0, 5.0, 7.0)},
    **{f"rmse_static_pct@{f:g}N": Published(RMSE_MM / 66.0 * 100, _WHERE, 0.00005 / 66.0 * 100,
                                            note="compared as 0.1629 mm / 66 mm (printed 0.247 %)")
       for f in (3.0, 5.0, 7.0)},
    "rmse_static_all": Published(RMSE_MM, _WHERE, 0.00005),
    "rmse_static_all_pct": Published(RMSE_MM / 66.0 * 100, _WHERE, 0.00005 / 66.0 * 100,
                                     note="compared as 0.1629 mm / 66 mm (printed 0.247 %)"),
}

EXPERIMENT = Experiment(
    name=NAME, title="Notched robot shape under drive forces (002 §5.2, Fig 13)", paper="002",
    fixture="notched", params=NotchedShapeParams, plan=plan, analyse=analyse, validate=validate,
    headline=("rmse_static@*", "rmse_static_all", "rmse_static_over_pcc"), published=PUBLISHED,
    park={"notched_drive": 0.0},  # after an abort: release the cable
    # the simulated camera of this rig: a close-up of the 66 mm robot (the GCCR view would image
    # its 9 mm-spaced dots a few pixels apart); dots of 1.5 mm radius
    sim_camera={"distance_mm": 300.0, "target_mm": [70.0, 390.0], "marker_radius_mm": 1.5},
    plots=(plot,), fits=(FIT,))
