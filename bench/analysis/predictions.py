"""The models' predictions for the bench's robots (the papers' three prototypes unless the bench
config's [robot] describes others: `models.robot`), as readable tables.

`print_predictions()` (or `predictions_text()`) is what `bench demo` prints before the
experiments:

* GCCR (000): tip deflection a (along gravity), b (along the base axis) and tip angle θ0
  at L = 0.20 … 0.75 m, with and without SAM, the paper's static model vs the exact
  distributed-weight elastica; the load/deflection stiffness and the SAM compensation
  distance at 0.75 m; the paper's reproducible rates (87.1 %, 10.4 %, 79.6 %).
* Notched robot (002): tip position at drive forces 3, 5, 7 N (Algorithm 1).
* Arm / lead-screw cylinders (004): series stiffness of the cylinders (eq 13) over their
  stroke and the arm's stiffness at a few postures.
"""

from __future__ import annotations

import io
import math
import sys

import numpy as np

from models import arm, gccr, notched, stiffness

NOTCHED_FORCES_N = (3.0, 5.0, 7.0)  # 002 Fig 12B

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


def _gccr_lines(robot: dict) -> list[str]:
    p = gccr.load_gccr_params(robot["gccr"])
    out = [f"GCCR with SAM (paper 000, docs/errata.md readings; EI = {p.ei_nm2:.4g} N·m²,"
           f" Ξ = {p.xi_kg_per_m:.3g} kg/m)"]
    for load in (0.0, p.tip_load_max_n):
        out.append(f"  end load F_cp = {load:.2f} N      a = sag along gravity, b = along the base axis (mm)")
        out.append("   L (m)  M_s (N·m) | paper SAM: a      b    θ0(°) | paper no SAM: a | "
                   "exact SAM: a      b    θ0(°) | exact no SAM: a")
        for L in robot_lengths(robot):
            ps = gccr.paper_shape(L, p, tip_load_n=load, n_points=2)
            pn = gccr.paper_shape(L, p, tip_load_n=load, sam=False, n_points=2)
            es = gccr.exact_shape(L, p, tip_load_n=load, n_points=2)
            en = gccr.exact_shape(L, p, tip_load_n=load, sam=False, n_points=2)
            out.append(f"   {L:4.2f}   {ps.moment_nm:7.4f}  | {1e3 * ps.a_m:13.1f} {1e3 * ps.b_m:6.1f}"
                       f" {math.degrees(ps.theta0_rad):6.2f} | {1e3 * pn.a_m:15.1f} |"
                       f" {1e3 * es.a_m:12.1f} {1e3 * es.b_m:6.1f} {math.degrees(es.theta0_rad):6.2f} |"
                       f" {1e3 * en.a_m:15.1f}")
    L = p.length_max_m
    ks = {(m, s): gccr.model_stiffness(L, p, sam=s, model=m)
          for m in ("paper", "exact") for s in (True, False)}
    out.append(f"  stiffness k_r at L = {L:.2f} m (fit 0.1–{p.tip_load_max_n:.1f} N, eq 22), N/m:"
               f" paper {ks['paper', True]:.2f} (SAM) / {ks['paper', False]:.2f} (no SAM);"
               f" exact {ks['exact', True]:.2f} / {ks['exact', False]:.2f}")
    out.append(f"  SAM compensation distance at {L:.2f} m (Table 4 CD_p, paper 97 mm):"
               f" paper model {1e3 * gccr.compensation_distance_m(L, p):.1f} mm,"
               f" exact {1e3 * gccr.compensation_distance_m(L, p, model='exact'):.1f} mm")
    stretch = 100 * gccr.cable_stretch_rate(p.cable_d_m, 0.3)
    bend = 100 * gccr.cable_bend_rate(math.pi / 4)
    gain = 100 * gccr.stiffness_enhancement(3.18, 1.77)
    out.append(f"  paper's numbers: cable rate stretching {stretch:.1f} % (87.1), horizontal bending π/4"
               f" {bend:.1f} % (10.4), stiffness gain 3.18 vs 1.77 N/m {gain:.2f} % (\"nearly 79.6\")")
    return out


def _notched_lines(robot: dict) -> list[str]:
    p = notched.load_notched_params(robot["notched"])
    out = [f"Notched continuum robot (paper 002, Algorithm 1; {p.n_joints} joints,"
           f" length {1e3 * p.length_m:.0f} mm)"]
    out.append("   F (N)  direction |  tip x (mm)  tip z (mm)  tip angle (°) | iterations")
    for direction in ("forward", "reverse"):
        for F in NOTCHED_FORCES_N:
            r = notched.solve_static(F, p, direction=direction)
            out.append(f"   {F:4.1f}   {direction:9s} | {1e3 * r.tip_m[0]:10.3f} {1e3 * r.tip_m[2]:11.3f}"
                       f" {math.degrees(r.tip_angle_rad):14.2f} | {r.iterations:6d}")
    return out


ARM_POSTURES_DEG = ((-30.0, -65.0), (0.0, -30.0), (30.0, -30.0), (65.0, 0.0))  # (β1, ψ)


def _arm_lines(robot: dict) -> list[str]:
    p = arm.load_arm_params(robot["arm"])
    out = ["Arm with lead-screw cylinders (paper 004; series stiffness eq 13, compliance eq 6–12)"]
    for name, cyl in (("big", p.big_cylinder), ("small", p.small_cylinder)):
        ks = [stiffness.cylinder_stiffness_n_per_m(L, cyl)
              for L in np.linspace(cyl.min_length_m, cyl.max_length_m, 3)]
        out.append(f"  {name:5s} cylinder K (N/µm) at min / mid / max stroke: "
                   + " / ".join(f"{k / stiffness.N_PER_UM:.0f}" for k in ks))
    out.append("   β1 (°)  ψ (°) | wrist x, z (m) | cylinders K big, small (N/µm) |"
               " 1/C_ii x, z, y (N/µm) | K_ii x, z, y (N/µm)")
    for b1, psi in ARM_POSTURES_DEG:
        c = arm.compliance(math.radians(b1), math.radians(psi), p)
        g = c.pose.wrist_m
        kb, ks_ = (k / stiffness.N_PER_UM for k in c.cylinder_stiffness_n_per_m)
        d = c.directional_n_per_um
        kd = c.K_diag_n_per_m / 1e6
        out.append(f"   {b1:6.1f} {psi:6.1f} | {g[0]:6.3f} {g[1]:6.3f}  | {kb:13.0f} {ks_:6.0f}        |"
                   f" {d[0]:6.1f} {d[1]:6.1f} {d[2]:6.2f} | {kd[0]:6.1f} {kd[1]:6.1f} {kd[2]:6.2f}")
    return out


def print_predictions(file=sys.stdout, robot: dict | None = None) -> None:
    """Print the tables of the model predictions of the robot description `robot` (`models.robot`
    tables; None: the papers' three prototypes) to ``file``."""
    from models.robot import robot_tables

    robot = robot if robot is not None else robot_tables()
    for block in (_gccr_lines(robot), _notched_lines(robot), _arm_lines(robot)):
        for line in block:
            print(line, file=file)
        print(file=file)


def predictions_text(robot: dict | None = None) -> str:
    """The tables of :func:`print_predictions` as one string (``bench demo`` prints it)."""
    buf = io.StringIO()
    print_predictions(buf, robot)
    return buf.getvalue().rstrip("\n")
