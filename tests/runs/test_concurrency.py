"""Four processes writing to one catalogue at once lose nothing (SQLite WAL + transactions)."""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
from pathlib import Path

import bench
from bench.campaigns.catalog import Catalog

N = 25

#: one writer process: N runs, each through a new connection (the worst case for locking)
WRITER = """
import sys, time
from bench.campaigns.catalog import Catalog
path, w, n, go = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
import os
while not os.path.exists(go):
    time.sleep(0.005)
for i in range(n):
    uid = f"{w:02d}-{i:04d}-0000-0000-000000000000"
    rec = {"uid": uid, "experiment": "spring-calibration", "started_utc": f"2026-01-01T00:00:{i:02d}.000Z",
           "operator": f"w{w}", "seed": i, "sim": True, "verdict": "pass", "params": {"i": i},
           "tags": {"writer": str(w)},
           "measurements": [{"name": f"m{k}", "value": w * 1000 + i + k / 10, "unit": "N",
                             "verdict": "info", "limit": None} for k in range(5)],
           "log_path": f"/nowhere/{uid}.mcap", "log_size": 1, "integrity": "complete"}
    with Catalog(path) as cat:
        cat.add(rec)
"""


def test_four_processes_writing_at_once_lose_nothing(tmp_path):
    path = tmp_path / "cat.sqlite"
    go = tmp_path / "go"
    root = str(Path(bench.__file__).resolve().parent.parent)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}
    procs = [subprocess.Popen([sys.executable, "-c", WRITER, str(path), str(w), str(N), str(go)], env=env)
             for w in range(4)]
    go.touch()   # all four start writing together
    for p in procs:
        assert p.wait(120) == 0
    with Catalog(path) as cat:
        assert cat.count() == 4 * N
        assert cat.db.execute("SELECT COUNT(*) FROM measurements").fetchone()[0] == 4 * N * 5
        assert cat.db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        for w in range(4):
            runs = cat.query(where=[f"writer={w}"])
            assert [r["seed"] for r in runs] == list(range(N))
            assert runs[3]["measurements"][2]["value"] == w * 1000 + 3 + 0.2
    assert sqlite3.connect(path).execute("PRAGMA journal_mode").fetchone()[0] == "wal"
