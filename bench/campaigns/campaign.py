"""Campaigns of many runs: the demo, and replay / fit of many logs on the local pool or Dask.

`run_campaign(out_dir, seed, jobs)` runs every registered experiment with its
``[demo]`` parameters (shortened: fewer cycles, shorter settle times — listed
in the report), writes one MCAP + scores per experiment, ``scores.json``
(all experiments, keyed by name), ``report.md`` and the plots.

`replay_logs(...)` and `fit_logs(...)` are `bench replay` / `bench fit` of many logs through
`bench.campaigns.executor` (tasks: a log path → scores / a fit; results catalogued as they finish).
"""

from __future__ import annotations

import contextlib
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from bench import experiments
from common.errors import BenchError, RunAborted
from common.files import write_text_atomic


def _one(name: str, out_dir: str, seed: int, *, recorder_factory=None, config: str | None = None,
         identity: dict | None = None, sim_preset: str | None = None, overrides=None, catalog=None,
         subscribers=()) -> dict:
    """One experiment of the demo → its result (an error as text). A run ended by a signal: in a pool
    worker a result, and the worker starts no further experiment; in the demo's own process the demo
    ends there (bench.campaigns.interrupt)."""
    from bench.campaigns.catalog import Cataloguer
    from bench.campaigns.interrupt import busy, ended_by_signal, interrupted
    from bench.running.runner import run_experiment

    t0 = time.perf_counter()
    if interrupted():   # queued to this worker before the Ctrl-C: never started
        return {"name": name, "error": "not started: the demo was interrupted", "wall_s": 0.0}
    subs = [*subscribers, *([Cataloguer(catalog)] if catalog is not False else [])]
    try:
        with busy():
            o = run_experiment(name, sim=True, config=config, seed=seed, out_dir=out_dir, demo=True,
                               progress=False, overrides=overrides, interactive=False,
                               print_fn=lambda *a: None, recorder_factory=recorder_factory,
                               identity={**(identity or {}), "source": "demo"}, sim_preset=sim_preset,
                               subscribers=subs)
    except BenchError as exc:
        if isinstance(exc, RunAborted):   # a signal ended the run
            ended_by_signal(exc)
        return {"name": name, "error": str(exc), "wall_s": time.perf_counter() - t0,
                "log": str(Path(out_dir) / f"{name}.mcap")}
    except Exception as exc:  # a bug in one experiment must not lose the other seven
        from bench.campaigns.executor import internal_error

        return {"name": name, "error": internal_error(exc), "wall_s": time.perf_counter() - t0,
                "log": str(Path(out_dir) / f"{name}.mcap")}
    if o.scores is None:  # a demo run always scores (not a dry run)
        return {"name": name, "error": "the run produced no scores", "wall_s": time.perf_counter() - t0,
                "log": str(o.log_path)}
    return {"name": name, "scores": o.scores.as_dict(), "wall_s": time.perf_counter() - t0,
            "log": str(o.log_path), "params": o.params,
            "virtual_s": o.preflight.duration_s}


def run_campaign(out_dir: Path, seed: int = 1, jobs: int = 2, progress: bool = True,
                 names: list[str] | None = None, recorder_factory=None,
                 config: str | None = None, identity: dict | None = None, sim_preset: str | None = None,
                 overrides: dict[str, Any] | None = None, catalog=False, subscribers=()) -> list[dict]:
    """Every experiment (or `names`) with its demo parameters (see the module docstring). Each run is
    catalogued as it ends into `catalog` (a path, None: the default catalogue; False: none);
    `subscribers` (in-process runs only, e.g. the live view's pacer) get each run's bus."""
    from bench.running.progress import progress_bar

    names = names or [n for n in experiments.names() if experiments.get(n).in_demo]
    todo = longest_first(names, config)
    out_dir.mkdir(parents=True, exist_ok=True)
    results: dict[str, dict] = {}
    bar = progress_bar(total=len(todo), desc="demo", unit="experiment", disable=not progress)
    over = overrides or {}
    if jobs <= 1 or recorder_factory is not None or subscribers:  # a live view: in this process
        for n in todo:
            results[n] = _one(n, str(out_dir), seed, recorder_factory=recorder_factory, config=config,
                              identity=identity, sim_preset=sim_preset, overrides=over.get(n),
                              catalog=catalog, subscribers=subscribers)
            bar.update(1)
    else:
        from bench.campaigns.interrupt import worker_init

        with ProcessPoolExecutor(max_workers=jobs, initializer=worker_init) as pool:
            futs = {pool.submit(_one, n, str(out_dir), seed, config=config, identity=identity,
                                sim_preset=sim_preset, overrides=over.get(n), catalog=catalog): n
                    for n in todo}
            try:
                for f in as_completed(futs):
                    r = f.result()
                    results[r["name"]] = r
                    bar.set_postfix_str(r["name"])
                    bar.update(1)
            except BaseException:  # Ctrl-C / SIGTERM: stop every worker now, keep the finished logs
                from bench.campaigns.interrupt import stop_workers

                stop_workers(pool)
                raise
    bar.close()
    ordered = [results[n] for n in names]
    combined = {r["name"]: r["scores"] for r in ordered if "scores" in r}
    write_text_atomic(out_dir / "scores.json", json.dumps(combined, indent=2) + "\n")
    return ordered


def longest_first(names: list[str], config: str | None = None) -> list[str]:
    """`names` by the estimated virtual duration of their demo runs (preflight on the simulated
    bench's config), longest first, so that parallel workers finish together."""
    from bench.running.preflight import preflight
    from bench.running.rig_info import rig_info_from_config
    from drivers.config import load_config, load_sim_config

    info = rig_info_from_config(load_sim_config() if config is None else load_config(config), sim=True)

    def estimate(name: str) -> float:
        try:
            exp = experiments.get(name)
            return preflight(exp.plan(exp.resolve(demo=True), info), info).duration_s
        except Exception:  # the run itself reports what is wrong
            return 0.0

    est = {n: estimate(n) for n in names}
    return sorted(names, key=lambda n: -est[n])



def run_fits(out_dir: Path, results: list[dict]) -> list[dict]:
    """Each experiment's demo fit (its descriptor's ``demo_fit``) on the campaign's logs
    (→ fits.json): fitted value ± stderr vs plant truth."""
    from bench.analysis.fit import fit_log

    out = []
    for r in results:
        if "scores" not in r:
            continue
        name = r["name"]
        demo_fit = experiments.get(name).demo_fit
        if demo_fit is None:
            continue
        model, params = demo_fit
        try:
            res = fit_log(out_dir / f"{name}.mcap", model, list(params))
        except BenchError as exc:
            out.append({"experiment": name, "model": model, "error": str(exc)})
            continue
        out.append({"experiment": name, **res.as_dict()})
    write_text_atomic(out_dir / "fits.json", json.dumps(out, indent=2) + "\n")
    return out



# -- many logs: replay and fit on the executor ---------------------------------------------
def catalogue_campaign(out_dir: Path, catalog=None, *, scored_by: str = "demo") -> bool:
    """Every run that left a log under `out_dir` (the demo's part 1 and part 2, finished or cut short)
    into the catalogue with its outcome, and each directory's fits (its fits.json) into their runs."""
    from bench.campaigns.catalog import catalogue_runs, run_logs

    logs = run_logs(out_dir)
    ok = catalogue_runs(logs, catalog, scored_by=scored_by)
    for d in sorted({p.parent for p in logs}):
        try:
            fits = json.loads((d / "fits.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        for f in fits if isinstance(fits, list) else []:
            log = d / f"{f.get('experiment')}.mcap"
            if isinstance(f, dict) and "error" not in f and log.is_file():
                fit = {k: v for k, v in f.items() if k != "experiment"}
                ok = catalogue_fit(log, f["model"], fit, catalog) and ok
    return ok


def replay_task(task: dict) -> dict:
    """Worker task: {"log", "out", "override"} → `replay_log`'s result + the log's catalogue record."""
    from bench.analysis.replaying import replay_log
    from bench.campaigns.catalog.records import record_of_log

    r = replay_log(task["log"], task["out"], task.get("override"), experiment=task.get("experiment"))
    r["record"] = record_of_log(task["log"], r["scores"], override=task.get("override"))
    return r


def replay_logs(logs, out_dir, override=None, *, jobs: int = 2, dask: str | None = None, catalog=None,
                progress: bool = True, client=None, inline: bool | None = None,
                experiment: str | None = None) -> list[dict]:
    """`bench replay` of many logs: results in the order of `logs`, each catalogued as it finishes
    (a failed log: {"log", "error"})."""
    from bench.campaigns.catalog import Catalog
    from bench.campaigns.executor import run_tasks

    out = Path(out_dir)   # made by the first scores written: a replay that scores nothing writes nothing
    tasks = [{"log": str(p), "out": str(out), "override": override, "experiment": experiment} for p in logs]
    results: dict[str, dict] = {}
    cat = None
    try:
        cat = Catalog(catalog)
    except BenchError as exc:
        print(f"bench replay: warning: not cataloguing ({exc})", file=sys.stderr)

    def on_result(task, res):
        if "error" in res:
            results[task["log"]] = {"log": task["log"], "error": res["error"]}
            if cat is not None:   # failed twice: recorded, the other logs go on
                cat.add_failure(f"replay:{task['log']}", "replay", task["log"], task, res["error"],
                                res.get("attempts", 0))
            return
        rec = res.pop("record")
        if cat is not None:
            cat.add(rec, scored_by="replay")
        results[task["log"]] = res

    try:
        run_tasks(replay_task, tasks, on_result=on_result, jobs=1 if len(tasks) == 1 else jobs, dask=dask,
                  progress=progress, desc="replay", client=client, inline=inline)
    finally:
        if cat is not None:
            cat.close()
    return [results[t["log"]] for t in tasks if t["log"] in results]


def fit_task(task: dict) -> dict:
    """Worker task: {"log", "model", "params", "shape_model"} → the fit (FitResult.as_dict())."""
    from bench.analysis.fit import fit_log
    from common.jsonsafe import json_safe

    res = fit_log(task["log"], task["model"], task["params"], shape_model=task["shape_model"],
                  experiment=task.get("experiment"))
    fit = json_safe(res.as_dict(), default=str)   # plain JSON types only
    return {"log": task["log"], "fit": fit, "experiment": res.experiment}


def fit_logs(logs, model: str, names: list[str], *, shape_model: str = "exact", jobs: int = 2,
             dask: str | None = None, progress: bool = True, catalog=None,
             experiment: str | None = None) -> list[dict]:
    """`bench fit` of many logs (results in the order of `logs`); every fit also lands in the
    catalogued run's fits (by model), when the run is catalogued."""
    from bench.campaigns.catalog import Catalog
    from bench.campaigns.catalog.records import legacy_uid
    from bench.campaigns.executor import run_tasks
    from bench.record import open_log
    from bench.record.identity import identity_of

    tasks = [{"log": str(p), "model": model, "params": names, "shape_model": shape_model,
              "experiment": experiment} for p in logs]
    results: dict[str, dict] = {}
    from bench.campaigns.catalog import catalog_path

    have = catalog_path(catalog).exists()   # fits go into catalogued runs; no catalogue is made for them
    with Catalog(catalog) if have else contextlib.nullcontext() as cat:
        def on_result(task, res):
            results[task["log"]] = {"log": task["log"], **res}
            if "error" not in res and cat is not None:
                with open_log(task["log"]) as log:
                    uid = identity_of(log.metadata).get("uid") or legacy_uid(Path(task["log"]))
                cat.add_fit(uid, model, res["fit"])

        run_tasks(fit_task, tasks, on_result=on_result, jobs=jobs, dask=dask, progress=progress, desc="fit")
    return [results[t["log"]] for t in tasks if t["log"] in results]


def catalogue_fit(log, model: str, fit: dict, catalog=None) -> bool:
    """Put one fit into the catalogued run of `log` (by its uid); a warning, never an error. No
    catalogue file: nothing to update (none is created for it)."""
    from bench.campaigns.catalog import Catalog, catalog_path
    from bench.campaigns.catalog.records import legacy_uid
    from bench.record import open_log
    from bench.record.identity import identity_of
    from common.jsonsafe import json_safe

    if not catalog_path(catalog).exists():
        return False
    try:
        with open_log(log) as lg:
            uid = identity_of(lg.metadata).get("uid") or legacy_uid(Path(log))
        with Catalog(catalog) as cat:
            return cat.add_fit(uid, model, json_safe(fit, default=str))
    except Exception as exc:  # the fit's output matters more than its cataloguing
        print(f"bench fit: warning: fit not catalogued ({exc})", file=sys.stderr)
        return False


def fit_many_cli(args) -> int:
    """`bench fit LOG LOG... --model M --params a,b`: one line per fitted parameter and log."""
    from bench.campaigns.executor import dask_address

    names = [n.strip() for n in args.params.split(",") if n.strip()]
    res = fit_logs(args.log, args.model, names, shape_model=args.shape_model, jobs=args.jobs,
                   experiment=args.experiment,
                   dask=dask_address(args.dask), progress=sys.stderr.isatty(), catalog=args.catalog)
    bad = 0
    for r in res:
        if "error" in r:
            bad += 1
            print(f"bench fit: error: {r['log']}: {r['error']}", file=sys.stderr)
            continue
        f = r["fit"]
        bad += 0 if f.get("success", True) else 1
        for name, p in f["params"].items():
            t = p.get("truth")
            print(f"{r['log']}: {name} = {p['value']:.6g} ± {p['stderr']:.2g}"
                  + ("" if t is None else f"  (truth {t:.6g})"))
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        write_text_atomic(out / "fits.json", json.dumps(res, indent=2) + "\n")
        print(f"wrote {out}/fits.json")
    return 0 if not bad else 1
