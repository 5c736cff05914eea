"""Topics of a bench log and the JSON schemas of the bench's own messages.

Every topic of an MCAP log written by `bench.record.Recorder`:

| topic | schema (encoding) | content |
|---|---|---|
| `/can/<bus>/rx`, `/can/<bus>/tx` | `bench.CanFrameBatch` (json) | raw CAN frames, one message per bus, |
| | | direction and 10 ms window of log time |
| `/actuators/<name>/state` | `bench.ActuatorState` (json) | position_mm, velocity_mm_s, current_a, flags |
| `/loadcells/<name>` | `bench.ForceSample` (json) | force_n (calibrated, tared), raw counts |
| `/tension` | `bench.ForceSample` (json) | cable tension force_n |
| `/imu/attitude` | `bench.ImuAttitude` (json) | roll_rad, pitch_rad, yaw_rad of the tip IMU |
| `/imu/raw` | `bench.ImuRaw` (json) | raw MAVLink IMU fields |
| `/commands` | `bench.Command` (json) | device, command, setpoints (e.g. position_mm) |
| `/camera/image` | `foxglove.CompressedImage` (protobuf) | JPEG/PNG camera frames |
| `/camera/markers` | `foxglove.ImageAnnotations` (protobuf) | detected marker points (px), labels |
| `/camera/annotations` | `foxglove.ImageAnnotations` (protobuf) | vision annotation groups |
| `/camera/calibration` | `foxglove.CameraCalibration` (protobuf) | camera intrinsics |
| `/markers` | `bench.MarkerMeasurement` (json) | markers per frame: plane_mm, robot_mm |
| `/markers/corrected` | `bench.MarkerMeasurement` (json) | the operator's corrections applied (derived log) |
| `/shape/measures` | `bench.ShapeMeasures` (json) | θ0, tip, length, curvature per measured frame |
| `/capture` | `bench.Capture` (json) | capture steps: averaged signals |
| `/truth` | `bench.Truth` (json) | simulated plant truth |
| `/shape/measured` | `bench.Shape` (json) | marker points in the plane frame (x_mm, y_mm) |
| `/shape/model` | `bench.Shape` (json) | the model's predicted shape, plane frame |
| `/events` | `bench.Event` (json) | step start/end, operator notes, signals |
| `/faults` | `bench.Fault` (json) | `SafetyFault.as_dict()` |
| `/scores` | `bench.Score` (json) | name, value, unit, limit, verdict |
| anything else | `bench.Message` (json) | a free-form JSON object |

Every JSON message carries `t_s` (seconds, epoch-like, the bench clock) unless noted;
the MCAP log time of a message is its `t_s` in nanoseconds. Units are in the field names.

Metadata records (MCAP metadata, name -> {"json": <JSON text>}): whatever the caller passes
(bench config, camera calibration, model parameter sets, experiment name and parameters,
random seed, simulated plant truth) plus `software` (bench version, git commit, python,
mcap versions) and `recording` (part number, creation time, topics table version).
Attachments: the DBC, the calibration JSON, ... (any bytes or file).
"""

from __future__ import annotations

import json
from fnmatch import fnmatchcase

from bench.record.messages import (
    CAMERA_IMAGE_TOPIC,
    CAPTURE_TOPIC,
    CORRECTED_MARKERS_TOPIC,
    EVENTS_TOPIC,
    MARKERS_TOPIC,
    TRUTH_TOPIC,
    CaptureMessage,
    EventMessage,
    MarkersMessage,
)

__all__ = ["CAMERA_IMAGE_TOPIC", "CAPTURE_TOPIC", "EVENTS_TOPIC", "MARKERS_TOPIC", "SCHEMAS", "TOPICS",
           "TRUTH_TOPIC", "schema_bytes", "schema_for_topic", "topics_markdown"]

SCHEMA_VERSION = 1

_NUM = {"type": "number"}
_BOOL = {"type": "boolean"}
_STR = {"type": "string"}
_INT = {"type": "integer"}
_T = {"type": "number", "description": "time of the sample, seconds (bench clock, epoch-like)"}


def _obj(title: str, description: str, properties: dict, required=(), additional=True) -> dict:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": list(required),
        "additionalProperties": additional,
    }


CAN_FRAME = {
    "type": "object",
    "properties": {
        "t_s": {"type": "number", "description": "frame timestamp, seconds (to the microsecond or better)"},
        "id": {"type": "integer", "description": "arbitration id"},
        "dlc": {"type": "integer", "description": "data length code"},
        "data": {"type": "string", "description": "payload bytes as lowercase hex"},
        "is_extended": {"type": "boolean", "description": "29-bit identifier"},
        "is_remote": {"type": "boolean", "description": "remote transmission request"},
        "is_error": {"type": "boolean", "description": "error frame"},
        "is_fd": {"type": "boolean", "description": "CAN FD frame"},
        "brs": {"type": "boolean", "description": "CAN FD bit-rate switch"},
        "esi": {"type": "boolean", "description": "CAN FD error state indicator"},
    },
    "required": ["t_s", "id", "dlc", "data", "is_extended", "is_remote", "is_error", "is_fd", "brs", "esi"],
}

SCHEMAS: dict[str, dict] = {
    "bench.CanFrameBatch": _obj(
        "bench.CanFrameBatch",
        "Raw CAN frames of one bus and direction within one batch window (10 ms of log time).",
        {"bus": _STR, "direction": {"type": "string", "enum": ["rx", "tx"]},
         "frames": {"type": "array", "items": CAN_FRAME}},
        required=("bus", "direction", "frames"),
    ),
    "bench.ActuatorState": _obj(
        "bench.ActuatorState",
        "Decoded actuator status (ACT_STATUS).",
        {"t_s": _T, "position_mm": {"type": "number", "description": "nut position from home, mm"},
         "velocity_mm_s": {"type": "number", "description": "velocity, mm/s"},
         "current_a": {"type": "number", "description": "motor current, A"},
         "enabled": _BOOL, "homed": _BOOL, "moving": _BOOL, "limit_low": _BOOL, "limit_high": _BOOL,
         "fault": {"type": ["string", "integer", "null"], "description": "fault code name"}},
    ),
    "bench.ForceSample": _obj(
        "bench.ForceSample",
        "Decoded force sample (FORCE_DATA) of a load cell or the cable tension sensor.",
        {"t_s": _T, "force_n": {"type": "number", "description": "calibrated, tared force, N"},
         "counts": {"type": "integer", "description": "raw ADC counts"},
         "overload": _BOOL, "adc_error": _BOOL, "tared": _BOOL},
    ),
    "bench.ImuAttitude": _obj(
        "bench.ImuAttitude",
        "Attitude of the tip IMU (MAVLink ATTITUDE).",
        {"t_s": _T, "roll_rad": _NUM, "pitch_rad": _NUM, "yaw_rad": _NUM,
         "rollspeed_rad_s": _NUM, "pitchspeed_rad_s": _NUM, "yawspeed_rad_s": _NUM},
    ),
    "bench.ImuRaw": _obj("bench.ImuRaw", "Raw tip-IMU message fields (MAVLink).", {"t_s": _T}),
    "bench.Command": _obj(
        "bench.Command",
        "A command the host sent to a device, with its setpoints (units in the setpoint names).",
        {"t_s": _T, "device": _STR, "command": _STR, "setpoints": {"type": "object"}},
    ),
    "bench.Shape": _obj(
        "bench.Shape",
        "A robot shape in the plane frame (calibration board in the bending plane), mm.",
        {"t_s": _T, "source": {"type": "string", "description": "measured | model | ..."},
         "points": {"type": "array", "items": {"type": "object", "properties": {
             "x_mm": {"type": "number", "description": "plane x, mm"},
             "y_mm": {"type": "number", "description": "plane y, mm"}}}}},
    ),
    "bench.CameraFrameInfo": _obj(
        "bench.CameraFrameInfo",
        "What a GenICam camera reported with a frame (drivers/genicam.py): frame id, the camera's and the "
        "host's timestamps (ns), exposure, gain, trigger, pixel format and size.",
        {"t_s": _T, "device": _STR, "frame_id": _INT, "camera_timestamp_ns": _INT,
         "system_timestamp_ns": _INT, "exposure_us": _NUM, "gain_db": _NUM, "trigger": _STR,
         "trigger_mode": {"type": ["string", "null"]}, "trigger_source": {"type": ["string", "null"]},
         "pixel_format": _STR, "width": _INT, "height": _INT},
    ),
    "bench.ShapeMeasures": _obj(
        "bench.ShapeMeasures",
        "The measurement tools on one measured frame (vision.shape_measures), robot frame: tip position, "
        "marker chord length, bending angle θ0 between the base and tip tangents, the largest curvature.",
        {"t_s": _T, "label": _STR, "tags": {"type": "object"},
         "frame": {"type": "string", "enum": ["robot", "plane"]},
         "tip_x_mm": _NUM, "tip_y_mm": _NUM, "length_mm": _NUM, "theta0_deg": _NUM,
         "curvature_max_1_m": _NUM},
    ),
    "bench.Event": EventMessage.json_schema(),
    "bench.Fault": _obj(
        "bench.Fault",
        "A safety fault (common.errors.SafetyFault.as_dict()).",
        {"t_s": {"type": ["number", "null"]}, "kind": _STR, "device": {"type": ["string", "null"]},
         "message": _STR},
    ),
    "bench.Score": _obj(
        "bench.Score",
        "A scored measurement: value with unit, limit and verdict (pass/marginal/fail).",
        {"t_s": _T, "name": _STR, "value": {"type": ["number", "null"]}, "unit": _STR,
         "limit": {}, "verdict": _STR},
    ),
    "bench.Capture": CaptureMessage.json_schema(),
    "bench.MarkerMeasurement": MarkersMessage.json_schema(),
    "bench.Truth": _obj("bench.Truth", "Simulated plant truth (parameters of the plant, SI units).",
                        {"fixture": _STR, "truth": {"type": "object"}}),
    "bench.Message": _obj("bench.Message", "A free-form bench message.", {}),
}

#: (topic pattern, schema name, description) — the first matching pattern wins.
TOPICS: list[tuple[str, str, str]] = [
    ("/can/*/rx", "bench.CanFrameBatch", "received CAN frames of a bus, batched per 10 ms"),
    ("/can/*/tx", "bench.CanFrameBatch", "transmitted CAN frames of a bus, batched per 10 ms"),
    ("/actuators/*/state", "bench.ActuatorState", "decoded actuator state"),
    ("/loadcells/*", "bench.ForceSample", "decoded load-cell force"),
    ("/tension", "bench.ForceSample", "decoded cable tension"),
    ("/imu/attitude", "bench.ImuAttitude", "tip IMU attitude"),
    ("/imu/raw", "bench.ImuRaw", "tip IMU raw fields"),
    ("/commands", "bench.Command", "commands and setpoints sent to devices"),
    (CAMERA_IMAGE_TOPIC, "foxglove.CompressedImage", "camera frames (JPEG/PNG)"),
    ("/camera/markers", "foxglove.ImageAnnotations", "detected markers overlaid on the image"),
    ("/camera/annotations", "foxglove.ImageAnnotations", "vision annotation groups (accepted/rejected)"),
    ("/camera/calibration", "foxglove.CameraCalibration", "camera intrinsics (with the images, 1/s)"),
    ("/camera/info", "bench.CameraFrameInfo", "GenICam camera: frame id, camera timestamps, exposure, gain, "
     "trigger per frame"),
    (MARKERS_TOPIC, MarkersMessage.SCHEMA, "marker positions per frame, plane and robot frames, mm"),
    (CORRECTED_MARKERS_TOPIC, MarkersMessage.SCHEMA,
     "markers with the operator's corrections (a derived log of `bench vision correct`; provenance "
     "per frame)"),
    (CAPTURE_TOPIC, CaptureMessage.SCHEMA, "capture steps: averaged signals"),
    (TRUTH_TOPIC, "bench.Truth", "simulated plant truth at mount"),
    ("/shape/measures", "bench.ShapeMeasures", "measurement tools per measured frame: θ0, tip, curvature"),
    ("/shape/*", "bench.Shape", "measured / model shape in plane coordinates, mm"),
    (EVENTS_TOPIC, EventMessage.SCHEMA, "experiment events: steps, operator notes, signals"),
    ("/faults", "bench.Fault", "safety faults"),
    ("/scores", "bench.Score", "scores of the experiment"),
]

_cache: dict[str, str] = {}


def schema_for_topic(topic: str) -> str:
    """Name of the schema a topic is written with (see `TOPICS`); `bench.Message` if none matches."""
    name = _cache.get(topic)
    if name is None:
        name = "bench.Message"
        for pattern, schema, _ in TOPICS:
            if fnmatchcase(topic, pattern) and (pattern.count("/") == topic.count("/")):
                name = schema
                break
        _cache[topic] = name
    return name


def schema_bytes(name: str) -> bytes:
    return json.dumps(SCHEMAS[name], separators=(",", ":")).encode()


def topics_markdown() -> str:
    """The TOPICS table as Markdown (for the README)."""
    rows = ["| topic | schema | content |", "|---|---|---|"]
    rows += [f"| `{p}` | `{s}` | {d} |" for p, s, d in TOPICS]
    return "\n".join(rows)
