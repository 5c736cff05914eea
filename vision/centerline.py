"""The measured centreline: ordered marker points and a smooth interpolant by arc length.

The parameter is the cumulative chord length (mm) from the base marker; x(s), y(s) are
``scipy.interpolate.CubicSpline`` with not-a-knot ends for >= 4 points (linear for 2-3).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline, interp1d


@dataclass
class Centerline:
    points_mm: np.ndarray  # (N, 2) ordered from the base
    s_mm: np.ndarray = field(init=False)  # (N,) chord-length parameter

    def __post_init__(self):
        p = np.asarray(self.points_mm, dtype=np.float64).reshape(-1, 2)
        if len(p) < 2:
            raise ValueError("a centreline needs at least 2 points")
        seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
        if np.any(seg <= 0):
            raise ValueError("a centreline cannot contain repeated points")
        self.points_mm = p
        self.s_mm = np.concatenate([[0.0], np.cumsum(seg)])
        if len(p) >= 4:
            self._f = CubicSpline(self.s_mm, p, axis=0)
        else:
            self._f = interp1d(self.s_mm, p, axis=0)

    @property
    def length_mm(self) -> float:
        """Chord length of the marker polyline (mm)."""
        return float(self.s_mm[-1])

    def __call__(self, s_mm) -> np.ndarray:
        """Points (..., 2) at arc-length parameters ``s_mm`` (clipped to the measured span)."""
        return self._f(np.clip(np.asarray(s_mm, dtype=np.float64), 0.0, self.length_mm))

    def resample(self, n: int) -> np.ndarray:
        return self(np.linspace(0.0, self.length_mm, n))

    def tangent_angle(self, s_mm) -> np.ndarray:
        """Tangent direction (rad, atan2(dy, dx)) at ``s_mm``."""
        s = np.clip(np.asarray(s_mm, dtype=np.float64), 0.0, self.length_mm)
        if isinstance(self._f, CubicSpline):
            d = self._f(s, 1)
        else:
            i = np.clip(np.searchsorted(self.s_mm, s, side="right") - 1, 0, len(self.s_mm) - 2)
            d = self.points_mm[i + 1] - self.points_mm[i]
        return np.arctan2(d[..., 1], d[..., 0])
