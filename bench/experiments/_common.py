"""What every experiment's analysis reads from a closed log, and shared plan pieces.

`RunLog(log)` collects, in log order, the engine's ``/capture`` and ``/markers``
messages and ``/events``, plus the metadata (experiment parameters, model
parameter sets, plant truth). A derived log with the operator's corrections
(`bench vision correct`) is read from ``/markers/corrected`` instead of the raw
``/markers`` (`RunLog.markers_topic`, `RunLog.corrections`). Analyses use only this — never the rig — so a
live run and `bench replay` compute the same numbers from the same messages.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import numpy as np

from bench.record import legacy
from bench.record.messages import (
    CORRECTED_MARKERS_TOPIC,
    EVENTS_TOPIC,
    TRUTH_TOPIC,
    CaptureMessage,
    MarkersMessage,
)
from bench.record.outcome import outcome_of_events
from common.errors import ConfigError, RecordingError


@dataclass
class CaptureRec:
    t_s: float
    label: str
    tags: dict
    t: np.ndarray
    values: dict[str, np.ndarray]
    mean: dict[str, float]
    std: dict[str, float]

    def median(self, signal: str, middle: float = 1.0) -> float:
        """Median of the central fraction `middle` of the samples."""
        v = self.values[signal]
        n = len(v)
        k = int(round(n * (1 - middle) / 2))
        part = v[k:n - k] if n - 2 * k > 0 else v
        return float(np.median(part))


@dataclass
class MarkersRec:
    t_s: float
    label: str
    tags: dict
    plane_mm: np.ndarray
    robot_mm: np.ndarray
    rejected: int
    frame_t_s: float = float("nan")  # the camera frame's time (its /camera/image message)


class RunLog:
    """The experiment-relevant content of a closed log."""

    def __init__(self, log, params_override: dict | None = None, *, experiment=None):
        self.log = log
        md = log.metadata
        if "experiment" not in md:
            raise RecordingError(f"{getattr(log, 'path', 'log')}: no 'experiment' metadata — not a run "
                                 "recorded by `bench run`")
        self.experiment = md["experiment"]
        self.name = self.experiment["name"]
        # a log of an older version reads with today's names (bench/record/legacy.py)
        recorded = legacy.upgrade_params(self.name, dict(self.experiment.get("params", {})))
        #: the run's parameters: typed by the experiment's schema when it is given
        self.params: Any = recorded
        renames = legacy.signal_renames(md)
        self.truth = legacy.upgrade_truth(dict(md.get("truth") or {}), md)
        self.model_params_raw = legacy.upgrade_model_params(copy.deepcopy(md.get("model_params") or {}))
        self.rig = md.get("rig", {})
        self.override = params_override or {}
        self.captures: list[CaptureRec] = []
        self.markers: list[MarkersRec] = []
        self.events: list[dict] = []
        self.truth_updates: list[dict] = []
        corrected = CORRECTED_MARKERS_TOPIC in getattr(log, "topics", {})
        #: where the markers come from: the raw detections, or the operator-corrected derived topic
        self.markers_topic = CORRECTED_MARKERS_TOPIC if corrected else MarkersMessage.TOPIC
        self.corrections = dict(md.get("corrections") or {}) if corrected else {}
        for m in log.messages([CaptureMessage.TOPIC, self.markers_topic, EVENTS_TOPIC, TRUTH_TOPIC]):
            d = m.data
            if m.topic == CaptureMessage.TOPIC:
                c = CaptureMessage.from_json(d)
                self.captures.append(CaptureRec(
                    m.t_s, c.label, c.tags, np.asarray(c.t_s, float),
                    {renames.get(k, k): np.asarray([np.nan if x is None else x for x in v], float)
                     for k, v in c.values.items()},
                    {renames.get(k, k): (np.nan if v is None else v) for k, v in c.mean.items()},
                    {renames.get(k, k): (np.nan if v is None else v) for k, v in c.std.items()}))
            elif m.topic == self.markers_topic:
                mk = MarkersMessage.from_json(d)
                self.markers.append(MarkersRec(m.t_s, mk.label, mk.tags, mk.plane_array(), mk.robot_array(),
                                               mk.rejected, mk.frame_t_s))
            elif m.topic == EVENTS_TOPIC:
                self.events.append(dict(d, t_s=m.t_s))
            else:
                self.truth_updates.append(d)
        mounts = [u for u in self.truth_updates if "label" not in u]   # the truth after a mount
        if mounts and not self.truth:
            self.truth = legacy.upgrade_truth(dict(mounts[-1].get("truth", {})), md)
        self.complete = bool(getattr(log, "complete", True))
        self.faulted = any(e.get("kind") in ("run_faulted", "run_aborted") for e in self.events)
        outcome = outcome_of_events(self.events)
        if not outcome.complete:
            from bench.record.outcome import integrity

            state = integrity(log)
            damaged = "" if state == "intact" else f"; the file is {state}"
            raise RecordingError(f"{getattr(log, 'path', 'log')}: not scored: the run did not complete "
                                 f"(outcome: {outcome.text()}){damaged}")
        if experiment is not None:
            try:
                self.params = experiment.build_params(recorded, where="the log's recorded parameters")
            except ConfigError as exc:
                raise RecordingError(f"{getattr(log, 'path', 'log')}: {exc} (a log of another version of "
                                     "the experiment?)") from None

    @classmethod
    def from_records(cls, experiment, params: dict, truth: dict, model_params: dict,
                     captures: list[CaptureRec], markers: list[MarkersRec], events: list[dict]) -> RunLog:
        """A RunLog of records made without a log (`bench.campaigns.plant_only`: an experiment's plan
        run on a plant alone), typed by `experiment`'s schema like a log's."""
        run = cls.__new__(cls)
        run.log = None
        run.experiment = {"name": experiment.name, "params": dict(params)}
        run.name = experiment.name
        run.params = experiment.build_params(params, where="the plant-only run's parameters")
        run.truth = dict(truth)
        run.model_params_raw = copy.deepcopy(model_params)
        run.rig = {}
        run.override = {}
        run.captures, run.markers, run.events = list(captures), list(markers), list(events)
        run.truth_updates = []
        run.complete, run.faulted = True, False
        return run

    def truth_snapshots(self, label: str | None = None, **tags) -> list[dict]:
        """The truth the plan asked the backend for (`RecordTruth`) with this label and these tags,
        in log order ([] on a backend that knows none, e.g. a real bench)."""
        return [u.get("truth") or {} for u in self.truth_updates if "label" in u
                and (label is None or u["label"] == label)
                and all((u.get("tags") or {}).get(k) == v for k, v in tags.items())]

    def tare_stderr_n(self, sensor: str) -> float | None:
        """The standard error of the last tare of `sensor` (its ``tare`` event, N), None when the
        log records none (a log of an older version, or a sensor that does not give it)."""
        u = [e.get("stderr_n") for e in self.events if e.get("kind") == "tare" and e.get("sensor") == sensor]
        return float(u[-1]) if u and isinstance(u[-1], int | float) else None

    def captures_with(self, label: str | None = None, **tags) -> list[CaptureRec]:
        return _select(self.captures, label, tags)

    def markers_with(self, label: str | None = None, **tags) -> list[MarkersRec]:
        return _select(self.markers, label, tags)

    def plant_truth(self, key: str) -> float | None:
        """The simulated plant's recorded truth `key` (None: not a simulated run, or not a number)."""
        v = (self.truth.get("plant") or {}).get(key)
        return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else None

    def model_params(self, name: str) -> dict:
        """The recorded parameter set `name` (e.g. "gccr"), with --params overrides merged in."""
        raw = copy.deepcopy(self.model_params_raw.get(name))
        if raw is None:
            raise RecordingError(f"the log has no model parameter set {name!r} in its metadata")
        over = self.override.get(name, {})
        for k, v in over.items():
            if k not in raw:
                raise ConfigError(f"--params: [{name}] has no key {k!r} (known: {', '.join(sorted(raw))})")
            raw[k] = v
        return raw


def _select(recs: list, label: str | None, tags: dict) -> list:
    """The records with this label (None: any) whose tags include every one of `tags`."""
    return [r for r in recs if (label is None or r.label == label)
            and all(r.tags.get(k) == v for k, v in tags.items())]


def truth_value(truth: dict, *keys: str, default: Any = None) -> Any:
    """First of `keys` found in `truth` (searching nested dicts too). Kept for experiment files
    written against it (bench.api); the project's analyses read `RunLog.plant_truth(key)`, the
    plant's own field."""
    for k in keys:
        if k in truth:
            return truth[k]
    for v in truth.values():
        if isinstance(v, dict):
            r = truth_value(v, *keys, default=None)
            if r is not None:
                return r
    return default


def linear_fit(x, y) -> dict:
    """Least-squares line y = a x + b with standard errors and R² (scipy.stats.linregress)."""
    from scipy import stats

    x = np.asarray(x, float)
    y = np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if len(x) < 3 or np.ptp(x) == 0:
        return {"slope": np.nan, "intercept": np.nan, "slope_stderr": np.nan, "intercept_stderr": np.nan,
                "r2": np.nan, "n": int(len(x))}
    r = stats.linregress(x, y)
    return {"slope": float(r.slope), "intercept": float(r.intercept), "slope_stderr": float(r.stderr),
            "intercept_stderr": float(r.intercept_stderr), "r2": float(r.rvalue ** 2), "n": int(len(x))}


def rel_error_pct(value: float, reference: float) -> float:
    if reference is None or not np.isfinite(reference) or reference == 0:
        return float("nan")
    return float(abs(value - reference) / abs(reference) * 100.0)


def nan_to_big(r, big: float = 1e3) -> np.ndarray:
    """Residuals with NaN/inf replaced by `big` (a model that cannot be evaluated is far off)."""
    r = np.asarray(r, float)
    return np.where(np.isfinite(r), r, big)
