"""The GCCR bent by its rods under gravity: 000's static model with an imposed bend, and its inverse.

The three rods set the length and the bend (000 eq 1–2, docs/errata.md#000-eq-2): the common
rod displacement grows the robot, ΔL_i = −r θ cos(ψ_i − φ) bends it by θ in the plane φ
(φ = 0: the vertical bending plane, θ > 0 up, against gravity). Imposed bending is a rest
curvature κ_a = θ/L; under its own weight, the end load and the SAM moment the robot then
obeys EI(κ − κ_a) = P(b − y) − M_s (000 eq 8 with docs/errata.md#000-eq-8, κ and κ_a in the
sag sense). A constant κ_a is a constant moment: EI κ = P(b − y) − (M_s + EI θ_up/L), so the
paper's static model (000 eq 8–20 corrected, `models.cantilever.tip_load_solution`) solves it
with the moment M = M_s + EI θ/L — resisting when M ≥ 0, aiding the sag when the bend points
down (M < 0). ``model="exact"`` is the distributed-weight elastica (`models.elastica`) with
the same rest curvature (a tip moment EI κ_a) instead of the paper's lumped half-weight.

Frames: the robot frame of the bench (x along the base axis, y up), metres. The inverse
(`inverse_tip`) finds (L, θ) whose model tip is a target by least squares
(`scipy.optimize.least_squares`, bounded), started from the constant-curvature arc through the
target (no gravity); `rod_positions_mm` turns (L, θ) into rod positions from L0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from models.gccr import GccrParams, _sam_moment_scalar, circle_points, load_gccr_params
from models.inputs import checked
from models.kinematics import rod_length_changes

__all__ = ["BentTip", "bent_tip", "bent_shape_m", "inverse_tip", "rod_positions_mm", "tip_jacobian"]

MODELS = ("paper", "exact")


@dataclass(frozen=True)
class BentTip:
    """The model's tip (robot frame, m) for a length and an imposed bend."""

    length_m: float
    theta_rad: float
    x_m: float
    y_m: float
    tip_angle_rad: float  # tangent at the tip above the base axis


def _params(params) -> GccrParams:
    return load_gccr_params() if params is None else params


def _moment_nm(L: float, theta: float, p: GccrParams, sam: bool) -> float:
    ms = _sam_moment_scalar(L, p, p.sam_dls, p.sam_friction) if sam else 0.0
    return ms + p.ei_nm2 * theta / L


@checked
def bent_tip(length_m: float, theta_rad: float, params: GccrParams | None = None, *, tip_load_n: float = 0.0,
             end_mass_kg: float = 0.0, sam: bool = False, model: str = "paper") -> BentTip:
    """The model's tip for length L (m) and imposed bend θ (rad, up positive). `end_mass_kg`: a
    weighed guided end at the tip (its weight adds to the end load)."""
    from models.cantilever import tip_load_solution

    if model not in MODELS:
        raise ValueError(f"gccr_bending: model must be one of {MODELS}, got {model!r}")
    p = _params(params)
    L, th = float(length_m), float(theta_rad)
    if not (math.isfinite(L) and L > 0 and math.isfinite(th)):
        raise ValueError(f"gccr_bending: length_m > 0 and a finite theta_rad needed, got {length_m!r}, "
                         f"{theta_rad!r}")
    F = float(tip_load_n) + float(end_mass_kg) * p.gravity_m_s2
    if model == "exact":
        from models.elastica import solve_cantilever

        ms = _sam_moment_scalar(L, p, p.sam_dls, p.sam_friction) if sam else 0.0
        r = solve_cantilever(L, p.ei_nm2, weight_n_per_m=p.weight_n_per_m, tip_force_n=(0.0, -F),
                             tip_moment_nm=ms + p.ei_nm2 * th / L, n_points=41)
        return BentTip(L, th, float(r.x_m[-1]), float(r.y_m[-1]), float(r.theta_rad[-1]))
    P = 0.5 * p.weight_n_per_m * L + F
    M = _moment_nm(L, th, p, sam)
    sol = tip_load_solution(P * L * L / p.ei_nm2, abs(M) * L / p.ei_nm2,
                            sense="resisting" if M >= 0 else "aiding")
    a, b = sol.a_over_l * L, sol.b_over_l * L
    return BentTip(L, th, float(b), float(-a), float(-sol.theta0_rad))


@checked
def bent_shape_m(tip: BentTip, n_points: int = 41) -> np.ndarray:
    """The model's shape for the paper model: the eq-21 circle through base and tip tangent to the
    base axis (docs/errata.md#000-eq-21), (n, 2) robot frame m."""
    ab = circle_points(-tip.y_m, tip.x_m, n_points)
    return np.column_stack([ab[:, 1], -ab[:, 0]])


@checked
def tip_jacobian(length_m: float, theta_rad: float, params=None, *, h=(1e-4, 1e-4), **kw) -> np.ndarray:
    """∂(x, y)/∂(L, θ) of the model tip, central differences (2, 2)."""
    out = np.empty((2, 2))
    for j, step in enumerate(h):
        d = np.zeros(2)
        d[j] = step
        a = bent_tip(length_m + d[0], theta_rad + d[1], params, **kw)
        b = bent_tip(length_m - d[0], theta_rad - d[1], params, **kw)
        out[:, j] = [(a.x_m - b.x_m) / (2 * step), (a.y_m - b.y_m) / (2 * step)]
    return out


def _arc_guess(x: float, y: float) -> tuple[float, float]:
    """(L, θ) of the constant-curvature arc from the base (tangent to the x axis) through (x, y)."""
    if abs(y) < 1e-12:
        return max(x, 1e-6), 0.0
    R = (x * x + y * y) / (2 * y)   # signed radius, centre at (0, R)
    theta = 2.0 * math.atan2(y, x)
    return abs(R * theta), theta


@checked
def inverse_tip(target_m, params: GccrParams | None = None, *, bounds=((0.2, 0.8), (-1.2, 1.2)),
                start=None, **kw) -> tuple[float, float, float]:
    """(L, θ, residual m): the length and bend whose model tip (`bent_tip`) is `target_m` (x, y),
    within `bounds` ((L_min, L_max), (θ_min, θ_max)). `start`: (L, θ) to begin from (default the
    arc through the target, raised by the gravity the arc ignores)."""
    from scipy.optimize import least_squares

    x, y = (float(v) for v in target_m)
    lo = np.array([bounds[0][0], bounds[1][0]], float)
    hi = np.array([bounds[0][1], bounds[1][1]], float)
    x0 = np.clip(np.array(start if start is not None else _arc_guess(x, y), float), lo + 1e-9, hi - 1e-9)

    def res(u):
        try:
            t = bent_tip(u[0], u[1], params, **kw)
        except ValueError:
            return np.array([1.0, 1.0])
        return np.array([t.x_m - x, t.y_m - y])

    sol = least_squares(res, x0, bounds=(lo, hi), x_scale=np.array([0.1, 0.3]), xtol=1e-12, ftol=1e-12,
                        gtol=1e-12, max_nfev=200)
    return float(sol.x[0]), float(sol.x[1]), float(np.hypot(*sol.fun))


@checked
def rod_positions_mm(length_m: float, theta_rad: float, params: GccrParams | None = None,
                     l0_m: float | None = None) -> np.ndarray:
    """Rod positions (mm from L0) for length L and bend θ in the vertical plane (000 eq 1–2):
    (L − L0) + ΔL_i, ΔL_i = −r θ cos ψ_i."""
    p = _params(params)
    L0 = p.length_min_m if l0_m is None else l0_m
    dl = rod_length_changes(theta_rad, 0.0, p.rod_radius_m)
    return (float(length_m) - L0 + np.asarray(dl, float)) * 1000.0
