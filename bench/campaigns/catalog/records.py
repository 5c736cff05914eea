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


def record_from(log, scores: dict | None, *, override: dict | None = None, outcome=None) -> dict:
    """The catalogue record of an open log and its scores (`Scores.as_dict()`; None for a run that
    did not complete: catalogued with its outcome and no verdict). `outcome`: the run's
    `bench.record.outcome.Outcome` (read from the log when not given)."""
    from bench.record.outcome import COMPLETE, integrity, run_outcome

    path = Path(log.path).resolve()
    if outcome is None:
        outcome = run_outcome(log)
    scores = scores or {}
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
        "fits": scores.get("fits") or {}, "truth": scores.get("truth") or md.get("truth") or {},
        "log_path": str(path), "log_size": path.stat().st_size,
        "integrity": integrity(log),
        "outcome": outcome.word if outcome is not None else COMPLETE,
        "outcome_detail": outcome.detail if outcome is not None else "",
        "score_params": override or None,
        "scored_utc": now_utc(),
    }, default=str, allow_nan=False))


def record_of_log(path, scores: dict | None = None, *, override: dict | None = None, experiment=None) -> dict:
    """Open `path`, score it unless `scores` are given (the experiment's analysis of the log alone),
    and return its record. A run that did not complete (aborted, safety stop, failed to start,
    unfinished) is not scored: its record has its outcome and no verdict."""
    from bench.analysis.replaying import experiment_of_log
    from bench.record import open_log
    from bench.record.outcome import run_outcome

    log = open_log(path)
    try:
        exp = experiment_of_log(log, experiment)   # not a run's log: a clear error
        outcome = run_outcome(log)
        if scores is None and outcome is not None and outcome.complete:
            scores = exp.score(log, params_override=override).as_dict()
        return record_from(log, scores if outcome is None or outcome.complete else None,
                           override=override, outcome=outcome)
    finally:
        close = getattr(log, "close", None)
        if close:
            close()
