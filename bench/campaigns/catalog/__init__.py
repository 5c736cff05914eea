"""The run catalogue: an embedded SQLite index of every run, rebuilt from the logs on demand.

`Catalog(path)` (store.py) holds the runs; `record_of_log` / `record_from` (records.py) make the
record of a log; `index_logs` (index.py) rebuilds from MCAP logs; `export_rows` (export.py) gives one
row per measurement. `Cataloguer` is the catalogue as a subscriber of a run's event stream
(`bench run` catalogues inside the run's pipeline; `bench demo` once its staging directory is in
place, `catalogue_runs`); `catalogue(records, ...)` adds records (replay, index).
"""

from __future__ import annotations

import sys
from pathlib import Path

from bench.campaigns.catalog.records import record_from, record_of_log
from bench.campaigns.catalog.store import Catalog, catalog_path
from common.events import RUN_STOP

__all__ = ["Catalog", "Cataloguer", "catalog_path", "resolve_catalog_arg", "record_from", "record_of_log",
           "catalogue", "catalogue_logs", "add_catalog_arg", "catalogue_runs", "run_logs", "forget_logs"]


def add_catalog_arg(parser) -> None:
    parser.add_argument("--catalog", metavar="FILE",
                        help="run catalogue (SQLite; default $BENCH_CATALOG, else [bench] catalog of the "
                             "--config, else the per-user ~/.local/share/continuum-bench/catalog.sqlite)")


def resolve_catalog_arg(args) -> None:
    """args.catalog as the path the command uses (see `catalog_path`); called once by the CLI."""
    if hasattr(args, "catalog"):
        args.catalog = str(catalog_path(args.catalog, config=getattr(args, "config", None)))


def catalogue(records: list[dict], catalog=None, *, scored_by: str = "run", warn=None) -> bool:
    """Add records to the catalogue; a failure is a warning on stderr (the logs are the truth:
    `bench runs index DIR` adds them later), never an error of the run. True when written."""
    warn = warn or (lambda text: print(text, file=sys.stderr))
    if not records:
        return True
    try:
        with Catalog(catalog) as cat:
            cat.add_many(records, scored_by=scored_by)
        return True
    except Exception as exc:  # the run and its log must not be lost to a catalogue problem
        warn(f"bench: warning: runs not catalogued in {catalog_path(catalog)} ({exc}); "
             "`bench runs index DIR` adds them from the logs")
        return False


def catalogue_logs(items, catalog=None, *, scored_by: str = "run", warn=None) -> bool:
    """Catalogue (log path, scores dict) pairs: the record is read from each closed log."""
    warn = warn or (lambda text: print(text, file=sys.stderr))
    records = []
    for path, scores in items:
        try:
            records.append(record_of_log(path, scores))
        except Exception as exc:
            warn(f"bench: warning: {path} not catalogued ({exc})")
    return catalogue(records, catalog, scored_by=scored_by, warn=warn)


class Cataloguer:
    """The catalogue as a subscriber of a run's bus (`common.events`): on the run's ``run_stop``
    (`bench.running.events.RunStop`, published once the run's files sit where they stay) it adds
    the run. `record(stop)` is the one place that decides what a run's end puts into the
    catalogue: every run that left a log, with its outcome (complete and scored; aborted, safety
    stop, failed to start: unscored; bench/record/outcome.py). `replaces`: the log a completed run
    replaced (`bench run --force`): that run is kept, forgotten by path first (`forget_logs`)."""

    def __init__(self, catalog=None, *, scored_by: str = "run", warn=None, replaces: Path | None = None):
        self.catalog = catalog
        self.scored_by = scored_by
        self.warn = warn
        self.replaces = replaces
        #: what the last run_stop did: True catalogued, False not (a warning said why), None nothing
        self.catalogued: bool | None = None

    def __call__(self, ev) -> None:
        if ev.kind == RUN_STOP:
            self.catalogued = self.record(ev.payload)

    def record(self, stop) -> bool | None:
        """Catalogue the run `stop` ended (None: it left no log)."""
        out = stop.outcome
        log = getattr(out, "log_path", None)
        if log is None or not Path(log).is_file():
            return None
        if not stop.complete:
            return catalogue_runs([log], self.catalog, scored_by=self.scored_by, warn=self.warn)
        if self.replaces is not None:
            forget_logs([self.replaces], self.catalog, why=f"replaced by `bench {self.scored_by} --force`",
                        warn=self.warn)
        return catalogue_runs([log], self.catalog, scores={log: out.scores.as_dict()},
                              scored_by=self.scored_by, warn=self.warn)


def run_logs(directory) -> list[Path]:
    """Every run log under `directory` (NAME.mcap; not the later parts of a split recording, not the
    hidden staging directories of an unfinished --force rerun)."""
    from bench.campaigns.catalog.index import find_logs

    d = Path(directory)
    if not d.is_dir():
        return []
    return [p for p in find_logs([d]) if not any(part.startswith(".") for part in p.relative_to(d).parts)]


def catalogue_runs(logs, catalog=None, *, scores: dict | None = None, scored_by: str = "run",
                   warn=None) -> bool:
    """Catalogue every run of `logs` that left a log, with its outcome (complete, aborted, safety stop,
    failed to start, unfinished: bench/record/outcome.py). A completed run's scores come from
    `scores` ({log path: Scores.as_dict()}), else from the NAME.scores.json beside its log, else from
    scoring the log; the others are catalogued unscored. A warning, never an error, on failure."""
    import json

    known = {str(Path(k).resolve()): v for k, v in (scores or {}).items()}
    items = []
    for log in logs:
        p = Path(log)
        got = known.get(str(p.resolve()))
        if got is None:
            beside = p.with_name(f"{p.stem}.scores.json")
            try:
                got = json.loads(beside.read_text(encoding="utf-8")) if beside.is_file() else None
            except (OSError, ValueError):
                got = None
        items.append((p, got))
    return catalogue_logs(items, catalog, scored_by=scored_by, warn=warn)


def forget_logs(paths, catalog=None, *, why: str, warn=None) -> None:
    """The catalogued runs whose logs at `paths` were deleted (replaced by a --force rerun): kept, with
    no log path and integrity "deleted: WHY", so no other run's file is taken for theirs."""
    warn = warn or (lambda text: print(text, file=sys.stderr))
    wanted = [str(Path(p).resolve()) for p in paths]
    if not wanted or not catalog_path(catalog).exists():
        return
    try:
        with Catalog(catalog) as cat:
            cat.forget_logs(wanted, why)
    except Exception as exc:  # noqa: BLE001 - bookkeeping; the runs are what matters
        warn(f"bench: warning: the catalogue still lists the replaced logs ({exc})")
