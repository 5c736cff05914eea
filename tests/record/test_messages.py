"""The typed bench messages (bench/record/messages.py): the exact payloads the bench writes, reading
older logs' payloads, the JSON schemas registered for the topics, and the one JSON sanitiser."""

from __future__ import annotations

import dataclasses
import json

from bench.record.messages import (
    CaptureMessage,
    EventMessage,
    ExperimentInfo,
    MarkersMessage,
    RunInfo,
)
from bench.record.topics import SCHEMAS, schema_for_topic


def test_markers_payload_is_exact_and_round_trips():
    m = MarkersMessage(label="L", tags={"k": 1}, frame_t_s=1.5, plane_mm=[[1.0, 2.0]], robot_mm=[[3.0, 4.0]],
                       rejected=2, plane_offset_mm=4.5)
    d = m.to_json()
    assert list(d) == ["label", "tags", "frame_t_s", "plane_mm", "robot_mm", "rejected", "plane_offset_mm"]
    assert MarkersMessage.from_json(json.loads(json.dumps(d))) == m
    assert "plane_offset_mm" not in MarkersMessage(**{**m.__dict__, "plane_offset_mm": None}).to_json()


def test_markers_of_an_older_log():
    old = MarkersMessage.from_json({"label": "x", "frame_t_s": 2.0, "plane_mm": [], "robot_mm": None})
    assert old.tags == {} and old.rejected == 0 and old.plane_offset_mm is None
    assert old.plane_array().shape == (0, 2) and old.robot_array().shape == (0, 2)
    assert MarkersMessage.from_json({"plane_offset_mm": float("nan")}).plane_offset_mm is None
    assert MarkersMessage.from_json({"plane_offset_mm": True}).plane_offset_mm is None


def test_capture_and_events_keep_the_written_key_order():
    c = CaptureMessage(label="c", tags={}, signals=["f_n"], t_s=[0.0, 0.1], values={"f_n": [1.0, None]},
                       mean={"f_n": 1.0}, std={"f_n": 0.0})
    assert list(c.to_json()) == ["label", "tags", "signals", "t_s", "values", "mean", "std"]
    assert CaptureMessage.from_json(c.to_json()) == c
    engine = EventMessage(kind="step_start", step=3, text="move", fields={"dur_s": 1.0}).to_json()
    assert engine == {"kind": "step_start", "step": 3, "text": "move", "dur_s": 1.0}
    assert list(engine) == ["kind", "step", "text", "dur_s"]
    recorder = EventMessage(kind="note", t_s=5.0, fields={"text": "hello"}).to_json()
    assert list(recorder) == ["t_s", "kind", "text"]
    back = EventMessage.from_json(engine)
    assert back.step == 3 and back.fields == {"dur_s": 1.0}


def test_metadata_records_round_trip():
    e = ExperimentInfo(name="spring-calibration", title="T", paper="P", fixture="spring", params={"a": 1})
    assert ExperimentInfo.from_json(e.to_json()) == e
    r = RunInfo(seed=1, sim=True, planned_steps=10, estimated_s=2.5, sim_notes=["imu"])
    assert RunInfo.from_json(r.to_json()) == r


def test_the_topic_schemas_come_from_the_messages():
    for cls in (MarkersMessage, CaptureMessage, EventMessage):
        assert schema_for_topic(cls.TOPIC) == cls.SCHEMA
        assert SCHEMAS[cls.SCHEMA] == cls.json_schema()
    fields = {f.name for f in dataclasses.fields(MarkersMessage)}
    assert set(SCHEMAS["bench.MarkerMeasurement"]["properties"]) == fields
    event = SCHEMAS["bench.Event"]
    assert event["required"] == ["kind"] and "fields" not in event["properties"]
