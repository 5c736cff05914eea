"""Least-squares fits of model parameters to a recorded run, with uncertainties.

`fit_log(path, model, names)` reads a closed log, builds the residuals of the
named model against the measured data, and solves with
`scipy.optimize.least_squares`; the covariance is s²·(JᵀJ)⁻¹ at the optimum
(s² = residual sum of squares / (m − n)), the standard errors its diagonal's
roots. A fit also says when its parameters are not identified by the data
(`diagnose`): a parameter at a bound, a NaN/inf or huge standard error (≥ 50 % of
the value), a strongly correlated pair (|ρ| ≥ 0.95), or a flat cost (the residuals do
not change with the parameter). `FitResult.identifiable` is False then, the CLI says
why and exits 1. `FitResult.override()` is the ``--params`` table that re-scores the log
with the fitted set (`bench replay LOG --params FILE`, or `rescore`).

Models and parameters come from the experiments: each descriptor lists its fit models
(`bench.api.FitModel`: command-line parameter names → parameter-set keys and bounds, and the
problem builder), so ``bench fit LOG --model M --params a,b`` fits what the log's experiment
declares (`models_of`; ``bench fit --help`` lists them for the registered experiments).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bench.experiments._descriptor import Problem
from common.errors import ConfigError


def models_of(names: list[str] | None = None) -> dict[str, dict[str, list[str]]]:
    """{model: {parameter: [experiments declaring it]}} over the registered experiments."""
    from bench import experiments

    out: dict[str, dict[str, list[str]]] = {}
    for n in names if names is not None else experiments.names():
        try:
            exp = experiments.get(n)
        except ConfigError:  # an installed experiment that does not load: the others still fit
            continue
        for fm in exp.fits:
            for par in fm.params:
                out.setdefault(fm.name, {}).setdefault(par, []).append(exp.name)
    return out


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
    #: why the data do not identify the parameters (empty: identified), see `diagnose`
    problems: list[str] = field(default_factory=list)
    #: correlation matrix of the parameters (names in `params` order), None if not computable
    correlation: list[list[float]] | None = None

    @property
    def identifiable(self) -> bool:
        return not self.problems

    @property
    def status(self) -> str:
        """"converged", "NOT identifiable: …" or "NOT converged: …" (what the CLI prints)."""
        if not self.success:
            return f"NOT converged: {self.message}"
        if self.problems:
            return "converged, but NOT identifiable: " + "; ".join(self.problems)
        return "converged"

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
                "identifiable": self.identifiable, "problems": list(self.problems),
                "correlation": self.correlation,
                "params": {p.name: p.as_dict() for p in self.params}, **self.extra}

    def toml(self) -> str:
        lines = [f"# bench fit: model {self.model} on a {self.experiment} log; rms residual {self.rms:.6g}"]
        for table, kv in self.override().items():
            lines.append(f"[{table}]")
            for k, v in kv.items():
                lines.append(f"{k} = {v!r}")
        return "\n".join(lines) + "\n"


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
        cov = cov_z * np.outer(sc, sc)
        err = np.sqrt(np.clip(np.diag(cov_z), 0, None)) * sc
    except np.linalg.LinAlgError:
        cov, err = None, np.full(n, np.nan)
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
    return Solution(x, err, rms, m, bool(res.success), str(res.message), cov, change)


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


def fit_log(path, model: str, names: list[str], *, shape_model: str = "exact", experiment=None) -> FitResult:
    """Fit `names` of `model` to the data of the log at `path` (`experiment`: the log's experiment,
    a name, file or descriptor, when the log's own record does not find it)."""
    from bench.analysis.replaying import experiment_of_log
    from bench.experiments._common import RunLog
    from bench.record import open_log

    with open_log(path) as log:
        exp = experiment_of_log(log, experiment)
        run = RunLog(log, experiment=exp)
    fm = exp.fit_model(model)
    if fm is None:
        models = models_of()
        users = sorted({e for ps in models.get(model, {}).values() for e in ps})
        hint = (f"use a log of: {', '.join(users)}" if users else
                f"known models: {', '.join(sorted(models)) or 'none'}")
        own = ", ".join(f.name for f in exp.fits) or "none"
        raise ConfigError(f"bench fit: a {exp.name!r} log has no data for model {model!r} (its models: "
                          f"{own}; {hint})")
    known = fm.params
    bad = [n for n in names if n not in known]
    if bad or not names:
        what = ", ".join(bad) or "(none given)"
        raise ConfigError(f"bench fit: model {model!r} of a {exp.name!r} log has no parameter(s) {what} "
                          f"(known: {', '.join(known)})")
    problem: Problem = fm.problem(run, [known[n] for n in names], shape_model=shape_model)
    lo = [known[n].lower for n in names]
    hi = [known[n].upper for n in names]
    sol = solve(problem, lo, hi)
    problems, corr = diagnose(names, sol, lo, hi)
    params = [FitParam(n, known[n].table, known[n].key, float(v), float(e), float(x0), t)
              for n, v, e, x0, t in zip(names, sol.x, sol.stderr, problem.x0, problem.truth)]
    return FitResult(model, exp.name, params, sol.rms, sol.n_residuals, sol.success, sol.message,
                     dict(problem.extra), problems, corr)


def rescore(path, fit: FitResult, experiment=None):
    """The log's scores with the fitted parameter set (same analysis as live and replay)."""
    from bench.analysis.replaying import analyse_log

    return analyse_log(path, fit.override(), experiment=experiment)[1]


def finite(x: Any) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False
