"""Annotations of detections for a person to check: as data (for the recorder's
foxglove.ImageAnnotations) and drawn onto an image (the same data, drawn with OpenCV).

:func:`annotation_groups` returns a list of dicts whose keys are exactly the keyword
arguments of ``bench.record.Recorder.write_annotations``::

    for group in annotation_groups(measurement):
        rec.write_annotations("/camera/annotations", t_s, **group)

Groups: accepted markers (green, labelled by id), rejected blobs (red, labelled with the
reason), missing tracked markers at their last position (orange, "id?"), and the
centreline through the accepted markers (green LINE_STRIP).  Colours are RGBA in 0..1.
"""

from __future__ import annotations

import cv2
import numpy as np

GREEN = (0.1, 0.9, 0.2, 1.0)
RED = (1.0, 0.15, 0.1, 1.0)
ORANGE = (1.0, 0.6, 0.0, 1.0)


def _pts(a) -> list[tuple[float, float]]:
    a = np.asarray(a, dtype=np.float64).reshape(-1, 2)
    return [(float(u), float(v)) for u, v in a if np.isfinite(u) and np.isfinite(v)]


def annotation_groups(result=None, *, points_px=None, ids=None, rejected=(), missing_px=None,
                      missing_ids=None) -> list[dict]:
    """Annotation groups of a :class:`vision.measure.Measurement`, a
    :class:`vision.track.TrackFrame` (plus ``missing_px`` = last known positions) or of
    explicit ``points_px``/``ids``/``rejected``."""
    if result is not None:
        if hasattr(result, "missing"):  # TrackFrame
            ok = ~np.asarray(result.missing)
            points_px = np.asarray(result.points_px)[ok]
            ids = [int(i) for i in np.where(ok)[0]]
            missing_ids = [int(i) for i in np.where(~ok)[0]]
        else:
            points_px = result.points_px
            ids = ([int(i) for i in result.ids] if result.ids is not None else list(range(len(points_px))))
            rejected = result.rejected
    pts = _pts(points_px if points_px is not None else np.zeros((0, 2)))
    if ids is None:
        ids = list(range(len(pts)))
    groups = [{"points_px": pts, "labels": [str(i) for i in ids], "color": GREEN,
               "lines_px": pts if len(pts) >= 2 else None}]
    rej = list(rejected or ())
    if rej:
        groups.append({"points_px": [(float(r.center_px[0]), float(r.center_px[1])) for r in rej],
                       "labels": [r.reason for r in rej], "color": RED, "lines_px": None})
    if missing_px is not None and missing_ids:
        mp = np.asarray(missing_px, dtype=np.float64).reshape(-1, 2)
        groups.append({"points_px": _pts(mp), "labels": [f"{i}?" for i in missing_ids], "color": ORANGE,
                       "lines_px": None})
    return groups


def draw_overlay(image: np.ndarray, groups: list[dict], radius_px: int = 8) -> np.ndarray:
    """A copy of ``image`` with the annotation groups drawn (circles, labels, polylines)."""
    out = image.copy() if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    for g in groups:
        r, gg, b, _ = g["color"]
        col = (int(255 * b), int(255 * gg), int(255 * r))
        if g.get("lines_px"):
            line = np.rint(np.asarray(g["lines_px"]) * 16).astype(np.int32).reshape(-1, 1, 2)
            cv2.polylines(out, [line], False, col, 1, cv2.LINE_AA, 4)
        for (u, v), text in zip(g["points_px"], g.get("labels") or [""] * len(g["points_px"])):
            c = (int(round(u * 16)), int(round(v * 16)))
            cv2.circle(out, c, radius_px * 16, col, 1, cv2.LINE_AA, 4)
            cv2.drawMarker(out, (int(round(u)), int(round(v))), col, cv2.MARKER_CROSS, 5, 1)
            if text:
                cv2.putText(out, str(text), (int(u) + radius_px, int(v) - radius_px),
                            cv2.FONT_HERSHEY_SIMPLEX, 0.4, col, 1, cv2.LINE_AA)
    return out
