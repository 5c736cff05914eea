"""Notched continuum robot of paper 002: friction, statics, kinematics, friction rig.

Frame (one bending plane): z along the undeformed axis, x lateral toward the
pulled cable, y = z × x; origin at the centre of the proximal face of the base
disk, so the straight robot's tip is (0, 0, 0.066). A joint angle θ_i > 0
bends toward the pulled cable (toward +x), i.e. Rot(Y, θ_i) (002 eq 38).

Robot (002 §2–4, ERRATA): n joints, each a pair of flexure strips of length l
(one BCM beam, `models.bcm`, with EI of both strips), between n + 1 rigid disks
of height h_g; the pulled cable runs through holes at offset r_c.

* Tension at a hole edge (002 eq 12–18, ERRATA default "node" model): the cable
  turns by β; with the normal force N on the bisector of the turn,
  (T_in − T_out) cos(β/2) = μN and (T_in + T_out) sin(β/2) = N give
  k = T_out/T_in = (1 − μ tan(β/2)) / (1 + μ tan(β/2)) (loading, "forward",
  k < 1) and 1/k (unloading, "reverse"). The printed eq 17 (which does not
  follow from eq 13–15; it is ≈ 1 − 2μβ, twice the friction of the node and
  capstan models) is `model="printed"`: k = (√(1 + σ²(1 + μ²)) ∓ μσ)²/(1 + σ²),
  σ = tan β. Each joint's cable turns at two hole edges by β = θ_i/2 each.
* Statics (Algorithm 1, eq 19–32, ERRATA): the body distal to joint i is loaded
  only by the cable segment crossing notch i, tension F_i along U_i→W_{i−1}
  (eq 22–26, eq 23 with r_c), applied at U_i, moment (U_i − O_i′) × F_i
  (eq 27, ERRATA sign), F_1 = k(θ_1/2) F_0, F_i = k(θ_{i−1}/2) k(θ_i/2) F_{i−1}
  (eq 29, ERRATA indexing). The BCM beam gets the axial compression
  P = −F_iz and the transverse force F_ix; its end is X_i = l·ŷ (lateral),
  Z_i = l·x̂ (axial), θ_i (eq 30–32 with the ERRATA denominator and axes).
  Because F_i depends only on θ_1…θ_i, the fixed point of Algorithm 1 is
  lower-triangular in the joint index: each joint's 3-unknown fixed point
  (θ_i, X_i, Z_i) is solved in turn — the same solution as iterating all joints
  together (tested against a literal Algorithm 1). Per map evaluation the BCM's
  linear dependence of the lateral deflection X on itself (through the cable
  direction) is solved exactly, the remaining dominant eigenvalue ρ of the map is
  removed by a secant relaxation ω = 1/(1 − ρ) on θ, and each joint is warm-
  started by Lagrange extrapolation in its input tension from the joints already
  solved (all joints are the same beam). Convergence: |G(θ) − θ| ≤ tol_rad per
  joint (1e-9 default; the paper's 1e-5 via tol_rad=1e-5), typically after 1–4
  evaluations; `iterations` reports the evaluations summed over the joints.
* Kinematics: static-model chain (eq 38–39, ERRATA: Rot(Z, Φ) first, one factor
  per joint) and PCC (eq 33–37, d_c = 2 r_c); cable length eq 40 with (n + 1)·h_g;
  inverse kinematics by polynomial fitting (eq 41–43, atan2).
* Friction rig (002 §5.1): cable angles eq 44 (√(H_i² + d²)), μ from eq 47 (the
  small root of eq 45–46), friction force eq 48.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from models.bcm import MAX_COMPRESSION, MAX_DEFLECTION
from models.params import ParamError, load_params, resolve_path

__all__ = [
    "ConvergenceError",
    "FrictionRigParams",
    "NotchedParams",
    "StaticResult",
    "StaticBatchResult",
    "RigAngles",
    "PccResult",
    "CableLengthFit",
    "load_notched_params",
    "tension_ratio",
    "solve_static",
    "solve_static_batch",
    "chain_frames",
    "forward_kinematics",
    "backbone_points_m",
    "cable_length_m",
    "pcc_joint_angle",
    "pcc_cable_lengths",
    "pcc_from_cable_lengths",
    "fit_inverse_kinematics",
    "rig_angles",
    "friction_coefficient",
    "friction_force",
]

_POS = {"min": 0.0, "min_exclusive": True}


class ConvergenceError(ValueError):
    """The static model's fixed-point iteration did not converge."""


@dataclass(frozen=True)
class FrictionRigParams:
    """Geometry of the friction-coefficient rig (002 Fig 9, eq 44). Guessed values."""

    d_m: float = field(metadata=_POS)
    l_a_m: float = field(metadata=_POS)
    h_a_m: float = field(metadata=_POS)
    l_i_m: float = field(metadata={"min": 0.0})
    wheel_radius_m: float = field(metadata={"min": 0.0})
    heights_m: tuple[float, ...] = field(metadata=_POS)


@dataclass(frozen=True)
class NotchedParams:
    """The notched robot prototype (002 Table 2 with ERRATA), `models/params/notched.toml`."""

    youngs_modulus_pa: float = field(metadata=_POS)
    beam_length_m: float = field(metadata=_POS)
    beam_thickness_m: float = field(metadata=_POS)
    beam_depth_m: float = field(metadata=_POS)
    n_strips: int = field(metadata={"min": 1})
    n_joints: int = field(metadata={"min": 1, "max": 200})
    disk_height_m: float = field(metadata={"min": 0.0})
    cable_offset_m: float = field(metadata=_POS)
    outer_diameter_m: float = field(metadata=_POS)
    inner_diameter_m: float = field(metadata={"min": 0.0})
    mu: float = field(metadata={"min": 0.0})
    friction_rig: FrictionRigParams | None = None

    @property
    def second_moment_m4(self) -> float:
        """I = n_strips · depth · T³/12 (ERRATA)."""
        return self.n_strips * self.beam_depth_m * self.beam_thickness_m**3 / 12.0

    @property
    def ei_nm2(self) -> float:
        return self.youngs_modulus_pa * self.second_moment_m4

    @property
    def cable_spacing_m(self) -> float:
        """d_c = 2 r_c, the distance between the two cables (ERRATA eq 33)."""
        return 2.0 * self.cable_offset_m

    @property
    def length_m(self) -> float:
        """Straight length n·l + (n + 1)·h_g."""
        return self.n_joints * self.beam_length_m + (self.n_joints + 1) * self.disk_height_m


def load_notched_params(source="notched") -> NotchedParams:
    """Load a notched parameter set (`source` as for `models.params.load_params`: bundled name,
    path or dict) and check its geometry; every error (`ParamError`) names the key and the file."""
    p = load_params(source, NotchedParams)
    where = "<dict>" if isinstance(source, dict) else str(resolve_path(source))
    problems = []
    if not p.inner_diameter_m < p.outer_diameter_m:
        problems.append(f"inner_diameter_m ({p.inner_diameter_m}) must be < outer_diameter_m "
                        f"({p.outer_diameter_m})")
    if not p.cable_offset_m < 0.5 * p.outer_diameter_m:
        problems.append(f"cable_offset_m ({p.cable_offset_m}) must be < outer_diameter_m/2 "
                        f"({0.5 * p.outer_diameter_m}): the cable runs inside the robot")
    rig = p.friction_rig
    if rig is not None:
        if not rig.heights_m:
            problems.append("[friction_rig] heights_m must list at least one height")
        elif not rig.h_a_m > max(rig.heights_m):
            problems.append(f"[friction_rig] h_a_m ({rig.h_a_m}) must exceed every heights_m "
                            f"(max {max(rig.heights_m)})")
    if problems:
        raise ParamError(f"{where}: " + "; ".join(problems))
    return p


@functools.lru_cache(maxsize=1)
def _bundled() -> NotchedParams:
    return load_notched_params("notched")


def _params(params: NotchedParams | None) -> NotchedParams:
    if params is None:
        return _bundled()
    if not isinstance(params, NotchedParams):
        raise TypeError(f"params must be a NotchedParams or None, got {type(params).__name__}")
    return params


# --------------------------------------------------------------------------- friction at a hole


def _check_mu(mu: float) -> float:
    mu = float(mu)
    if not math.isfinite(mu) or mu < 0.0:
        raise ValueError(f"friction coefficient mu must be finite and >= 0, got {mu!r}")
    return mu


def _sign(direction: str) -> float:
    if direction == "forward":
        return 1.0
    if direction == "reverse":
        return -1.0
    raise ValueError(f"direction must be 'forward' (loading) or 'reverse' (unloading), got {direction!r}")


def tension_ratio(beta_rad, mu, direction: str = "forward", *, model: str = "node"):
    """T_out/T_in of a cable turning by β over a hole edge (002 eq 12–18, ERRATA).

    model="node" (default): k = (1 − μ tan(β/2)) / (1 + μ tan(β/2)) forward
    (loading, k < 1), its inverse reverse. model="printed": the printed eq 17,
    k = (√(1 + σ²(1 + μ²)) − μσ)² / (1 + σ²), σ = tan β (forward; reverse = 1/k).
    The turn angle enters as |β|. Raises ValueError for μ < 0, non-finite input,
    |β| ≥ π, or a forward turn that locks the cable (μ tan(|β|/2) ≥ 1).
    """
    mu = _check_mu(mu)
    sgn = _sign(direction)
    b = np.abs(np.asarray(beta_rad, dtype=float))
    if not np.all(np.isfinite(b)):
        raise ValueError(f"tension_ratio: beta_rad must be finite, got {beta_rad!r}")
    if np.any(b >= math.pi):
        raise ValueError(f"tension_ratio: |beta_rad| must be < pi, got {beta_rad!r}")
    if model == "node":
        q = mu * np.tan(0.5 * b)
        if np.any(q >= 1.0):
            raise ValueError(
                f"tension_ratio: mu·tan(beta/2) >= 1 (mu={mu}, beta={beta_rad!r}): the cable locks"
            )
        k = (1.0 - q) / (1.0 + q)
    elif model == "printed":
        if np.any(b >= math.pi / 2):
            raise ValueError(f"tension_ratio: printed eq 17 needs |beta| < pi/2, got {beta_rad!r}")
        s = np.tan(b)
        k = (np.sqrt(1.0 + s * s * (1.0 + mu * mu)) - mu * s) ** 2 / (1.0 + s * s)
    else:
        raise ValueError(f"tension_ratio: model must be 'node' or 'printed', got {model!r}")
    if sgn < 0:
        k = 1.0 / k
    return float(k) if np.ndim(k) == 0 else k


# --------------------------------------------------------------------------- static model


@dataclass(frozen=True, eq=False)
class StaticResult:
    """Equilibrium of the notched robot under one drive force (002 Algorithm 1)."""

    drive_force_n: float
    joint_angles_rad: np.ndarray  # (n,) bend θ_i of each joint's beam
    tip_m: np.ndarray  # (3,) (x lateral toward the pulled cable, y, z axial)
    tip_angle_rad: float  # Σ θ_i, the tip tangent's angle from the base axis
    beam_tips_m: np.ndarray  # (n, 2) beam end (lateral X_i, axial Z_i) in the joint's base frame
    tensions_n: np.ndarray  # (n,) cable tension F_i across notch i
    cable_length_m: float  # pulled cable between the base's proximal face and the tip (eq 40)
    iterations: int  # fixed-point map evaluations, summed over the joints
    converged: bool
    mu: float
    direction: str
    params: NotchedParams = field(repr=False)

    @property
    def points_m(self) -> np.ndarray:
        """(2n + 2, 3) centres of the disk faces, base → tip (`backbone_points_m`)."""
        return backbone_points_m(self.joint_angles_rad, self.beam_tips_m, self.params)


@dataclass(frozen=True, eq=False)
class StaticBatchResult:
    """`solve_static_batch`: the fields of `StaticResult` with a leading batch axis."""

    drive_force_n: np.ndarray  # (N,)
    joint_angles_rad: np.ndarray  # (N, n)
    tip_m: np.ndarray  # (N, 3)
    tip_angle_rad: np.ndarray  # (N,)
    beam_tips_m: np.ndarray  # (N, n, 2)
    tensions_n: np.ndarray  # (N, n)
    cable_length_m: np.ndarray  # (N,)
    iterations: np.ndarray  # (N,) int
    converged: np.ndarray  # (N,) bool
    mu: float
    direction: str
    params: NotchedParams = field(repr=False)

    def __len__(self) -> int:
        return int(self.drive_force_n.shape[0])


@functools.lru_cache(maxsize=32)
def _constants(p: NotchedParams) -> tuple[float, float, float, float, float, int, float]:
    l = p.beam_length_m
    ei = p.ei_nm2
    return (
        p.cable_offset_m / l,  # rb
        l * l / ei,  # force scale: f = F l²/EI
        (p.beam_thickness_m / l) ** 2 / 12.0,  # t²/12
        l,
        p.disk_height_m,
        p.n_joints,
        ei,
    )


def _check_options(mu, direction, friction_model, tol_rad, max_iter, params):
    p = _params(params)
    mu = p.mu if mu is None else _check_mu(mu)
    sgn = _sign(direction)
    if friction_model not in ("node", "printed"):
        raise ValueError(f"friction_model must be 'node' or 'printed', got {friction_model!r}")
    if not (isinstance(tol_rad, (int, float)) and math.isfinite(tol_rad) and tol_rad > 0):
        raise ValueError(f"tol_rad must be a positive number, got {tol_rad!r}")
    if not (isinstance(max_iter, int) and max_iter >= 1):
        raise ValueError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    return p, mu, sgn


def _range_error(what: str, joint: int, force: float) -> ValueError:
    return ValueError(
        f"notched static model: {what} at joint {joint} for drive force {force:g} N — "
        "outside the BCM's range (002 §3.1); reduce the drive force"
    )


def _check_joint(y: float, P: float, k: float, max_deflection: float | None, joint: int, force: float):
    if max_deflection is not None and abs(y) > max_deflection:
        raise _range_error(f"beam deflection |y|/l = {abs(y):.4g} > {max_deflection:g}", joint, force)
    if P > MAX_COMPRESSION:
        raise _range_error(f"axial load f_x = {P:.4g} > {MAX_COMPRESSION:g}", joint, force)
    if not k > 0.0:
        raise ValueError(f"notched static model: the cable locks at joint {joint} (mu·tan(beta/2) >= 1)")


def solve_static(
    drive_force_n: float,
    params: NotchedParams | None = None,
    *,
    mu: float | None = None,
    direction: str = "forward",
    friction_model: str = "node",
    tol_rad: float = 1e-9,
    max_iter: int = 100,
    max_deflection: float | None = MAX_DEFLECTION,
) -> StaticResult:
    """Static equilibrium under the drive force F_0 (002 Algorithm 1, eq 19–32, ERRATA).

    mu: cable friction (None → params.mu, 0.15 for the bundled set); direction "forward" (loading)
    or "reverse" (unloading); friction_model "node" (ERRATA default) or
    "printed" (eq 17). Raises ValueError for a negative or non-finite force,
    bad options, loads beyond the BCM's range, and `ConvergenceError` when the
    iteration does not reach tol_rad within max_iter map evaluations per joint.
    """
    f0 = drive_force_n
    if isinstance(f0, bool) or not isinstance(f0, (int, float)):
        try:
            f0 = float(f0)
        except (TypeError, ValueError):
            raise ValueError(f"drive_force_n must be a number, got {drive_force_n!r}") from None
    f0 = float(f0)
    if not (math.isfinite(f0) and f0 >= 0.0):
        raise ValueError(f"drive_force_n must be finite and >= 0 (N), got {drive_force_n!r}")
    p, mu, sgn = _check_options(mu, direction, friction_model, tol_rad, max_iter, params)
    rb, fs, t2_12, l, hg, n, _ = _constants(p)
    printed = friction_model == "printed"
    mus = sgn * mu
    cos, sin, sqrt, tan = math.cos, math.sin, math.sqrt, math.tan

    def kr(b):  # tension ratio for a turn b >= 0 (inline copy of tension_ratio)
        if printed:
            s = tan(b)
            kf = (sqrt(1.0 + s * s * (1.0 + mu * mu)) - mu * s) ** 2 / (1.0 + s * s)
            return kf if sgn > 0 else 1.0 / kf
        q = mus * tan(0.5 * b)
        return (1.0 - q) / (1.0 + q)

    f_in = f0 * fs  # non-dimensional tension F l²/EI before the W_{j-1} turn
    om = 1.0
    fins: list[float] = []
    thetas: list[float] = []
    xs: list[float] = []
    zs: list[float] = []
    tens: list[float] = []
    total = 0
    for j in range(n):
        th, X, W = _guess_scalar(f_in, rb, fins, thetas, xs, zs)
        Z = 1.0 - W
        th_p = r_p = 0.0
        have_prev = False
        for it in range(1, max_iter + 1):  # noqa: B007 (used after the loop)
            c = cos(th)
            s = sin(th)
            ux0 = rb * (1.0 - c)
            uz = rb * s - Z
            ux = ux0 - X
            nn = sqrt(ux * ux + uz * uz)
            if printed:
                k = kr(abs(0.5 * th))
            else:
                q = mus * tan(0.25 * abs(th))
                k = (1.0 - q) / (1.0 + q)
            g = f_in * k / nn
            P = -g * uz  # axial compression (BCM f_x)
            det = 12.0 - 5.2 * P + 0.15 * P * P
            a11 = (4.0 - P * (2.0 / 15.0)) / det
            a12 = (6.0 - 0.1 * P) / det
            a22 = (12.0 - 1.2 * P) / det
            # lateral end deflection solved implicitly: X = y_BCM(f_y(X), m(X)) is linear in X
            a1 = a11 - a12 * rb * s
            yn = (a1 * g * ux0 + a12 * rb * c * P) / (1.0 + a1 * g)
            fy = g * (ux0 - yn)
            m = rb * (c * P - s * fy)  # (U_i − O_i′) × F_i (ERRATA eq 27)
            tn = a12 * fy + a22 * m
            xn = (
                1.0
                - P * t2_12
                - 0.6 * yn * yn
                + 0.1 * yn * tn
                - tn * tn / 15.0
                - P * (yn * yn / 700.0 - yn * tn / 700.0 + tn * tn * (11.0 / 6300.0))
            )
            r = tn - th
            if abs(r) <= tol_rad:
                break
            if not math.isfinite(r):
                raise ConvergenceError(
                    f"notched static model diverged at joint {j + 1} for drive force {f0:g} N"
                )
            if have_prev:
                dth = th - th_p
                if abs(dth) > 1e-13:
                    sl = (r - r_p) / dth
                    if sl < -0.2:
                        om = -1.0 / sl
            th_p, r_p, have_prev = th, r, True
            th += om * r
            X = yn
            Z = xn
        else:
            raise ConvergenceError(
                f"notched static model: joint {j + 1} not converged to {tol_rad:g} rad in {max_iter} "
                f"iterations for drive force {f0:g} N (last step {abs(r):.3g} rad)"
            )
        total += it
        if (max_deflection is not None and abs(yn) > max_deflection) or P > MAX_COMPRESSION or not k > 0.0:
            _check_joint(yn, P, k, max_deflection, j + 1, f0)
        if printed:
            kj = kr(abs(0.5 * tn))
        else:
            q = mus * tan(0.25 * abs(tn))
            kj = (1.0 - q) / (1.0 + q)
        fins.append(f_in)
        thetas.append(tn)
        xs.append(yn)
        zs.append(xn)
        fi = f_in * kj  # F_j = F_in·k(θ_j/2) at the converged θ_j (W_{j-1} turn)
        tens.append(fi)
        f_in = fi * kj  # the U_j turn into disk j
    # planar forward kinematics (eq 38–39 with Φ = 0) and cable length (eq 40)
    phi = 0.0
    cph, sph = 1.0, 0.0  # cos/sin of the heading, by angle addition
    px = 0.0
    pz = hg
    cable = (n + 1) * hg
    for j in range(n):
        bx, bz = xs[j] * l, zs[j] * l
        px += bz * sph + bx * cph
        pz += bz * cph - bx * sph
        c, s = cos(thetas[j]), sin(thetas[j])
        cable += l * sqrt((rb * (1.0 - c) - xs[j]) ** 2 + (rb * s - zs[j]) ** 2)
        phi += thetas[j]
        cph, sph = cph * c - sph * s, sph * c + cph * s
        px += hg * sph
        pz += hg * cph
    inv_fs = 1.0 / fs
    return StaticResult(
        drive_force_n=f0,
        joint_angles_rad=np.array(thetas),
        tip_m=np.array((px, 0.0, pz)),
        tip_angle_rad=phi,
        beam_tips_m=np.array((xs, zs)).T * l,
        tensions_n=np.array(tens) * inv_fs,
        cable_length_m=cable,
        iterations=total,
        converged=True,
        mu=mu,
        direction=direction,
        params=p,
    )


_CHUNK = 16384
#: batches at least this large warm-start every joint from a table of the one-joint solution
_TABLE_MIN = 4096
_TABLE_NODES = 4097


def solve_static_batch(
    drive_forces_n,
    params: NotchedParams | None = None,
    *,
    mu: float | None = None,
    direction: str = "forward",
    friction_model: str = "node",
    tol_rad: float = 1e-9,
    max_iter: int = 100,
    max_deflection: float | None = MAX_DEFLECTION,
) -> StaticBatchResult:
    """`solve_static` for many drive forces at once (numpy-vectorised, same fixed point).

    Each element runs the scalar iteration (same map, relaxation and stopping rule
    |G(θ) − θ| ≤ tol_rad per joint, same range checks). Small batches also use the
    scalar warm starts, so they reproduce `solve_static` to rounding, iteration
    counts included. Batches of ≥ 4096 elements warm-start every joint from a
    table of the one-joint solution over the input tension (all joints are the
    same beam), solved once per call; the iteration then stops after about one
    map evaluation per joint. Both reach the same fixed point within the
    tolerance (agreement with `solve_static` ~1e-11 rad, tested), only the
    `iterations` counts differ. Raises ValueError / ConvergenceError naming the
    first bad element; nothing is returned when any element fails.
    """
    f0 = np.asarray(drive_forces_n, dtype=float)
    if f0.ndim != 1:
        raise ValueError(f"drive_forces_n must be a 1-D sequence, got shape {f0.shape}")
    bad = ~(np.isfinite(f0) & (f0 >= 0.0))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"drive_forces_n[{i}] must be finite and >= 0 (N), got {f0[i]!r}")
    p, mu, sgn = _check_options(mu, direction, friction_model, tol_rad, max_iter, params)
    rb, fs, t2_12, l, hg, n, _ = _constants(p)
    N = f0.shape[0]
    th_out = np.empty((n, N))
    x_out = np.empty((n, N))
    z_out = np.empty((n, N))
    ten_out = np.empty((n, N))
    tip = np.zeros((3, N))
    phi = np.empty(N)
    cable = np.empty(N)
    its = np.zeros(N, dtype=np.int64)
    printed = friction_model == "printed"
    kern = (rb, t2_12, mu, sgn, printed)
    table = None
    with np.errstate(invalid="ignore", divide="ignore"):
        if N >= _TABLE_MIN and float(f0.max()) > 0.0:
            table = _joint_table(f0, p, mu, direction, friction_model, max_iter, max_deflection, kern, fs)
        for a in range(0, N, _CHUNK):
            b = min(N, a + _CHUNK)
            sl = slice(a, b)
            _batch_chunk(
                f0[sl], fs, n, kern, (tol_rad, max_iter, max_deflection, l, hg), table,
                th_out[:, sl], x_out[:, sl], z_out[:, sl], ten_out[:, sl],
                its[sl], tip[:, sl], phi[sl], cable[sl],
            )
    return StaticBatchResult(
        drive_force_n=f0.copy(),
        joint_angles_rad=np.ascontiguousarray(th_out.T),
        tip_m=np.ascontiguousarray(tip.T),
        tip_angle_rad=phi,
        beam_tips_m=np.stack((x_out.T, z_out.T), axis=2) * l,
        tensions_n=np.ascontiguousarray(ten_out.T) / fs,
        cable_length_m=cable,
        iterations=its,
        converged=np.ones(N, dtype=bool),
        mu=mu,
        direction=direction,
        params=p,
    )


def _k_batch(b, mu, sgn, printed):
    """Tension ratio for turns b >= 0 (arrays), as in `tension_ratio`."""
    return _k_from_u(np.abs(np.tan(0.5 * b)), mu, sgn, printed)


def _k_from_u(au, mu, sgn, printed):
    """Tension ratio of a turn β = |θ|/2 from au = |tan(θ/4)| = tan(β/2) (arrays)."""
    if printed:
        s = (2.0 * au) / (1.0 - au * au)  # tan β
        kf = (np.sqrt(1.0 + s * s * (1.0 + mu * mu)) - mu * s) ** 2 / (1.0 + s * s)
        return kf if sgn > 0 else 1.0 / kf
    q = au * (sgn * mu)
    return (1.0 - q) / (1.0 + q)


def _sincos_quarter(th):
    """(sin θ, cos θ, |tan(θ/4)|) from one tan (numpy's tan is SIMD-fast, sin/cos are not)."""
    u = np.tan(0.25 * th)
    u2 = u * u
    den = 1.0 + u2
    den *= den
    np.divide(1.0, den, out=den)
    s = (1.0 - u2) * u
    s *= 4.0 * den
    c = (u2 - 6.0) * u2
    c += 1.0
    c *= den
    np.abs(u, out=u)
    return s, c, u


def _joint_batch(fin, th, X, Z, om, kern, tol, max_iter, joint, f0):
    """Iterate one joint's fixed point for arrays of input tensions (the scalar loop, masked).

    Returns (θ, X, Z, k, P, evaluations, ω) per element. Elements leave the
    iteration as soon as their own |G(θ) − θ| ≤ tol.
    """
    rb, t2_12, mu, sgn, printed = kern
    M = fin.shape[0]
    th_o, x_o, z_o = np.empty(M), np.empty(M), np.empty(M)
    k_o, p_o, om_o = np.empty(M), np.empty(M), np.empty(M)
    its = np.empty(M, dtype=np.int64)
    idx = None  # None: every element still active
    th_p = r_p = None
    for it in range(1, max_iter + 1):
        s, c, au = _sincos_quarter(th)
        ux0 = 1.0 - c
        ux0 *= rb
        uz = rb * s
        uz -= Z
        ux = ux0 - X
        nn = ux * ux
        nn += uz * uz
        np.sqrt(nn, out=nn)
        k = _k_from_u(au, mu, sgn, printed)
        g = fin * k
        g /= nn
        P = g * uz
        np.negative(P, out=P)
        inv = (0.15 * P - 5.2) * P
        inv += 12.0
        np.divide(1.0, inv, out=inv)
        a12 = (6.0 - 0.1 * P) * inv
        a1 = (4.0 - P * (2.0 / 15.0)) * inv
        a1 -= (rb * s) * a12
        ga1 = g * a1
        cP = c * P
        yn = ga1 * ux0
        yn += (rb * a12) * cP
        ga1 += 1.0
        yn /= ga1
        fy = ux0 - yn
        fy *= g
        m = cP - s * fy
        m *= rb
        tn = a12 * fy
        tn += ((12.0 - 1.2 * P) * inv) * m
        y2 = yn * yn
        yt = yn * tn
        t2 = tn * tn
        xn = (-0.6 * y2 + 0.1 * yt) - t2 * (1.0 / 15.0)
        xn -= P * (t2_12 + y2 * (1.0 / 700.0) - yt * (1.0 / 700.0) + t2 * (11.0 / 6300.0))
        xn += 1.0
        r = tn - th
        done = np.abs(r) <= tol
        if done.all():
            sel = slice(None) if idx is None else idx
            th_o[sel], x_o[sel], z_o[sel] = tn, yn, xn
            k_o[sel], p_o[sel], om_o[sel] = k, P, om
            its[sel] = it
            return th_o, x_o, z_o, k_o, p_o, its, om_o
        if done.any():
            di = np.flatnonzero(done) if idx is None else idx[done]
            th_o[di], x_o[di], z_o[di] = tn[done], yn[done], xn[done]
            k_o[di], p_o[di], om_o[di] = k[done], P[done], om[done]
            its[di] = it
            keep = ~done
            idx = np.flatnonzero(keep) if idx is None else idx[keep]
            th, om, fin, r, yn, xn = th[keep], om[keep], fin[keep], r[keep], yn[keep], xn[keep]
            if th_p is not None:
                th_p, r_p = th_p[keep], r_p[keep]
        if not np.all(np.isfinite(r)):
            bad = np.flatnonzero(~np.isfinite(r))[0]
            i = int(bad if idx is None else idx[bad])
            raise ConvergenceError(
                f"notched static model diverged at joint {joint} for drive force {f0[i]:g} N"
            )
        if th_p is not None:
            dth = th - th_p
            sl = (r - r_p) / dth
            upd = (np.abs(dth) > 1e-13) & (sl < -0.2)
            om = np.where(upd, -1.0 / sl, om)
        th_p, r_p = th, r
        th = th + om * r
        X = yn
        Z = xn
    i = int(idx[0]) if idx is not None else 0
    raise ConvergenceError(
        f"notched static model: joint {joint} not converged to {tol:g} rad in {max_iter} "
        f"iterations for drive force {f0[i]:g} N"
    )


def _joint_table(f0, p, mu, direction, friction_model, max_iter, max_defl, kern, fs):
    """One-joint solution (θ, X, 1 − Z) on a uniform grid of input tensions (warm starts).

    The largest input tension of the batch is found by solving its largest drive
    force with `solve_static` (which also raises the proper error if that force
    is out of range).
    """
    top = solve_static(float(f0.max()), p, mu=mu, direction=direction, friction_model=friction_model,
                       max_iter=max_iter, max_deflection=max_defl)
    k = tension_ratio(0.5 * top.joint_angles_rad, mu, direction, model=friction_model)
    f_hi = float(np.max(top.tensions_n / k)) * fs * (1.0 + 1e-6)
    nodes = np.linspace(0.0, f_hi, _TABLE_NODES)
    th0 = kern[0] * nodes
    th, X, Z, *_ = _joint_batch(nodes, th0, 0.5 * th0, np.ones_like(nodes), np.ones_like(nodes), kern,
                                1e-14, max(max_iter, 200), 0, nodes / fs)
    W = 1.0 - Z
    inv_h = (_TABLE_NODES - 1) / f_hi
    return inv_h, (th, np.diff(th)), (X, np.diff(X)), (W, np.diff(W))


def _table_guess(f, table):
    inv_h, *cols = table
    u = f * inv_h
    i = u.astype(np.int64)
    np.minimum(i, _TABLE_NODES - 2, out=i)
    u -= i
    return [v.take(i) + u * d.take(i) for v, d in cols]


def _batch_chunk(f0, fs, n, kern, opts, table, th_out, x_out, z_out, ten_out, its, tip, phi, cable):
    """One cache-sized chunk of `solve_static_batch`; arrays are (n, M) joint-major."""
    rb, t2_12, mu, sgn, printed = kern
    tol, max_iter, max_defl, l, hg = opts
    f_in = f0 * fs
    M = f_in.shape[0]
    om = np.ones(M)
    fin_hist = np.empty((n, M))
    for j in range(n):
        if table is None:
            th, X, W = _guess_batch(f_in, rb, j, fin_hist, th_out, x_out, z_out)
        else:
            th, X, W = _table_guess(f_in, table)
        thj, xj, zj, kk, PP, it, om = _joint_batch(f_in, th, X, 1.0 - W, om, kern, tol, max_iter, j + 1, f0)
        th_out[j], x_out[j], z_out[j] = thj, xj, zj
        its += it
        _check_batch(xj, PP, kk, max_defl, j + 1, f0)
        kj = _k_batch(np.abs(0.5 * thj), mu, sgn, printed)
        fin_hist[j] = f_in
        ten_out[j] = f_in * kj
        f_in = ten_out[j] * kj
    # forward kinematics (eq 38–39, Φ = 0) and cable length (eq 40), as in solve_static;
    # the heading's cos/sin by angle addition (one sin/cos pair per joint)
    ph = np.zeros(M)
    cph = np.ones(M)
    sph = np.zeros(M)
    px = np.zeros(M)
    pz = np.full(M, hg)
    cab = np.full(M, (n + 1) * hg)
    for j in range(n):
        thj, xj, zj = th_out[j], x_out[j], z_out[j]
        bx, bz = xj * l, zj * l
        px += bz * sph + bx * cph
        pz += bz * cph - bx * sph
        s, c, _ = _sincos_quarter(thj)
        u = rb * (1.0 - c) - xj
        v = rb * s - zj
        cab += l * np.sqrt(u * u + v * v)
        ph += thj
        cph, sph = cph * c - sph * s, sph * c + cph * s
        px += hg * sph
        pz += hg * cph
    tip[0] = px
    tip[2] = pz
    phi[:] = ph
    cable[:] = cab


def _lagrange_weights(f, nodes):
    """Weights of the Lagrange polynomial through (0, 0) and `nodes`, evaluated at f."""
    ws = []
    for i, fi in enumerate(nodes):
        w = f / fi
        for jj, fj in enumerate(nodes):
            if jj != i:
                w = w * ((f - fj) / (fi - fj))  # same factor order as _guess_scalar
        ws.append(w)
    return ws


def _guess_scalar(f, rb, fins, thetas, xs, zs):
    """Warm start of a joint: (θ, X, 1 − Z) extrapolated in the input tension f.

    All joints are the same beam, so each joint's solution is one smooth function
    of its input tension, 0 at f = 0: interpolate through the origin and the last
    (up to) three solved joints (Lagrange). Only a starting point — the iteration
    converges to the same tolerance from any nearby guess.
    """
    j = len(fins)
    if j == 0 or f == 0.0:
        th = rb * f
        return th, 0.5 * th, 0.0
    fc = fins[-1]
    if j >= 3:
        fa, fb = fins[-3], fins[-2]
        if min(abs(fa - fb), abs(fa - fc), abs(fb - fc)) > _SPREAD * fc:
            wa = (f / fa) * ((f - fb) / (fa - fb)) * ((f - fc) / (fa - fc))
            wb = (f / fb) * ((f - fa) / (fb - fa)) * ((f - fc) / (fb - fc))
            wc = (f / fc) * ((f - fa) / (fc - fa)) * ((f - fb) / (fc - fb))
            return (
                wa * thetas[-3] + wb * thetas[-2] + wc * thetas[-1],
                wa * xs[-3] + wb * xs[-2] + wc * xs[-1],
                wa * (1.0 - zs[-3]) + wb * (1.0 - zs[-2]) + wc * (1.0 - zs[-1]),
            )
    elif j == 2:
        fb = fins[-2]
        if abs(fb - fc) > _SPREAD * fc:
            wb = (f / fb) * ((f - fc) / (fb - fc))
            wc = (f / fc) * ((f - fb) / (fc - fb))
            return (
                wb * thetas[-2] + wc * thetas[-1],
                wb * xs[-2] + wc * xs[-1],
                wb * (1.0 - zs[-2]) + wc * (1.0 - zs[-1]),
            )
    w = f / fc
    return w * thetas[-1], w * xs[-1], w * w * (1.0 - zs[-1])


def _guess_batch(f, rb, j, fins, th_o, x_o, z_o):
    """`_guess_scalar` for arrays (same formulas, element by element); arrays (n, M)."""
    if j == 0:
        th = rb * f
        return th, 0.5 * th, np.zeros_like(f)
    q = min(j, 3)
    pos = f != 0.0
    last = fins[j - 1]
    if q > 1:
        nodes = [fins[i] for i in range(j - q, j)]
        spread = None
        for a in range(q):
            for b in range(a + 1, q):
                d = np.abs(nodes[a] - nodes[b])
                spread = d if spread is None else np.minimum(spread, d)
        ok = pos & (spread > _SPREAD * last)
    else:
        ok = np.zeros(f.shape, dtype=bool)
    th = X = W = None
    if ok.any():
        if not ok.all():
            nodes = [np.where(ok, nd, 1.0 + i) for i, nd in enumerate(nodes)]
        ws = _lagrange_weights(f, nodes)
        rows = range(j - q, j)
        th = X = W = 0.0
        for w, i in zip(ws, rows):
            th = th + w * th_o[i] if i > j - q else w * th_o[i]
            X = X + w * x_o[i] if i > j - q else w * x_o[i]
            W = W + w * (1.0 - z_o[i]) if i > j - q else w * (1.0 - z_o[i])
        if ok.all():
            return th, X, W
    # proportional guess f/f_last (q = 1, degenerate spread, or f = 0)
    w1 = np.where(pos, f / np.where(pos, last, 1.0), 0.0)
    th1, X1, W1 = w1 * th_o[j - 1], w1 * x_o[j - 1], w1 * w1 * (1.0 - z_o[j - 1])
    if th is None:
        return th1, X1, W1
    return np.where(ok, th, th1), np.where(ok, X, X1), np.where(ok, W, W1)


#: smallest relative spread of the input tensions for polynomial warm starts
_SPREAD = 1e-4


def _check_batch(y, P, k, max_defl, joint, f0):
    if max_defl is not None:
        bad = np.abs(y) > max_defl
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise _range_error(f"beam deflection |y|/l = {abs(y[i]):.4g} > {max_defl:g}", joint, float(f0[i]))
    bad = P > MAX_COMPRESSION
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise _range_error(f"axial load f_x = {P[i]:.4g} > {MAX_COMPRESSION:g}", joint, float(f0[i]))
    if not np.all(k > 0.0):
        raise ValueError(f"notched static model: the cable locks at joint {joint} (mu·tan(beta/2) >= 1)")


# --------------------------------------------------------------------------- kinematics


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s, 0.0], [0.0, 1.0, 0.0, 0.0], [-s, 0.0, c, 0.0], [0.0, 0.0, 0.0, 1.0]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0, 0.0], [s, c, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


def _trans(x: float, y: float, z: float) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def _chain_inputs(joint_angles_rad, beam_tips_m, p: NotchedParams):
    th = np.asarray(joint_angles_rad, dtype=float)
    bt = np.asarray(beam_tips_m, dtype=float)
    if th.shape != (p.n_joints,) or bt.shape != (p.n_joints, 2):
        raise ValueError(
            f"expected joint_angles_rad ({p.n_joints},) and beam_tips_m ({p.n_joints}, 2), "
            f"got {th.shape} and {bt.shape}"
        )
    if not (np.all(np.isfinite(th)) and np.all(np.isfinite(bt))):
        raise ValueError("joint angles and beam tips must be finite")
    return th, bt


def chain_frames(joint_angles_rad, beam_tips_m, params: NotchedParams | None = None, *, twist_rad=0.0):
    """(2n + 2, 4, 4) frames of the disk faces, base → tip (002 eq 38–39, ERRATA).

    T = Rot(Z, Φ) · Π_i [Trans(0, 0, h_g) Trans(x_i, 0, z_i) Rot(Y, θ_i)] · Trans(0, 0, h_g):
    one factor per joint (eq 38), the twist Φ about Z₀ applied first (ERRATA eq 39),
    the last disk closing the chain. beam_tips_m[i] = (x_i lateral, z_i axial) of
    joint i's beam end in its base frame (e.g. `StaticResult.beam_tips_m`).
    """
    p = _params(params)
    th, bt = _chain_inputs(joint_angles_rad, beam_tips_m, p)
    hg = p.disk_height_m
    t = _rot_z(float(twist_rad))
    frames = [t]
    lift = _trans(0.0, 0.0, hg)
    for i in range(p.n_joints):
        t = t @ lift
        frames.append(t)  # top face of disk i (base of beam i+1)
        t = t @ _trans(bt[i, 0], 0.0, bt[i, 1]) @ _rot_y(th[i])
        frames.append(t)  # bottom face of disk i+1 (beam end)
    frames.append(t @ lift)  # tip: top face of the last disk
    return np.array(frames)


def forward_kinematics(joint_angles_rad, beam_tips_m, params: NotchedParams | None = None, *, twist_rad=0.0):
    """Tip pose T (4, 4) of the static-model chain (002 eq 38–39, ERRATA)."""
    return chain_frames(joint_angles_rad, beam_tips_m, params, twist_rad=twist_rad)[-1]


def backbone_points_m(joint_angles_rad, beam_tips_m, params: NotchedParams | None = None, *, twist_rad=0.0):
    """(2n + 2, 3) centres of the disk faces base → tip (e.g. for markers and plots)."""
    return chain_frames(joint_angles_rad, beam_tips_m, params, twist_rad=twist_rad)[:, :3, 3]


def cable_length_m(joint_angles_rad, beam_tips_m, params: NotchedParams | None = None) -> float:
    """Pulled-cable length Σ‖U_i W_{i−1}‖ + (n + 1)·h_g (002 eq 40, ERRATA (n + 1)·h_g)."""
    p = _params(params)
    th, bt = _chain_inputs(joint_angles_rad, beam_tips_m, p)
    rc = p.cable_offset_m
    gap = np.hypot(rc * (1.0 - np.cos(th)) - bt[:, 0], rc * np.sin(th) - bt[:, 1])
    return float(gap.sum() + (p.n_joints + 1) * p.disk_height_m)


@dataclass(frozen=True, eq=False)
class PccResult:
    """Piecewise-constant-curvature chain (002 eq 33–37)."""

    joint_angle_rad: float  # θ of every joint (eq 33)
    total_angle_rad: float  # Θ = nθ (eq 34)
    beam_tips_m: np.ndarray  # (n, 2) arc end of each joint: (l(1 − cos θ)/θ, l sin θ/θ)
    tip_m: np.ndarray  # (3,)
    points_m: np.ndarray  # (2n + 2, 3) disk-face centres


def _arc_end(l: float, th: float) -> tuple[float, float]:
    if abs(th) < 1e-8:
        return 0.5 * l * th, l * (1.0 - th * th / 6.0)
    return l * (1.0 - math.cos(th)) / th, l * math.sin(th) / th


def pcc_joint_angle(l1_m, l2_m, params: NotchedParams | None = None):
    """θ = 2 asin((l2 − l1)/(2 d_c)) from the two cables' gap lengths (002 eq 33, d_c = 2 r_c).

    l1: the pulled cable's gap length across one joint (θ > 0 bends toward it).
    """
    p = _params(params)
    for name, v in (("l1_m", l1_m), ("l2_m", l2_m)):
        a = np.asarray(v, dtype=float)
        if not np.all(np.isfinite(a)) or np.any(a < 0):
            raise ValueError(f"pcc_joint_angle: {name} must be finite and >= 0 m, got {v!r}")
    d = (np.asarray(l2_m, dtype=float) - np.asarray(l1_m, dtype=float)) / (2.0 * p.cable_spacing_m)
    if np.any(np.abs(d) > 1.0):
        raise ValueError(f"pcc_joint_angle: |l2 − l1| must be <= 2 d_c = {2 * p.cable_spacing_m:g} m")
    th = 2.0 * np.arcsin(d)
    return float(th) if np.ndim(th) == 0 else th


def pcc_cable_lengths(joint_angle_rad: float, params: NotchedParams | None = None) -> tuple[float, float]:
    """(L1, L2) of the pulled and the opposite cable for a PCC bend θ per joint (eq 35).

    L_k = n·l_k + C, C = (n + 1)·h_g; across a joint the cables are chords of the
    arcs of radius R ∓ r_c (R = l/θ): l_k = 2(R ∓ r_c) sin(θ/2).
    """
    p = _params(params)
    th = float(joint_angle_rad)
    if not math.isfinite(th) or abs(th) >= math.pi:
        raise ValueError(f"joint_angle_rad must be finite and |θ| < π, got {joint_angle_rad!r}")
    l, rc, n = p.beam_length_m, p.cable_offset_m, p.n_joints
    half = 2.0 * math.sin(0.5 * th)
    chord = l * (half / th) if th != 0 else l
    l1, l2 = chord - rc * half, chord + rc * half
    C = (n + 1) * p.disk_height_m
    return n * l1 + C, n * l2 + C


def pcc_from_cable_lengths(l1_m: float, l2_m: float, params: NotchedParams | None = None, *, twist_rad=0.0):
    """PCC forward kinematics from the total cable lengths (002 eq 33–37).

    l_k = (L_k − C)/n (eq 35), θ from eq 33, then the chain of eq 36 (each joint an
    arc of the beam length l between rigid disks).
    """
    p = _params(params)
    n = p.n_joints
    C = (n + 1) * p.disk_height_m
    for name, v in (("l1_m", l1_m), ("l2_m", l2_m)):
        if not (math.isfinite(float(v)) and float(v) > C):
            raise ValueError(f"pcc_from_cable_lengths: {name} must be finite and > the disks' "
                             f"(n + 1)·h_g = {C:g} m, got {v!r}")
    th = pcc_joint_angle((float(l1_m) - C) / n, (float(l2_m) - C) / n, p)
    bx, bz = _arc_end(p.beam_length_m, th)
    tips = np.tile([bx, bz], (n, 1))
    frames = chain_frames(np.full(n, th), tips, p, twist_rad=twist_rad)
    return PccResult(
        joint_angle_rad=th,
        total_angle_rad=n * th,
        beam_tips_m=tips,
        tip_m=frames[-1, :3, 3].copy(),
        points_m=frames[:, :3, 3].copy(),
    )


@dataclass(frozen=True, eq=False)
class CableLengthFit:
    """Inverse kinematics by fitting (002 eq 41–43): L(x) and L(z) as 6th-order polynomials."""

    poly_x: np.polynomial.Polynomial  # L as a function of the tip's lateral distance R (m)
    poly_z: np.polynomial.Polynomial  # L as a function of the tip's axial coordinate z (m)
    max_residual_x_m: float
    max_residual_z_m: float
    x_range_m: tuple[float, float]
    z_range_m: tuple[float, float]

    def cable_length_m(self, tip_m) -> tuple[float, float]:
        """(L, Φ) for a tip (x, y, z): Φ = atan2(y, x) (eq 42, ERRATA), R = √(x² + y²) (eq 43), L = L(R).

        Raises ValueError when R lies outside the fitted range.
        """
        x, y, _ = (float(v) for v in tip_m)
        R = math.hypot(x, y)
        lo, hi = self.x_range_m
        if not (lo - 1e-12 <= R <= hi + 1e-12):
            raise ValueError(f"tip radius R = {R:.6g} m outside the fitted range [{lo:.6g}, {hi:.6g}] m")
        return float(self.poly_x(R)), math.atan2(y, x)


def fit_inverse_kinematics(
    params: NotchedParams | None = None,
    *,
    mu: float | None = None,
    direction: str = "forward",
    max_force_n: float = 10.0,
    n_samples: int = 201,
    degree: int = 6,
) -> CableLengthFit:
    """Fit L(x), L(z) (002 eq 41) over drive forces 0 … max_force_n with the static model.

    L is the pulled cable's length (eq 40); x, z the tip in the bending plane.
    """
    if not (math.isfinite(max_force_n) and max_force_n > 0):
        raise ValueError(f"max_force_n must be > 0, got {max_force_n!r}")
    if n_samples < degree + 2:
        raise ValueError(f"n_samples must be >= degree + 2 = {degree + 2}, got {n_samples}")
    res = solve_static_batch(np.linspace(0.0, max_force_n, n_samples), params, mu=mu, direction=direction)
    x, z, L = res.tip_m[:, 0], res.tip_m[:, 2], res.cable_length_m
    px = np.polynomial.Polynomial.fit(x, L, degree)
    pz = np.polynomial.Polynomial.fit(z, L, degree)
    return CableLengthFit(
        poly_x=px,
        poly_z=pz,
        max_residual_x_m=float(np.max(np.abs(px(x) - L))),
        max_residual_z_m=float(np.max(np.abs(pz(z) - L))),
        x_range_m=(float(x.min()), float(x.max())),
        z_range_m=(float(z.min()), float(z.max())),
    )


# --------------------------------------------------------------------------- friction rig (§5.1)


@dataclass(frozen=True, eq=False)
class RigAngles:
    """Geometry of the friction rig for each height H_i (002 eq 44, ERRATA √(H_i² + d²))."""

    heights_m: np.ndarray
    alpha_rad: np.ndarray  # α_i, the cable angle at the segment used in eq 45–47
    theta_rad: np.ndarray
    beta_rad: np.ndarray
    lx_m: np.ndarray  # L_xi


def rig_angles(rig: FrictionRigParams | None = None) -> RigAngles:
    """The 13 cable angles of the friction experiment (002 eq 44, with ERRATA).

    α_i = π − atan(H_i/d) − asin(L_a sin β_i / L_xi) − asin(r/L_xi)
    θ_i = π − atan(d/H_i) − atan(L_i/(H_a − H_i)),  β_i = θ_i − π/2 + atan(L_i/(H_a − H_i))
    L_xi = √(L_a² + H_i² + d² − 2 L_a √(H_i² + d²) cos β_i).
    Raises ValueError when a height leaves eq 44's principal branch (H_i ≥ H_a,
    asin argument > 1, or an obtuse angle at the wheel that asin cannot represent).
    """
    if rig is None:
        rig = _bundled().friction_rig
        if rig is None:
            raise ValueError("the bundled notched parameters have no [friction_rig] table")
    H = np.asarray(rig.heights_m, dtype=float)
    d, La, Ha, Li, r = rig.d_m, rig.l_a_m, rig.h_a_m, rig.l_i_m, rig.wheel_radius_m
    if np.any(H >= Ha):
        raise ValueError(f"friction rig: every height H_i must be < H_a = {Ha} m")
    a_l = np.arctan(Li / (Ha - H))
    theta = np.pi - np.arctan(d / H) - a_l
    beta = theta - np.pi / 2 + a_l
    R = np.sqrt(H * H + d * d)
    lx = np.sqrt(La * La + H * H + d * d - 2.0 * La * R * np.cos(beta))
    s1 = La * np.sin(beta) / lx
    if np.any(s1 > 1.0) or np.any(r / lx > 1.0) or np.any(La * La > lx * lx + R * R):
        raise ValueError("friction rig geometry leaves the principal branch of eq 44 (check d, L_a, H_i)")
    alpha = np.pi - np.arctan(H / d) - np.arcsin(s1) - np.arcsin(r / lx)
    return RigAngles(heights_m=H, alpha_rad=alpha, theta_rad=theta, beta_rad=beta, lx_m=lx)


def friction_coefficient(force_n, weight_n, alpha1_rad, alpha2_rad):
    """μ from the friction rig (002 eq 47, the physical small root of eq 45–46).

    Eliminating T and N from eq 45–46 gives
    (F − mg) t₁t₂ μ² − (F + mg)(t₁ + t₂) μ + (F − mg) = 0, t_k = tan(α_k/2); eq 47
    is its small root, computed here in the cancellation-free form
    μ = 2c / (b + √(b² − 4ac)). F > mg is the loading branch of the experiment; for
    F < mg (unloading, friction reversed) the same law holds with F and mg swapped,
    so μ(F, mg) = μ(mg, F) ≥ 0. Arrays broadcast. Raises ValueError for non-positive
    or non-finite forces, angles outside (0, π), or data no μ can explain
    (discriminant < 0 or μ tan(α/2) ≥ 1, i.e. a negative cable tension).
    """
    F, W, a1, a2 = (np.asarray(v, dtype=float) for v in (force_n, weight_n, alpha1_rad, alpha2_rad))
    for name, v in (("force_n", F), ("weight_n", W)):
        if not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise ValueError(f"friction_coefficient: {name} must be finite and > 0, got {v!r}")
    for name, v in (("alpha1_rad", a1), ("alpha2_rad", a2)):
        if not np.all(np.isfinite(v)) or np.any(v <= 0) or np.any(v >= math.pi):
            raise ValueError(f"friction_coefficient: {name} must be in (0, pi), got {v!r}")
    hi, lo = np.maximum(F, W), np.minimum(F, W)
    t1, t2 = np.tan(0.5 * a1), np.tan(0.5 * a2)
    a = (hi - lo) * t1 * t2
    b = (hi + lo) * (t1 + t2)
    c = hi - lo
    disc = b * b - 4.0 * a * c
    if np.any(disc < 0):
        raise ValueError("friction_coefficient: no real μ explains these forces and angles (eq 47)")
    mu = 2.0 * c / (b + np.sqrt(disc))
    if np.any(mu * np.maximum(t1, t2) >= 1.0):
        raise ValueError("friction_coefficient: μ·tan(α/2) >= 1 — the forces imply a locked cable")
    return float(mu) if np.ndim(mu) == 0 else mu


def friction_force(force_loading_n, force_unloading_n):
    """Friction force of the rig f = (F₁ − F₂)/2 (002 eq 48), loading vs unloading."""
    f1 = np.asarray(force_loading_n, dtype=float)
    f2 = np.asarray(force_unloading_n, dtype=float)
    if not (np.all(np.isfinite(f1)) and np.all(np.isfinite(f2))):
        raise ValueError("friction_force: forces must be finite")
    f = 0.5 * (f1 - f2)
    return float(f) if np.ndim(f) == 0 else f
