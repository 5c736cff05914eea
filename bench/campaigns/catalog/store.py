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

SCHEMA_VERSION = 2
ENV = "BENCH_CATALOG"
#: the per-user catalogue: $XDG_DATA_HOME/continuum-bench/catalog.sqlite (~/.local/share/... by default)
APP_DIR = "continuum-bench"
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
    # every run that left a log, with how it ended (bench/record/outcome.py); version 1 held only
    # completed, scored runs, and called an intact file "complete"
    2: """
ALTER TABLE runs ADD COLUMN outcome TEXT;
ALTER TABLE runs ADD COLUMN outcome_detail TEXT;
UPDATE runs SET outcome = 'complete', outcome_detail = '' WHERE outcome IS NULL;
UPDATE runs SET integrity = 'intact' WHERE integrity = 'complete';
CREATE INDEX runs_outcome ON runs(outcome);
""",
}

RUN_COLUMNS = ("uid", "experiment", "started_utc", "ended_utc", "operator", "specimen", "station", "seed",
               "sim", "git_commit", "source", "sweep", "point_key", "verdict", "params", "point", "identity",
               "fits", "truth", "log_path", "log_size", "integrity", "outcome", "outcome_detail",
               "score_params", "scored_by", "scored_utc", "catalogued_utc")
JSON_COLUMNS = {"params", "point", "identity", "fits", "truth", "score_params"}
#: columns `--where KEY=VALUE` may name directly (also param.K, point.K / plant.K, tag.K, a bare tag name)
WHERE_COLUMNS = {"uid", "experiment", "started_utc", "ended_utc", "operator", "specimen", "station", "seed",
                 "sim", "git_commit", "source", "sweep", "verdict", "integrity", "outcome", "log_path"}
#: the names `bench runs export` gives columns that the catalogue names otherwise
WHERE_ALIASES = {"run_verdict": "verdict"}
VERDICTS = ("pass", "marginal", "fail")
#: columns that describe the cataloguing, not the run (left out when comparing catalogues)
BOOKKEEPING = ("scored_by", "scored_utc", "catalogued_utc")


def user_catalog() -> Path:
    """The per-user default: one catalogue for every directory a user runs the bench from."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / APP_DIR / "catalog.sqlite"


def station_catalog(config: str | os.PathLike | None) -> Path | None:
    """``[bench] catalog`` of a bench config (relative to the config file), or None. Read on its own
    (the config is validated by the command that uses it)."""
    import tomllib

    if not config:
        return None
    p = Path(config)
    try:
        with open(p, "rb") as f:
            value = (tomllib.load(f).get("bench") or {}).get("catalog")
    except (OSError, tomllib.TOMLDecodeError, AttributeError):
        return None   # the command's own config loading names the problem
    if not isinstance(value, str) or not value:
        return None
    q = Path(value).expanduser()
    return q if q.is_absolute() else p.parent / q


def catalog_path(arg: str | os.PathLike | None = None, *, config: str | os.PathLike | None = None) -> Path:
    """Where the catalogue is: --catalog FILE, else $BENCH_CATALOG, else the station's ``[bench]
    catalog`` of --config FILE, else the per-user catalogue (`user_catalog`)."""
    if arg:
        return Path(arg)
    if os.environ.get(ENV):
        return Path(os.environ[ENV])
    return station_catalog(config) or user_catalog()


def _utc() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def _dumps(v) -> str | None:
    return None if v is None else json.dumps(v, sort_keys=True, allow_nan=False, default=str)


SQLITE_MAGIC = b"SQLite format 3\x00"


class CatalogError(ConfigError):
    """A catalogue file that is not one, or is damaged (exit 2; the logs rebuild it)."""


def _damaged(path, exc) -> CatalogError:
    return CatalogError(f"catalogue {path}: the file is damaged ({exc}); the logs are the truth: move it "
                        "away and rebuild it with `bench runs index DIR...`")


def _is_damage(exc: sqlite3.Error) -> bool:
    """A damaged or foreign file (not a lock another writer holds, which is waited for)."""
    return isinstance(exc, sqlite3.DatabaseError) and not (
        isinstance(exc, sqlite3.OperationalError) and ("locked" in str(exc) or "busy" in str(exc)))


def _guarded(path, fn, *args):
    """fn(*args), a damaged-file error turned into a CatalogError naming `path`."""
    try:
        return fn(*args)
    except sqlite3.Error as exc:
        if _is_damage(exc):
            raise _damaged(path, exc) from None
        raise


class _Cursor(sqlite3.Cursor):
    """Rows are read lazily: a damaged page found while iterating is a CatalogError too."""

    path: Path

    def __next__(self):
        return _guarded(self.path, super().__next__)

    def fetchone(self):
        return _guarded(self.path, super().fetchone)

    def fetchall(self):
        return list(self)


class _Connection(sqlite3.Connection):
    """sqlite3's connection with every damaged-file error turned into a CatalogError (one line,
    exit 2, how to rebuild), at any statement and any row."""

    path: Path = Path("?")

    def _cursor(self) -> _Cursor:
        cur = self.cursor(_Cursor)
        cur.path = self.path
        return cur

    def execute(self, sql, parameters=(), /):
        return _guarded(self.path, self._cursor().execute, sql, parameters)

    def executemany(self, sql, parameters, /):
        return _guarded(self.path, self._cursor().executemany, sql, parameters)


def _check_file(path: Path) -> None:
    """A file that exists must be a SQLite database (an empty file is not: sqlite would silently
    make a new catalogue of it)."""
    try:
        with open(path, "rb") as f:
            head = f.read(len(SQLITE_MAGIC))
    except OSError as exc:
        raise CatalogError(f"catalogue {path}: cannot read ({exc.strerror or exc})") from None
    if head != SQLITE_MAGIC:
        what = "an empty file" if not head else "not a SQLite file"
        raise CatalogError(f"catalogue {path} is not a run catalogue ({what}); give another --catalog FILE, "
                           "or move it away and rebuild the catalogue with `bench runs index DIR...`")


class Catalog:
    """One catalogue file. Use as a context manager (or call close())."""

    def __init__(self, path: str | os.PathLike | None = None, *, create: bool = True):
        self.path = catalog_path(path)
        if not self.path.exists() and not create:
            raise CatalogError(f"catalogue {self.path} does not exist (runs are catalogued by `bench run`, "
                               "`bench demo`, `bench replay`, `bench sweep`; `bench runs index DIR` builds "
                               "one from logs; --catalog FILE or $BENCH_CATALOG names another)")
        if self.path.is_dir():
            raise CatalogError(f"catalogue {self.path} is a directory; give a file, e.g. "
                               f"--catalog {self.path / 'catalog.sqlite'}")
        if not self.path.exists():
            self._create()
        _check_file(self.path)
        try:
            self.db = sqlite3.connect(self.path, timeout=BUSY_TIMEOUT_S, isolation_level=None,
                                      factory=_Connection)
        except (OSError, sqlite3.Error) as exc:
            raise CatalogError(f"catalogue {self.path}: cannot open ({exc})") from None
        self.db.path = self.path
        self.db.row_factory = sqlite3.Row
        try:
            self.db.execute(f"PRAGMA busy_timeout = {int(BUSY_TIMEOUT_S * 1000)}")
            self._retry(lambda: self.db.execute("PRAGMA journal_mode = WAL"))
            self.db.execute("PRAGMA foreign_keys = ON")
            self.db.execute("PRAGMA synchronous = NORMAL")
            self._migrate()
        except (sqlite3.DatabaseError, ConfigError) as exc:
            self.db.close()
            if isinstance(exc, ConfigError):
                raise
            raise CatalogError(f"catalogue {self.path}: not a usable SQLite catalogue ({exc}); move it "
                               "away and rebuild it with `bench runs index DIR...`") from None

    def _create(self) -> None:
        """A new catalogue appears whole: built under a temporary name, then linked into place (so a
        0-byte file is never a catalogue being made, and two processes creating it at once agree)."""
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}-{time.monotonic_ns()}.new")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            db = sqlite3.connect(tmp, isolation_level=None)
            try:
                db.execute("PRAGMA journal_mode = WAL")
                for v in range(1, SCHEMA_VERSION + 1):
                    for stmt in MIGRATIONS[v].split(";"):
                        if stmt.strip():
                            db.execute(stmt)
                db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
            finally:
                db.close()
            try:
                os.link(tmp, self.path)
            except FileExistsError:
                pass                              # another process made it first: use theirs
            except OSError:                       # a file system without hard links
                if not self.path.exists():
                    os.replace(tmp, self.path)
        except (OSError, sqlite3.Error) as exc:
            raise CatalogError(f"catalogue {self.path}: cannot create ({exc})") from None
        finally:
            for p in (tmp, Path(f"{tmp}-wal"), Path(f"{tmp}-shm")):
                p.unlink(missing_ok=True)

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
            if version == 0 and db.execute("SELECT COUNT(*) FROM sqlite_master").fetchone()[0]:
                raise CatalogError(f"catalogue {self.path} is a SQLite database of something else (tables "
                                   "but no catalogue schema); give another --catalog FILE")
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
                row["outcome"] = r.get("outcome") or "complete"   # a record without one: a scored run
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

    def forget_logs(self, paths: list[str], why: str) -> int:
        """Runs whose log files at `paths` were deleted: log path cleared, integrity "deleted: WHY"."""
        def write(db):
            n = 0
            for p in paths:
                n += db.execute("UPDATE runs SET log_path = NULL, log_size = NULL, integrity = ? "
                                "WHERE log_path = ?", (f"deleted: {why}", p)).rowcount
            return n
        return self._write(write)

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

    def point_keys(self, *, complete: bool = False) -> set[str]:
        """The sweep points catalogued (`complete`: only those whose run completed)."""
        q = "SELECT point_key FROM runs WHERE point_key IS NOT NULL"
        return {r[0] for r in self.db.execute(q + (" AND outcome = 'complete'" if complete else ""))}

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

    def known(self, what: str) -> list[str]:
        """What the catalogue's runs hold, for filters and their error messages: "experiment",
        "sweep", "tag" (tag keys), "param" (experiment parameter names), "point" (sweep point keys)."""
        each = "SELECT DISTINCT j.key FROM runs, json_each(runs.{0}) j WHERE json_valid({0})"
        q = {"experiment": "SELECT DISTINCT experiment FROM runs",
             "sweep": "SELECT DISTINCT sweep FROM runs WHERE sweep IS NOT NULL",
             "tag": "SELECT DISTINCT key FROM tags",
             "param": each.format("params"), "point": each.format("point")}[what]
        return sorted(str(r[0]) for r in self.db.execute(q) if r[0] is not None)

    def query(self, *, experiment: str | None = None, since: str | None = None, where=(),
              verdict: str | None = None, sweep: str | None = None, measurements: bool = True) -> list[dict]:
        """Runs matching every filter, oldest first. `where`: "KEY=VALUE" items (see `where_clause`).
        A filter naming nothing the catalogue or the bench knows (a typo) is a ConfigError listing
        the valid names, never an empty answer."""
        sql, args = ["SELECT * FROM runs WHERE 1"], []
        if experiment:
            from bench import experiments as registry

            names = set(registry.names()) | set(self.known("experiment"))
            if experiment not in names:
                raise ConfigError(f"--experiment {experiment!r}: no such experiment (known: "
                                  f"{', '.join(sorted(names))})")
            sql.append("AND experiment = ?")
            args.append(experiment)
        if since:
            sql.append("AND started_utc >= ?")
            args.append(normalise_since(since))
        if verdict:
            if verdict not in VERDICTS:
                raise ConfigError(f"--verdict {verdict!r}: expected one of {', '.join(VERDICTS)}")
            sql.append("AND verdict = ?")
            args.append(verdict)
        if sweep:
            sweeps = self.known("sweep")
            if sweep not in sweeps:
                raise ConfigError(f"--sweep {sweep!r}: no such sweep in {self.path} (sweeps: "
                                  f"{', '.join(sweeps) or 'none'})")
            sql.append("AND sweep = ?")
            args.append(sweep)
        for item in where:
            clause, values = self.where_clause(str(item))
            sql.append(clause)
            args.extend(values)
        sql.append("ORDER BY started_utc, uid")
        return [self._row(r, measurements) for r in self.db.execute(" ".join(sql), args)]

    def where_clause(self, item: str) -> tuple[str, list]:
        """One `--where KEY=VALUE`: KEY is a run column (the names `bench runs export` writes:
        experiment, operator, verdict or run_verdict, outcome, ...), ``param.NAME`` (an experiment
        parameter), ``point.NAME`` / ``plant.NAME`` (a sweep point's value), ``tag.NAME``, or a
        bare tag name. Anything else is an error listing what is valid."""
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--where {item!r}: expected KEY=VALUE ({self._where_help()})")
        col = WHERE_ALIASES.get(key, key)
        if col in WHERE_COLUMNS:
            if col == "sim":
                value = str(int(value.lower() in ("1", "true", "yes")))
            return f"AND CAST({col} AS TEXT) = ?", [value]
        prefix, _, name = key.partition(".")
        if prefix == "param" and name:
            self._must_know("param", name, key)
            return "AND CAST(json_extract(params, ?) AS TEXT) = ?", ["$." + json.dumps(name), value]
        if prefix in ("point", "plant") and name:
            point_key = name if prefix == "point" else key   # point.plant.mu = plant.mu
            self._must_know("point", point_key, key)
            return "AND CAST(json_extract(point, ?) AS TEXT) = ?", ["$." + json.dumps(point_key), value]
        tag = name if prefix == "tag" and name else key
        if prefix == "tag" or tag in self.known("tag"):
            self._must_know("tag", tag, key)
            return ("AND EXISTS (SELECT 1 FROM tags t WHERE t.uid = runs.uid AND t.key = ? AND t.value = ?)",
                    [tag, value])
        raise ConfigError(f"--where {item!r}: unknown key {key!r} ({self._where_help()})")

    def _must_know(self, what: str, name: str, key: str) -> None:
        known = self.known(what)
        if name not in known:
            label = {"param": "experiment parameter", "point": "sweep point value", "tag": "tag"}[what]
            raise ConfigError(f"--where {key}=...: no catalogued run has the {label} {name!r} "
                              f"(known: {', '.join(known) or 'none'})")

    def _where_help(self) -> str:
        tags = self.known("tag")
        return ("a run column: " + ", ".join(sorted(WHERE_COLUMNS | set(WHERE_ALIASES)))
                + "; or param.NAME, point.NAME (plant.NAME), tag.NAME"
                + (f"; tags in this catalogue: {', '.join(tags)}" if tags else ""))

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
