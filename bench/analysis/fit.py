"""Least-squares fits of model parameters to a recorded run, with uncertainties.

`fit_log(path, model, names)` reads a closed log, builds the residuals of the
named model against the measured data, and solves with
`scipy.optimize.least_squares`; the covariance is s²·(JᵀJ)⁻¹ at the optimum
(s² = residual sum of squares / (m − n)) — what white, independent residuals would give. A
simulated or real bench's residuals are not white: the model-form error (a model that is not the
robot) leaves smooth, correlated misfits, and s²·(JᵀJ)⁻¹ then misses the truth by many σ. The
standard errors reported are the *block* ones: the larger of a model-discrepancy term
(`correlation_inflation`: the correlated share of the residuals read as a discrepancy over the whole
data set) and the linearised residual block bootstrap (`block_covariance`: the residual vector cut
into `BLOCKS` contiguous blocks — a shape, a branch, a stretch of a sweep —, the sandwich
(JᵀJ)⁻¹ (Σ_k J_kᵀ r_k r_kᵀ J_k) (JᵀJ)⁻¹ · K/(K − n)), never below the white one
(`stderr_white`), plus the problem's systematics (`bench.analysis.lsq.Systematic`: an error every
residual shares, e.g. a tare's, propagated through the fit). tests/bench/test_fit_coverage.py checks
that the truth lies inside value ± 1.96 stderr in ≥ 90 % of fits on simulated logs (seeds and plants;
benchmarks/fit_coverage.py the full set). A fit also says when its parameters are not identified by the
data (`diagnose`): a parameter at a bound, a NaN/inf or huge standard error (≥ 50 % of the value), a
strongly correlated pair (|ρ| ≥ 0.95), or a flat cost (the residuals do not change with the parameter).
`FitResult.identifiable` is False then, the CLI says why and exits 1. `FitResult.override()` is
the ``--params`` table that re-scores the log with the fitted set (`bench replay LOG --params
FILE`, or `rescore`).

Models and parameters come from the experiments: each descriptor lists its fit models
(`bench.api.FitModel`: command-line parameter names → parameter-set keys and bounds, and the
problem builder), so ``bench fit LOG --model M --params a,b`` fits what the log's experiment
declares (`models_of`; ``bench fit --help`` lists them for the registered experiments). The solver
and its diagnostics are `bench.analysis.lsq`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from bench.analysis.lsq import Problem, diagnose, solve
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
    #: the s²·(JᵀJ)⁻¹ standard error (independent residuals), beside the block one in `stderr`
    stderr_white: float | None = None

    def as_dict(self) -> dict:
        d = {"key": f"{self.table}.{self.key}", "value": self.value, "stderr": self.stderr,
             "initial": self.initial}
        if self.stderr_white is not None:
            d["stderr_white"] = self.stderr_white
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
    white = sol.stderr_white if sol.stderr_white is not None else [None] * len(names)
    params = [FitParam(n, known[n].table, known[n].key, float(v), float(e), float(x0), t,
                       None if w is None else float(w))
              for n, v, e, x0, t, w in zip(names, sol.x, sol.stderr, problem.x0, problem.truth, white)]
    return FitResult(model, exp.name, params, sol.rms, sol.n_residuals, sol.success, sol.message,
                     dict(problem.extra), problems, corr)


def rescore(path, fit: FitResult, experiment=None):
    """The log's scores with the fitted parameter set (same analysis as live and replay)."""
    from bench.analysis.replaying import analyse_log

    return analyse_log(path, fit.override(), experiment=experiment)[1]


