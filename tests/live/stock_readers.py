"""A bench log read by the stock readers a user opens it with (imported by tests, not collected).

`read_stock(path)` runs tests/live/node/read_mcap.mjs: @mcap/core (the TypeScript MCAP library of
Foxglove and Lichtblick: indexed and streamed reads, CRCs checked), @mcap/support (zstd/lz4, protobuf
schemas as the viewers load them) and ajv (each JSON message against its channel's jsonschema).
`assert_stock_reads(path)` checks that what it reads is what the official Python reader reads:
every message, byte for byte, per topic, every message decoded and valid, the same metadata and
attachments.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
from collections import defaultdict
from pathlib import Path

import pytest
from mcap.reader import make_reader

NODE_DIR = Path(__file__).resolve().parent / "node"


def read_stock(path: Path, timeout_s: float = 120) -> dict:
    """What the stock TypeScript MCAP stack reads from `path` (skips when Node is not installed)."""
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed: the stock MCAP reader (@mcap/core) cannot run")
    if not (NODE_DIR / "node_modules" / "@mcap" / "core").is_dir():
        pytest.fail("the stock MCAP readers are not installed: run `make test` (or "
                    "`npm ci --prefix tests/live/node`)")
    r = subprocess.run([node, str(NODE_DIR / "read_mcap.mjs"), str(path)], cwd=NODE_DIR, capture_output=True,
                       text=True, timeout=timeout_s)
    assert r.returncode == 0, f"@mcap/core could not read {path}: {r.stderr[-3000:]}"
    return json.loads(r.stdout)


def read_official(path: Path) -> dict:
    """Per topic (count, sha1 of the payloads in log-time order), metadata and attachment names, as the
    official Python reader (`mcap`) sees them."""
    hashes: dict[str, object] = defaultdict(hashlib.sha1)
    counts: dict[str, int] = defaultdict(int)
    with open(path, "rb") as f:
        reader = make_reader(f)
        for _, channel, message in reader.iter_messages(log_time_order=True):
            hashes[channel.topic].update(message.data)  # type: ignore[attr-defined]
            counts[channel.topic] += 1
        metadata = [m.name for m in reader.iter_metadata()]
        attachments = [a.name for a in reader.iter_attachments()]
    return {"topics": {t: (counts[t], hashes[t].hexdigest()) for t in counts},  # type: ignore[attr-defined]
            "metadata": metadata, "attachments": attachments}


def assert_stock_reads(path: Path) -> dict:
    """The stock readers read `path` whole and as the official reader does; returns their report."""
    stock = read_stock(path)
    official = read_official(path)
    total = sum(n for n, _ in official["topics"].values())
    assert stock["statistics"] is not None and int(stock["statistics"]["messageCount"]) == total
    assert stock["streamed"] == total and stock["streamDone"], (stock["streamed"], total)
    got = {t: (v["count"], v["sha1"]) for t, v in stock["topics"].items()}
    assert got == official["topics"]
    bad = {t: (v["decodeErrors"], v["invalid"], v["firstError"]) for t, v in stock["topics"].items()
           if v["decodeErrors"] or v["invalid"]}
    assert not bad, bad
    assert stock["metadata"] == official["metadata"] and stock["attachments"] == official["attachments"]
    return stock
