"""Catalogue records: one plain dict per run, built from a closed log (its metadata is the source of
truth) and the run's scores. Tasks on workers return these, so nothing but JSON types crosses."""

from __future__ import annotations

import hashlib
import json
import uuid
from pathlib import Path

from bench.record.identity import identity_of, now_utc

#: namespace of the uids given to logs recorded before run identities existed
LEGACY_NAMESPACE = uuid.UUID("6f1d3c9e-2b1a-4c55-9a43-0c1d2e3f4a5b")


def legacy_uid(path: Path) -> str:
    """A stable uid for a log without an identity record (from its bytes, so a move keeps it)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        h.update(f.read(1 << 20))
    h.update(str(path.stat().st_size).encode())
    return str(uuid.uuid5(LEGACY_NAMESPACE, h.hexdigest()))


def record_from(log, scores: dict, *, override: dict | None = None) -> dict:
    """The catalogue record of an open log and its scores (`Scores.as_dict()`)."""
    path = Path(log.path).resolve()
    md = log.metadata
    ident = identity_of(md)
    exp = md.get("experiment") if isinstance(md.get("experiment"), dict) else {}
    run = md.get("run") if isinstance(md.get("run"), dict) else {}
    sweep: dict = ident["sweep"] if isinstance(ident.get("sweep"), dict) else {}
    uid = ident.get("uid") or legacy_uid(path)
    sim = ident.get("sim", run.get("sim"))
    return json.loads(json.dumps({
        "uid": uid,
        "experiment": scores.get("experiment") or exp.get("name"),
        "started_utc": ident.get("start_utc") or (md.get("recording") or {}).get("created_utc"),
        "ended_utc": ident.get("end_utc"),
        "operator": ident.get("operator"), "specimen": ident.get("specimen"), "station": ident.get("station"),
        "seed": ident.get("seed", run.get("seed") if sim else None), "sim": sim,
        "git_commit": ident.get("git_commit") or (md.get("software") or {}).get("git_commit"),
        "source": ident.get("source") or "run",
        "sweep": sweep.get("name"), "point_key": sweep.get("key"), "point": sweep.get("point"),
        "params": exp.get("params", {}),
        "identity": ident or None,
        "tags": ident.get("tags") or {},
        "verdict": scores.get("verdict"),
        "measurements": [{k: m.get(k) for k in ("name", "value", "unit", "verdict", "limit")}
                         for m in scores.get("measurements", [])],
        "fits": scores.get("fits") or {}, "truth": scores.get("truth") or {},
        "log_path": str(path), "log_size": path.stat().st_size,
        "integrity": "complete" if log.complete else (log.problem or "incomplete"),
        "score_params": override or None,
        "scored_utc": now_utc(),
    }, default=str, allow_nan=False))


def record_of_log(path, scores: dict | None = None, *, override: dict | None = None, experiment=None) -> dict:
    """Open `path`, score it unless `scores` are given (the experiment's analysis of the log alone),
    and return its record."""
    from bench.analysis.replaying import experiment_of_log
    from bench.record import open_log

    log = open_log(path)
    try:
        if scores is None:
            scores = experiment_of_log(log, experiment).score(log, params_override=override).as_dict()
        return record_from(log, scores, override=override)
    finally:
        close = getattr(log, "close", None)
        if close:
            close()
