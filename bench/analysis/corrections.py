"""The operator's corrections applied to a run log, non-destructively.

`correct_log(src, corrections, dst)` writes a *derived* log (`bench.record.derive`): every
record of `src` unchanged — the raw detections on ``/markers`` included — plus

* ``/markers/corrected``: one message per ``/markers`` message, at the same log time, with the
  corrections for its frame applied (`vision.corrections.apply_corrections`; ``robot_mm``
  recomputed with the rig's camera frame) and a ``provenance`` field: the source topic, the
  corrections file (name, SHA-256) and, for a corrected frame, every change (marker, action,
  from/to mm, the file's line and note);
* the metadata record ``corrections``: the file's name, hash and text, the source log's name,
  size and SHA-256, the corrected frames.

The analyses read ``/markers/corrected`` instead of ``/markers`` when a log has it
(`bench.experiments._common.RunLog`), so `bench replay DST` scores the corrected track; the
frames without a correction are the same numbers as before. A correction that names no frame of
the log is an error (nothing is written).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

from bench.record import open_log
from bench.record.derive import derive_log
from bench.record.messages import CAMERA_IMAGE_TOPIC, CORRECTED_MARKERS_TOPIC, MARKERS_TOPIC, MarkersMessage
from common.errors import ConfigError
from vision.calibration import Calibration
from vision.corrections import Corrections, apply_corrections
from vision.plane import pixels_to_plane, plane_to_robot_mm

__all__ = ["CorrectionResult", "correct_log"]


@dataclass
class CorrectionResult:
    path: Path
    frames: int                       # /markers messages copied to /markers/corrected
    corrected_frames: list[int] = field(default_factory=list)
    changes: int = 0


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def correct_log(src, corrections: Corrections, dst) -> CorrectionResult:
    src, dst = Path(src), Path(dst)
    log = open_log(src, all_parts=True)
    try:
        if MARKERS_TOPIC not in log.topics:
            raise ConfigError(f"{src}: the log has no {MARKERS_TOPIC} (no measured frames to correct)")
        if CORRECTED_MARKERS_TOPIC in log.topics:
            raise ConfigError(f"{src} is already a corrected log ({CORRECTED_MARKERS_TOPIC}); correct its "
                              "source, with every correction in one file")
        md = log.metadata
        rig_md = md.get("rig")
        rig = rig_md if isinstance(rig_md, dict) else {}
        frame_cfg = dict(rig.get("camera_frame") or {})
        cal = None
        raw_cal = md.get("calibration")
        if isinstance(raw_cal, dict) and raw_cal:
            cal = Calibration.from_dict(raw_cal, f"log {src}, metadata record 'calibration'")
        # camera frame index of each time (frames grabbed at one instant: in their recorded order)
        index: dict[float, list[int]] = {}
        if CAMERA_IMAGE_TOPIC in log.topics:
            for i, m in enumerate(log.messages(CAMERA_IMAGE_TOPIC)):
                index.setdefault(round(m.t_s, 6), []).append(i)
        prov = corrections.provenance()
        extra, corrected_frames, n_changes = [], [], 0
        used: set[int] = set()
        for m in log.messages(MARKERS_TOPIC):
            mk = MarkersMessage.from_json(m.data)
            same = index.get(round(mk.frame_t_s, 6))
            frame = same.pop(0) if same else None
            cs = corrections.for_frame(frame, mk.frame_t_s)
            payload = mk.to_json()
            info = {"source_topic": MARKERS_TOPIC, **prov}
            if cs:
                off = mk.plane_offset_mm or 0.0

                def to_mm(px, off=off):
                    if cal is None:
                        raise ConfigError(f"{src}: a correction in pixels needs the log's calibration, "
                                          "and it "
                                          "has none; give the position in mm")
                    return pixels_to_plane(px, cal, off)

                applied = apply_corrections(mk.plane_array(), cs, to_mm)
                payload["plane_mm"] = applied.points_mm.tolist()
                payload["robot_mm"] = plane_to_robot_mm(applied.points_mm, frame_cfg).tolist()
                info["frame"] = frame
                info["changes"] = applied.changes
                used.update(c.line for c in cs)
                corrected_frames.append(frame if frame is not None else -1)
                n_changes += len(applied.changes)
            payload["provenance"] = info
            extra.append((CORRECTED_MARKERS_TOPIC, m.t_s, payload, MarkersMessage.SCHEMA))
    finally:
        log.close()
    unused = [c for c in corrections.items if c.line not in used]
    if unused:
        c = unused[0]
        raise ConfigError(f"{corrections.source}, line {c.line}: {c.where} is no measured frame of {src} "
                          "(frames count the log's camera images from 0, as `bench vision measure` "
                          "prints them)"
                          + (f"; and {len(unused) - 1} more" if len(unused) > 1 else ""))
    meta = {"corrections": {"topic": CORRECTED_MARKERS_TOPIC, **prov, "text": corrections.text,
                            "source_log": src.name, "source_bytes": src.stat().st_size,
                            "source_sha256": _sha256(src), "corrected_frames": corrected_frames,
                            "changes": n_changes}}
    derive_log(src, dst, extra, meta)
    return CorrectionResult(dst, len(extra), corrected_frames, n_changes)
