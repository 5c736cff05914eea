"""Replay: score recorded logs again, one or many (in parallel processes).

`replay_log(path, out_dir, override)` opens the log, finds its experiment in
the metadata and runs that experiment's ``analyse`` — the very code a live run
uses — then writes ``NAME.scores.json``.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from common.errors import BenchError, ConfigError
from models.schema import load_toml


def collect_logs(items) -> list[Path]:
    """LOG files and directories (→ their *.mcap, sorted) as paths; errors name what is missing."""
    logs: list[Path] = []
    for it in items:
        p = Path(it)
        if p.is_dir():
            found = sorted(p.glob("*.mcap"))
            if not found:
                raise ConfigError(f"{p}: no *.mcap logs in this directory")
            logs.extend(found)
        elif p.exists():
            logs.append(p)
        else:
            raise ConfigError(f"{p}: no such log")
    return logs


def load_override(path) -> dict:
    """A --params TOML: tables named by model parameter set ([gccr], [notched], [arm])."""
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"--params {p}: file not found")
    data = load_toml(p, what="--params file")
    bad = [k for k, v in data.items() if not isinstance(v, dict)]
    if bad:
        raise ConfigError(f"--params {p}: expected tables [gccr], [notched] or [arm]; got top-level key(s) "
                          + ", ".join(bad))
    unknown = sorted(set(data) - set(PARAM_SETS))
    if unknown:
        raise ConfigError(f"--params {p}: unknown table(s) {', '.join(f'[{t}]' for t in unknown)}; the "
                          f"model parameter sets are {', '.join(f'[{t}]' for t in PARAM_SETS)}")
    for table, values in data.items():
        check_param_values(table, values, f"--params {p}")
    return data


def _param_sets() -> dict:
    from models.arm import ArmParams
    from models.gccr import GccrParams
    from models.notched import NotchedParams

    return {"gccr": GccrParams, "notched": NotchedParams, "arm": ArmParams}


#: the model parameter sets a --params file may override (bundled TOML name → dataclass)
PARAM_SETS = ("gccr", "notched", "arm")


def _merged(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merged(base[k], v) if isinstance(v, dict) and isinstance(base.get(k), dict) else v
    return out


def check_param_values(table: str, values: dict, where: str) -> None:
    """ConfigError unless `values` (keys of the bundled set `table`) make a valid parameter set:
    unknown keys, wrong types, non-finite or out-of-range numbers are named with `where` (the file)
    and the table."""
    from models.params import PARAMS_DIR, from_dict, read_toml

    base, _ = read_toml(PARAMS_DIR / f"{table}.toml")
    from_dict(_param_sets()[table], _merged(base, values), where, table)


def experiment_of_log(log, given=None):
    """The descriptor that scores `log`: `given` (a name, file or descriptor; its name must be the
    log's), else the file the log records as its source when that file is there, else the
    registered experiment of the log's name. An error says how to point at the experiment."""
    from bench import experiments

    path = getattr(log, "path", "log")
    md = log.metadata.get("experiment")
    if not isinstance(md, dict) or "name" not in md:
        raise ConfigError(f"{path}: not a `bench run` log (no experiment metadata)")
    name = md["name"]
    if given is not None:
        exp = experiments.get(given)
        if exp.name != name:
            raise ConfigError(f"{path}: a log of experiment {name!r}, not of {exp.name!r} ({given})")
        return exp
    src_md = md.get("source")
    src = src_md if isinstance(src_md, dict) else {}
    if src.get("kind") == "file":
        ref = Path(str(src.get("ref", "")))
        if ref.is_file():
            return experiments.load_file(ref)
        same = experiments.loaded_file(name, src.get("sha256"))   # the very code, loaded in this process
        if same is not None:
            return same
        raise ConfigError(f"{path}: experiment {name!r} was loaded from the file {ref}, which is not "
                          "there any more: give it with --experiment FILE")
    try:
        return experiments.get(name)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}; a log of another lab's experiment? give it with "
                          "--experiment NAME|FILE") from None


def analyse_log(path, override: dict | None = None, *, experiment=None):
    """(experiment name, Scores) of one log (`experiment`: see `experiment_of_log`)."""
    from bench.record import open_log
    from bench.record.outcome import integrity, verify_log
    from common.errors import RecordingError

    log = open_log(path)
    try:
        exp = experiment_of_log(log, experiment)
        md = log.metadata["experiment"]
        verify_log(log)
        state = integrity(log)
        if state != "intact":
            raise RecordingError(f"{path}: the file is {state}; not scored from part of its data: "
                                 f"`bench recover {path} -o OUT` keeps what is intact, and "
                                 "`bench replay OUT` scores that (marked partial)")
        try:
            scores = exp.score(log, params_override=override)
        except BenchError:
            raise
        except (TypeError, KeyError, AttributeError, IndexError, ValueError, RecursionError) as exc:
            # a well-formed log whose messages or metadata do not have the recorded form
            raise RecordingError(f"{path}: the log's data does not have the form a {md['name']!r} run "
                                 f"records ({exc}); the log is damaged or was written by another program "
                                 "(`bench info` checks it)") from exc
        rec = log.metadata.get("recovered")
        if isinstance(rec, dict) and (rec.get("dropped") or rec.get("problem")):
            lost = "; ".join(str(d) for d in rec.get("dropped") or []) or str(rec.get("problem"))
            scores.partial = f"recovered by `bench recover` from a damaged log: {lost}"
        return md["name"], scores
    finally:
        log.close()


def replay_outputs(logs, out_dir) -> list[Path]:
    """What `bench replay` of `logs` into `out_dir` writes: NAME.scores.json and NAME.series.json (NAME:
    the log's file name, as `replay_log` names them) and summary.md."""
    out = Path(out_dir)
    return [out / "summary.md"] + [out / f"{Path(p).stem}.{kind}.json" for p in logs
                                   for kind in ("scores", "series")]


def replay_log(path, out_dir, override: dict | None = None, experiment=None) -> dict:
    """Score one log; writes NAME.scores.json (NAME = the experiment, or the log's file name when
    it differs, so that several logs of one experiment do not overwrite each other)."""
    name, scores = analyse_log(path, override, experiment=experiment)
    stem = Path(path).stem
    label = name if stem == name else stem
    p = scores.write(out_dir, stem=label)
    return {"log": str(path), "name": label, "scores": scores.as_dict(), "path": str(p)}


def _safe_replay(path, out_dir, override) -> dict:
    try:
        return replay_log(path, out_dir, override)
    except BenchError as exc:
        return {"log": str(path), "error": str(exc)}


def replay_many(logs, out_dir, override=None, *, jobs: int = 2, progress: bool = True) -> list[dict]:
    from tqdm import tqdm

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if len(logs) == 1 or jobs <= 1:
        return [_safe_replay(p, out, override) for p in tqdm(logs, desc="replay", disable=not progress)]
    results = []
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futs = [pool.submit(_safe_replay, p, out, override) for p in logs]
        for f in tqdm(as_completed(futs), total=len(futs), desc="replay", disable=not progress):
            results.append(f.result())
    order = {str(p): i for i, p in enumerate(logs)}
    return sorted(results, key=lambda r: order[r["log"]])


def summary_table(results: list[dict]) -> str:
    """Markdown table: experiment, verdict, counts, and each experiment's headline figures."""
    rows = ["| experiment | verdict | pass | marginal | fail | headline |",
            "|---|---|---|---|---|---|"]
    for r in results:
        s = r["scores"]
        ms = s["measurements"]
        n = {v: sum(1 for m in ms if m["verdict"] == v) for v in ("pass", "marginal", "fail")}
        head = []
        for m in headline(s["experiment"], ms):
            v = m["value"]
            head.append(f"{m['name']}={'nan' if v is None else f'{v:.4g}'}{m['unit'] and ' ' + m['unit']}"
                        + (f" ({m['verdict']})" if m["verdict"] != "info" else ""))
        cause = verdict_cause(s, shown=[m["name"] for m in headline(s["experiment"], ms)])
        name = r.get("name", s["experiment"])
        rows.append(f"| {name} | **{s['verdict']}** | {n['pass']} | {n['marginal']} | {n['fail']} "
                    f"| {'; '.join(head + ([cause] if cause else []))} |")
    return "\n".join(rows)


def verdict_cause(scores: dict, *, shown=(), most: int = 1) -> str:
    """Why a verdict is not pass, for the headline: the measurements with the run's verdict
    (``marginal: EE_L@0.75m_nosam=3.015 % (limit ≤ 3 %) and 1 more``); "" for a pass. `shown`: names the
    headline lists with their values already (named only)."""
    v = scores.get("verdict")
    if v not in ("marginal", "fail"):
        return ""
    ms = [m for m in scores.get("measurements", []) if m.get("verdict") == v and m.get("basis") != "truth"]
    parts = []
    for m in ms[:most]:
        if m["name"] in shown:
            parts.append(m["name"])
            continue
        val = "nan" if m.get("value") is None else f"{m['value']:.4g}"
        unit = f" {m['unit']}" if m.get("unit") else ""
        lim = str((m.get("limit") or {}).get("text") or "").split(" (marginal")[0]
        parts.append(f"{m['name']}={val}{unit}" + (f" (limit {lim})" if lim else ""))
    more = f" and {len(ms) - most} more" if len(ms) > most else ""
    partial = f"scored from partial data ({scores['partial']})" if scores.get("partial") else ""
    why = "; ".join(x for x in (", ".join(parts) + more, partial) if x)
    return f"{v}: {why}" if why else ""


def headline(experiment: str, ms: list[dict]) -> list[dict]:
    """The measurements an experiment's descriptor names in its headline (fnmatch patterns), else
    its first three limited ones."""
    from fnmatch import fnmatchcase

    from bench import experiments

    try:
        pats = experiments.get(experiment).headline
    except BenchError:
        pats = ()
    if not pats:
        return [m for m in ms if m.get("limit") is not None][:3]
    return [m for p in pats for m in ms if fnmatchcase(m["name"], p)]
