"""Scoring metrics: shape errors (000 §5.2), feature-point RMSE (002 §5.2), hysteresis of a
loading/unloading loop (000 §5.4, Fig 13) and the linear-fit stiffness (000 eq 22, Fig 12–13).

All functions are pure, take array-likes in SI units, and raise ``ValueError`` with a clear
message for NaN/inf, mismatched lengths or too few points.
"""

from __future__ import annotations

import math

import numpy as np

from models.inputs import checked

__all__ = [
    "resample_by_arc_length",
    "shape_errors",
    "feature_point_rmse",
    "hysteresis",
    "linear_stiffness",
]


def _curve(points, name: str) -> np.ndarray:
    c = np.asarray(points, dtype=float)
    if c.ndim != 2 or c.shape[1] not in (2, 3):
        raise ValueError(f"metrics: {name} must be an (n, 2) or (n, 3) array of points, got shape {c.shape}")
    if c.shape[0] < 2:
        raise ValueError(f"metrics: {name} needs at least 2 points, got {c.shape[0]}")
    if not np.all(np.isfinite(c)):
        i = int(np.argwhere(~np.isfinite(c))[0][0])
        raise ValueError(f"metrics: {name} has a non-finite coordinate at point {i}")
    return c


@checked
def resample_by_arc_length(points, n: int = 101) -> np.ndarray:
    """``n`` points equally spaced in arc length along the polyline ``points`` (base first).

    Repeated points are dropped; the curve must have a non-zero length.
    """
    c = _curve(points, "points")
    if isinstance(n, bool) or int(n) != n or n < 2:
        raise ValueError(f"metrics: n must be an integer >= 2, got {n!r}")
    seg = np.linalg.norm(np.diff(c, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 0])
    c, seg = c[keep], seg[seg > 0]
    if seg.size == 0:
        raise ValueError("metrics: the curve has zero length (all points coincide)")
    s = np.concatenate([[0.0], np.cumsum(seg)])
    q = np.linspace(0.0, s[-1], int(n))
    return np.column_stack([np.interp(q, s, c[:, j]) for j in range(c.shape[1])])


@checked
def shape_errors(predicted, measured, length_m, n: int = 101, *, norm_length_m: float | None = None) -> dict:
    """Shape errors of 000 §5.2 between a predicted and a measured centreline.

    Both curves (n_i, 2|3), base first, are resampled to ``n`` points equally spaced in arc
    length and paired point by point. Returns (metres and fractions):

    * ``EE_d`` — distance between the two tips (the "guided end" error),
    * ``AE_d`` — mean of the paired point distances (the average error),
    * ``EE_L = EE_d / L_n``, ``AE_L = AE_d / L_n`` with L_n = ``norm_length_m`` if given,
      else ``length_m`` (the text's definition). The paper's Table 3/4 "%" columns are
      normalised by 0.75 m, the maximum length (docs/errata.md#000-tables-3-and-4): pass
      ``norm_length_m=0.75``.
    * ``max_d`` — the largest paired distance, ``norm_length_m`` — L_n used.
    """
    p = _curve(predicted, "predicted")
    m = _curve(measured, "measured")
    if p.shape[1] != m.shape[1]:
        raise ValueError(f"metrics: predicted and measured must have the same dimension "
                         f"({p.shape[1]} vs {m.shape[1]})")
    L = _positive(length_m, "length_m")
    Ln = L if norm_length_m is None else _positive(norm_length_m, "norm_length_m")
    pr = resample_by_arc_length(p, n)
    mr = resample_by_arc_length(m, n)
    d = np.linalg.norm(pr - mr, axis=1)
    ee = float(d[-1])
    ae = float(d.mean())
    return {"EE_d": ee, "EE_L": ee / Ln, "AE_d": ae, "AE_L": ae / Ln, "max_d": float(d.max()),
            "norm_length_m": Ln}


@checked
def feature_point_rmse(predicted, measured) -> float:
    """RMSE of the positions of corresponding feature points (002 §5.2):
    √(mean_i |p_i − q_i|²), same units as the input (divide by the length for the fraction)."""
    p = np.asarray(predicted, dtype=float)
    q = np.asarray(measured, dtype=float)
    if p.shape != q.shape:
        raise ValueError("metrics: predicted and measured feature points differ in shape "
                         f"({p.shape} vs {q.shape})")
    if p.ndim != 2 or p.shape[0] < 1 or p.shape[1] not in (2, 3):
        raise ValueError(f"metrics: feature points must be an (n, 2) or (n, 3) array, got shape {p.shape}")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
        raise ValueError("metrics: feature points must be finite "
                         "(a missing point must be removed from both sets)")
    return float(np.sqrt(np.mean(np.sum((p - q) ** 2, axis=1))))


def _positive(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"metrics: {name} must be a number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"metrics: {name} must be finite and > 0, got {value!r}")
    return v


def _branch(load, defl, name: str, min_points: int = 2) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(load, dtype=float).ravel()
    y = np.asarray(defl, dtype=float).ravel()
    if x.size != y.size:
        raise ValueError(f"metrics: {name}: load and deflection have different lengths "
                         f"({x.size} vs {y.size})")
    if x.size < min_points:
        raise ValueError(f"metrics: {name}: needs at least {min_points} points, got {x.size}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ValueError(f"metrics: {name}: load and deflection must be finite (NaN/inf found)")
    return x, y


def _monotone_branch(x, y, name):
    order = np.argsort(x, kind="stable")
    x, y = x[order], y[order]
    ux, inv = np.unique(x, return_inverse=True)
    if ux.size < 2:
        raise ValueError(f"metrics: {name}: needs at least 2 distinct loads")
    uy = np.bincount(inv, weights=y) / np.bincount(inv)  # repeated loads: mean deflection
    return ux, uy


@checked
def hysteresis(load_up, defl_up, load_down, defl_down) -> dict:
    """Hysteresis of a loading/unloading loop (000 §5.4, Fig 13).

    Each branch is sorted by load (repeated loads averaged) and interpolated linearly; on
    the common load range the gap is g(F) = defl_down(F) − defl_up(F). Returns:

    * ``max_gap`` — max |g| (same unit as the deflections), ``load_at_max_gap`` its load,
    * ``loop_area`` — ∫ |g| dF over the common range (exact for the piecewise-linear
      branches: the grid holds every sample load of both branches and each crossing of
      the branches), in load × deflection units (N·m = J for SI input),
    * ``signed_area`` — ∫ g dF, ``load_range`` — (lo, hi) of the common range.
    """
    xu, yu = _monotone_branch(*_branch(load_up, defl_up, "loading branch"), "loading branch")
    xd, yd = _monotone_branch(*_branch(load_down, defl_down, "unloading branch"), "unloading branch")
    lo, hi = max(xu[0], xd[0]), min(xu[-1], xd[-1])
    if not hi > lo:
        raise ValueError(f"metrics: the loading ({xu[0]:g}…{xu[-1]:g}) and unloading ({xd[0]:g}…{xd[-1]:g})"
                         " branches do not overlap in load")
    grid = np.unique(np.concatenate([[lo, hi], xu[(xu > lo) & (xu < hi)], xd[(xd > lo) & (xd < hi)]]))
    g = np.interp(grid, xd, yd) - np.interp(grid, xu, yu)
    # add the zero crossings of g so that ∫|g| is exact for piecewise-linear branches
    s = np.sign(g)
    cross = np.flatnonzero(s[:-1] * s[1:] < 0)
    if cross.size:
        t = g[cross] / (g[cross] - g[cross + 1])
        xc = grid[cross] + t * (grid[cross + 1] - grid[cross])
        grid = np.sort(np.concatenate([grid, xc]))
        g = np.interp(grid, xd, yd) - np.interp(grid, xu, yu)
    i = int(np.argmax(np.abs(g)))
    return {"max_gap": float(abs(g[i])), "load_at_max_gap": float(grid[i]),
            "loop_area": float(np.trapezoid(np.abs(g), grid)), "signed_area": float(np.trapezoid(g, grid)),
            "load_range": (float(lo), float(hi))}


@checked
def linear_stiffness(load, deflection, min_load: float = 0.0):
    """Linear-fit stiffness (000 eq 22 k_r = F/ΔX, fitted as in Fig 12–13).

    Least squares of the deflection on the load over the points with load ≥ ``min_load``
    (the load is the controlled variable): δ = F/k + δ0. Returns ``(k, intercept, r2)``:
    k in load/deflection units (N/m), intercept δ0 = deflection at zero load (deflection
    units), r2 the coefficient of determination. Needs ≥ 3 points and ≥ 2 distinct loads;
    a deflection that does not change with the load (infinite k) raises ValueError.
    """
    x, y = _branch(load, deflection, "linear_stiffness", min_points=1)
    ml = float(min_load)
    if not math.isfinite(ml):
        raise ValueError(f"metrics: min_load must be finite, got {min_load!r}")
    sel = x >= ml
    x, y = x[sel], y[sel]
    if x.size < 3:
        raise ValueError(f"metrics: linear_stiffness needs at least 3 points with load >= {ml:g}, "
                         f"got {x.size}")
    xm, ym = x.mean(), y.mean()
    sxx = float(np.sum((x - xm) ** 2))
    if sxx <= 1e-300 or np.unique(x).size < 2:
        raise ValueError("metrics: linear_stiffness needs at least 2 distinct loads")
    sxy = float(np.sum((x - xm) * (y - ym)))
    slope = sxy / sxx
    if slope == 0.0:
        raise ValueError("metrics: the deflection does not change with the load (infinite stiffness)")
    intercept = float(ym - slope * xm)
    ss_res = float(np.sum((y - (intercept + slope * x)) ** 2))
    ss_tot = float(np.sum((y - ym) ** 2))
    r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else 1.0
    return 1.0 / slope, intercept, r2
