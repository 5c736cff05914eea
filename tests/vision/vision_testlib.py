"""Helpers of the vision tests (imported via the sys.path entry added by conftest.py)."""

from __future__ import annotations

import numpy as np

BOARD = "checkerboard:9x6:20"

def robot_points(n: int = 9, kappa: float = 0.006, length: float = 160.0, base=(10.0, 20.0),
                 h_mm: float = 6.0) -> np.ndarray:
    """Marker centres (n, 3) along a planar constant-curvature arc from ``base`` (plane mm)."""
    s = np.linspace(0.0, length, n)
    if abs(kappa) < 1e-12:
        x, y = s, np.zeros_like(s)
    else:
        x, y = np.sin(kappa * s) / kappa, (1 - np.cos(kappa * s)) / kappa
    return np.stack([base[0] + x, base[1] + y, np.full(n, h_mm)], axis=1)


def match(found: np.ndarray, truth: np.ndarray, tol: float) -> tuple[np.ndarray, int, int]:
    """Nearest-neighbour errors of truth points found within ``tol``; (errors, missed, false)."""
    found = np.asarray(found).reshape(-1, 2)
    truth = np.asarray(truth).reshape(-1, 2)
    if len(found) == 0:
        return np.zeros(0), len(truth), 0
    d = np.linalg.norm(truth[:, None] - found[None], axis=2)
    best = d.min(axis=1)
    hit = best <= tol
    used = d.argmin(axis=1)[hit]
    false = len(found) - len(set(used.tolist()))
    return best[hit], int((~hit).sum()), int(false)
