"""Annotations of detections for a person to check: as data (for the recorder's
foxglove.ImageAnnotations) and drawn onto an image (the same data, drawn with OpenCV).

:func:`annotation_groups` returns a list of dicts whose keys are exactly the keyword
arguments of ``bench.record.Recorder.write_annotations``::

    for group in annotation_groups(measurement):
        rec.write_annotations("/camera/annotations", t_s, **group)

Groups: accepted markers (green, labelled by id), rejected blobs (red, labelled with the
reason), missing tracked markers at their last position (orange, "id?"), and the
centreline through the accepted markers (green LINE_STRIP).  Colours are RGBA in 0..1.

:func:`frame_annotations` adds what an annotated video shows (Kinovea's trajectory view):
each marker's trail over the last frames, the measured centreline (the spline of
`vision.centerline.Centerline` through the markers, in plane mm, projected into the image),
the model's predicted shape, untracked blobs, a scale bar valid in the measurement plane and
the time.  Besides the keys above a group may carry ``strips_px`` (several polylines) and
``texts`` ((u, v, text) placed at a pixel); the recorder writes both into the same
foxglove.ImageAnnotations message, and :func:`draw_overlay` draws both.
"""

from __future__ import annotations

import cv2
import numpy as np

GREEN = (0.1, 0.9, 0.2, 1.0)
RED = (1.0, 0.15, 0.1, 1.0)
ORANGE = (1.0, 0.6, 0.0, 1.0)
CYAN = (0.1, 0.8, 1.0, 1.0)
MAGENTA = (1.0, 0.2, 0.9, 1.0)
WHITE = (1.0, 1.0, 1.0, 1.0)
YELLOW = (1.0, 0.95, 0.2, 1.0)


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


def _bgr(color) -> tuple[int, int, int]:
    r, g, b = color[:3]
    return (int(255 * b), int(255 * g), int(255 * r))


def _polyline(out: np.ndarray, pts, col, thickness: int = 1) -> None:
    a = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    a = a[np.all(np.isfinite(a), axis=1)]
    if len(a) >= 2:
        line = np.rint(a * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(out, [line], False, col, thickness, cv2.LINE_AA, 4)


def draw_overlay(image: np.ndarray, groups: list[dict], radius_px: int = 8) -> np.ndarray:
    """A copy of ``image`` with the annotation groups drawn (circles, labels, polylines, texts)."""
    out = image.copy() if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    for g in groups:
        col = _bgr(g["color"])
        thick = max(1, int(round(float(g.get("line_px", 1.0)))))
        if g.get("lines_px"):
            _polyline(out, g["lines_px"], col, thick)
        for strip in g.get("strips_px") or ():
            _polyline(out, strip, col, thick)
        for (u, v), text in zip(g["points_px"], g.get("labels") or [""] * len(g["points_px"])):
            c = (int(round(u * 16)), int(round(v * 16)))
            cv2.circle(out, c, radius_px * 16, col, 1, cv2.LINE_AA, 4)
            cv2.drawMarker(out, (int(round(u)), int(round(v))), col, cv2.MARKER_CROSS, 5, 1)
            if text:
                cv2.putText(out, str(text), (int(u) + radius_px, int(v) - radius_px),
                            cv2.FONT_HERSHEY_SIMPLEX, 0.4, col, 1, cv2.LINE_AA)
        for u, v, text in g.get("texts") or ():
            org = (int(round(u)), int(round(v)))
            cv2.putText(out, str(text), org, cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
            cv2.putText(out, str(text), org, cv2.FONT_HERSHEY_SIMPLEX, 0.5, col, 1, cv2.LINE_AA)
    return out


def _group(color, points_px=(), labels=None, *, lines_px=None, strips_px=None, texts=None,
           line_px: float = 1.0) -> dict:
    g = {"points_px": _pts(points_px if len(points_px) else np.zeros((0, 2))),
         "labels": labels, "color": color, "lines_px": lines_px}
    if strips_px:
        g["strips_px"] = [_pts(s) for s in strips_px if len(_pts(s)) >= 2]
    if texts:
        g["texts"] = [(float(u), float(v), str(t)) for u, v, t in texts]
    if line_px != 1.0:
        g["line_px"] = float(line_px)
    return g


def nice_length_mm(target_mm: float) -> float:
    """The round scale-bar length (1, 2 or 5 × 10^k mm) nearest below `target_mm`."""
    if not target_mm > 0:
        return 1.0
    k = 10.0 ** np.floor(np.log10(target_mm))
    for m in (5.0, 2.0, 1.0):
        if m * k <= target_mm:
            return float(m * k)
    return float(k)


def scale_bar(calibration, offset_mm: float = 0.0, *, fraction: float = 0.2, margin_px: int = 24) -> dict:
    """A scale bar in the image's lower-left corner: a line of a round length in the measurement
    plane (at `offset_mm`; valid only there, the bar says so), its end ticks and its label."""
    from vision.plane import pixels_to_plane, plane_to_pixels

    w, h = calibration.image_size
    p0 = np.array([[margin_px, h - margin_px], [margin_px + fraction * w, h - margin_px]], float)
    mm = pixels_to_plane(p0, calibration, offset_mm)
    length = nice_length_mm(float(np.linalg.norm(mm[1] - mm[0])))
    d = (mm[1] - mm[0]) / np.linalg.norm(mm[1] - mm[0])
    ends = plane_to_pixels(np.array([mm[0], mm[0] + length * d]), calibration, offset_mm)
    n = np.array([-(ends[1, 1] - ends[0, 1]), ends[1, 0] - ends[0, 0]])
    n = 5.0 * n / (np.linalg.norm(n) or 1.0)
    ticks = [[ends[0] - n, ends[0] + n], [ends[1] - n, ends[1] + n]]
    label = f"{length:g} mm" + (f" (plane +{offset_mm:g} mm)" if offset_mm else "")
    return _group(WHITE, lines_px=_pts(ends), strips_px=ticks, line_px=2.0,
                  texts=[(ends[0, 0], ends[0, 1] - 10, label)])


def frame_annotations(frame, calibration=None, *, offset_mm: float = 0.0, trails=None, model_mm=None,
                      untracked_px=None, time_text: str | None = None, missing_px=None,
                      mm_of=None) -> list[dict]:
    """Everything an annotated video frame shows, as annotation groups.

    frame: a :class:`vision.track.TrackFrame` (or a Measurement); trails: {marker id: (T, 2)
    px of its last frames}; model_mm: the model's predicted shape (M, 2) in plane mm (drawn
    magenta); untracked_px: blobs neither tracked nor new (red, "?"); time_text: the clock
    (top left).  With a calibration, the measured centreline (cyan: the spline through the
    markers in plane mm, projected) and a scale bar are drawn.  `mm_of` is the frame's
    markers in plane mm (default ``frame.points_mm``)."""
    from vision.plane import plane_to_pixels

    groups = annotation_groups(frame, missing_px=missing_px,
                               missing_ids=None if missing_px is None else
                               [int(i) for i in np.flatnonzero(np.asarray(frame.missing))])
    if trails:
        groups.append(_group(YELLOW, strips_px=[t for t in trails.values()]))
    mm = getattr(frame, "points_mm", None) if mm_of is None else mm_of
    if calibration is not None and mm is not None:
        ok = np.asarray(mm, float).reshape(-1, 2)
        ok = ok[np.all(np.isfinite(ok), axis=1)]
        if len(ok) >= 2 and np.all(np.linalg.norm(np.diff(ok, axis=0), axis=1) > 0):
            from vision.centerline import Centerline

            curve = Centerline(ok).resample(max(20, 8 * len(ok)))
            groups.append(_group(CYAN, lines_px=_pts(plane_to_pixels(curve, calibration, offset_mm))))
    if calibration is not None and model_mm is not None and len(model_mm) >= 2:
        px = plane_to_pixels(np.asarray(model_mm, float).reshape(-1, 2), calibration, offset_mm)
        groups.append(_group(MAGENTA, lines_px=_pts(px), line_px=2.0))
    if untracked_px is not None and len(untracked_px):
        u = np.asarray(untracked_px, float).reshape(-1, 2)
        groups.append(_group(RED, u, ["?"] * len(u)))
    if calibration is not None:
        groups.append(scale_bar(calibration, offset_mm))
    if time_text:
        groups.append(_group(WHITE, texts=[(10.0, 22.0, time_text)]))
    return groups


def target_group(targets_mm, calibration, offset_mm: float = 0.0) -> dict:
    """Target points (plane mm) as a labelled group ("target", white)."""
    from vision.plane import plane_to_pixels

    t = np.asarray(targets_mm, float).reshape(-1, 2)
    px = plane_to_pixels(t, calibration, offset_mm) if len(t) else np.zeros((0, 2))
    return _group(WHITE, px, ["target"] * len(px))
