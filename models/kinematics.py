"""Constant-curvature kinematics of a rod-driven continuum segment (paper 000, eq 1–2).

Conventions (docs/errata.md#000-eq-2): the segment's virtual bone is an arc of length L,
bending angle θ0 ≥ 0 (tip tangent vs base axis) in the bending plane at angle φ
from the base x-axis. Rod i sits at the angle ψ_i = π(2i − 1)/3 around the bone at
the distance r; as a parallel curve of the arc its length changes by

    ΔL_i = −r θ0 cos(ψ_i − φ)                         (derived; the default)

(the rod on the inside of the bend, ψ_i = φ, is shortest). The printed eq 2,
ΔL_i = r θ0 cos(ψ_i + φ), is available as ``convention="printed"``. The three
rods sum to zero change (pure bending); a common change of all rods is a change
of the bone length L (the GCCR's growth).

Eq 1 (tip in the bending plane): P = [(1 − cos θ0)/κ, 0, sin θ0/κ], κ = θ0/L,
rotated by φ about the base z-axis (the base axis). All functions broadcast
over numpy arrays and are exact at θ0 → 0 (the straight segment).
"""

from __future__ import annotations

import numpy as np

from models.inputs import checked

__all__ = [
    "ROD_ANGLES_RAD",
    "rod_length_changes",
    "bending_from_rod_changes",
    "rod_lengths",
    "bone_from_rod_lengths",
    "arc_tip",
    "arc_points",
    "sample_workspace",
]

#: ψ_i = π(2i − 1)/3, i = 1, 2, 3 (000 eq 2)
ROD_ANGLES_RAD = np.pi * (2.0 * np.arange(1, 4) - 1.0) / 3.0

_CONVENTIONS = ("errata", "printed")


def _arr(value, name: str) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"kinematics: {name} must be finite, got {value!r}")
    return a


def _check_convention(convention: str) -> None:
    if convention not in _CONVENTIONS:
        raise ValueError(f"kinematics: convention must be one of {_CONVENTIONS}, got {convention!r}")


def _check_radius(r_m) -> np.ndarray:
    r = _arr(r_m, "r_m")
    if np.any(r <= 0):
        raise ValueError(f"kinematics: rod offset r_m must be > 0, got {r_m!r}")
    return r


@checked
def rod_length_changes(theta0_rad, phi_rad, r_m, *, convention: str = "errata") -> np.ndarray:
    """Inverse kinematics (000 eq 2): ΔL_i of the three rods, shape (..., 3).

    ``convention="errata"``: ΔL_i = −r θ0 cos(ψ_i − φ); ``"printed"``: r θ0 cos(ψ_i + φ).
    """
    _check_convention(convention)
    th = _arr(theta0_rad, "theta0_rad")[..., None]
    ph = _arr(phi_rad, "phi_rad")[..., None]
    r = _check_radius(r_m)[..., None]
    if convention == "errata":
        return -r * th * np.cos(ROD_ANGLES_RAD - ph)
    return r * th * np.cos(ROD_ANGLES_RAD + ph)


@checked(infinite=("atol_m",))  # atol_m = inf: no check of the common part
def bending_from_rod_changes(delta_l_m, r_m, *, convention: str = "errata", atol_m: float = 1e-9):
    """Forward kinematics (000 eq 2 inverted): rod changes (..., 3) → (θ0, φ).

    Uses X = Σ ΔL_i cos ψ_i, Y = Σ ΔL_i sin ψ_i: for the default ("errata") convention
    X = −(3/2) r θ0 cos φ, Y = −(3/2) r θ0 sin φ, so θ0 = 2√(X² + Y²)/(3r),
    φ = atan2(−Y, −X) ∈ (−π, π]; for the printed one X = (3/2) r θ0 cos φ,
    Y = −(3/2) r θ0 sin φ. θ0 ≥ 0; φ = 0 for a straight segment. The rod
    changes must sum to zero (within ``atol_m`` per rod); a common part is a
    bone-length change — use :func:`bone_from_rod_lengths` for absolute lengths.
    """
    _check_convention(convention)
    d = _arr(delta_l_m, "delta_l_m")
    if d.shape[-1:] != (3,):
        raise ValueError(f"kinematics: delta_l_m must have shape (..., 3), got {d.shape}")
    r = _check_radius(r_m)
    common = d.mean(axis=-1)
    if np.any(np.abs(common) > atol_m):
        raise ValueError(
            "kinematics: rod changes must sum to zero for pure bending "
            f"(mean {np.max(np.abs(common)):.3g} m);"
            " pass absolute rod lengths to bone_from_rod_lengths to separate the length change")
    X = d @ np.cos(ROD_ANGLES_RAD)
    Y = d @ np.sin(ROD_ANGLES_RAD)
    theta0 = 2.0 * np.hypot(X, Y) / (3.0 * r)
    phi = np.arctan2(-Y, -X) if convention == "errata" else np.arctan2(-Y, X)
    phi = np.where(theta0 > 0, phi, 0.0)
    return theta0, phi


@checked
def rod_lengths(length_m, theta0_rad, phi_rad, r_m, *, convention: str = "errata") -> np.ndarray:
    """Absolute rod lengths l_i = L + ΔL_i, shape (..., 3)."""
    L = _arr(length_m, "length_m")
    if np.any(L < 0):
        raise ValueError(f"kinematics: length_m must be >= 0, got {length_m!r}")
    return L[..., None] + rod_length_changes(theta0_rad, phi_rad, r_m, convention=convention)


@checked
def bone_from_rod_lengths(rod_lengths_m, r_m, *, convention: str = "errata"):
    """Absolute rod lengths (..., 3) → (L, θ0, φ): L is their mean (the bone length)."""
    lr = _arr(rod_lengths_m, "rod_lengths_m")
    if lr.shape[-1:] != (3,):
        raise ValueError(f"kinematics: rod_lengths_m must have shape (..., 3), got {lr.shape}")
    L = lr.mean(axis=-1)
    if np.any(L <= 0):
        raise ValueError("kinematics: mean rod length must be > 0")
    theta0, phi = bending_from_rod_changes(lr - L[..., None], r_m, convention=convention, atol_m=np.inf)
    return L, theta0, phi


def _one_minus_cos_over(theta):
    # (1 − cos θ)/θ = sin(θ/2) · sinc(θ/2); numpy's sinc(x) = sin(πx)/(πx)
    return np.sin(theta / 2.0) * np.sinc(theta / (2.0 * np.pi))


@checked
def arc_tip(length_m, theta0_rad, phi_rad=0.0) -> np.ndarray:
    """Tip position (000 eq 1) in the base frame, shape (..., 3).

    Base frame: z along the base axis, x toward φ = 0. In the bending plane the tip is
    L·[(1 − cos θ0)/θ0, sin θ0/θ0] (= [(1 − cos θ0)/κ, sin θ0/κ]), then rotated by φ about z.
    """
    L = _arr(length_m, "length_m")
    if np.any(L < 0):
        raise ValueError(f"kinematics: length_m must be >= 0, got {length_m!r}")
    th = _arr(theta0_rad, "theta0_rad")
    ph = _arr(phi_rad, "phi_rad")
    lateral = L * _one_minus_cos_over(th)
    axial = L * np.sinc(th / np.pi)
    return np.stack(np.broadcast_arrays(lateral * np.cos(ph), lateral * np.sin(ph), axial), axis=-1)


@checked
def arc_points(length_m, theta0_rad, phi_rad=0.0, n_points: int = 101) -> np.ndarray:
    """Points of the constant-curvature arc from base to tip, equally spaced in arc
    length: shape (..., n_points, 3) (eq 1 applied to the arc lengths s = 0…L)."""
    if isinstance(n_points, bool) or int(n_points) != n_points or n_points < 2:
        raise ValueError(f"kinematics: n_points must be an integer >= 2, got {n_points!r}")
    L = _arr(length_m, "length_m")[..., None]
    th = _arr(theta0_rad, "theta0_rad")[..., None]
    ph = _arr(phi_rad, "phi_rad")[..., None]
    u = np.linspace(0.0, 1.0, int(n_points))
    return arc_tip(L * u, th * u, ph)


@checked
def sample_workspace(n: int, *, length_m=(0.20, 0.75), theta0_rad=(0.0, np.pi / 2),
                     phi_rad=(0.0, 2.0 * np.pi), seed: int | None = 0) -> dict[str, np.ndarray]:
    """Monte-Carlo workspace (000 §2.3, Fig 3): n uniform samples of (L, θ0, φ) in the
    given ranges (a scalar range = fixed value) and the tip positions (n, 3).

    A fixed length gives the constant-length robot's surface; a length range the
    GCCR's thick shell. Deterministic from ``seed``.
    """
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ValueError(f"kinematics: n must be a positive integer, got {n!r}")
    rng = np.random.default_rng(seed)

    def draw(rng_value, name):
        v = _arr(rng_value, name)
        if v.ndim == 0:
            return np.full(int(n), float(v))
        if v.shape != (2,) or v[1] < v[0]:
            raise ValueError(f"kinematics: {name} must be a value or a (lo, hi) range, got {rng_value!r}")
        return rng.uniform(v[0], v[1], int(n))

    L = draw(length_m, "length_m")
    if np.any(L < 0):
        raise ValueError("kinematics: length_m must be >= 0")
    th = draw(theta0_rad, "theta0_rad")
    ph = draw(phi_rad, "phi_rad")
    return {"length_m": L, "theta0_rad": th, "phi_rad": ph, "tip_m": arc_tip(L, th, ph)}
