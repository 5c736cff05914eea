"""Sweeps: one experiment on the simulated bench over a grid or a Latin hypercube of parameters.

``--param k=START:STOP:N``: `k` is an experiment parameter (its TOML ``[params]``) or
``plant.NAME``, a truth field of the simulated plant the experiment mounts (the plant's own truth
dataclass — ``[sim.plants.FIXTURE]`` of the sim config — so whatever fields a plant has can be
swept; unknown names are an error listing the plant's fields). A grid is the product of the
`linspace`s; ``samples=N`` draws N points of a scrambled Latin hypercube (scipy.stats.qmc, seeded)
over the [START, STOP] boxes instead. Every point runs once per seed.

Each run is one task (its parameters → `run_point` → the catalogue record), recorded to
``OUT/pNNNN-sSEED/NAME.mcap`` and catalogued as it finishes; a point's key (experiment, values, seed,
demo) is in its log's identity, so running the same sweep again skips what the catalogue has.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common.errors import ConfigError
from common.files import write_text_atomic
from common.jsonsafe import json_safe

PLANT_PREFIX = "plant."


@dataclass(frozen=True)
class Axis:
    """One swept parameter: `n` values from `start` to `stop` (ints when both ends are ints)."""

    key: str
    start: float
    stop: float
    n: int
    integer: bool = False

    def values(self) -> list:
        v = np.linspace(self.start, self.stop, self.n)
        return [int(round(x)) for x in v] if self.integer else [float(x) for x in v]

    def scale(self, u: np.ndarray) -> list:
        v = self.start + u * (self.stop - self.start)
        return [int(round(x)) for x in v] if self.integer else [float(x) for x in v]


def parse_axis(text: str) -> Axis:
    """`k=START:STOP:N` (N ≥ 1; `k=VALUE` is a single value)."""
    key, sep, spec = str(text).partition("=")
    key = key.strip()
    hint = "expected KEY=START:STOP:N, e.g. --param plant.mu=0.05:0.2:4"
    if not sep or not key:
        raise ConfigError(f"--param {text!r}: {hint}")
    parts = [p.strip() for p in spec.split(":")]
    if len(parts) == 1:
        parts = [parts[0], parts[0], "1"]
    if len(parts) != 3:
        raise ConfigError(f"--param {text!r}: {hint}")
    try:
        start, stop = float(parts[0]), float(parts[1])
        n = int(parts[2])
    except ValueError:
        raise ConfigError(f"--param {text!r}: START and STOP must be numbers and N an integer; "
                          f"{hint}") from None
    if n < 1 or not (math.isfinite(start) and math.isfinite(stop)):
        raise ConfigError(f"--param {text!r}: N must be >= 1 and START/STOP finite; {hint}")
    integer = all(_is_int_text(p) for p in parts[:2])
    return Axis(key, start, stop, n, integer)


def _is_int_text(t: str) -> bool:
    try:
        int(t)
        return True
    except ValueError:
        return False


def points(axes: list[Axis], samples: int | None = None, seed: int = 0) -> list[dict]:
    """The grid (product of the axes' values) or `samples` Latin-hypercube points."""
    if not axes:
        return [{}]
    keys = [a.key for a in axes]
    if len(set(keys)) != len(keys):
        raise ConfigError(f"--param: a parameter is given twice ({', '.join(keys)})")
    if samples is None:
        grid = itertools.product(*(a.values() for a in axes))
        return [dict(zip(keys, combo, strict=True)) for combo in grid]
    if samples < 1:
        raise ConfigError(f"--samples must be >= 1, got {samples}")
    from scipy.stats import qmc

    u = qmc.LatinHypercube(d=len(axes), seed=seed).random(samples)
    cols = [a.scale(u[:, i]) for i, a in enumerate(axes)]
    return [{k: cols[i][j] for i, k in enumerate(keys)} for j in range(samples)]


def split_point(point: dict, fixture: str | None) -> tuple[dict, dict]:
    """(experiment overrides, {fixture: plant truth overrides}) of a point."""
    exp = {k: v for k, v in point.items() if not k.startswith(PLANT_PREFIX)}
    plant = {k[len(PLANT_PREFIX):]: v for k, v in point.items() if k.startswith(PLANT_PREFIX)}
    if plant and not fixture:
        raise ConfigError("plant.* parameters need an experiment that mounts a simulated plant")
    return exp, ({fixture: plant} if plant else {})


def point_fixture(exp, point: dict) -> str | None:
    """The fixture a point's run mounts: an experiment serving several robots (``robot=...``) says
    which from the point's own parameters (`Experiment.fixture_of`)."""
    overrides = {k: v for k, v in point.items() if not k.startswith(PLANT_PREFIX)}
    try:
        return exp.fixture_of(exp.resolve(overrides))
    except ConfigError:
        return exp.fixture  # check_point names what is wrong with the point


def check_point(name: str, point: dict, demo: bool, robot: dict | None = None) -> None:
    """Validate a point before anything runs: experiment keys through the experiment's own
    resolution (on the robot description `robot` of the sweep's config), plant keys by the one converter
    on the plant's truth dataclass (unknown fields, types and ranges, as [sim.plants.FIXTURE])."""
    from bench import experiments

    exp = experiments.get(name)
    overrides, plants = split_point(point, point_fixture(exp, point))
    exp.resolve(overrides, demo=demo, robot=robot)
    for fixture, truth in plants.items():
        from drivers.sim.plants import truth_class
        from models.schema import from_dict

        try:   # the fields of the plant's truth dataclass, checked as [sim.plants.FIXTURE] is
            from_dict(truth_class(fixture), json_safe(truth, default=str), "--param plant.*",
                      f"sim.plants.{fixture}")
        except ConfigError as exc:
            raise ConfigError(f"{exc} (the plant truth of experiment {name!r})") from None

def point_key(name: str, point: dict, seed: int, demo: bool, config: str | None = None) -> str:
    """What makes two sweep runs the same run: experiment, parameter values, seed, demo set (and the
    bench config simulated, when not the shipped one)."""
    key: dict = {"experiment": name, "point": point, "seed": seed, "demo": bool(demo)}
    if config is not None:
        key["config"] = config
    text = json.dumps(key, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def plan_sweep(name: str, axes: list[Axis], *, seeds: int = 1, seed: int = 1, samples: int | None = None,
               out_dir: str | Path, demo: bool = False, sweep_name: str | None = None,
               identity: dict | None = None, config: str | Path | None = None) -> list[dict]:
    """Every task of the sweep (plain dicts), point-major then seed. `name`: a registered experiment
    or an experiment file (each task names it so that a worker process finds it again); `config`:
    the bench config simulated (None: the shipped drivers/bench.sim.toml)."""
    from bench import experiments
    from drivers.config import load_config

    if seeds < 1:
        raise ConfigError(f"--seeds must be >= 1, got {seeds}")
    exp = experiments.get(name)
    ref, name = experiments.ref_of(exp), exp.name
    pts = points(axes, samples, seed=seed)
    cfg = None if config is None else str(Path(config).resolve())
    robot = None if cfg is None else load_config(cfg).robot_tables()
    for p in pts[:1] + pts[-1:]:   # the extremes: every key and value kind is checked once
        check_point(ref, p, demo, robot)
    out = Path(out_dir).resolve()
    label = sweep_name or out.name
    tasks = []
    for i, p in enumerate(pts):
        for s in range(seed, seed + seeds):
            key = point_key(name, p, s, demo, cfg)
            ident = {**(identity or {}), "source": "sweep",
                     "sweep": {"name": label, "index": i, "point": p, "key": key}}
            tasks.append({"experiment": ref, "point": p, "seed": s, "demo": demo, "index": i, "key": key,
                          "out_dir": str(out / f"p{i:04d}-s{s}"), "identity": ident, "config": cfg})
    return tasks


def run_point(task: dict) -> dict:
    """Worker task: run one sweep point on the simulated bench → its catalogue record."""
    from bench import experiments
    from bench.campaigns.catalog.records import record_of_log
    from bench.campaigns.interrupt import ended_by_signal
    from bench.running.runner import run_experiment
    from common.errors import BenchError, RunAborted

    exp = experiments.get(task["experiment"])
    overrides, plants = split_point(task["point"], point_fixture(exp, task["point"]))
    try:
        o = run_experiment(task["experiment"], sim=True, config=task.get("config"), seed=task["seed"],
                           overrides=overrides,
                           out_dir=task["out_dir"], demo=task["demo"], progress=False, interactive=False,
                           print_fn=lambda *a: None, identity=task["identity"], sim_plants=plants,
                           pause_handler=_abort)
    except BenchError as exc:
        if isinstance(exc, RunAborted):   # a signal: this worker starts no other point (--jobs 1: raised)
            ended_by_signal(exc)
        log = Path(task["out_dir"]) / f"{task['experiment']}.mcap"
        if not log.is_file():
            raise
        # a run that ended early (a safety stop...) left its log: catalogued with its outcome, and
        # not tried again on top of it (the sweep resumes it next time, after setting it aside)
        return record_of_log(log)
    if o.scores is None:  # pragma: no cover - run_experiment scores every run it records
        raise ConfigError(f"{task['experiment']} point {task['index']}: the run produced no scores")
    return record_of_log(o.log_path, o.scores.as_dict())


def _abort(engine) -> str:
    """A sweep run asked to pause (Ctrl-C reaching the worker) aborts instead of waiting for an
    operator who is not there; the sweep resumes it next time."""
    return "abort"


def run_sweep(tasks: list[dict], catalog, *, jobs: int = 2, dask: str | None = None, progress: bool = True,
              resume: bool = True, client=None, inline: bool | None = None) -> dict:
    """Run the tasks not yet in the catalogue, cataloguing each as it finishes.
    Returns {"skipped", "ok", "failed", "where"}."""
    from bench.campaigns.catalog.store import Catalog
    from bench.campaigns.executor import SchedulerLost, run_tasks

    with Catalog(catalog) as cat:
        have = cat.point_keys(complete=True) if resume else set()
        todo = [t for t in tasks if t["key"] not in have]
        for t in todo:   # an earlier run of the point that did not complete: kept, out of the way
            _set_aside_earlier(t, cat)
        ended_early = []

        def on_result(task, res):
            if "error" in res:
                cat.add_failure(task["key"], "sweep", f"{task['experiment']} point {task['index']} "
                                f"seed {task['seed']}", task, res["error"], res.get("attempts", 0))
            else:
                cat.add(res, scored_by="sweep")
                if res.get("outcome", "complete") != "complete":
                    ended_early.append(task)

        try:
            st = run_tasks(run_point, todo, on_result=on_result, jobs=jobs, dask=dask, progress=progress,
                           desc="sweep", client=client, inline=inline)
        except SchedulerLost:   # its workers may still be closing the logs of the points they ran
            _await_logs(todo)
            raise
        finally:   # runs that finished (or ended) while their results could not come back: from their logs
            _catalogue_left_behind(todo, cat)
    st["ok"] -= len(ended_early)
    st["failed"] += len(ended_early)
    return {"skipped": len(tasks) - len(todo), **st}


def _point_log(task: dict) -> Path:
    return Path(task["out_dir"]) / f"{task['experiment']}.mcap"


def _set_aside_earlier(task: dict, cat) -> None:
    """An earlier, unfinished run in the point's directory moves to NAME-<outcome>-<time>/ beside it
    (the new run must not overwrite it) and is catalogued at its new path."""
    from bench.campaigns.catalog.records import record_of_log
    from bench.record.outputs import held_run, log_outcome, set_aside

    log = _point_log(task)
    if not log.is_file():
        return
    outcome = log_outcome(log)
    word = outcome.word if outcome is not None else "unfinished"
    kept = set_aside(held_run(log.parent, task["experiment"]), log.parent, task["experiment"], word)
    try:
        cat.add(record_of_log(kept / log.name), scored_by="sweep")
    except Exception:  # noqa: BLE001 - an unreadable earlier log is kept on disk all the same
        pass


#: after a lost scheduler: how long its workers' logs may take to close, and how long one must rest
AWAIT_LOGS_S, QUIET_S = 30.0, 5.0


def _await_logs(todo: list[dict], limit_s: float = AWAIT_LOGS_S, quiet_s: float = QUIET_S) -> None:
    """Until no point's log has appeared or changed for `quiet_s` (every log closed, its MCAP footer
    written, or a worker cut off mid-run: the log stays truncated), at most `limit_s`: the logs a
    worker was writing when the scheduler went away are catalogued as they end, not half-written."""
    from bench.record.reader import MAGIC

    def state() -> dict[Path, tuple[int, int, bool]]:
        out = {}
        for log in map(_point_log, todo):
            try:
                st = log.stat()
                with log.open("rb") as f:
                    f.seek(max(0, st.st_size - len(MAGIC)))
                    closed = f.read() == MAGIC
                out[log] = (st.st_size, st.st_mtime_ns, closed)
            except OSError:
                pass
        return out

    end = time.monotonic() + limit_s
    last, quiet_since = state(), time.monotonic()
    while time.monotonic() < end:   # (a log may also appear: a task the worker had already started)
        time.sleep(0.2)
        now = state()
        if now != last:
            last, quiet_since = now, time.monotonic()
        elif time.monotonic() - quiet_since >= quiet_s or (now and all(c for *_, c in now.values())
                                                            and len(now) == len(todo)):
            break


def _catalogue_left_behind(todo: list[dict], cat) -> None:
    """Every point's log that is not catalogued at its path (its result was lost with the scheduler, or
    the sweep was interrupted): catalogued from the log, with its outcome."""
    from bench.campaigns.catalog import catalogue_runs

    paths = {r[0] for r in cat.db.execute("SELECT log_path FROM runs WHERE log_path IS NOT NULL")}
    missing = [p for p in map(_point_log, todo) if p.is_file() and str(p.resolve()) not in paths]
    if missing:
        catalogue_runs(missing, cat.path, scored_by="sweep")


# -- summary -------------------------------------------------------------------------------------------
def summary(tasks: list[dict], catalog) -> tuple[list[str], list[list], list[dict]]:
    """(header, rows, runs) of the sweep's runs in the catalogue: point values, seed, verdict and the
    experiment's headline measurements (bench.analysis.replaying.headline)."""
    from bench.analysis.replaying import headline
    from bench.campaigns.catalog.store import Catalog

    with Catalog(catalog) as cat:
        runs: dict[str, dict] = {}
        for r in cat.by_point_keys([t["key"] for t in tasks]):   # a completed run before an earlier one
            if r["point_key"] not in runs or r.get("outcome") == "complete":
                runs[r["point_key"]] = r
        failures = {f["key"]: f for f in cat.failures("sweep")}
    axes = list(tasks[0]["point"]) if tasks else []
    heads: list[str] = []
    for r in runs.values():
        for m in headline(r["experiment"], r["measurements"]):
            label = _label(m)
            if label not in heads:
                heads.append(label)
    header = ["point", "seed", *axes, "verdict", *heads]
    rows, done = [], []
    for t in tasks:
        got = runs.get(t["key"])
        vals = [t["point"][a] for a in axes]
        if got is None:
            state = "failed" if t["key"] in failures else "not run"
            rows.append([t["index"], t["seed"], *vals, state, *([None] * len(heads))])
            continue
        done.append(got)
        by = {_label(m): m["value"] for m in got["measurements"]}
        rows.append([t["index"], t["seed"], *vals, got["verdict"] or got.get("outcome"),
                     *(by.get(h) for h in heads)])
    return header, rows, done


def _label(m: dict) -> str:
    return f"{m['name']} ({m['unit']})" if m["unit"] else m["name"]


def summary_markdown(header: list[str], rows: list[list]) -> str:
    def cell(v):
        if v is None:
            return "—"
        if isinstance(v, float):
            return f"{v:.5g}"
        return str(v)

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


def write_summary(out_dir: str | Path, tasks: list[dict], catalog) -> dict:
    """OUT/sweep.md, sweep.json and OUT/plots/<measurement>_vs_<param>.png (each headline measurement
    against each swept parameter: every run, and the mean over seeds)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    header, rows, runs = summary(tasks, catalog)
    md = summary_markdown(header, rows)
    write_text_atomic(out / "sweep.md", md + "\n")
    write_text_atomic(out / "sweep.json", json.dumps({"header": header, "rows": rows}, indent=1) + "\n")
    axes = list(tasks[0]["point"]) if tasks else []
    n_axes = len(axes)
    plots = []
    varying = [a for a in axes if len({t["point"][a] for t in tasks}) > 1]
    if varying and any(r is not None for r in rows):
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        (out / "plots").mkdir(exist_ok=True)
        for j, h in enumerate(header[3 + n_axes:]):
            col = 3 + n_axes + j
            for a in varying:
                i = header.index(a)
                xy = [(row[i], row[col]) for row in rows if row[col] is not None]
                if not xy:
                    continue
                x, y = np.array(xy, float).T
                fig, ax = plt.subplots(figsize=(5, 3.5))
                ax.plot(x, y, "o", alpha=0.6, label="runs")
                ux = np.unique(x)
                ax.plot(ux, [y[x == u].mean() for u in ux], "-", label="mean over runs")
                ax.set_xlabel(a)
                ax.set_ylabel(h)
                ax.set_title(f"{h} vs {a}", fontsize=9)
                ax.legend(fontsize=7)
                fig.tight_layout()
                p = out / "plots" / f"{_safe(h)}_vs_{_safe(a)}.png"
                fig.savefig(p, dpi=90)
                plt.close(fig)
                plots.append(str(p))
    return {"markdown": md, "plots": plots, "runs": len(runs), "rows": len(rows)}


def _safe(text: str) -> str:
    return "".join(c if c.isalnum() or c in "._-" else "_" for c in text).strip("_")
