"""Measurement tools on a measured shape: what a Kinovea / Vision Master user measures by hand.

Given the markers of one frame (mm, ordered base → tip, any planar frame), `measure_shape`
returns

* the tip position (the last marker) and the marker chord length;
* the bending angle θ0 between the base and the tip tangents (000's θ0: the angle the robot
  turns through; positive counter-clockwise in the points' frame), the tangents taken from
  the measured centreline (`vision.centerline.Centerline`: a not-a-knot cubic spline by chord
  length through the markers; linear for 2–3 markers, where θ0 is the angle between the
  first and the last chord);
* the curvature κ(s) = dθ/ds along the robot (1/m) at every marker's arc position, from the
  same spline, and its largest magnitude;
* distances (mm) and directions (deg from the frame's x axis) between chosen marker pairs
  ("i-j", Kinovea's line tool) and the angle at the middle marker of chosen triples
  ("i-j-k", Kinovea's angle tool, 0–180°).

Marker ids count from the base (0). A chosen pair or triple naming a marker the frame does
not have (missing, or beyond the markers seen) measures NaN, never an error: a tool is
chosen once for a whole video.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from common.errors import VisionError
from vision.centerline import Centerline

__all__ = ["ShapeMeasures", "Tools", "measure_shape", "parse_tools"]


@dataclass(frozen=True)
class Tools:
    """The chosen marker pairs (distance, direction) and triples (angle at the middle one)."""

    pairs: tuple[tuple[int, int], ...] = ()
    triples: tuple[tuple[int, int, int], ...] = ()

    @property
    def names(self) -> list[str]:
        return [f"{i}-{j}" for i, j in self.pairs] + [f"{i}-{j}-{k}" for i, j, k in self.triples]


def parse_tools(specs) -> Tools:
    """``["0-4", "0-2-4"]`` (or one comma-separated string) → Tools; ids are marker ids from the base."""
    if isinstance(specs, str):
        specs = [s for s in specs.split(",") if s.strip()]
    pairs: list[tuple[int, int]] = []
    triples: list[tuple[int, int, int]] = []
    for raw in specs or ():
        s = str(raw).strip()
        if not re.fullmatch(r"\d+(-\d+){1,2}", s):
            raise VisionError(f"measurement tool {raw!r}: expected I-J (distance and direction between "
                              "two markers) or I-J-K (the angle at J), marker ids counted from the base, "
                              "e.g. 0-4 or 0-2-4")
        ids = tuple(int(v) for v in s.split("-"))
        if len(set(ids)) != len(ids):
            raise VisionError(f"measurement tool {raw!r}: the markers must differ")
        if len(ids) == 2:
            pairs.append((ids[0], ids[1]))
        else:
            triples.append((ids[0], ids[1], ids[2]))
    return Tools(tuple(pairs), tuple(triples))


@dataclass
class ShapeMeasures:
    """The measurement tools on one frame's markers (NaN where a frame cannot give a value)."""

    n_markers: int
    tip_mm: tuple[float, float]
    length_mm: float
    theta0_deg: float
    s_mm: np.ndarray            # arc position of each marker along the centreline
    curvature_1_m: np.ndarray   # κ at each marker (1/m), dθ/ds of the centreline
    distances_mm: dict[str, float] = field(default_factory=dict)   # "i-j" -> |p_j − p_i|
    directions_deg: dict[str, float] = field(default_factory=dict)  # "i-j" -> atan2 of p_j − p_i
    angles_deg: dict[str, float] = field(default_factory=dict)     # "i-j-k" -> angle at j

    @property
    def curvature_max_1_m(self) -> float:
        k = self.curvature_1_m[np.isfinite(self.curvature_1_m)]
        return float(np.max(np.abs(k))) if len(k) else math.nan

    def columns(self) -> dict[str, float]:
        """Flat name → value, the CSV columns and log fields (units in the names)."""
        out = {"tip_x_mm": self.tip_mm[0], "tip_y_mm": self.tip_mm[1], "length_mm": self.length_mm,
               "theta0_deg": self.theta0_deg, "curvature_max_1_m": self.curvature_max_1_m}
        for k, v in self.distances_mm.items():
            out[f"distance_{k}_mm"] = v
            out[f"direction_{k}_deg"] = self.directions_deg[k]
        for k, v in self.angles_deg.items():
            out[f"angle_{k}_deg"] = v
        return out

    def to_json(self) -> dict:
        d: dict[str, Any] = {k: _num(v) for k, v in self.columns().items()}
        d["s_mm"] = [_num(v) for v in self.s_mm]
        d["curvature_1_m"] = [_num(v) for v in self.curvature_1_m]
        return d


def _num(v) -> float | None:
    return float(v) if v is not None and math.isfinite(v) else None


def _angle_diff(a: float, b: float) -> float:
    """b − a wrapped to (−π, π]."""
    return float((b - a + math.pi) % (2 * math.pi) - math.pi)


def measure_shape(points_mm, tools: Tools | None = None, ids=None) -> ShapeMeasures:
    """The measurement tools on markers (N, 2) mm ordered base → tip (NaN rows: missing markers,
    left out of the centreline). `ids`: the marker id of each row (default 0..N−1)."""
    p = np.asarray(points_mm, dtype=np.float64).reshape(-1, 2)
    ids = np.arange(len(p)) if ids is None else np.asarray(ids, dtype=np.int64).reshape(-1)
    if len(ids) != len(p):
        raise ValueError("measure_shape: one id per point")
    ok = np.all(np.isfinite(p), axis=1)
    q = p[ok]
    tools = tools or Tools()
    nan = math.nan
    tip = (float(q[-1, 0]), float(q[-1, 1])) if len(q) else (nan, nan)
    s = np.full(len(q), nan)
    kappa = np.full(len(q), nan)
    length = theta0 = nan
    if len(q) >= 2 and np.all(np.linalg.norm(np.diff(q, axis=0), axis=1) > 0):
        c = Centerline(q)
        s = c.s_mm.copy()
        length = c.length_mm
        ta = c.tangent_angle(np.array([0.0, c.length_mm]))
        theta0 = math.degrees(_angle_diff(float(ta[0]), float(ta[1])))
        if len(q) >= 4:
            d1, d2 = c._f(s, 1), c._f(s, 2)  # noqa: SLF001 - the spline's own derivatives
            speed = np.hypot(d1[:, 0], d1[:, 1])
            kappa = (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / speed ** 3 * 1000.0  # 1/mm → 1/m
        elif len(q) == 3:  # the circle through three markers, signed
            a, b, cc = q
            cross = (b[0] - a[0]) * (cc[1] - a[1]) - (b[1] - a[1]) * (cc[0] - a[0])
            den = np.linalg.norm(b - a) * np.linalg.norm(cc - b) * np.linalg.norm(cc - a)
            kappa = np.full(3, 2.0 * cross / den * 1000.0 if den > 0 else nan)
        else:
            kappa = np.zeros(2)
    s_all = np.full(len(p), nan)
    k_all = np.full(len(p), nan)
    s_all[ok], k_all[ok] = s, kappa
    at = {int(i): p[r] for r, i in enumerate(ids) if ok[r]}
    m = ShapeMeasures(int(ok.sum()), tip, float(length), float(theta0), s_all, k_all)
    for i, j in tools.pairs:
        key = f"{i}-{j}"
        if i in at and j in at:
            d = at[j] - at[i]
            m.distances_mm[key] = float(np.hypot(*d))
            m.directions_deg[key] = math.degrees(math.atan2(d[1], d[0]))
        else:
            m.distances_mm[key] = m.directions_deg[key] = nan
    for i, j, k in tools.triples:
        key = f"{i}-{j}-{k}"
        if i in at and j in at and k in at:
            u, v = at[i] - at[j], at[k] - at[j]
            nu, nv = np.hypot(*u), np.hypot(*v)
            m.angles_deg[key] = math.degrees(math.acos(float(np.clip(u @ v / (nu * nv), -1, 1)))) \
                if nu > 0 and nv > 0 else nan
        else:
            m.angles_deg[key] = nan
    return m
