"""Least-squares fits of model parameters to a recorded run, with uncertainties.

`fit_log(path, model, names)` reads a closed log, builds the residuals of the
named model against the measured data, and solves with
`scipy.optimize.least_squares`; the covariance is s²·(JᵀJ)⁻¹ at the optimum
(s² = residual sum of squares / (m − n)), the standard errors its diagonal's
roots. `FitResult.override()` is the ``--params`` table that re-scores the log
with the fitted set (`bench replay LOG --params FILE`, or `rescore`).

Models and parameters (command-line names → parameter-set keys):

* ``gccr``: ``ei`` (ei_nm2), ``mu`` (mu), ``ks`` (spring_k_n_m) — the measured
  shapes (any GCCR experiment: marker points vs `models.gccr.exact_shape`, or
  ``--shape-model paper``);
* ``notched``: ``mu`` (and ``e``, youngs_modulus_pa) — the notched-shape feature points
  vs `models.notched.solve_static`; or, for a friction log, ``mu`` (and ``mu_slope``,
  dμ/dα) of eq 45–47 fitted to the measured loading forces;
* ``cylinder``: ``stiffness``, ``backlash`` — the force–displacement branches;
* ``spring``: ``ks`` — force vs extension.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bench.errors import ConfigError

#: model → {cli name: (parameter set, key, lower bound, upper bound)}
PARAMS: dict[str, dict[str, tuple[str, str, float, float]]] = {
    "gccr": {"ei": ("gccr", "ei_nm2", 1e-3, 10.0), "mu": ("gccr", "mu", 0.0, 2.0),
             "ks": ("gccr", "spring_k_n_m", 0.0, 1e4)},
    "notched": {"mu": ("notched", "mu", 0.0, 1.0), "e": ("notched", "youngs_modulus_pa", 1e7, 1e12),
                "mu_slope": ("friction", "mu_slope_per_rad", -2.0, 2.0)},
    "cylinder": {"stiffness": ("cylinder", "stiffness_n_per_um", 1e-4, 1e4),
                 "backlash": ("cylinder", "backlash_um", 0.0, 1e4)},
    "spring": {"ks": ("gccr", "spring_k_n_m", 0.0, 1e5)},
}

#: the experiments whose logs each model can be fitted to
EXPERIMENTS = {
    "gccr": ("shape-vs-length", "sam-effect", "stiffness", "hysteresis"),
    "notched": ("notched-shape", "friction"),
    "cylinder": ("cylinder-stiffness",),
    "spring": ("spring-calibration",),
}


@dataclass
class FitParam:
    name: str
    table: str
    key: str
    value: float
    stderr: float
    initial: float
    truth: float | None = None

    def as_dict(self) -> dict:
        d = {"key": f"{self.table}.{self.key}", "value": self.value, "stderr": self.stderr,
             "initial": self.initial}
        if self.truth is not None:
            d["truth"] = self.truth
            d["error"] = self.value - self.truth
            d["error_pct"] = (self.value - self.truth) / self.truth * 100 if self.truth else None
        return d


@dataclass
class FitResult:
    model: str
    experiment: str
    params: list[FitParam]
    rms: float
    n_residuals: int
    success: bool
    message: str
    extra: dict = field(default_factory=dict)

    def override(self) -> dict:
        """``--params`` tables: {set: {key: value}} (only keys of recorded parameter sets)."""
        out: dict[str, dict[str, float]] = {}
        for p in self.params:
            if p.table in ("gccr", "notched", "arm"):
                out.setdefault(p.table, {})[p.key] = p.value
        return out

    def as_dict(self) -> dict:
        return {"model": self.model, "experiment": self.experiment, "rms": self.rms,
                "n_residuals": self.n_residuals, "success": self.success, "message": self.message,
                "params": {p.name: p.as_dict() for p in self.params}, **self.extra}

    def toml(self) -> str:
        lines = [f"# bench fit: model {self.model} on a {self.experiment} log; rms residual {self.rms:.6g}"]
        for table, kv in self.override().items():
            lines.append(f"[{table}]")
            for k, v in kv.items():
                lines.append(f"{k} = {v!r}")
        return "\n".join(lines) + "\n"


@dataclass
class Problem:
    """Residuals r(x) of the named parameters x (in the parameter sets' units)."""

    residuals: Callable[[np.ndarray], np.ndarray]
    x0: np.ndarray
    x_scale: np.ndarray
    truth: list[float | None]
    extra: dict = field(default_factory=dict)


def solve(problem: Problem, lo, hi) -> tuple[np.ndarray, np.ndarray, float, int, bool, str]:
    """least_squares in scaled variables; returns x, stderr, rms, m, success, message."""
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
    try:
        cov = np.linalg.inv(res.jac.T @ res.jac) * s2
        err = np.sqrt(np.clip(np.diag(cov), 0, None)) * sc
    except np.linalg.LinAlgError:
        err = np.full(n, np.nan)
    rms = float(np.sqrt(np.mean(res.fun ** 2))) if m else float("nan")
    return res.x * sc, err, rms, m, bool(res.success), str(res.message)


def fit_log(path, model: str, names: list[str], *, shape_model: str = "exact") -> FitResult:
    """Fit `names` of `model` to the data of the log at `path`."""
    from bench.experiments._common import RunLog
    from bench.record import open_log

    if model not in PARAMS:
        raise ConfigError(f"bench fit: unknown model {model!r} (known: {', '.join(PARAMS)})")
    known = PARAMS[model]
    bad = [n for n in names if n not in known]
    if bad or not names:
        what = ", ".join(bad) or "(none given)"
        raise ConfigError(f"bench fit: model {model!r} has no parameter(s) {what} "
                          f"(known: {', '.join(known)})")
    run = RunLog(open_log(path))
    if run.name not in EXPERIMENTS[model]:
        raise ConfigError(f"bench fit: a {run.name!r} log has no data for model {model!r} "
                          f"(use a log of: {', '.join(EXPERIMENTS[model])})")
    from bench.experiments import get

    builder = getattr(get(run.name).module, "fit_problem", None)
    if builder is None:
        raise ConfigError(f"bench fit: experiment {run.name!r} defines no fit for model {model!r}")
    problem: Problem = builder(run, model, [known[n] for n in names], shape_model=shape_model)
    lo = [known[n][2] for n in names]
    hi = [known[n][3] for n in names]
    x, err, rms, m, ok, msg = solve(problem, lo, hi)
    params = [FitParam(n, known[n][0], known[n][1], float(v), float(e), float(x0), t)
              for n, v, e, x0, t in zip(names, x, err, problem.x0, problem.truth)]
    return FitResult(model, run.name, params, rms, m, ok, msg, dict(problem.extra))


def rescore(path, fit: FitResult):
    """The log's scores with the fitted parameter set (same analysis as live and replay)."""
    from bench.replaying import analyse_log

    return analyse_log(path, fit.override())[1]


def nan_to_big(r: np.ndarray, big: float = 1e3) -> np.ndarray:
    r = np.asarray(r, float)
    return np.where(np.isfinite(r), r, big)


def truth_of(truth: dict, *keys: str) -> float | None:
    from bench.experiments._common import truth_value

    v = truth_value(truth, *keys)
    try:
        return None if v is None else float(v)
    except (TypeError, ValueError):
        return None


def finite(x: Any) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False
