"""`bench runs index DIR...`: (re)build the catalogue from self-describing MCAP logs alone.

Every ``*.mcap`` under the directories (later parts of split recordings left out) is scored by its
experiment's analysis and catalogued under its identity's uid. Runs of the catalogue whose log is no
longer at its path are reported: *moved* when the same uid was found elsewhere (the path is
updated), *missing* otherwise (kept, never silently dropped)."""

from __future__ import annotations

import re
from pathlib import Path

from bench.campaigns.catalog.records import record_of_log
from bench.campaigns.catalog.store import Catalog
from common.errors import ConfigError

_PART = re.compile(r"\.part\d{3}\.mcap$")


def find_logs(items) -> list[Path]:
    logs: list[Path] = []
    for it in items:
        p = Path(it)
        if p.is_dir():
            logs.extend(sorted(q for q in p.rglob("*.mcap") if not _PART.search(q.name)))
        elif p.is_file():
            logs.append(p)
        else:
            raise ConfigError(f"{p}: no such log or directory")
    return logs


def index_task(task: dict) -> dict:
    """Worker task: {"log": path} → the log's catalogue record."""
    return record_of_log(task["log"])


def index_logs(cat: Catalog, items, *, jobs: int = 2, dask: str | None = None, progress: bool = True) -> dict:
    """Index the logs of `items` into `cat`. Returns {"indexed", "failed": [(log, error)],
    "moved": [(uid, old, new)], "missing": [(uid, path)], "duplicates": [(uid, path, path)]}."""
    from bench.campaigns.executor import run_tasks

    logs = find_logs(items)
    before = {r["uid"]: r["log_path"] for r in cat.db.execute("SELECT uid, log_path FROM runs")}
    seen: dict[str, str] = {}
    out: dict = {"indexed": 0, "failed": [], "moved": [], "missing": [], "duplicates": []}

    def on_result(task, res):
        if "error" in res:
            out["failed"].append((task["log"], res["error"]))
            return
        uid = res["uid"]
        if uid in seen:   # a copy of a log: the first one found stays catalogued
            out["duplicates"].append((uid, seen[uid], res["log_path"]))
            return
        seen[uid] = res["log_path"]
        cat.add(res, scored_by="index")
        out["indexed"] += 1

    run_tasks(index_task, [{"log": str(p.resolve())} for p in logs], on_result=on_result, jobs=jobs,
              dask=dask, progress=progress, desc="index")
    for uid, old in sorted(before.items()):
        if not old or Path(old).exists():   # no path: a log deleted on purpose (a --force rerun)
            continue
        if uid in seen and seen[uid] != old:
            out["moved"].append((uid, old, seen[uid]))
        elif uid not in seen:
            out["missing"].append((uid, old))
    return out


