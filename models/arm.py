"""Arm with diagonal electric cylinders (paper 004): kinematics and compliance.

Geometry (reading of 004 Fig 2 and eq 1–2 with docs/errata.md#004-eq-2; see models/params/arm.toml):
base pivots F = (0, 0) and E = (0, L_EF); big arm: long links FD and EC,
cylinder ED, elbow short link DC (vertical, rigid); small arm: long links DA and
CB, cylinder CA, wrist short link AB (rigid); wrist point G = A + (L_GI, L_AI).
x horizontal, z vertical (the arm plane x-o-z), y out of the plane. β1 is the
angle of FD from +x, ψ = β1 + β2 that of DA (parallelograms keep DC and AB vertical).

* Position (eq 1), cylinder lengths (eq 2, docs/errata.md#004-eq-2: √(L_AD² + L_CD² − 2 L_AD L_CD sin ψ)),
  joint rates (eq 3: ω11 = β̇1, ω21 = β̇2), cylinder speeds (eq 4–5, the projection
  of the driven joint's velocity on the cylinder axis, here as dL/dt).
* Compliance (eq 6–12). In the arm plane the pin-jointed long links and cylinders
  form a statically determinate truss (8 members, nodes D, C, A, B; the rigid wrist
  adds G with two rigid members). Castigliano (eq 10): for unit loads at G the member
  forces t follow from nodal equilibrium and C_ab = Σ t_a t_b / k, k = EA/l for a
  link (eq 11: A = b·h), K_cyl(L) for a cylinder (004 eq 13, models.stiffness), rigid
  short links and wrist contribute nothing. Out of the plane (y) eq 12 is
  dimensionally wrong (docs/errata.md#004-eq-12); derived instead: each arm's pair of long links is a
  clamped beam (pins turn about y only) with EI = 2·E·t·w³/12 and the torsional
  rigidity of the pair, GJ = 6·E·I_link·s²/l² (differential bending of the two links,
  clamped-guided by the rigid short links of length s) + 2·G·J_link; the strain
  energy ∫M_b²/2EI + T²/2GJ of a unit y-load at G gives C_yy (a cantilever alone:
  F l³/3EI). In-plane and out-of-plane decouple.
* C is ordered (x, z, y) as eq 6; K = C⁻¹ (eq 9). The paper's Table 2
  "directional stiffness" is 1/C_ii (force and deflection in the same direction),
  reported next to K_ii (docs/errata.md#004-table-2).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Annotated

import numpy as np

from models.inputs import checked
from models.params import ParamError, load_params, resolve_path
from models.schema import Positive, Range, check
from models.stiffness import CylinderParams, cylinder_stiffness_n_per_m

__all__ = [
    "ArmParams",
    "ArmPose",
    "ArmCompliance",
    "load_arm_params",
    "pose",
    "wrist_position_m",
    "cylinder_lengths_m",
    "inverse_kinematics",
    "joint_rates",
    "cylinder_speeds_m_s",
    "compliance",
    "compliance_at_wrist",
    "MEMBERS",
]



@dataclass(frozen=True)
class ArmParams:
    """The 004 arm (`models/params/arm.toml`)."""

    big_link_length_m: Positive
    small_link_length_m: Positive
    big_short_link_m: Positive
    small_short_link_m: Positive
    wrist_offset_x_m: float
    wrist_offset_z_m: float
    beta1_min_deg: float
    beta1_max_deg: float
    psi_min_deg: float
    psi_max_deg: float
    youngs_modulus_pa: Positive
    poisson_ratio: Annotated[float, Range(0.0, 0.5)]
    big_link_width_m: Positive
    big_link_thickness_m: Positive
    small_link_width_m: Positive
    small_link_thickness_m: Positive
    big_cylinder: CylinderParams
    small_cylinder: CylinderParams
    #: the load-cell fixture pad in series with a cylinder on the bench's cylinder test rig (not 004's)
    fixture_stiffness_n_per_um: Positive = 2.0

    def __post_init__(self):
        check(self)   # the field types' ranges, also for sets built with dataclasses.replace


@checked
def load_arm_params(source="arm") -> ArmParams:
    """Load an arm parameter set (`source` as for `models.params.load_params`: bundled name, path
    or dict) and check its ranges; every error (`ParamError`) names the key and the file."""
    where = "<dict>" if isinstance(source, dict) else str(resolve_path(source))
    try:
        p = load_params(source, ArmParams)
    except ParamError:
        raise
    except ValueError as exc:  # a consistency check of a nested dataclass (e.g. CylinderParams)
        raise ParamError(f"{where}: {exc}") from exc
    problems = [f"{lo} ({getattr(p, lo)}) must be < {hi} ({getattr(p, hi)})"
                for lo, hi in (("beta1_min_deg", "beta1_max_deg"), ("psi_min_deg", "psi_max_deg"))
                if not getattr(p, lo) < getattr(p, hi)]
    if problems:
        raise ParamError(f"{where}: " + "; ".join(problems))
    return p


@functools.lru_cache(maxsize=1)
def _bundled() -> ArmParams:
    return load_arm_params("arm")


def _params(params: ArmParams | None) -> ArmParams:
    if params is None:
        return _bundled()
    if not isinstance(params, ArmParams):
        raise TypeError(f"params must be an ArmParams or None, got {type(params).__name__}")
    return params


#: truss members (node, node, kind): kind "big"/"small" link, "big_cyl"/"small_cyl", "rigid"
MEMBERS = (
    ("F", "D", "big"),
    ("E", "C", "big"),
    ("E", "D", "big_cyl"),
    ("D", "C", "rigid"),
    ("D", "A", "small"),
    ("C", "B", "small"),
    ("C", "A", "small_cyl"),
    ("A", "B", "rigid"),
    ("A", "G", "rigid"),
    ("B", "G", "rigid"),
)
_FREE = ("D", "C", "A", "B", "G")


@dataclass(frozen=True, eq=False)
class ArmPose:
    """Joint positions (x, z) in m of one posture."""

    beta1_rad: float
    psi_rad: float
    nodes_m: dict  # name → np.ndarray (2,)
    big_cylinder_m: float  # L_ED (eq 2)
    small_cylinder_m: float  # L_AC (eq 2, docs/errata.md#004-eq-2)

    @property
    def wrist_m(self) -> np.ndarray:
        return self.nodes_m["G"]


def _check_angles(beta1: float, psi: float, p: ArmParams) -> None:
    for name, v in (("beta1_rad", beta1), ("psi_rad", psi)):
        if not math.isfinite(v):
            raise ValueError(f"arm: {name} must be finite, got {v!r}")
    eps = 1e-9
    if not math.radians(p.beta1_min_deg) - eps <= beta1 <= math.radians(p.beta1_max_deg) + eps:
        raise ValueError(
            f"arm: beta1 = {math.degrees(beta1):.3f}° outside [{p.beta1_min_deg}, {p.beta1_max_deg}]°"
        )
    if not math.radians(p.psi_min_deg) - eps <= psi <= math.radians(p.psi_max_deg) + eps:
        raise ValueError(f"arm: psi = {math.degrees(psi):.3f}° outside [{p.psi_min_deg}, {p.psi_max_deg}]°")


def _finite_arrays(**values) -> list[np.ndarray]:
    out = []
    for name, v in values.items():
        a = np.asarray(v, dtype=float)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"arm: {name} must be finite, got {v!r}")
        out.append(a)
    return out


@checked
def pose(beta1_rad: float, psi_rad: float, params: ArmParams | None = None) -> ArmPose:
    """Node positions for the big-arm angle β1 and the small-arm angle ψ = β1 + β2 (eq 1–2)."""
    p = _params(params)
    b1, ps = float(beta1_rad), float(psi_rad)
    _check_angles(b1, ps, p)
    up_big = np.array([0.0, p.big_short_link_m])
    up_small = np.array([0.0, p.small_short_link_m])
    F = np.zeros(2)
    E = F + up_big
    D = p.big_link_length_m * np.array([math.cos(b1), math.sin(b1)])
    C = D + up_small
    A = D + p.small_link_length_m * np.array([math.cos(ps), math.sin(ps)])
    B = A + up_small
    G = A + np.array([p.wrist_offset_x_m, p.wrist_offset_z_m])
    l_ed, l_ac = cylinder_lengths_m(b1, ps, p)
    return ArmPose(b1, ps, {"F": F, "E": E, "D": D, "C": C, "A": A, "B": B, "G": G}, l_ed, l_ac)


@checked
def wrist_position_m(beta1_rad, psi_rad, params: ArmParams | None = None):
    """(x_G, z_G) — 004 eq 1 with β1 + β2 = ψ. Arrays broadcast; ValueError for non-finite angles."""
    p = _params(params)
    b1, ps = np.broadcast_arrays(*_finite_arrays(beta1_rad=beta1_rad, psi_rad=psi_rad))
    x = p.big_link_length_m * np.cos(b1) + p.small_link_length_m * np.cos(ps) + p.wrist_offset_x_m
    z = p.big_link_length_m * np.sin(b1) + p.small_link_length_m * np.sin(ps) + p.wrist_offset_z_m
    return (float(x), float(z)) if np.ndim(x) == 0 else (x, z)


@checked
def cylinder_lengths_m(beta1_rad, psi_rad, params: ArmParams | None = None):
    """(L_ED, L_AC) — 004 eq 2 with the corrected second line (sin ψ, ψ = β1 + β2). Arrays broadcast."""
    p = _params(params)
    b1, ps = np.broadcast_arrays(*_finite_arrays(beta1_rad=beta1_rad, psi_rad=psi_rad))
    L1, s1 = p.big_link_length_m, p.big_short_link_m
    L2, s2 = p.small_link_length_m, p.small_short_link_m
    l_ed = np.sqrt(L1 * L1 + s1 * s1 - 2.0 * L1 * s1 * np.sin(b1))
    l_ac = np.sqrt(L2 * L2 + s2 * s2 - 2.0 * L2 * s2 * np.sin(ps))
    return (float(l_ed), float(l_ac)) if np.ndim(l_ed) == 0 else (l_ed, l_ac)


@checked
def inverse_kinematics(
    x_m: float, z_m: float, params: ArmParams | None = None, *, branch: str = "down"
) -> tuple[float, float]:
    """(β1, ψ) placing the wrist point G at (x, z) (inverse of eq 1).

    branch "down": β2 = ψ − β1 ≤ 0 (small arm below the big arm's direction), "up": β2 ≥ 0.
    Raises ValueError when the point is out of reach or outside the joint ranges.
    """
    if branch not in ("down", "up"):
        raise ValueError(f"branch must be 'down' or 'up', got {branch!r}")
    p = _params(params)
    px, pz = float(x_m) - p.wrist_offset_x_m, float(z_m) - p.wrist_offset_z_m
    L1, L2 = p.big_link_length_m, p.small_link_length_m
    r2 = px * px + pz * pz
    c = (r2 - L1 * L1 - L2 * L2) / (2.0 * L1 * L2)  # cos β2
    if not (math.isfinite(c) and -1.0 <= c <= 1.0):
        raise ValueError(f"arm: wrist point ({x_m}, {z_m}) m is out of reach")
    b2 = -math.acos(c) if branch == "down" else math.acos(c)
    b1 = math.atan2(pz, px) - math.atan2(L2 * math.sin(b2), L1 + L2 * math.cos(b2))
    psi = b1 + b2
    _check_angles(b1, psi, p)
    return b1, psi


@checked
def joint_rates(vx_m_s: float, vz_m_s: float, beta1_rad: float, psi_rad: float, params=None):
    """(ω11, ω21) = (β̇1, β̇2) for a wrist velocity (v_x, v_z) — 004 eq 3."""
    p = _params(params)
    _finite_arrays(vx_m_s=vx_m_s, vz_m_s=vz_m_s, beta1_rad=beta1_rad, psi_rad=psi_rad)
    b1, ps = float(beta1_rad), float(psi_rad)
    sb2 = math.sin(ps - b1)
    if abs(sb2) < 1e-9:
        raise ValueError("arm: singular posture (links aligned, sin β2 = 0)")
    L1, L2 = p.big_link_length_m, p.small_link_length_m
    w11 = (vx_m_s * math.cos(ps) + vz_m_s * math.sin(ps)) / (L1 * sb2)
    xa = L1 * math.cos(b1) + L2 * math.cos(ps)
    za = L1 * math.sin(b1) + L2 * math.sin(ps)
    w21 = -(vx_m_s * xa + vz_m_s * za) / (L1 * L2 * sb2)
    return w11, w21


@checked
def cylinder_speeds_m_s(vx_m_s: float, vz_m_s: float, beta1_rad: float, psi_rad: float, params=None):
    """(v13, v23): extension speeds of the big and small cylinders (004 eq 4–5).

    Eq 5 projects the driven joint's velocity on the cylinder axis; for the
    triangles EFD and ACD this equals dL/dt of eq 2: L̇_ED = −L_DF L_EF cos β1 β̇1 / L_ED,
    L̇_AC = −L_AD L_CD cos ψ ψ̇ / L_AC (ψ̇ = ω11 + ω21).
    """
    p = _params(params)
    w11, w21 = joint_rates(vx_m_s, vz_m_s, beta1_rad, psi_rad, p)
    l_ed, l_ac = cylinder_lengths_m(beta1_rad, psi_rad, p)
    v13 = -p.big_link_length_m * p.big_short_link_m * math.cos(beta1_rad) * w11 / l_ed
    v23 = -p.small_link_length_m * p.small_short_link_m * math.cos(psi_rad) * (w11 + w21) / l_ac
    return v13, v23


@dataclass(frozen=True, eq=False)
class ArmCompliance:
    """Compliance and stiffness at the wrist point, ordered (x, z, y) as 004 eq 6."""

    C_m_per_n: np.ndarray  # (3, 3)
    K_n_per_m: np.ndarray  # (3, 3) = C⁻¹ (eq 9)
    directional_n_per_m: np.ndarray  # (3,) 1/C_ii — the paper's Table 2 "directional stiffness"
    K_diag_n_per_m: np.ndarray  # (3,) K_ii of K = C⁻¹
    member_forces_per_n: np.ndarray  # (n_members, 2): tension per unit load at G along x, z
    member_stiffness_n_per_m: np.ndarray  # (n_members,) (inf for rigid members)
    cylinder_stiffness_n_per_m: tuple[float, float]  # (big, small), eq 13 at this posture
    pose: ArmPose

    @property
    def directional_n_per_um(self) -> np.ndarray:
        return self.directional_n_per_m / 1e6


def _member_stiffness(p: ArmParams, ps: ArmPose, nodes) -> tuple[np.ndarray, tuple[float, float]]:
    k_big = cylinder_stiffness_n_per_m(ps.big_cylinder_m, p.big_cylinder)
    k_small = cylinder_stiffness_n_per_m(ps.small_cylinder_m, p.small_cylinder)
    E = p.youngs_modulus_pa
    a_big = p.big_link_width_m * p.big_link_thickness_m  # eq 11: A = b·h
    a_small = p.small_link_width_m * p.small_link_thickness_m
    ks = []
    for i, j, kind in MEMBERS:
        L = float(np.linalg.norm(nodes[j] - nodes[i]))
        ks.append(
            {
                "big": E * a_big / L,
                "small": E * a_small / L,
                "big_cyl": k_big,
                "small_cyl": k_small,
                "rigid": math.inf,
            }[kind]
        )
    return np.array(ks), (k_big, k_small)


def _truss_member_forces(nodes) -> np.ndarray:
    """Member tensions for unit loads at G along x and z, by nodal equilibrium (statics)."""
    n_eq = 2 * len(_FREE)
    Bm = np.zeros((n_eq, len(MEMBERS)))
    row = {name: 2 * k for k, name in enumerate(_FREE)}
    for e, (i, j, _) in enumerate(MEMBERS):
        u = nodes[j] - nodes[i]
        u = u / np.linalg.norm(u)
        if i in row:  # tension pulls node i toward j
            Bm[row[i] : row[i] + 2, e] += u
        if j in row:
            Bm[row[j] : row[j] + 2, e] -= u
    loads = np.zeros((n_eq, 2))
    g = row["G"]
    loads[g, 0] = 1.0
    loads[g + 1, 1] = 1.0
    if abs(np.linalg.det(Bm)) < 1e-12:
        raise ValueError("arm: singular truss (degenerate posture)")
    return np.linalg.solve(Bm, -loads)


def _out_of_plane_compliance(p: ArmParams, nodes) -> float:
    """C_yy of a unit y-load at G: bending + torsion energy of the two link pairs (see module doc)."""
    E = p.youngs_modulus_pa
    G_mod = E / (2.0 * (1.0 + p.poisson_ratio))
    total = 0.0
    for start, end, w, t, s in (
        ("F", "D", p.big_link_width_m, p.big_link_thickness_m, p.big_short_link_m),
        ("D", "A", p.small_link_width_m, p.small_link_thickness_m, p.small_short_link_m),
    ):
        d = nodes[end] - nodes[start]
        L = float(np.linalg.norm(d))
        tv = d / L
        nv = np.array([-tv[1], tv[0]])
        i_link = t * w**3 / 12.0  # out-of-plane bending of one link
        j_link = _rect_torsion_constant(w, t)
        ei = 2.0 * E * i_link
        gj = 6.0 * E * i_link * s * s / (L * L) + 2.0 * G_mod * j_link
        r0 = nodes["G"] - nodes[start]
        a = float(r0 @ tv)  # bending moment arm at the start of the beam; M_b(s) = a − s
        b = float(r0 @ nv)  # constant torque arm
        total += (a * a * L - a * L * L + L**3 / 3.0) / ei + b * b * L / gj
    return total


def _rect_torsion_constant(w: float, t: float) -> float:
    """St-Venant torsion constant of a w × t rectangle (Roark's series approximation)."""
    a, b = max(w, t), min(w, t)
    return a * b**3 * (1.0 / 3.0 - 0.21 * (b / a) * (1.0 - b**4 / (12.0 * a**4)))


@checked(finite=False)  # rigid members have infinite stiffness; C and K are checked inside
def compliance(beta1_rad: float, psi_rad: float, params: ArmParams | None = None) -> ArmCompliance:
    """Compliance C and stiffness K = C⁻¹ at the wrist point (004 eq 6–13), ordered (x, z, y)
    (docs/errata.md#004-eq-6)."""
    p = _params(params)
    ps = pose(beta1_rad, psi_rad, p)
    nodes = ps.nodes_m
    t = _truss_member_forces(nodes)
    k, kcyl = _member_stiffness(p, ps, nodes)
    flex = np.where(np.isinf(k), 0.0, 1.0 / k)
    c_plane = (t * flex[:, None]).T @ t  # Castigliano: Σ t_a t_b / k (eq 10)
    C = np.zeros((3, 3))
    C[:2, :2] = c_plane
    C[2, 2] = _out_of_plane_compliance(p, nodes)
    if not (np.all(np.isfinite(C)) and np.all(np.diag(C) > 0)):
        raise ValueError(f"arm.compliance: no finite, positive compliance at beta1={beta1_rad!r}, "
                         f"psi={psi_rad!r} rad (check the parameter set's stiffnesses and dimensions)")
    K = np.linalg.inv(C)
    return ArmCompliance(
        C_m_per_n=C,
        K_n_per_m=K,
        directional_n_per_m=1.0 / np.diag(C),
        K_diag_n_per_m=np.diag(K).copy(),
        member_forces_per_n=t,
        member_stiffness_n_per_m=k,
        cylinder_stiffness_n_per_m=kcyl,
        pose=ps,
    )


@checked(finite=False)  # = compliance (rigid members: infinite stiffness)
def compliance_at_wrist(
    x_m: float, z_m: float, params: ArmParams | None = None, *, branch: str = "down"
) -> ArmCompliance:
    """`compliance` at the posture placing the wrist point at (x, z) (004 Fig 12 maps)."""
    p = _params(params)
    b1, psi = inverse_kinematics(x_m, z_m, p, branch=branch)
    return compliance(b1, psi, p)
