"""The run catalogue: an embedded SQLite index of every run, rebuilt from the logs on demand.

`Catalog(path)` (store.py) holds the runs; `record_of_log` / `record_from` (records.py) make the
record of a log; `index_logs` (index.py) rebuilds from MCAP logs; `export_rows` (export.py) gives one
row per measurement. `catalogue(records, ...)` is what `bench run`, `demo`, `replay` call after a run.
"""

from __future__ import annotations

import sys

from bench.campaigns.catalog.records import record_from, record_of_log
from bench.campaigns.catalog.store import Catalog, catalog_path

__all__ = ["Catalog", "catalog_path", "record_from", "record_of_log", "catalogue", "catalogue_logs",
           "add_catalog_arg"]


def add_catalog_arg(parser) -> None:
    parser.add_argument("--catalog", metavar="FILE",
                        help="run catalogue (SQLite; default $BENCH_CATALOG or logs/catalog.sqlite)")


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


def catalogue_outcome(outcome, args, scored_by: str = "run") -> bool:
    """After `run_experiment`: its log and scores into the catalogue of args.catalog."""
    if outcome is None or outcome.log_path is None or outcome.scores is None:
        return False
    return catalogue_logs([(outcome.log_path, outcome.scores.as_dict())], getattr(args, "catalog", None),
                          scored_by=scored_by)
