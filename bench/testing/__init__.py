"""Mocked-driver CI for a lab's own experiments: run them on the simulated bench from tests.

The pytest plugin (`bench.testing.plugin`, installed with the package as the ``pytest11`` entry
point ``continuum_bench``) gives every test the fixtures ``sim_bench``, ``run_experiment`` and
``bench_sim_config``, the option ``--bench-config FILE`` and the marker ``hardware`` (docs/api.md,
"Testing"). Outside pytest, `run` is the same thing as a function::

    from bench.testing import run
    r = run("path/to/my_experiment.py", {"hold_s": 2.0}, out_dir="/tmp/x")
    assert r.verdict == "pass" and r.value("k_vs_model") < 5.0
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bench.analysis.score import Measurement, Scores

__all__ = ["ExperimentRun", "run"]


@dataclass
class ExperimentRun:
    """One experiment run from a test: its scores, its log and its row in the run catalogue."""

    scores: Scores
    log_path: Path
    record: dict[str, Any]
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def verdict(self) -> str:
        return self.scores.verdict

    def measurement(self, name: str) -> Measurement:
        """The measurement `name` (KeyError naming the ones there are)."""
        try:
            return self.scores.get(name)
        except KeyError:
            raise KeyError(f"no measurement {name!r}; the run has {', '.join(self.names())}") from None

    def value(self, name: str) -> float:
        return float(self.measurement(name).value)

    def names(self) -> list[str]:
        return [m.name for m in self.scores.measurements]

    def failing(self) -> list[str]:
        """The measurements that fail (with their value and limit), for an assertion's message."""
        return [f"{m.name} = {m.value:.6g} {m.unit} ({m.limit.text(m.unit) if m.limit else ''})"
                for m in self.scores.measurements if m.verdict == "fail"]


def run(experiment: Any, params: Mapping[str, Any] | None = None, *, out_dir: str | Path,
        faults: Iterable[Mapping[str, Any]] = (), seed: int = 1, demo: bool = False,
        config: str | Path | None = None, hardware: bool = False, catalog: str | Path | None = None,
        sim_plants: Mapping[str, Mapping[str, Any]] | None = None) -> ExperimentRun:
    """Run `experiment` (a registered name, an experiment file or an `Experiment`) with `params`
    (overrides of its TOML's values) and score it; the log, scores and catalogue go to `out_dir`
    (catalogue: ``out_dir/catalog.sqlite`` unless `catalog`).

    Simulated bench (default): the devices of `config` (default: the shipped ``drivers/bench.sim.toml``)
    with `faults` injected (drivers/sim/faults.py: ``{"kind": "silent", "device": "spring", "at_s":
    2.0}``) and `sim_plants` ({fixture: plant truth overrides}). ``hardware=True``: the real bench
    of `config` (no faults can be injected there; operator steps need whoever answers them)."""
    from bench.campaigns.catalog import Catalog
    from bench.campaigns.catalog.records import record_of_log
    from bench.running.runner import run_experiment
    from common.errors import ConfigError

    out = Path(out_dir)
    if hardware and (faults or sim_plants):
        raise ConfigError("fault injection and plant truths need the simulated bench, not hardware")
    if hardware and config is None:
        raise ConfigError("a run on hardware needs its bench config (--bench-config FILE)")
    o = run_experiment(experiment, sim=not hardware, config=None if config is None else str(config),
                       seed=seed, overrides=dict(params or {}), out_dir=out, demo=demo, progress=False,
                       interactive=False if not hardware else None, print_fn=lambda *a: None,
                       identity={"source": "test"}, sim_faults=list(faults),
                       sim_plants=dict(sim_plants or {}))
    assert o.scores is not None and o.log_path is not None
    rec = record_of_log(o.log_path, o.scores.as_dict())
    with Catalog(catalog or out / "catalog.sqlite") as cat:
        cat.add(rec, scored_by="test")
        row = next(r for r in cat.query() if r["uid"] == rec["uid"])
    return ExperimentRun(o.scores, Path(o.log_path), row, dict(o.params))
