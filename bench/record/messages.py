"""The bench's own recorded messages, one typed definition each: writer, readers and JSON schema.

| class | topic / record | schema | writer | readers |
|---|---|---|---|---|
| `MarkersMessage` | `/markers` | `bench.MarkerMeasurement` | engine | experiments, vision_log |
| `CaptureMessage` | `/capture` | `bench.Capture` | engine | experiments |
| `EventMessage` | `/events` | `bench.Event` | engine, recorder | experiments, reports |
| `ExperimentInfo` | metadata `experiment` | - | runner | replay, experiments |
| `RunInfo` | metadata `run` | - | runner | reports |

``to_json()`` is the exact payload written (key order included: logs of a seed stay
identical); ``from_json(d)`` reads what any version of the bench wrote (fields added
later are optional, with the default the older logs imply). ``json_schema()`` is the
JSON Schema registered for the topic in the MCAP file (`bench.record.topics.SCHEMAS`).
Values are made JSON-able by `common.jsonsafe.json_safe` (numpy → Python, NaN/inf → null).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from common.jsonsafe import json_safe

__all__ = ["CaptureMessage", "EventMessage", "ExperimentInfo", "MarkersMessage", "RunInfo"]

#: the bench's own topics that several modules write or read (one spelling each)
MARKERS_TOPIC = "/markers"
#: the markers with the operator's corrections applied (a derived log, `bench vision correct`)
CORRECTED_MARKERS_TOPIC = "/markers/corrected"
CAPTURE_TOPIC = "/capture"
EVENTS_TOPIC = "/events"
TRUTH_TOPIC = "/truth"
CAMERA_IMAGE_TOPIC = "/camera/image"

_T = {"type": "number", "description": "time of the sample, seconds (bench clock, epoch-like)"}


def _number(v: Any) -> float | None:
    """A recorded number read back: a float, None for anything else (absent, null, a string)."""
    return json_safe(float(v)) if isinstance(v, int | float) and not isinstance(v, bool) else None


def _schema(cls: type, title: str, description: str, required: tuple[str, ...] = ()) -> dict:
    """JSON Schema of a message dataclass, from each field's ``metadata["schema"]``."""
    props = {f.name: dict(f.metadata.get("schema", {})) for f in dataclasses.fields(cls)}
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "description": description,
        "type": "object",
        "properties": props,
        "required": list(required),
        "additionalProperties": True,
    }


def _f(schema: dict, **kw: Any) -> Any:
    return field(metadata={"schema": schema}, **kw)


@dataclass(frozen=True)
class MarkersMessage:
    """Markers measured in one camera frame (the engine's CaptureImage step)."""

    TOPIC: ClassVar[str] = MARKERS_TOPIC
    SCHEMA: ClassVar[str] = "bench.MarkerMeasurement"

    label: str = _f({"type": "string"})
    tags: dict[str, Any] = _f({"type": "object", "description": "the step's tags"})
    frame_t_s: float = _f(_T)
    plane_mm: list[list[float]] = _f({"type": "array", "description": "[[x_mm, y_mm], ...] plane frame"})
    robot_mm: list[list[float]] = _f({"type": "array", "description": "[[x_mm, y_mm], ...] robot frame"})
    rejected: int = _f({"type": "integer", "description": "rejected blobs"})
    #: the measurement plane's offset toward the camera used for this frame (absent in older logs)
    plane_offset_mm: float | None = _f({"type": "number"}, default=None)

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {"label": self.label, "tags": dict(self.tags), "frame_t_s": self.frame_t_s,
                             "plane_mm": self.plane_mm, "robot_mm": self.robot_mm,
                             "rejected": int(self.rejected)}
        if self.plane_offset_mm is not None:
            d["plane_offset_mm"] = float(self.plane_offset_mm)
        return d

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> MarkersMessage:
        return cls(label=d.get("label", ""), tags=dict(d.get("tags", {})),
                   frame_t_s=d.get("frame_t_s", math.nan), plane_mm=list(d.get("plane_mm") or []),
                   robot_mm=list(d.get("robot_mm") or []), rejected=int(d.get("rejected", 0)),
                   plane_offset_mm=_number(d.get("plane_offset_mm")))

    def plane_array(self) -> np.ndarray:
        """plane_mm as an (N, 2) float array."""
        return np.asarray(self.plane_mm or np.zeros((0, 2)), float).reshape(-1, 2)

    def robot_array(self) -> np.ndarray:
        """robot_mm as an (N, 2) float array."""
        return np.asarray(self.robot_mm or np.zeros((0, 2)), float).reshape(-1, 2)

    @classmethod
    def json_schema(cls) -> dict:
        return _schema(cls, cls.SCHEMA, "Markers measured in one camera frame: plane_mm [[x_mm, y_mm], ...] "
                       "(plane frame), robot_mm (robot frame), rejected blob count, plane_offset_mm (the "
                       "measurement plane's offset toward the camera used for this frame; absent in older "
                       "logs).")


@dataclass(frozen=True)
class CaptureMessage:
    """A capture step: every signal sampled over the step, with its mean and standard deviation."""

    TOPIC: ClassVar[str] = CAPTURE_TOPIC
    SCHEMA: ClassVar[str] = "bench.Capture"

    label: str = _f({"type": "string"})
    tags: dict[str, Any] = _f({"type": "object", "description": "the step's tags"})
    signals: list[str] = _f({"type": "array", "description": "signal names (units in the names)"})
    t_s: list[float] = _f({"type": "array", "description": "sample times, s (bench clock)"})
    values: dict[str, list[Any]] = _f({"type": "object", "description": "signal -> samples"})
    mean: dict[str, Any] = _f({"type": "object", "description": "signal -> mean"})
    std: dict[str, Any] = _f({"type": "object", "description": "signal -> standard deviation"})

    def to_json(self) -> dict[str, Any]:
        return {"label": self.label, "tags": dict(self.tags), "signals": list(self.signals), "t_s": self.t_s,
                "values": self.values, "mean": self.mean, "std": self.std}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> CaptureMessage:
        return cls(label=d.get("label", ""), tags=dict(d.get("tags", {})), signals=list(d.get("signals", [])),
                   t_s=list(d["t_s"]), values=dict(d["values"]), mean=dict(d.get("mean", {})),
                   std=dict(d.get("std", {})))

    @classmethod
    def json_schema(cls) -> dict:
        return _schema(cls, cls.SCHEMA, "A capture step of the engine: averaged signals with their units in "
                       "the names.")


@dataclass(frozen=True)
class EventMessage:
    """An experiment event: step_start, step_end, note (operator), signal, split, run_end, ..."""

    TOPIC: ClassVar[str] = EVENTS_TOPIC
    SCHEMA: ClassVar[str] = "bench.Event"

    kind: str = _f({"type": "string"})
    step: int | str | None = _f({"type": ["string", "integer", "null"]}, default=None)
    text: str | None = _f({"type": "string"}, default=None)
    t_s: float | None = _f(_T, default=None)
    #: further fields of the event (JSON-able), written after the named ones
    fields: dict[str, Any] = field(default_factory=dict, metadata={"schema": {}})

    def to_json(self) -> dict[str, Any]:
        """The engine's form (kind, step, text, fields...), or the recorder's (t_s, kind, fields...)."""
        d: dict[str, Any] = {}
        if self.t_s is not None:
            d["t_s"] = self.t_s
        d["kind"] = self.kind
        if self.step is not None or self.text is not None:
            d["step"] = self.step
            d["text"] = self.text
        d.update(self.fields)
        return d

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> EventMessage:
        rest = {k: v for k, v in d.items() if k not in ("kind", "step", "text", "t_s")}
        return cls(kind=d["kind"], step=d.get("step"), text=d.get("text"), t_s=d.get("t_s"), fields=rest)

    @classmethod
    def json_schema(cls) -> dict:
        s = _schema(cls, cls.SCHEMA, "An experiment event: step_start, step_end, note (operator), signal, "
                    "split, ...", required=("kind",))
        del s["properties"]["fields"]  # not a key of its own: the extra fields sit at the top level
        return s


@dataclass(frozen=True)
class ExperimentInfo:
    """The ``experiment`` metadata record of a run log: what ran, with which parameters."""

    name: str
    title: str
    paper: str
    fixture: str | None
    params: dict[str, Any]
    demo: bool = False
    #: where the experiment came from ({"kind": builtin | entry_point | file, "ref", "sha256"}), so
    #: replay finds the same code again (bench.experiments.Source)
    source: dict[str, Any] | None = None

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "title": self.title, "paper": self.paper, "fixture": self.fixture,
                "params": self.params, "demo": self.demo, "source": self.source}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> ExperimentInfo:
        return cls(name=d["name"], title=d.get("title", ""), paper=d.get("paper", ""),
                   fixture=d.get("fixture"), params=dict(d.get("params", {})),
                   demo=bool(d.get("demo", False)), source=d.get("source"))


@dataclass(frozen=True)
class RunInfo:
    """The ``run`` metadata record of a run log: seed, simulated or not, the plan's size and length."""

    seed: int
    sim: bool
    planned_steps: int
    estimated_s: float
    #: hardware of the config replaced by the simulation (IMU, camera), one line each
    sim_notes: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        return {"seed": self.seed, "sim": self.sim, "planned_steps": self.planned_steps,
                "estimated_s": self.estimated_s, "sim_notes": list(self.sim_notes)}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> RunInfo:
        return cls(seed=d.get("seed", 0), sim=bool(d.get("sim", False)),
                   planned_steps=d.get("planned_steps", 0), estimated_s=d.get("estimated_s", math.nan),
                   sim_notes=list(d.get("sim_notes", [])))
