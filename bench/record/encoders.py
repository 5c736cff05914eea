"""The recorder's encoder sinks: each turns one kind of the run's events into MCAP messages, or the
run's metadata into attachments. The core (`bench.record.recorder.Recorder`) owns the file; an
encoder only calls ``rec.put(topic, t_ns, encode, schema)``.

=====================  ==============  ============================================================
encoder                event kind      writes
=====================  ==============  ============================================================
`ImageEncoder`         ``image``       foxglove.CompressedImage (a frame without its encoded bytes
                                       is JPEG-encoded by `drivers.camera.encode_image`, the one
                                       encoder), with the calibration repeated next to the images
`CalibrationEncoder`   (with images)   foxglove.CameraCalibration on ``/camera/calibration`` from the
                                       metadata "calibration", every `CALIBRATION_EVERY_S`
`AnnotationEncoder`    ``annotations`` foxglove.ImageAnnotations (points, labels, a line strip)
=====================  ==============  ============================================================

Attachment encoders (``metadata -> {name: bytes}``, `ATTACHMENT_ENCODERS`): ``layout.json`` (the
Foxglove layout of the run's devices) and ``bench-nodes.dbc`` (the per-node DBC), both from the
metadata's "bench_config". The CANopen nodes' EDS files come with the run's attachments
(`bench.running.run_metadata.attachments`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol

from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.Point2_pb2 import Point2
from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation
from foxglove_schemas_protobuf.TextAnnotation_pb2 import TextAnnotation
from mcap_protobuf.schema import build_file_descriptor_set

from bench.record.topics import schema_bytes
from common.errors import CameraError, RecordingError
from common.events import ANNOTATIONS, RigEvent
from drivers.camera import encode_image
from drivers.protocol import node_dbc_attachment

__all__ = ["ATTACHMENT_ENCODERS", "CALIBRATION_EVERY_S", "AnnotationEncoder", "CalibrationEncoder",
           "ImageEncoder", "MessageSink", "PROTOBUF_SCHEMAS", "layout_attachment", "schema_record"]

class MessageSink(Protocol):
    """What an encoder writes into: the recorder core (`bench.record.recorder.Recorder`)."""

    def put(self, topic: str, t_ns: int, encode: Callable[[], bytes], schema: str | None = None) -> None: ...

    def ns(self, t_s: float) -> int: ...


#: the protobuf schemas the encoders write (every other schema is a JSON Schema of `topics`)
PROTOBUF_SCHEMAS = {"foxglove.CompressedImage": CompressedImage,
                    "foxglove.ImageAnnotations": ImageAnnotations,
                    "foxglove.CameraCalibration": CameraCalibration}
#: how often (log time) /camera/calibration is repeated next to the images (late live viewers, seeking)
CALIBRATION_EVERY_S = 1.0
#: the JPEG quality of a frame recorded without its own encoded bytes
JPEG_QUALITY = 90


def schema_record(name: str) -> tuple[str, bytes]:
    """(schema encoding, schema data) of a schema name, exactly as the recorder registers it."""
    cls = PROTOBUF_SCHEMAS.get(name)
    if cls is not None:
        return "protobuf", build_file_descriptor_set(cls).SerializeToString()
    return "jsonschema", schema_bytes(name)


def _stamp(msg: Any, t_ns: int) -> None:
    msg.timestamp.seconds, msg.timestamp.nanos = divmod(t_ns, 1_000_000_000)


def calibration_message(cal: Any) -> CameraCalibration | None:
    """foxglove.CameraCalibration from a calibration dict (`vision.Calibration.to_dict()`): the
    pinhole K, the OpenCV distortion (plumb_bob for 5 coefficients, rational_polynomial for 8),
    R = I and P = [K | 0] (a single, unrectified camera); None without a usable calibration."""
    if not isinstance(cal, dict) or "camera_matrix" not in cal or "image_size" not in cal:
        return None
    try:
        k = [float(v) for row in cal["camera_matrix"] for v in row]
        d = [float(v) for v in cal.get("dist_coeffs") or []]
        w, h = (int(v) for v in cal["image_size"])
    except (TypeError, ValueError):
        return None
    if len(k) != 9 or not all(math.isfinite(v) for v in k + d):
        return None
    model = "plumb_bob" if len(d) <= 5 else "rational_polynomial"
    d = d + [0.0] * ((5 if len(d) <= 5 else 8) - len(d))
    return CameraCalibration(width=w, height=h, distortion_model=model, D=d, K=k,
                             R=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
                             P=[k[0], k[1], k[2], 0.0, k[3], k[4], k[5], 0.0, k[6], k[7], k[8], 0.0])


class CalibrationEncoder:
    """The run's camera calibration (metadata "calibration") on ``/camera/calibration``."""

    kinds: tuple[str, ...] = ()

    def __init__(self, calibration: Any):
        self.message = calibration_message(calibration)
        self._last_ns: int | None = None

    def due(self, t_ns: int) -> bool:
        """The calibration should be written next to an image at `t_ns` (first, then every interval)."""
        return self.message is not None and (self._last_ns is None
                                             or t_ns - self._last_ns >= CALIBRATION_EVERY_S * 1e9)

    def write(self, rec: MessageSink, t_ns: int, frame_id: str = "camera") -> None:
        if self.message is None:
            return
        self._last_ns = t_ns
        msg = CameraCalibration()
        msg.CopyFrom(self.message)
        msg.frame_id = frame_id
        _stamp(msg, t_ns)
        blob = msg.SerializeToString()
        rec.put("/camera/calibration", t_ns, lambda: blob, "foxglove.CameraCalibration")


class ImageEncoder:
    """Camera frames as foxglove.CompressedImage, the calibration repeated next to them."""

    kinds = ("image",)

    def __init__(self, calibration: CalibrationEncoder):
        self.calibration = calibration

    def on_event(self, rec: MessageSink, ev: RigEvent) -> None:
        frame = ev.payload
        data, fmt = frame.encoded, frame.format
        if data is None:
            try:
                data, fmt = encode_image(frame.image, "jpeg", JPEG_QUALITY), "jpeg"
            except CameraError as exc:
                raise RecordingError(f"cannot JPEG-encode the camera frame at t={ev.t_s}: {exc}") from exc
        self.write(rec, ev.topic, rec.ns(ev.t_s), data, fmt)

    def write(self, rec: MessageSink, topic: str, t_ns: int, data: bytes, fmt: str,
              frame_id: str = "camera") -> None:
        if self.calibration.due(t_ns):
            self.calibration.write(rec, t_ns, frame_id)
        msg = CompressedImage(frame_id=frame_id, data=data, format=fmt)
        _stamp(msg, t_ns)
        blob = msg.SerializeToString()
        rec.put(topic, t_ns, lambda: blob, "foxglove.CompressedImage")


class AnnotationEncoder:
    """Image overlays as ONE foxglove.ImageAnnotations message per event (Foxglove shows the latest
    message of a topic, so one frame's groups travel together). A group: the keyword arguments
    points_px [(u, v) px, origin top-left], labels, color (RGBA 0..1), thickness_px, font_size_px,
    lines_px (a LINE_STRIP, e.g. a fitted curve), strips_px (more polylines), texts ((u, v, text) at a
    pixel), line_px (the polylines' width)."""

    kinds = (ANNOTATIONS,)

    def on_event(self, rec: MessageSink, ev: RigEvent) -> None:
        self.write(rec, ev.topic, rec.ns(ev.t_s), ev.payload)

    def write(self, rec: MessageSink, topic: str, t_ns: int, groups: Sequence[Mapping[str, Any]]) -> None:
        sec, nsec = divmod(t_ns, 1_000_000_000)
        ann = ImageAnnotations()
        for g in groups:
            self._group(ann, sec, nsec, **g)
        blob = ann.SerializeToString()
        rec.put(topic, t_ns, lambda: blob, "foxglove.ImageAnnotations")

    @staticmethod
    def _group(ann: ImageAnnotations, sec: int, nsec: int, points_px, labels=None, *,
               color=(1.0, 0.2, 0.1, 1.0), thickness_px: float = 6.0, font_size_px: float = 14.0,
               lines_px=None, strips_px=None, texts=None, line_px: float = 2.0) -> None:
        col = Color(r=color[0], g=color[1], b=color[2], a=color[3])

        def strip(pts, kind=PointsAnnotation.LINE_STRIP, thickness=line_px) -> None:
            pa = PointsAnnotation(type=kind, thickness=thickness, outline_color=col)
            pa.timestamp.seconds, pa.timestamp.nanos = sec, nsec
            pa.points.extend(Point2(x=float(u), y=float(v)) for u, v in pts)
            ann.points.append(pa)

        if len(points_px):
            strip(points_px, PointsAnnotation.POINTS, thickness_px)
        for line in ([lines_px] if lines_px is not None else []) + list(strips_px or ()):
            if len(line) >= 2:
                strip(line)
        placed = [(float(u) + 6, float(v) - 6, t) for (u, v), t in zip(points_px, labels or ())]
        for u, v, text in placed + [(float(u), float(v), t) for u, v, t in texts or ()]:
            ta = TextAnnotation(position=Point2(x=u, y=v), text=str(text),
                                font_size=font_size_px, text_color=col,
                                background_color=Color(r=0, g=0, b=0, a=0.5))
            ta.timestamp.seconds, ta.timestamp.nanos = sec, nsec
            ann.texts.append(ta)


def layout_attachment(metadata: Mapping[str, Any]) -> dict[str, bytes]:
    """{"layout.json": the Foxglove layout of the run's own devices} from the metadata's bench config."""
    cfg = metadata.get("bench_config")
    if not (isinstance(cfg, dict) and cfg):
        return {}
    from bench.record.layout import layout_json

    return {"layout.json": layout_json(cfg)}


#: the attachments made from the run's metadata (an attachment given by name is never replaced)
ATTACHMENT_ENCODERS: tuple[Callable[[Mapping[str, Any]], Mapping[str, bytes]], ...] = (
    layout_attachment, node_dbc_attachment)
