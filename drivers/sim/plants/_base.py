"""Shared helpers of the physics plants: truth dataclasses from tables, checked positions."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, TypeVar

from models.schema import from_dict

T = TypeVar("T")


def truth_from(cls: type[T], fixture: str, truth: Mapping[str, Any] | None) -> T:
    """The truth dataclass `cls` of plant `fixture`: its defaults overridden by `truth`, read by the
    one converter (`models.schema.from_dict`; ranges on the fields' types, errors name
    ``[sim.plants.<fixture>]`` and the key)."""
    return from_dict(cls, dict(truth or {}), "", f"sim.plants.{fixture}")


def position(positions_mm: Mapping[str, float], name: str, fixture: str) -> float:
    if name not in positions_mm:
        raise ValueError(f"plant {fixture!r}: no position for actuator {name!r} "
                         f"(got {', '.join(sorted(positions_mm)) or 'none'})")
    v = float(positions_mm[name])
    if not math.isfinite(v):
        raise ValueError(f"plant {fixture!r}: actuator {name!r} position is not finite ({v})")
    return v
