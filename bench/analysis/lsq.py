"""The least-squares toolbox of the fits: `solve` a `Problem` (the experiments' residuals of named
parameters; `bench.experiments._descriptor` and `bench.api` re-export it) with
`scipy.optimize.least_squares` in scaled variables (block standard errors: a model-discrepancy term and
a block sandwich, never below the white s²·(JᵀJ)⁻¹, which is kept as `stderr_white`; plus the problem's
`Systematic` errors propagated through the fit), `diagnose` which parameters the data does not identify,
and `finite`. `bench.analysis.fit` drives it over a log; the experiments build their problems with their
own layer's helpers (`bench.experiments._common.nan_to_big`, `RunLog.plant_truth`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class Problem:
    """A fit's residuals r(x) of the named parameters x (in the parameter sets' units), its start
    `x0` and scale, the plant truth of each parameter where known (None: not known), extra
    notes for the fit's record, and the measurement's systematics (`bench.analysis.lsq.Systematic`:
    an error every residual shares, e.g. a tare's, with its standard uncertainty, which no residual
    statistic can see; `bench.analysis.fit.fit_log` solves it)."""

    residuals: Callable[[Any], Any]
    x0: Any
    x_scale: Any
    truth: list[float | None]
    extra: dict = field(default_factory=dict)
    systematics: tuple = ()


__all__ = ["BLOCKS", "CORRELATION_MAX", "FLAT_COST", "REL_STDERR_MAX", "Problem", "Solution", "Systematic",
           "block_covariance", "correlation_inflation", "diagnose", "finite", "solve",
           "systematic_covariance"]


@dataclass(frozen=True)
class Systematic:
    """An error every residual shares (a tare offset, a scale calibration): the residuals' change
    per unit of it, `dr_db` (length m), and its standard uncertainty `sigma` (GUM Type B). No residual
    statistic sees it; `solve` adds its propagation through the fit, σ²·(A g)(A g)ᵀ with
    A = (JᵀJ)⁻¹Jᵀ and g = dr_db, to the covariance."""

    name: str
    dr_db: Any
    sigma: float


@dataclass
class Solution:
    x: np.ndarray
    stderr: np.ndarray
    rms: float
    n_residuals: int
    success: bool
    message: str
    cov: np.ndarray | None
    cost_change: np.ndarray  # per parameter: relative change of the cost when it moves by 10 %
    stderr_white: np.ndarray | None = None  # s²·(JᵀJ)⁻¹'s: what independent residuals would give


#: contiguous residual blocks of the block covariance (fewer when there are fewer residuals)
BLOCKS = 8


def block_covariance(jz: np.ndarray, r: np.ndarray, n_blocks: int = BLOCKS) -> np.ndarray | None:
    """The block (cluster-robust) covariance of a least-squares fit in the solver's variables: the
    residuals cut into `n_blocks` contiguous blocks k, (JᵀJ)⁻¹ (Σ_k J_kᵀ r_k r_kᵀ J_k) (JᵀJ)⁻¹ scaled
    by K/(K − n) — the variance a residual block bootstrap gives, to first order. None when there
    are not more blocks than parameters."""
    m, n = jz.shape
    k = min(int(n_blocks), m)
    if k <= n:
        return None
    bread = np.linalg.inv(jz.T @ jz)
    meat = np.zeros((n, n))
    for idx in np.array_split(np.arange(m), k):
        g = jz[idx].T @ r[idx]
        meat += np.outer(g, g)
    return bread @ meat @ bread * (k / (k - n))


def systematic_covariance(jz: np.ndarray, sy: Systematic) -> np.ndarray:
    """The covariance (solver variables) a systematic error adds: the fit moves by
    δz = −(JᵀJ)⁻¹Jᵀ g·b for a shared error b (g = ∂r/∂b), so σ_b²·δz δzᵀ per unit."""
    g = np.asarray(sy.dr_db, float).reshape(-1)
    if g.shape[0] != jz.shape[0] or not (math.isfinite(sy.sigma) and sy.sigma >= 0):
        raise ValueError(f"systematic {sy.name!r}: dr_db has {g.shape[0]} entries for {jz.shape[0]} "
                         f"residuals, sigma {sy.sigma!r}")
    dz = np.linalg.solve(jz.T @ jz, jz.T @ g) * sy.sigma
    return np.outer(dz, dz)


def correlation_inflation(r: np.ndarray, n_params: int = 1) -> float:
    """The variance inflation of a model-discrepancy term: the residuals read as white noise plus a
    discrepancy δ correlated over the whole data set, a share ρ of their variance — ρ the largest of
    their lag-1 to lag-3 autocorrelations, in the problem's order (along a shape, a branch, a sweep;
    lags 2 and 3 for residuals that interleave the coordinates of 2-D or 3-D points). δ moves a
    parameter by at most ‖δ‖·√((JᵀJ)⁻¹)ᵢᵢ (Cauchy–Schwarz), ‖δ‖² = ρ·RSS, so the variance is
    s²(JᵀJ)⁻¹ᵢᵢ · ((1 − ρ) + ρ(m − n)): the white one for uncorrelated residuals, m − n times it
    for a misfit that is all discrepancy."""
    r = np.asarray(r, float)
    m = len(r)
    if m < 3 or not np.any(r):
        return 1.0
    rho = max(float(np.sum(r[k:] * r[:-k]) / np.sum(r * r)) for k in range(1, min(3, m - 1) + 1))
    rho = min(max(rho, 0.0), 1.0)
    return float((1.0 - rho) + rho * max(m - n_params, 1))


#: thresholds of `diagnose`
REL_STDERR_MAX = 0.5
CORRELATION_MAX = 0.95
FLAT_COST = 1e-6


def solve(problem: Problem, lo, hi) -> Solution:
    """least_squares in scaled variables (x, stderr from s²·(JᵀJ)⁻¹, rms, diagnostics)."""
    from scipy.optimize import least_squares

    sc = problem.x_scale

    def f(z):
        return problem.residuals(z * sc)

    z0 = np.clip(problem.x0, lo, hi) / sc
    res = least_squares(f, z0, bounds=(np.asarray(lo) / sc, np.asarray(hi) / sc), x_scale="jac",
                        method="trf", diff_step=1e-6)
    m, n = len(res.fun), len(z0)
    dof = max(1, m - n)
    s2 = float(2 * res.cost / dof)
    jz = np.asarray(res.jac, float)
    cov: np.ndarray | None
    try:
        jtj = jz.T @ jz
        if not np.all(np.isfinite(jtj)) or np.linalg.cond(jtj) > 1e14:
            raise np.linalg.LinAlgError("singular")
        cov_z = np.linalg.inv(jtj) * s2
        white = np.sqrt(np.clip(np.diag(cov_z), 0, None)) * sc
        r = np.asarray(res.fun, float)
        d_w = np.diag(cov_z)
        var = d_w * correlation_inflation(r, n)
        blk = block_covariance(jz, r)
        if blk is not None:
            var = np.maximum(var, np.diag(blk))
        scale = np.sqrt(np.maximum(var / np.where(d_w > 0, d_w, 1.0), 1.0))  # never below the white one
        cov_z = cov_z * np.outer(scale, scale)
        for sy in problem.systematics:
            cov_z = cov_z + systematic_covariance(jz, sy)
        cov = cov_z * np.outer(sc, sc)
        err = np.sqrt(np.clip(np.diag(cov_z), 0, None)) * sc
    except np.linalg.LinAlgError:
        cov, err, white = None, np.full(n, np.nan), np.full(n, np.nan)
    rms = float(np.sqrt(np.mean(res.fun ** 2))) if m else float("nan")
    x = res.x * sc
    cost = float(np.sum(res.fun ** 2))
    change = np.zeros(n)
    for i in range(n):  # does the cost depend on the parameter at all? (±10 % of it, or of its scale)
        best = 0.0
        for sign in (-1.0, 1.0):
            xi = x.copy()
            xi[i] = np.clip(x[i] + sign * 0.1 * (abs(x[i]) if x[i] else sc[i]), lo[i], hi[i])
            if xi[i] == x[i]:
                continue
            r = np.asarray(problem.residuals(xi), float)
            best = max(best, abs(float(np.sum(r ** 2)) - cost) / max(cost, 1e-300))
        change[i] = best
    return Solution(x, err, rms, m, bool(res.success), str(res.message), cov, change, white)


def diagnose(names: list[str], sol: Solution, lo, hi) -> tuple[list[str], list[list[float]] | None]:
    """Why the data do not identify the parameters (empty: they do), and the correlation matrix."""
    problems: list[str] = []
    for i, name in enumerate(names):
        v, e = float(sol.x[i]), float(sol.stderr[i])
        span = float(hi[i]) - float(lo[i])
        if min(abs(v - float(lo[i])), abs(float(hi[i]) - v)) <= 1e-6 * max(span, abs(v), 1e-12):
            bound = lo[i] if abs(v - float(lo[i])) <= abs(float(hi[i]) - v) else hi[i]
            problems.append(f"{name} = {v:.4g} sits at its bound {float(bound):.4g}")
        if sol.cost_change[i] < FLAT_COST:
            problems.append(f"the cost is flat in {name} (a 10 % change moves it by "
                            f"{sol.cost_change[i]:.1e}): the data do not constrain it")
        elif not math.isfinite(e):
            problems.append(f"{name} has no finite standard error")
        elif abs(e) >= REL_STDERR_MAX * max(abs(v), 1e-300):
            problems.append(f"{name} = {v:.4g} ± {e:.2g}: the standard error is "
                            f"{abs(e) / max(abs(v), 1e-300) * 100:.0f} % of the value")
    corr = None
    if sol.cov is not None:
        d = np.sqrt(np.clip(np.diag(sol.cov), 1e-300, None))
        c = sol.cov / np.outer(d, d)
        corr = [[float(round(x, 6)) for x in row] for row in c]
        for i in range(len(names)):
            for j in range(i + 1, len(names)):
                if abs(c[i, j]) >= CORRELATION_MAX:
                    problems.append(f"{names[i]} and {names[j]} are correlated (ρ = {c[i, j]:+.3f}): "
                                    "fit one of them, or add data that separates them")
    return problems, corr


def finite(x: Any) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False
