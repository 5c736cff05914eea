"""Ordering markers along the robot, from the base (vision_anchors.md section 3.6).

Start at the marker nearest the base point (plane mm; default the plane origin) and chain
greedily to the nearest unvisited marker within a gate (default 2.5 x the median
nearest-neighbour spacing, so one missing marker does not break the chain) that does not
turn back by more than ``max_turn_deg``.  Markers left off the chain are returned
separately (they are not on the robot).
"""

from __future__ import annotations

import numpy as np


def order_from_base(points_mm, base_mm=None, gate_mm: float | None = None,
                    max_turn_deg: float = 100.0) -> tuple[np.ndarray, np.ndarray]:
    """(indices of the chain base -> tip, indices left off the chain)."""
    p = np.asarray(points_mm, dtype=np.float64).reshape(-1, 2)
    n = len(p)
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    base = np.zeros(2) if base_mm is None else np.asarray(base_mm, dtype=np.float64).reshape(2)
    d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2)
    if gate_mm is None:
        if n >= 2:
            nn = np.where(np.eye(n, dtype=bool), np.inf, d).min(axis=1)
            gate_mm = 2.5 * float(np.median(nn))
        else:
            gate_mm = np.inf
    cos_max = np.cos(np.radians(max_turn_deg))
    chain = [int(np.argmin(np.linalg.norm(p - base, axis=1)))]
    free = np.ones(n, dtype=bool)
    free[chain[0]] = False
    while free.any():
        cur = chain[-1]
        cand = np.where(free & (d[cur] <= gate_mm))[0]
        if len(chain) >= 2 and len(cand):
            step = p[cur] - p[chain[-2]]
            step /= np.linalg.norm(step) + 1e-12
            vec = p[cand] - p[cur]
            cos = vec @ step / (np.linalg.norm(vec, axis=1) + 1e-12)
            cand = cand[cos >= cos_max]
        if len(cand) == 0:
            break
        nxt = int(cand[np.argmin(d[cur, cand])])
        chain.append(nxt)
        free[nxt] = False
    return np.asarray(chain, np.int64), np.where(free)[0].astype(np.int64)
