"""shape-tracking — closed-loop shape control: the model's inverse as feed-forward, vision feedback.

Given target tip positions in the bending plane, the robot is commanded with the model's
inverse (open loop), the camera measures the tip, and the command is corrected from the
measured tip error at camera rate — one move and one frame per iteration — until the tip is
within ``tolerance`` or the step budget (``max_iterations``) runs out.

* ``robot = "gccr"`` (000): targets ``targets_x_mm``, ``targets_y_mm`` = tips (x, y) in the robot
  frame (x along the base axis, y up). Feed-forward: `models.gccr_bending.inverse_tip` — 000's static model
  (eq 8–20 corrected) with the rods' imposed bend (eq 1–2) as a constant moment, the nominal
  parameter set, the weighed guided end — gives (L, θ), eq 2 the rod positions. Correction: the
  model's tip Jacobian ∂(x, y)/∂(L, θ) at the present command, Δu = gain · J⁻¹ (target − tip).
* ``robot = "notched"`` (002): targets ``targets_lateral_mm`` = the tip's lateral deflection; the
  target point is the static model's (Algorithm 1, `models.notched.solve_static_batch`) distal
  disk centre with that deflection. Feed-forward: the model's drive force for that point, reached
  with the tension sensor (the drive's force loop, as notched-shape seeks its forces).
  Correction: ΔF = gain · (target − tip)·t / |t|² with t = ∂tip/∂F of the model, applied as a
  drive move with the cable compliance (mm per N) measured while seeking.

Every command is clipped to the actuators' travel limits before it is sent (a GCCR correction
that would leave them is shortened along its direction) and the drivers enforce them too; the
analysis checks every recorded ``/commands`` setpoint against the rig's limits.

Scored (from the closed log alone): per target the open-loop tip error (the first frame, after
the feed-forward), the closed-loop error (the last frame), the iterations and the settling time
(from the target's first command to the first frame within tolerance); over the targets
``tip_error_open_loop_mm`` / ``tip_error_closed_loop_mm`` (means) and their maxima, the ratio,
and the travel check. The tip is the last marker (the GCCR's tip dot; the notched robot's distal
disk). 002 reports its static model's precision as 0.1629 mm feature-point RMSE (§5.2): shown
beside the notched robot's open-loop error (what the model alone achieves).
"""

from __future__ import annotations

import math

import numpy as np

from bench.analysis.plotting import pyplot, save
from bench.analysis.score import Limit, Scores
from bench.experiments import _gccr as g
from bench.experiments._common import RunLog
from bench.experiments._descriptor import Experiment, Params, param
from bench.running.plan import Capture, CaptureImage, Checkpoint, Home, Mark, Move, MoveMany, Tare, Wait
from common.errors import ConfigError

NAME = "shape-tracking"
ROBOTS = ("gccr", "notched")
DRIVE, TENSION = "notched_drive", "tension"
NOTCHED_CAMERA = {"distance_mm": 300.0, "target_mm": [70.0, 390.0], "marker_radius_mm": 1.5}
#: 002 §5.2: the static model's feature-point RMSE on the prototype
PAPER_RMSE_MM = 0.1629


class ShapeTrackingParams(Params):
    robot: str = param(choices=ROBOTS, doc="the robot: the GCCR (000) or the notched robot (002)")
    model: str = param(choices=("paper", "exact"),
                       doc="GCCR feed-forward: 000 eq 8–20 with the eq-2 bend, or the exact elastica")
    targets_x_mm: list[float] = param(doc="GCCR target tips: x along the base axis")
    targets_y_mm: list[float] = param(doc="GCCR target tips: y up (one per x)")
    targets_lateral_mm: list[float] = param(min=0.0, min_exclusive=True,
                                            doc="notched targets: the tip's lateral deflection")
    tolerance_mm: float = param(min=0.0, min_exclusive=True, doc="GCCR: the loop stops within this")
    notched_tolerance_mm: float = param(min=0.0, min_exclusive=True, doc="notched robot: the same")
    max_iterations: int = param(min=0, doc="step budget: vision corrections per target")
    gain: float = param(min=0.0, min_exclusive=True, max=1.5,
                        doc="share of the model-predicted correction applied per iteration")
    settle_s: float = param(min=0.0, doc="wait after each move before the frame")
    frames: int = param(min=1, doc="camera frames averaged per measurement")
    guided_end_mass_kg: float = param(min=0.0, doc="GCCR: the weighed guided end in the feed-forward")
    rod_speed_mm_s: float = param(min=0.0, min_exclusive=True)
    drive_speed_mm_s: float = param(min=0.0, min_exclusive=True)
    start_mm: float = param(doc="notched: drive position where the cable is slack")
    step_guess_mm_per_n: float = param(min=0.0, min_exclusive=True,
                                       doc="notched: first guess of the cable compliance (drive mm per N)")
    force_tolerance_n: float = param(min=0.0, min_exclusive=True,
                                     doc="notched: the feed-forward force loop stops within this")
    seek_iterations: int = param(min=1, doc="notched: force-seeking moves per target")
    capture_s: float = param(min=0.0, min_exclusive=True, doc="notched: tension sampling per move")


def fixture_for(params) -> str:
    return params["robot"]


def sim_camera_for(params) -> dict | None:
    """The simulated camera of the robot: notched-shape's close-up for the 66 mm notched robot."""
    return NOTCHED_CAMERA if params["robot"] == "notched" else None


def validate(p) -> None:
    if len(p["targets_x_mm"]) != len(p["targets_y_mm"]):
        raise ConfigError(f"shape-tracking: targets_x_mm and targets_y_mm pair up: give as many of each "
                          f"(got {len(p['targets_x_mm'])} and {len(p['targets_y_mm'])})")


# ------------------------------------------------------------------------------ models
def _gccr_params(robot=None):
    """The GCCR of the bench's robot description (`info.robot`, a log's `model_params_raw`; None or
    {}: the paper's prototype)."""
    from models.gccr import load_gccr_params

    return load_gccr_params(robot["gccr"]) if robot and "gccr" in robot else load_gccr_params()


def _notched_params(robot=None):
    """The notched robot of the bench's robot description (as `_gccr_params`)."""
    from models.notched import load_notched_params

    return load_notched_params(robot["notched"]) if robot and "notched" in robot else load_notched_params()


def _gccr_kw(p: dict) -> dict:
    return {"end_mass_kg": p["guided_end_mass_kg"], "model": p["model"], "sam": False}


def _rods_within(pos: np.ndarray, info) -> tuple[np.ndarray, bool]:
    """Rod positions clipped to the travel limits; whether any was clipped."""
    lim = np.array([info.actuators[r].limits_mm if r in info.actuators else (0.0, 600.0) for r in g.RODS])
    out = np.clip(pos, lim[:, 0], lim[:, 1])
    return out, bool(np.any(np.abs(out - pos) > 1e-9))


def _gccr_limit_step(u: np.ndarray, du: np.ndarray, info, params) -> tuple[np.ndarray, bool]:
    """u + s·du with the largest s ≤ 1 whose rod positions stay inside the travel (halving)."""
    from models.gccr_bending import rod_positions_mm

    s = 1.0
    for _ in range(30):
        v = u + s * du
        pos = rod_positions_mm(v[0], v[1], params)
        if not _rods_within(pos, info)[1] and v[0] > 0.05:
            return v, s < 1.0
        s *= 0.5
    return u, True


class NotchedCurve:
    """The static model's reachable tip curve (distal disk centre, robot frame mm: x axial, y
    lateral) over the drive force, on a grid (`solve_static_batch`, 002 Algorithm 1)."""

    def __init__(self, params=None, max_force_n: float = 10.0, n: int = 401):
        from models.notched import chain_frames, load_notched_params, solve_static_batch

        self.params = load_notched_params() if params is None else params
        f = np.linspace(0.0, max_force_n, n)
        res = solve_static_batch(f, self.params)
        tips = []
        for th, bt in zip(res.joint_angles_rad, res.beam_tips_m):
            faces = chain_frames(th, bt, self.params)[:, :3, 3]
            c = 0.5 * (faces[-2] + faces[-1])
            tips.append((c[2] * 1000.0, c[0] * 1000.0))
        self.force_n = f
        self.tip_mm = np.asarray(tips)

    def at(self, force_n: float) -> np.ndarray:
        return np.array([np.interp(force_n, self.force_n, self.tip_mm[:, k]) for k in (0, 1)])

    def slope(self, force_n: float, h: float = 0.02) -> np.ndarray:
        return (self.at(force_n + h) - self.at(force_n - h)) / (2 * h)

    def force_for_lateral(self, lateral_mm: float) -> float:
        lat = self.tip_mm[:, 1]
        if not lat[0] <= lateral_mm <= lat[-1]:
            raise ConfigError(f"shape-tracking: target lateral deflection {lateral_mm} mm is outside the "
                              f"model's range {lat[0]:.3f}..{lat[-1]:.3f} mm (drive forces "
                              f"0..{self.force_n[-1]:g} N)")
        return float(np.interp(lateral_mm, lat, self.force_n))

    def target(self, lateral_mm: float) -> np.ndarray:
        return self.at(self.force_for_lateral(lateral_mm))


def targets_mm(p: dict, robot=None) -> list[np.ndarray]:
    """The target tip points (robot frame mm) of the run's parameters (on the robot `robot`)."""
    if p["robot"] == "gccr":
        return [np.array([x, y], float) for x, y in zip(p["targets_x_mm"], p["targets_y_mm"])]
    curve = NotchedCurve(_notched_params(robot))
    return [curve.target(v) for v in p["targets_lateral_mm"]]


def _tip(result) -> np.ndarray | None:
    r = np.asarray(result.robot_mm, float).reshape(-1, 2)
    return r[-1].copy() if len(r) else None


# ------------------------------------------------------------------------------ plans
def plan(p: dict, info):
    yield Mark("experiment", name=NAME, robot=p["robot"])
    if p["robot"] == "gccr":
        yield from _plan_gccr(p, info)
    else:
        yield from _plan_notched(p, info)


def _capture(p: dict, i: int, it: int, target, model_mm=None, robot=None):
    offset = _marker_offset_mm(p, robot)
    overlay = {"target_robot_mm": [list(map(float, target))]}
    if model_mm is not None:
        overlay["model_robot_mm"] = np.asarray(model_mm, float).tolist()
    return CaptureImage(label="track", tags={"target": i, "it": it}, plane_offset_mm=offset,
                        frames=p["frames"], overlay=overlay)


def _marker_offset_mm(p: dict, robot=None) -> float:
    """Marker dots sit on the robot's surface: its outer radius toward the camera."""
    if p["robot"] == "gccr":
        return 0.5 * _gccr_params(robot).outer_diameter_m * 1000.0
    return 0.5 * _notched_params(robot).outer_diameter_m * 1000.0


def _plan_gccr(p: dict, info):
    from models.gccr_bending import bent_shape_m, bent_tip, inverse_tip, rod_positions_mm, tip_jacobian

    params = _gccr_params(info.robot)
    kw = _gccr_kw(p)
    tol = p["tolerance_mm"]
    lmax = min((info.actuators[r].limits_mm[1] for r in g.RODS if r in info.actuators), default=600.0)
    bounds = ((params.length_min_m, params.length_min_m + lmax / 1000.0), (-1.5, 1.5))
    yield Home(g.RODS)
    yield from g.sam(False)  # the SAM's stick-slip is not in the feed-forward model
    yield from g.hang(0.0)
    for i, target in enumerate(targets_mm(p, info.robot)):
        L, th, res = inverse_tip(target / 1000.0, params, bounds=bounds, **kw)
        u = np.array([L, th])
        yield Mark("target", target=i, target_mm=target.tolist(), length_m=L, theta_rad=th,
                   model_residual_mm=res * 1000.0)
        for it in range(p["max_iterations"] + 1):
            pos, clipped = _rods_within(rod_positions_mm(u[0], u[1], params), info)
            yield MoveMany(tuple(Move(r, float(x), p["rod_speed_mm_s"]) for r, x in zip(g.RODS, pos)))
            yield Mark("command", target=i, it=it, length_m=float(u[0]), theta_rad=float(u[1]),
                       rods_mm=pos.tolist(), clipped=clipped)
            yield Mark("length", length_m=float(pos.mean() / 1000.0 + params.length_min_m))  # it grows
            yield Wait(p["settle_s"])
            model = bent_shape_m(bent_tip(u[0], u[1], params, **kw)) * 1000.0
            r = yield _capture(p, i, it, target, model, info.robot)
            tip = _tip(r)
            if tip is None or it == p["max_iterations"]:  # a dry run's placeholder; the budget
                break
            err = target - tip
            if math.hypot(*err) <= tol:
                break
            jac = tip_jacobian(u[0], u[1], params, **kw) * 1000.0  # mm per (m, rad)
            du = p["gain"] * np.linalg.lstsq(jac, err, rcond=None)[0]
            u, _short = _gccr_limit_step(u, du, info, params)
        yield Checkpoint(f"target {i}")
    home = rod_positions_mm(params.length_min_m, 0.0, params)
    yield MoveMany(tuple(Move(r, float(x), p["rod_speed_mm_s"]) for r, x in zip(g.RODS, home)))


def seek_force(target_n: float, x: float, comp: float, p: dict, lo_hi, tags: dict):
    """Drive the cable until the tension sensor reads `target_n` (notched-shape's force loop: moves
    sized by the compliance estimate, which it refines); returns (drive position, compliance mm/N)."""
    lo, hi = lo_hi
    force = None
    step = 0.0
    for it in range(p["seek_iterations"]):
        yield Wait(p["settle_s"])
        r = yield Capture((TENSION,), p["capture_s"], 200.0, label="seek", tags={**tags, "seek": it})
        f_new = r.mean(TENSION)
        if force is not None and abs(f_new - force) > 0.05 and step != 0.0:
            comp = float(np.clip(step / (f_new - force), 0.01, 10.0))
        force = f_new
        if abs(target_n - force) <= p["force_tolerance_n"]:
            break
        step = float(np.clip((target_n - force) * comp * 0.9, lo - x, hi - x))
        if abs(step) < 1e-4:
            break
        x += step
        yield Move(DRIVE, x, p["drive_speed_mm_s"], expected_loads_n={TENSION: max(target_n, 0.0)})
    return x, comp


def _plan_notched(p: dict, info):
    lo, hi = info.actuators[DRIVE].limits_mm if DRIVE in info.actuators else (0.0, 50.0)
    curve = NotchedCurve(_notched_params(info.robot))
    tol = p["notched_tolerance_mm"]
    yield Home((DRIVE,))
    yield Tare((TENSION,))
    x = float(np.clip(p["start_mm"], lo, hi))
    yield Move(DRIVE, x, p["drive_speed_mm_s"])
    comp = p["step_guess_mm_per_n"]
    for i, lat in enumerate(p["targets_lateral_mm"]):
        force = curve.force_for_lateral(lat)
        target = curve.at(force)
        yield Mark("target", target=i, target_mm=target.tolist(), drive_force_n=force)
        x, comp = yield from seek_force(force, x, comp, p, (lo, hi), {"target": i})
        for it in range(p["max_iterations"] + 1):
            yield Mark("command", target=i, it=it, drive_mm=x, drive_force_n=force)
            yield Wait(p["settle_s"])
            r = yield _capture(p, i, it, target, _notched_model_mm(curve.params, force), info.robot)
            tip = _tip(r)
            if tip is None or it == p["max_iterations"]:
                break
            err = target - tip
            if math.hypot(*err) <= tol:
                break
            t = curve.slope(force)
            df = p["gain"] * float(err @ t) / float(t @ t)
            force = float(np.clip(force + df, 0.0, curve.force_n[-1]))
            x = float(np.clip(x + df * comp, lo, hi))
            yield Move(DRIVE, x, p["drive_speed_mm_s"], expected_loads_n={TENSION: max(force, 0.0)})
        yield Checkpoint(f"target {i}")
    yield Move(DRIVE, lo, p["drive_speed_mm_s"])


def _notched_model_mm(params, force_n: float) -> np.ndarray:
    """The static model's disk centres (robot frame mm: x axial, y lateral) at a drive force."""
    from models.notched import chain_frames, solve_static

    st = solve_static(max(force_n, 0.0), params)
    faces = chain_frames(st.joint_angles_rad, st.beam_tips_m, params)[:, :3, 3]
    c = 0.5 * (faces[0::2] + faces[1::2])
    return np.column_stack([c[:, 2], c[:, 0]]) * 1000.0


# ------------------------------------------------------------------------------ analysis
def _commands_within_limits(run: RunLog) -> tuple[int, int, float]:
    """(commands checked, commands outside the rig's travel, worst excess mm) from /commands."""
    limits = {n: a.get("limits_mm") for n, a in (run.rig.get("actuators") or {}).items()}
    n = bad = 0
    worst = 0.0
    for m in run.log.messages("/commands") if "/commands" in run.log.topics else ():
        d = m.data if isinstance(m.data, dict) else {}
        sp = d.get("setpoints") or {}
        lim = limits.get(d.get("device"))
        if lim is None or not isinstance(sp.get("position_mm"), int | float):
            continue
        n += 1
        x = float(sp["position_mm"])
        excess = max(lim[0] - x, x - lim[1], 0.0)
        if excess > 1e-6:
            bad += 1
            worst = max(worst, excess)
    return n, bad, worst


def analyse(run: RunLog) -> Scores:
    p = run.params
    s = Scores(NAME)
    tol = p["tolerance_mm"] if p["robot"] == "gccr" else p["notched_tolerance_mm"]
    targets = targets_mm(p, run.model_params_raw)
    starts = {e.get("target"): e["t_s"] for e in run.events if e.get("kind") == "target"}
    open_e, closed_e, rows = [], [], []
    for i, target in enumerate(targets):
        recs = run.markers_with("track", target=i)
        if not recs:
            raise ConfigError(f"shape-tracking: the log has no measured frame for target {i}")
        by_it: dict[int, list] = {}
        for r in recs:
            by_it.setdefault(int(r.tags["it"]), []).append(r)
        tips = {it: np.mean([x.robot_mm[-1] for x in rs], axis=0) for it, rs in sorted(by_it.items())}
        errs = {it: float(np.hypot(*(target - tip))) for it, tip in tips.items()}
        last = max(errs)
        within = [it for it, e in errs.items() if e <= tol]
        t0 = starts.get(i, recs[0].t_s)
        settle = (min(x.t_s for x in by_it[within[0]]) - t0) if within else float("nan")
        open_e.append(errs[0])
        closed_e.append(errs[last])
        tag = f"T{i}"
        s.add(f"tip_error_open_loop@{tag}", errs[0], "mm",
              doc="tip error after the feed-forward (model inverse)")
        s.add(f"tip_error_closed_loop@{tag}", errs[last], "mm", Limit.at_most(tol, 2 * tol), basis="sanity",
              doc="tip error at the end of the vision loop (within tolerance, or the step budget ran out)")
        s.add(f"iterations@{tag}", float(last), "", doc="vision corrections made")
        s.add(f"settling_time@{tag}", settle, "s",
              doc="from the target's first command to the first frame within tolerance (NaN: never)")
        rows.append({"target_mm": target.tolist(), "tips_mm": {str(k): v.tolist() for k, v in tips.items()},
                     "errors_mm": {str(k): v for k, v in errs.items()},
                     "open_loop_shape_mm": by_it[0][-1].robot_mm.tolist(),
                     "closed_loop_shape_mm": by_it[last][-1].robot_mm.tolist(),
                     "iterations": last, "settling_time_s": settle})
    mo, mc = float(np.mean(open_e)), float(np.mean(closed_e))
    paper = PAPER_RMSE_MM if p["robot"] == "notched" else None
    s.add("tip_error_open_loop_mm", mo, "mm", paper=paper,
          doc="mean tip error of the feed-forward alone over the targets"
              + (" (002 §5.2: its static model's feature-point RMSE 0.1629 mm)" if paper else ""))
    s.add("tip_error_open_loop_max_mm", float(np.max(open_e)), "mm", doc="largest open-loop tip error")
    s.add("tip_error_closed_loop_mm", mc, "mm", Limit.at_most(tol, 2 * tol), basis="sanity",
          doc=f"mean tip error with vision feedback over the targets (tolerance {tol:g} mm)")
    s.add("tip_error_closed_loop_max_mm", float(np.max(closed_e)), "mm", Limit.at_most(tol, 2 * tol),
          basis="sanity", doc="largest closed-loop tip error")
    ratio = mo / mc if mc > 0 else float("inf")
    s.add("open_over_closed_loop", ratio, "", Limit.at_least(5.0, 2.0), basis="sanity",
          doc="open-loop over closed-loop mean tip error: what the vision feedback gains")
    n_cmd, bad, worst = _commands_within_limits(run)
    s.add("commands_outside_travel", float(bad), "", Limit.at_most(0.0), basis="sanity",
          doc=f"/commands setpoints beyond the rig's travel limits ({n_cmd} checked; worst {worst:g} mm "
              "over)")
    s.truth = run.truth
    s.series = {"robot": p["robot"], "tolerance_mm": tol, "targets": rows}
    return s


def model_shapes(run) -> dict[float, np.ndarray]:
    """{frame t_s: the feed-forward model's shape (robot frame mm)} of the tracked frames (videos)."""
    from models.gccr_bending import bent_shape_m, bent_tip

    p = run.params
    cmds = {(e.get("target"), e.get("it")): e for e in run.events if e.get("kind") == "command"}
    out = {}
    robot = run.model_params_raw
    curve = NotchedCurve(_notched_params(robot)) if p["robot"] == "notched" else None
    for r in run.markers_with("track"):
        c = cmds.get((r.tags.get("target"), r.tags.get("it")))
        if c is None:
            continue
        if curve is None:
            out[r.frame_t_s] = bent_shape_m(bent_tip(c["length_m"], c["theta_rad"], _gccr_params(robot),
                                                     **_gccr_kw(p))) * 1000.0
        else:
            out[r.frame_t_s] = _notched_model_mm(curve.params, c["drive_force_n"])
    return out


def plot(series: dict, d, stem: str) -> list[str]:
    """(A) each target with the open-loop and the closed-loop measured shapes; (B) the tip error per
    iteration of the vision loop (log scale) with the tolerance."""
    plt = pyplot()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9.0, 4.4), gridspec_kw={"width_ratios": [1.2, 1.0]})
    for i, t in enumerate(series["targets"]):
        c = f"C{i}"
        ol = np.asarray(t["open_loop_shape_mm"], float).reshape(-1, 2)
        cl = np.asarray(t["closed_loop_shape_mm"], float).reshape(-1, 2)
        a1.plot(ol[:, 0], ol[:, 1], ":o", color=c, ms=2.5, mfc="none", lw=1)
        a1.plot(cl[:, 0], cl[:, 1], "-o", color=c, ms=2.5, lw=1.2)
        a1.plot(*t["target_mm"], "x", color=c, ms=9, mew=2, label=f"T{i}")
        its = sorted(int(k) for k in t["errors_mm"])
        a2.semilogy(its, [max(t["errors_mm"][str(k)], 1e-4) for k in its], "o-", color=c, label=f"T{i}")
    a2.axhline(series["tolerance_mm"], color="k", ls="--", lw=0.8, label="tolerance")
    gccr = series["robot"] == "gccr"
    a1.set_aspect("equal", adjustable="datalim")
    a1.set_xlabel("x along the base axis (mm)" if gccr else "axial (mm)")
    a1.set_ylabel("y up (mm)" if gccr else "lateral (mm)")
    a1.set_title("(A) × target, ··· open loop (model inverse), — closed loop", fontsize=8)
    a1.legend(fontsize=7, frameon=False)
    a2.set_xlabel("iteration (0 = feed-forward)")
    a2.set_ylabel("tip error (mm)")
    a2.set_title("(B) tip error per vision correction", fontsize=9)
    a2.legend(fontsize=7)
    fig.suptitle(f"Shape tracking, {series['robot']} robot: model inverse + vision feedback")
    return [save(fig, d, stem + ".png")]


EXPERIMENT = Experiment(
    name=NAME, title="Closed-loop shape tracking: model inverse + vision feedback (000 static model, "
                     "002 Algorithm 1)",
    paper="000, 002", fixture="gccr", params=ShapeTrackingParams, plan=plan, analyse=analyse,
    validate=validate,
    headline=("tip_error_open_loop_mm", "tip_error_closed_loop_mm", "open_over_closed_loop"),
    plots=(plot,), fixture_for=fixture_for, sim_camera_for=sim_camera_for, model_shapes=model_shapes,
    in_demo=False)  # run on demand: `bench demo` keeps the papers' eight experiments
