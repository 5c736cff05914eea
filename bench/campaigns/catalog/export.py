"""`bench runs export`: one row per measurement (run columns, parameters, tags, the measurement),
as CSV (stdlib) or Parquet (pyarrow, an optional extra)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from common.errors import ConfigError
from common.files import atomic_write

RUN_FIELDS = ("uid", "experiment", "started_utc", "ended_utc", "operator", "specimen", "station", "seed",
              "sim", "git_commit", "source", "sweep", "run_verdict", "outcome", "outcome_detail", "log_path",
              "log_size", "integrity")
MEASUREMENT_FIELDS = ("measurement", "value", "unit", "verdict", "limit")


def export_rows(runs: list[dict]) -> tuple[list[str], list[dict]]:
    """(columns, rows), one row per measurement (a run without any: one row): RUN_FIELDS, param.K
    (experiment parameters), point.K (a sweep point's values, e.g. point.plant.mu), tag.K, then
    MEASUREMENT_FIELDS."""
    params = sorted({k for r in runs for k in (r.get("params") or {})})
    points = sorted({k for r in runs for k in (r.get("point") or {})})
    tags = sorted({k for r in runs for k in (r.get("tags") or {})})
    cols = [*RUN_FIELDS, *(f"param.{k}" for k in params), *(f"point.{k}" for k in points),
            *(f"tag.{k}" for k in tags), *MEASUREMENT_FIELDS]
    rows = []
    for r in runs:
        base = {f: r.get(f) for f in RUN_FIELDS}
        base["run_verdict"] = r.get("verdict")
        for k in params:
            v = (r.get("params") or {}).get(k)
            base[f"param.{k}"] = json.dumps(v) if isinstance(v, (list, dict)) else v
        for k in points:
            base[f"point.{k}"] = (r.get("point") or {}).get(k)
        for k in tags:
            base[f"tag.{k}"] = (r.get("tags") or {}).get(k)
        for m in r.get("measurements", []):
            rows.append({**base, "measurement": m["name"], "value": m["value"], "unit": m["unit"],
                         "verdict": m["verdict"],
                         "limit": None if m.get("limit") is None else json.dumps(m["limit"], sort_keys=True)})
        if not r.get("measurements"):   # a run that did not complete: one row, its outcome, no values
            rows.append({**base, **dict.fromkeys(MEASUREMENT_FIELDS)})
    return cols, rows


def write_csv(path: str | Path, runs: list[dict]) -> int:
    cols, rows = export_rows(runs)
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(p) as tmp, open(tmp, "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)
    return len(rows)


def write_parquet(path: str | Path, runs: list[dict]) -> int:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ConfigError("--parquet needs the optional extra pyarrow (pip install pyarrow), which is not "
                          "installed; use --csv FILE (pandas.read_csv reads it)") from None
    cols, rows = export_rows(runs)
    table = pa.Table.from_pylist(rows, schema=None) if rows else pa.table({c: [] for c in cols})
    with atomic_write(Path(path)) as tmp:
        pq.write_table(table.select(cols) if rows else table, str(tmp))
    return len(rows)
