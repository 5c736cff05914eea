"""Two questions about a log, answered in the same words by every command (`bench info`, `replay`,
`runs`, the catalogue): is the *file* whole (integrity), and how did the *run* end (outcome)?

* integrity — ``intact`` (every record and chunk is there and checks), ``truncated: ...`` (the file
  stops early: a crash or a full disk), ``corrupt: ...`` (damaged bytes; what and where). The file's
  state, whatever the run did: an aborted run's log closed cleanly is *intact*.
* outcome — from the run's own events on ``/events`` (written by the engine):

  ============== =====================================================================
  complete        the plan ran to its end (``run_end``)
  aborted         stopped by the operator (SIGINT / SIGTERM) or by an error of the bench
  safety stop     a safety fault stopped the motion (trip, overload, silent device...)
  failed to start the run ended before its first step (a device that never answered, a
                  fault during the start-up)
  unfinished      the log ends before the run did (no end event: the process died)
  unknown         the log's events are damaged: how the run ended cannot be read
  ============== =====================================================================

Only a *complete* run is scored; the others are catalogued with their outcome and no verdict.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

#: "ConfigError: " and the like at the start of a recorded message: said in words, not class names
_CLASS_PREFIX = re.compile(r"^(?:[A-Z][A-Za-z]*(?:Error|Fault|Exception)): ")

INTACT = "intact"
COMPLETE, ABORTED, SAFETY_STOP, FAILED_TO_START, UNFINISHED, UNKNOWN = (
    "complete", "aborted", "safety stop", "failed to start", "unfinished", "unknown")
#: every outcome word, in the order of the table above
OUTCOMES = (COMPLETE, ABORTED, SAFETY_STOP, FAILED_TO_START, UNFINISHED, UNKNOWN)
#: the file's integrity words (the first word of `integrity()`)
INTEGRITY_WORDS = (INTACT, "truncated", "corrupt")


@dataclass(frozen=True)
class Outcome:
    """How a run ended: `word` (one of OUTCOMES) and `detail` (what, where; "" when complete)."""

    word: str
    detail: str = ""

    @property
    def complete(self) -> bool:
        return self.word == COMPLETE

    def text(self) -> str:
        return f"{self.word}: {self.detail}" if self.detail else self.word

    def as_dict(self) -> dict:
        return {"outcome": self.word, "detail": self.detail}


def integrity(log) -> str:
    """`intact`, or the reader's first problem (``truncated: ...`` / ``corrupt: ...``)."""
    if getattr(log, "complete", True):
        return INTACT
    problems = list(getattr(log, "problems", None) or [])
    return problems[0] if problems else (getattr(log, "problem", None) or "truncated")


def verify_log(log) -> list[str]:
    """Check every chunk of the log (every part of a split recording: decompression, CRCs, the data
    section's CRC, that every chunk is indexed once); what is corrupt. Marks the log not complete."""
    found = []
    for part in getattr(log, "parts", [log]):
        found += part.verify()
    if found and hasattr(log, "parts"):
        log.complete = False
        log.problems.insert(0, "corrupt: " + "; ".join(found[:5]))
        log.problem = "; ".join(log.problems)
    return found


def outcome_of_events(events: list[dict]) -> Outcome:
    """The outcome told by a run's events (the payloads of /events, in order)."""
    kinds = [e.get("kind") for e in events]
    if "run_end" in kinds:
        return Outcome(COMPLETE)
    started = any(k == "step" for k in kinds)
    for e in reversed(events):
        kind = e.get("kind")
        fields = e.get("fields") if isinstance(e.get("fields"), dict) else e
        if kind == "run_aborted":
            why = fields.get("reason") or "by the operator"
            steps = fields.get("steps")
            at = f" after {steps} step(s)" if isinstance(steps, int) else ""
            return Outcome(ABORTED, f"{why}{at}")
        if kind == "run_faulted":
            msg = _CLASS_PREFIX.sub("", str(fields.get("message") or fields.get("fault_kind") or "fault"))
            if not started:
                return Outcome(FAILED_TO_START, msg)
            if fields.get("fault_kind") == "error":
                return Outcome(ABORTED, f"error: {msg}")
            return Outcome(SAFETY_STOP, msg)
    if "run_start" not in kinds or not started:
        return Outcome(FAILED_TO_START if "run_start" in kinds else UNFINISHED,
                       "the log ends before the first step" if "run_start" in kinds
                       else "the log has no run_start event")
    return Outcome(UNFINISHED, "the log ends before the run did (no end event: the process stopped)")


def run_outcome(log) -> Outcome | None:
    """The outcome of the run recorded in `log` (an open LogReader); None for a log that is not
    a `bench run` log (no experiment metadata, e.g. `bench import`)."""
    md = getattr(log, "metadata", {}) or {}
    if not isinstance(md.get("experiment"), dict):
        return None
    from bench.record.messages import EVENTS_TOPIC
    from common.errors import BenchError

    events = []
    try:
        for m in log.messages([EVENTS_TOPIC]):
            try:
                d = m.data
            except BenchError:  # an undecodable event says nothing about the outcome
                continue
            if isinstance(d, dict):
                events.append(d)
    except BenchError as exc:   # a damaged chunk: what was read may not be the end of the story
        found = outcome_of_events(events)
        if found.complete:
            return found
        return Outcome(UNKNOWN, f"the events cannot all be read ({exc})")
    return outcome_of_events(events)
