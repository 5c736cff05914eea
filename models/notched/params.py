"""Parameters of the notched robot (002 Table 2, docs/errata.md#002-table-2) and its friction rig."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Annotated

from models.inputs import checked
from models.params import ParamError, load_params, resolve_path
from models.schema import NonNegative, Positive, Range, check

__all__ = ["FrictionRigParams", "NotchedParams", "load_notched_params"]



@dataclass(frozen=True)
class FrictionRigParams:
    """Geometry of the friction-coefficient rig (002 Fig 9, eq 44). Guessed values."""

    d_m: Positive
    l_a_m: Positive
    h_a_m: Positive
    l_i_m: NonNegative
    wheel_radius_m: NonNegative
    heights_m: tuple[Positive, ...]

    def __post_init__(self):
        check(self)   # the field types' ranges, also for sets built with dataclasses.replace


@dataclass(frozen=True)
class NotchedParams:
    """The notched robot prototype (002 Table 2, docs/errata.md#002-table-2), `models/params/notched.toml`."""

    youngs_modulus_pa: Positive
    beam_length_m: Positive
    beam_thickness_m: Positive
    beam_depth_m: Positive
    n_strips: Annotated[int, Range(1)]
    n_joints: Annotated[int, Range(1, 200)]
    disk_height_m: NonNegative
    cable_offset_m: Positive
    outer_diameter_m: Positive
    inner_diameter_m: NonNegative
    mu: NonNegative
    friction_rig: FrictionRigParams | None = None

    def __post_init__(self):
        check(self)   # the field types' ranges, also for sets built with dataclasses.replace

    @property
    def second_moment_m4(self) -> float:
        """I = n_strips · depth · T³/12 (docs/errata.md#002-table-2)."""
        return self.n_strips * self.beam_depth_m * self.beam_thickness_m**3 / 12.0

    @property
    def ei_nm2(self) -> float:
        return self.youngs_modulus_pa * self.second_moment_m4

    @property
    def cable_spacing_m(self) -> float:
        """d_c = 2 r_c, the distance between the two cables (docs/errata.md#002-eq-33)."""
        return 2.0 * self.cable_offset_m

    @property
    def length_m(self) -> float:
        """Straight length n·l + (n + 1)·h_g."""
        return self.n_joints * self.beam_length_m + (self.n_joints + 1) * self.disk_height_m


@checked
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
        raise ValueError(f"params must be a NotchedParams or None, got {type(params).__name__}")
    return params

