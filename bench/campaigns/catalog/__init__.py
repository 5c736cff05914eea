"""The run catalogue: an embedded SQLite index of every run, rebuilt from the logs on demand.

`Catalog(path)` (store.py) holds the runs; `record_of_log` / `record_from` (records.py) make the
record of a log; `index_logs` (index.py) rebuilds from MCAP logs; `export_rows` (export.py) gives one
row per measurement. `Cataloguer` is the catalogue as a subscriber of a run's event stream
(`bench run` and `bench demo` catalogue inside the run's pipeline); `catalogue(records, ...)` adds
records (replay, index).
"""

from __future__ import annotations

import sys

from bench.campaigns.catalog.records import record_from, record_of_log
from bench.campaigns.catalog.store import Catalog, catalog_path
from common.events import RUN_STOP

__all__ = ["Catalog", "Cataloguer", "catalog_path", "record_from", "record_of_log", "catalogue",
           "catalogue_logs", "add_catalog_arg"]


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


class Cataloguer:
    """The catalogue as a subscriber of a run's bus (`common.events`): on the run's ``run_stop``
    (`bench.running.events.RunStop`, published once the run's files sit where they stay) it adds
    the run. `record(stop)` is the one place that decides what a run's end puts into the
    catalogue: today the runs that completed and were scored (their closed log and scores)."""

    def __init__(self, catalog=None, *, scored_by: str = "run", warn=None):
        self.catalog = catalog
        self.scored_by = scored_by
        self.warn = warn
        #: what the last run_stop did: True catalogued, False not (a warning said why), None nothing
        self.catalogued: bool | None = None

    def __call__(self, ev) -> None:
        if ev.kind == RUN_STOP:
            self.catalogued = self.record(ev.payload)

    def record(self, stop) -> bool | None:
        """Catalogue the run `stop` ended (None: nothing to catalogue for it)."""
        out = stop.outcome
        if not stop.complete or out is None or out.log_path is None:
            return None
        return catalogue_logs([(out.log_path, out.scores.as_dict())], self.catalog, scored_by=self.scored_by,
                              warn=self.warn)
