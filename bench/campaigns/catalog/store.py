"""The SQLite catalogue of runs (stdlib sqlite3; WAL; one transaction per write; versioned schema).

Tables: ``runs`` (one row per run uid: experiment, identity, parameters, verdict, fits, log path,
size and integrity), ``measurements`` (every measurement of a run: value, unit, verdict, limit),
``tags`` (free key=value tags), ``failures`` (tasks of a sweep / replay that failed twice).
The catalogue is an index: `bench runs index DIR...` rebuilds it from the MCAP logs alone.
Several processes may write at once: every write is a ``BEGIN IMMEDIATE`` transaction and a
writer waits (busy timeout) for the others instead of failing.
"""

from __future__ import annotations

import json
import os
import sqlite3
import time
from pathlib import Path

from common.errors import ConfigError

SCHEMA_VERSION = 1
DEFAULT_PATH = Path("logs") / "catalog.sqlite"
ENV = "BENCH_CATALOG"
BUSY_TIMEOUT_S = 60.0

#: the schema of each version (applied in order to a fresh or older catalogue)
MIGRATIONS = {
    1: """
CREATE TABLE runs (
    uid TEXT PRIMARY KEY, experiment TEXT NOT NULL, started_utc TEXT, ended_utc TEXT,
    operator TEXT, specimen TEXT, station TEXT, seed INTEGER, sim INTEGER, git_commit TEXT,
    source TEXT, sweep TEXT, point_key TEXT, verdict TEXT,
    params TEXT, point TEXT, identity TEXT, fits TEXT, truth TEXT,
    log_path TEXT, log_size INTEGER, integrity TEXT,
    score_params TEXT, scored_by TEXT, scored_utc TEXT, catalogued_utc TEXT);
CREATE INDEX runs_experiment ON runs(experiment, started_utc);
CREATE INDEX runs_point ON runs(point_key);
CREATE TABLE measurements (
    uid TEXT NOT NULL REFERENCES runs(uid) ON DELETE CASCADE, seq INTEGER NOT NULL,
    name TEXT NOT NULL, value REAL, unit TEXT, verdict TEXT, limit_json TEXT,
    PRIMARY KEY (uid, name));
CREATE TABLE tags (
    uid TEXT NOT NULL REFERENCES runs(uid) ON DELETE CASCADE, key TEXT NOT NULL, value TEXT,
    PRIMARY KEY (uid, key));
CREATE TABLE failures (
    key TEXT PRIMARY KEY, kind TEXT, label TEXT, task TEXT, error TEXT, attempts INTEGER, at_utc TEXT);
""",
}

RUN_COLUMNS = ("uid", "experiment", "started_utc", "ended_utc", "operator", "specimen", "station", "seed",
               "sim", "git_commit", "source", "sweep", "point_key", "verdict", "params", "point", "identity",
               "fits", "truth", "log_path", "log_size", "integrity", "score_params", "scored_by",
               "scored_utc", "catalogued_utc")
JSON_COLUMNS = {"params", "point", "identity", "fits", "truth", "score_params"}
#: columns `--where KEY=VALUE` may name directly (anything else: a tag; param.K: an experiment parameter)
WHERE_COLUMNS = {"experiment", "operator", "specimen", "station", "seed", "sim", "git_commit", "source",
                 "sweep", "verdict", "integrity"}
#: columns that describe the cataloguing, not the run (left out when comparing catalogues)
BOOKKEEPING = ("scored_by", "scored_utc", "catalogued_utc")


def catalog_path(arg: str | os.PathLike | None = None) -> Path:
    """--catalog FILE, else $BENCH_CATALOG, else logs/catalog.sqlite."""
    return Path(arg or os.environ.get(ENV) or DEFAULT_PATH)


def _utc() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def _dumps(v) -> str | None:
    return None if v is None else json.dumps(v, sort_keys=True, allow_nan=False, default=str)


class Catalog:
    """One catalogue file. Use as a context manager (or call close())."""

    def __init__(self, path: str | os.PathLike | None = None, *, create: bool = True):
        self.path = catalog_path(path)
        if not self.path.exists() and not create:
            raise ConfigError(f"catalogue {self.path} does not exist (runs are catalogued by `bench run`, "
                              "`bench demo`, `bench replay`, `bench sweep`; `bench runs index DIR` builds "
                              "one from logs; --catalog FILE or $BENCH_CATALOG names another)")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.db = sqlite3.connect(self.path, timeout=BUSY_TIMEOUT_S, isolation_level=None)
        except (OSError, sqlite3.Error) as exc:
            raise ConfigError(f"catalogue {self.path}: cannot open ({exc})") from None
        self.db.row_factory = sqlite3.Row
        try:
            self.db.execute(f"PRAGMA busy_timeout = {int(BUSY_TIMEOUT_S * 1000)}")
            self._retry(lambda: self.db.execute("PRAGMA journal_mode = WAL"))
            self.db.execute("PRAGMA foreign_keys = ON")
            self.db.execute("PRAGMA synchronous = NORMAL")
            self._migrate()
        except sqlite3.DatabaseError as exc:
            self.db.close()
            raise ConfigError(f"catalogue {self.path}: not a usable SQLite catalogue ({exc}); move it away "
                              "and rebuild it with `bench runs index DIR...`") from None

    # -- plumbing ----------------------------------------------------------------------------------
    @staticmethod
    def _retry(fn, tries: int = 50):
        """Run fn, retrying while another connection holds a lock the busy handler does not cover
        (switching to WAL, a deferred transaction upgrading)."""
        for i in range(tries):
            try:
                return fn()
            except sqlite3.OperationalError as exc:
                if "locked" not in str(exc) and "busy" not in str(exc) or i == tries - 1:
                    raise
                time.sleep(0.02 * (i + 1))

    def _write(self, fn):
        """fn(db) inside one BEGIN IMMEDIATE transaction (rolled back on any error)."""
        def attempt():
            self.db.execute("BEGIN IMMEDIATE")
            try:
                out = fn(self.db)
            except BaseException:
                self.db.execute("ROLLBACK")
                raise
            self.db.execute("COMMIT")
            return out
        return self._retry(attempt)

    def _migrate(self) -> None:
        def migrate(db):
            version = db.execute("PRAGMA user_version").fetchone()[0]
            if version > SCHEMA_VERSION:
                raise ConfigError(f"catalogue {self.path} has schema version {version}, newer than this "
                                  f"bench's {SCHEMA_VERSION}: update continuum-bench")
            for v in range(version + 1, SCHEMA_VERSION + 1):
                for stmt in MIGRATIONS[v].split(";"):
                    if stmt.strip():
                        db.execute(stmt)
                db.execute(f"PRAGMA user_version = {v}")
        if self.db.execute("PRAGMA user_version").fetchone()[0] != SCHEMA_VERSION:
            self._write(migrate)

    def close(self) -> None:
        self.db.close()

    def __enter__(self) -> Catalog:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- writing -----------------------------------------------------------------------------------
    def add(self, record: dict, *, scored_by: str = "run") -> None:
        """Insert or replace one run (a record of `bench.campaigns.catalog.records`) in one transaction."""
        self.add_many([record], scored_by=scored_by)

    def add_many(self, records: list[dict], *, scored_by: str = "run") -> None:
        now = _utc()

        def write(db):
            for r in records:
                row = {c: r.get(c) for c in RUN_COLUMNS}
                for c in JSON_COLUMNS:
                    row[c] = _dumps(r.get(c))
                row["sim"] = None if r.get("sim") is None else int(bool(r["sim"]))
                row["scored_by"], row["catalogued_utc"] = scored_by, now
                row["scored_utc"] = r.get("scored_utc") or now
                cols = ", ".join(RUN_COLUMNS)
                marks = ", ".join(f":{c}" for c in RUN_COLUMNS)
                db.execute("DELETE FROM runs WHERE uid = ?", (row["uid"],))   # cascades
                db.execute(f"INSERT INTO runs ({cols}) VALUES ({marks})", row)
                db.executemany(
                    "INSERT INTO measurements (uid, seq, name, value, unit, verdict, limit_json) "
                    "VALUES (?, ?, ?, ?, ?, ?, ?)",
                    [(row["uid"], i, m["name"], m.get("value"), m.get("unit"), m.get("verdict"),
                      _dumps(m.get("limit"))) for i, m in enumerate(r.get("measurements", []))])
                db.executemany("INSERT INTO tags (uid, key, value) VALUES (?, ?, ?)",
                               [(row["uid"], k, str(v)) for k, v in (r.get("tags") or {}).items()])
                if row["point_key"]:
                    db.execute("DELETE FROM failures WHERE key = ?", (row["point_key"],))
        self._write(write)

    def add_failure(self, key: str, kind: str, label: str, task: dict, error: str, attempts: int) -> None:
        self._write(lambda db: db.execute(
            "INSERT OR REPLACE INTO failures (key, kind, label, task, error, attempts, at_utc) "
            "VALUES (?, ?, ?, ?, ?, ?, ?)", (key, kind, label, _dumps(task), error, attempts, _utc())))

    def add_fit(self, uid: str, model: str, fit: dict) -> bool:
        """Put a fit into a catalogued run's fits (by model); False when the run is not catalogued."""
        def write(db):
            row = db.execute("SELECT fits FROM runs WHERE uid = ?", (uid,)).fetchone()
            if row is None:
                return False
            fits = json.loads(row[0]) if row[0] else {}
            fits[model] = fit
            db.execute("UPDATE runs SET fits = ? WHERE uid = ?", (_dumps(fits), uid))
            return True
        return self._write(write)

    def set_log_path(self, uid: str, path: str, size: int | None) -> None:
        self._write(lambda db: db.execute("UPDATE runs SET log_path = ?, log_size = ? WHERE uid = ?",
                                          (path, size, uid)))

    # -- reading -----------------------------------------------------------------------------------
    def _row(self, row: sqlite3.Row, measurements: bool = True) -> dict:
        d = dict(row)
        for c in JSON_COLUMNS:
            if d.get(c) is not None:
                d[c] = json.loads(d[c])
        d["sim"] = None if d.get("sim") is None else bool(d["sim"])
        d["tags"] = {t["key"]: t["value"] for t in
                     self.db.execute("SELECT key, value FROM tags WHERE uid = ? ORDER BY key", (d["uid"],))}
        if measurements:
            d["measurements"] = [
                {"name": m["name"], "value": m["value"], "unit": m["unit"], "verdict": m["verdict"],
                 "limit": None if m["limit_json"] is None else json.loads(m["limit_json"])}
                for m in self.db.execute("SELECT * FROM measurements WHERE uid = ? ORDER BY seq",
                                         (d["uid"],))]
        return d

    def get(self, uid: str) -> dict:
        """One run by uid or a unique uid prefix (ConfigError otherwise)."""
        rows = self.db.execute("SELECT * FROM runs WHERE uid LIKE ? ORDER BY uid",
                               (uid.replace("%", "").replace("_", "") + "%",)).fetchall()
        if not rows:
            raise ConfigError(f"no run {uid!r} in the catalogue {self.path} (see `bench runs list`)")
        exact = [r for r in rows if r["uid"] == uid]
        if len(rows) > 1 and not exact:
            raise ConfigError(f"uid prefix {uid!r} is ambiguous in {self.path}: "
                              + ", ".join(r["uid"] for r in rows[:5]) + ("..." if len(rows) > 5 else ""))
        return self._row(exact[0] if exact else rows[0])

    def point_keys(self) -> set[str]:
        return {r[0] for r in self.db.execute("SELECT point_key FROM runs WHERE point_key IS NOT NULL")}

    def by_point_keys(self, keys) -> list[dict]:
        keys = list(keys)
        out: list[dict] = []
        for i in range(0, len(keys), 500):
            part = keys[i:i + 500]
            q = f"SELECT * FROM runs WHERE point_key IN ({', '.join('?' * len(part))})"
            out.extend(self._row(r) for r in self.db.execute(q, part))
        return out

    def failures(self, kind: str | None = None) -> list[dict]:
        q, a = "SELECT * FROM failures", tuple[str, ...]()
        if kind:
            q, a = q + " WHERE kind = ?", (kind,)
        return [dict(r) for r in self.db.execute(q + " ORDER BY at_utc, key", a)]

    def query(self, *, experiment: str | None = None, since: str | None = None, where=(),
              verdict: str | None = None, sweep: str | None = None, measurements: bool = True) -> list[dict]:
        """Runs matching every filter, oldest first. `where`: "KEY=VALUE" items (a column of
        WHERE_COLUMNS, param.NAME for an experiment parameter, otherwise a tag)."""
        sql, args = ["SELECT * FROM runs WHERE 1"], []
        if experiment:
            sql.append("AND experiment = ?")
            args.append(experiment)
        if since:
            sql.append("AND started_utc >= ?")
            args.append(normalise_since(since))
        if verdict:
            sql.append("AND verdict = ?")
            args.append(verdict)
        if sweep:
            sql.append("AND sweep = ?")
            args.append(sweep)
        for item in where:
            key, sep, value = str(item).partition("=")
            if not sep or not key:
                raise ConfigError(f"--where {item!r}: expected KEY=VALUE (a tag, or one of "
                                  f"{', '.join(sorted(WHERE_COLUMNS))}, or param.NAME)")
            if key in WHERE_COLUMNS:
                if key == "sim":
                    value = str(int(value.lower() in ("1", "true", "yes")))
                sql.append(f"AND CAST({key} AS TEXT) = ?")
            elif key.startswith("param."):
                sql.append("AND CAST(json_extract(params, ?) AS TEXT) = ?")
                args.append("$." + json.dumps(key[6:]))
            elif key.startswith("plant."):
                sql.append("AND CAST(json_extract(point, ?) AS TEXT) = ?")
                args.append("$." + json.dumps(key))
            else:
                sql.append("AND EXISTS (SELECT 1 FROM tags t WHERE t.uid = runs.uid AND t.key = ? "
                           "AND t.value = ?)")
                args.append(key)
            args.append(value)
        sql.append("ORDER BY started_utc, uid")
        return [self._row(r, measurements) for r in self.db.execute(" ".join(sql), args)]

    def dump(self, *, exclude=BOOKKEEPING) -> dict[str, dict]:
        """Every run by uid (measurements and tags included), bookkeeping columns left out: two
        catalogues of the same runs compare equal."""
        out = {}
        for r in self.db.execute("SELECT * FROM runs ORDER BY uid"):
            d = self._row(r)
            for c in exclude:
                d.pop(c, None)
            out[d["uid"]] = d
        return out

    def count(self) -> int:
        return self.db.execute("SELECT COUNT(*) FROM runs").fetchone()[0]


def normalise_since(text: str) -> str:
    """--since DATE (YYYY-MM-DD, or an ISO date-time) → the catalogue's UTC text form."""
    import datetime as dt

    t = text.strip()
    try:
        d = dt.datetime.fromisoformat(t.replace("Z", "+00:00"))
    except ValueError:
        raise ConfigError(f"--since {text!r}: expected a date YYYY-MM-DD or an ISO time "
                          "YYYY-MM-DDTHH:MM[:SS][Z]") from None
    if d.tzinfo is not None:
        d = d.astimezone(dt.UTC).replace(tzinfo=None)
    return d.isoformat(timespec="milliseconds") + "Z"
