"""Series stiffness of a lead-screw electric cylinder — paper 004 eq 13 (docs/errata.md#004-eq-13).

1/K = 1/K_R + 1/K_N + 1/K_S + 1/K_B: rod, double-nut (preloaded), screw shaft and
support bearings in series (the printed "K_R denotes the bearing" is K_B).
K_R, K_N, K_B are the catalogue/paper values (N/µm in the TOML, converted to N/m
here). The screw term is not given by the paper; it is the axial stiffness of the
shaft between the fixed bearing and the nut,

    K_S = E π d_r² / (4 L_free),

d_r the root diameter, and L_free grows with the cylinder's extension:
L_free = L_free,min + (L − L_min) for a cylinder of joint-to-joint length L — the
posture-dependent term that makes K vary over the workspace (004 Fig 7).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from models.inputs import checked
from models.schema import Positive, check

__all__ = [
    "N_PER_UM",
    "CylinderParams",
    "series_stiffness",
    "screw_stiffness_n_per_m",
    "screw_free_length_m",
    "cylinder_stiffness_n_per_m",
]

#: 1 N/µm in N/m
N_PER_UM = 1e6



@dataclass(frozen=True)
class CylinderParams:
    """One electric cylinder (004 "Simulation verification by FEA"; guesses marked in arm.toml)."""

    rod_stiffness_n_per_um: Positive  # K_R
    nut_stiffness_n_per_um: Positive  # K_N (double nut, preloaded)
    bearing_stiffness_n_per_um: Positive  # K_B (4 angular-contact bearings)
    screw_modulus_pa: Positive
    screw_root_diameter_m: Positive
    min_length_m: Positive  # joint-to-joint length, retracted
    max_length_m: Positive  # joint-to-joint length, extended
    screw_free_length_at_min_m: Positive  # bearing → nut when retracted

    def __post_init__(self):
        check(self)   # the field types' ranges, also for sets built with dataclasses.replace
        if not self.max_length_m > self.min_length_m:
            raise ValueError(
                f"cylinder: max_length_m ({self.max_length_m}) must exceed min_length_m ({self.min_length_m})"
            )


@checked(finite=False, infinite=("k",))  # math.inf (rigid) is a documented input and result
def series_stiffness(*k):
    """k_eq = 1/Σ(1/k_i) of springs in series (004 eq 13). Arrays broadcast; math.inf = rigid.

    Raises ValueError without arguments, or for a stiffness that is not > 0 (or NaN).
    """
    if not k:
        raise ValueError("series_stiffness: at least one stiffness is required")
    comp = 0.0
    for i, ki in enumerate(k):
        a = np.asarray(ki, dtype=float)
        if np.any(np.isnan(a)) or np.any(a <= 0):
            raise ValueError(f"series_stiffness: stiffness #{i + 1} must be > 0, got {ki!r}")
        comp = comp + 1.0 / a
    if np.any(comp == 0):
        return math.inf if np.ndim(comp) == 0 else np.where(comp == 0, np.inf, 1.0 / comp)
    out = 1.0 / comp
    return float(out) if np.ndim(out) == 0 else out


@checked
def screw_stiffness_n_per_m(free_length_m, modulus_pa: float, root_diameter_m: float):
    """Axial stiffness of the screw shaft K_S = E π d_r² / (4 L_free) (N/m)."""
    L = np.asarray(free_length_m, dtype=float)
    if not np.all(np.isfinite(L)) or np.any(L <= 0):
        raise ValueError(f"screw free length must be finite and > 0 m, got {free_length_m!r}")
    for name, v in (("modulus_pa", modulus_pa), ("root_diameter_m", root_diameter_m)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"screw {name} must be finite and > 0, got {v!r}")
    if not root_diameter_m < 1e100:
        raise ValueError(f"screw root_diameter_m = {root_diameter_m!r} m is beyond the numeric range")
    ks = modulus_pa * math.pi * root_diameter_m**2 / (4.0 * L)
    return float(ks) if np.ndim(ks) == 0 else ks


@checked
def screw_free_length_m(length_m, cyl: CylinderParams):
    """Bearing-to-nut length for a cylinder of joint-to-joint length L (m).

    Raises ValueError outside the cylinder's stroke [min_length_m, max_length_m].
    """
    L = np.asarray(length_m, dtype=float)
    tol = 1e-9
    if not np.all(np.isfinite(L)) or np.any(L < cyl.min_length_m - tol) or np.any(L > cyl.max_length_m + tol):
        raise ValueError(
            f"cylinder length {length_m!r} m outside its stroke "
            f"[{cyl.min_length_m}, {cyl.max_length_m}] m"
        )
    free = cyl.screw_free_length_at_min_m + (L - cyl.min_length_m)
    return float(free) if np.ndim(free) == 0 else free


@checked
def cylinder_stiffness_n_per_m(length_m, cyl: CylinderParams):
    """Equivalent axial stiffness of the cylinder at length L (004 eq 13, N/m)."""
    ks = screw_stiffness_n_per_m(screw_free_length_m(length_m, cyl), cyl.screw_modulus_pa,
                                 cyl.screw_root_diameter_m)
    return series_stiffness(
        cyl.rod_stiffness_n_per_um * N_PER_UM,
        cyl.nut_stiffness_n_per_um * N_PER_UM,
        ks,
        cyl.bearing_stiffness_n_per_um * N_PER_UM,
    )
