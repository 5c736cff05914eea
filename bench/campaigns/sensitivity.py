"""The simulated plant's uncertainty: each compared figure's sensitivity to each tuned reading.

A simulated plant is calibrated: some readings of its truth are not given by the paper and were
chosen so that it gives published numbers (the GCCR plant's friction and guided-end readings,
``GccrPlant.READINGS``). A figure the plant gives is then uncertain by as much as those readings
are: `compute(experiment)` runs the experiment's plan on the plant alone
(`bench.campaigns.plant_only`, noise free) with its default truth and with each reading at
(1 ∓ `step`) of its value, and tabulates the figures the experiment compares with the paper
(its ``published`` rows) and its headline. `bench.analysis.paper_compare` turns a row into the
plant's standard uncertainty (each reading's ±step taken as its 1σ range):

    u_plant = √Σ_r ((f(r·(1+step)) − f(r·(1−step))) / 2)²

The table is written beside the experiment as ``NAME.sensitivity.json`` (`bench plant-sensitivity
NAME --write`); it holds the plant truth it was computed with, and is used only for logs of that
plant (tests/sim/test_sensitivity.py checks it is current).

`split_report(tables)` is the calibration's own account (docs/paper-consistency.md#calibration):
the targets the readings were tuned on, the figures they predict, and the prediction errors.
"""

from __future__ import annotations

import fnmatch
import math
from collections.abc import Callable, Iterable
from typing import Any

from common.errors import ConfigError

FORMAT = 1
DEFAULT_STEP = 0.3


def plant_readings(fixture: str) -> dict[str, tuple[str, str]]:
    """{truth field: (symbol, what it was tuned to)} of a plant class (``READINGS``; {} if none)."""
    from drivers.sim.plants import make_plant

    return dict(getattr(type(make_plant(fixture)), "READINGS", {}) or {})


def rows_of(experiment, scores) -> list[str]:
    """The figures a table keeps: the published rows and the headline of `scores`."""
    names = [m.name for m in scores.measurements]
    keep = [n for n in names if n in (experiment.published or {})]
    keep += [n for n in names
             if any(fnmatch.fnmatchcase(n, pat) for pat in experiment.headline) and n not in keep]
    return keep


def _values(experiment, truth: dict) -> dict[str, float]:
    from bench.campaigns.plant_only import run_on_plant

    scores, _ = run_on_plant(experiment, truth=truth)
    return {m.name: float(m.value) for m in scores.measurements}


def _job(args):
    name, truth = args
    from bench import experiments

    return _values(experiments.get(name), truth)


def compute(experiment, *, step: float = DEFAULT_STEP, jobs: int = 1,
            progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The sensitivity table of `experiment` (a registered built-in: the runs may go to processes)."""
    from bench.campaigns.plant_only import run_on_plant

    if experiment.fixture is None:
        raise ConfigError(f"experiment {experiment.name!r} has no fixture: no simulated plant to vary")
    readings = plant_readings(experiment.fixture)
    if not readings:
        raise ConfigError(f"bench plant-sensitivity: the {experiment.fixture!r} plant declares no tuned "
                          "readings (READINGS): its figures have no plant uncertainty to tabulate")
    nominal_scores, plant = run_on_plant(experiment)
    base = {k: v for k, v in plant.truth().items() if not k.endswith("_now") and not k.endswith("_now_n")}
    rows = rows_of(experiment, nominal_scores)
    nominal = {m.name: float(m.value) for m in nominal_scores.measurements}
    tasks = []
    for r in readings:
        v = float(base[r])
        for sign in (-1.0, 1.0):
            tasks.append((r, sign, {r: v * (1.0 + sign * step)}))
    if jobs > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=jobs) as pool:
            results = list(pool.map(_job, [(experiment.name, t) for _, _, t in tasks]))
    else:
        results = []
        for r, sign, t in tasks:
            if progress:
                progress(f"{experiment.name}: {r} × {1 + sign * step:g}")
            results.append(_values(experiment, t))
    table: dict[str, Any] = {
        "format": FORMAT, "experiment": experiment.name, "plant": experiment.fixture, "step": step,
        "truth": {k: base[k] for k in sorted(base) if isinstance(base[k], (int, float, bool, str))},
        "readings": {r: {"value": float(base[r]), "symbol": sym, "tuned_to": what}
                     for r, (sym, what) in readings.items()},
        "rows": {},
    }
    for name in rows:
        row: dict[str, Any] = {"nominal": nominal.get(name), "minus": {}, "plus": {}}
        for (r, sign, _), vals in zip(tasks, results):
            row["plus" if sign > 0 else "minus"][r] = vals.get(name, math.nan)
        table["rows"][name] = row
    return table


def check_current(table: dict, experiment) -> list[str]:
    """Why a stored table does not describe the experiment's plant now ([] when it does): its truth
    must be the plant's default truth, and its readings the plant's READINGS."""
    from bench.analysis.paper_compare import paper_calibrated

    out = []
    if table.get("format") != FORMAT:
        out.append(f"format {table.get('format')!r} ≠ {FORMAT}")
    if not paper_calibrated(experiment.fixture, table.get("truth") or {}):
        out.append("its plant truth is not the plant's default truth (a reading changed?)")
    if set(table.get("readings") or {}) != set(plant_readings(experiment.fixture)):
        out.append("its readings are not the plant's READINGS")
    return out


def sensitivities(table: dict, name: str) -> dict[str, float]:
    """{reading: half the change of row `name` between −step and +step}."""
    row = table["rows"][name]
    return {r: 0.5 * (row["plus"][r] - row["minus"][r]) for r in table["readings"]}


def markdown(table: dict, rows: Iterable[str] | None = None) -> list[str]:
    """The table as Markdown: per row the nominal value and its change for each reading at ±step."""
    names = list(rows) if rows is not None else list(table["rows"])
    rs = list(table["readings"])
    step = table["step"] * 100
    head = " | ".join(f"{table['readings'][r]['symbol']}" for r in rs)
    out = [f"Plant sensitivity of `{table['experiment']}` ({table['plant']} plant): each figure at the "
           "default "
           f"truth and its change (−{step:g} % → +{step:g} %) with each tuned reading; u_plant is the "
           f"root-sum-square of the half changes.", "",
           f"| figure | nominal | {head} | u_plant |", "|---|---|" + "---|" * len(rs) + "---|"]
    from bench.analysis.paper_compare import plant_uncertainty

    for n in names:
        row = table["rows"].get(n)
        if not row:
            continue
        cells = [f"{row['minus'][r]:.4g} → {row['plus'][r]:.4g}" for r in rs]
        u = plant_uncertainty(table, n)
        out.append(f"| {n} | {row['nominal']:.4g} | " + " | ".join(cells) + f" | {u:.3g} |")
    return out
