"""Manual corrections of marker points: the operator's fix of a misdetected or missing point.

A corrections file is a CSV (a spreadsheet or `bench vision click` writes it), one correction
a row, applied in file order::

    frame,marker,action,x_mm,y_mm,u_px,v_px,note
    3,4,move,412.5,-88.1,,,glare on marker 4
    7,2,insert,,,640.2,311.7,marker 2 hidden by the load hook: clicked
    9,5,delete,,,,,a reflection, not a marker

* ``frame`` — the camera frame index (the "Frame" column of the trajectories CSV, the ``frame``
  of ``bench vision measure --json``); or give ``t_s`` (the frame's time, s) instead;
* ``marker`` — the marker's index from the base in that frame (0 = the base marker), as the
  annotated video and the log's ``/camera/markers`` label it;
* ``action`` — ``move`` (default: the marker is at this position), ``insert`` (a missing marker,
  inserted at index ``marker``; an index equal to the count appends) or ``delete`` (a
  misdetection, removed);
* the position in plane mm (``x_mm``, ``y_mm``) or in pixels (``u_px``, ``v_px``: mapped to the
  plane with the calibration and the frame's plane offset);
* ``note`` — free text, kept in the provenance.

Corrections never change what was measured: they make a *derived* marker list per frame
(:func:`apply_corrections`), and every changed point says where it came from.
"""

from __future__ import annotations

import csv
import hashlib
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from common.errors import VisionError

__all__ = ["ACTIONS", "Correction", "Corrections", "apply_corrections", "load_corrections",
           "write_corrections"]

ACTIONS = ("move", "insert", "delete")
COLUMNS = ("frame", "t_s", "marker", "action", "x_mm", "y_mm", "u_px", "v_px", "note")


@dataclass(frozen=True)
class Correction:
    marker: int
    action: str = "move"
    frame: int | None = None
    t_s: float | None = None
    x_mm: float | None = None
    y_mm: float | None = None
    u_px: float | None = None
    v_px: float | None = None
    note: str = ""
    line: int = 0  # line of the file (1 = the header)

    @property
    def where(self) -> str:
        at = f"frame {self.frame}" if self.frame is not None else f"t {self.t_s:.6f} s"
        return f"{at}, marker {self.marker}"

    def as_dict(self) -> dict:
        d = {"frame": self.frame, "t_s": self.t_s, "marker": self.marker, "action": self.action,
             "x_mm": self.x_mm, "y_mm": self.y_mm, "u_px": self.u_px, "v_px": self.v_px, "note": self.note}
        return {k: v for k, v in d.items() if v not in (None, "")}


@dataclass
class Corrections:
    items: list[Correction]
    source: str = "<corrections>"
    sha256: str = ""
    text: str = ""

    def __len__(self) -> int:
        return len(self.items)

    def for_frame(self, frame: int | None, t_s: float | None, tol_s: float = 1e-6) -> list[Correction]:
        out = []
        for c in self.items:
            if c.frame is not None:
                if frame is not None and c.frame == frame:
                    out.append(c)
            elif t_s is not None and c.t_s is not None and abs(c.t_s - t_s) <= tol_s:
                out.append(c)
        return out

    def provenance(self) -> dict:
        return {"file": Path(self.source).name, "sha256": self.sha256, "corrections": len(self.items)}


def _num(row: dict, key: str, where: str) -> float | None:
    raw = (row.get(key) or "").strip()
    if raw == "":
        return None
    try:
        v = float(raw)
    except ValueError:
        raise VisionError(f"{where}: {key} = {raw!r} is not a number") from None
    if not math.isfinite(v):
        raise VisionError(f"{where}: {key} = {raw!r} must be finite")
    return v


def parse_corrections(text: str, source: str = "<corrections>") -> Corrections:
    """Corrections from CSV text (see the module docstring); VisionError naming the line of a bad row."""
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise VisionError(f"{source}: no corrections (expected a header 'frame,marker,x_mm,y_mm' and rows)")
    reader = csv.DictReader(lines)
    head = [h.strip() for h in reader.fieldnames or []]
    reader.fieldnames = head
    unknown = [h for h in head if h not in COLUMNS]
    if unknown:
        raise VisionError(f"{source}: unknown column(s) {', '.join(unknown)} (columns: {', '.join(COLUMNS)})")
    if "marker" not in head or not ({"frame", "t_s"} & set(head)):
        raise VisionError(f"{source}: the header needs 'marker' and 'frame' (or 't_s'), got {','.join(head)}")
    items = []
    for n, row in enumerate(reader, start=2):
        where = f"{source}, line {n}"
        frame = _num(row, "frame", where)
        t_s = _num(row, "t_s", where)
        marker = _num(row, "marker", where)
        if marker is None or marker < 0 or marker != int(marker):
            raise VisionError(f"{where}: marker must be an index from the base (0, 1, ...), got "
                              f"{row.get('marker')!r}")
        if frame is None and t_s is None:
            raise VisionError(f"{where}: give the frame (index) or t_s (time, s)")
        if frame is not None and (frame < 0 or frame != int(frame)):
            raise VisionError(f"{where}: frame must be an index (0, 1, ...), got {row.get('frame')!r}")
        action = (row.get("action") or "move").strip().lower() or "move"
        if action not in ACTIONS:
            raise VisionError(f"{where}: action {action!r} (choose {', '.join(ACTIONS)})")
        xy = (_num(row, "x_mm", where), _num(row, "y_mm", where))
        uv = (_num(row, "u_px", where), _num(row, "v_px", where))
        has_mm, has_px = None not in xy, None not in uv
        if action != "delete":
            if has_mm == has_px:
                raise VisionError(f"{where}: a {action} needs the position either in mm (x_mm, y_mm) or in "
                                  "pixels (u_px, v_px), not both and not neither")
        elif any(v is not None for v in xy + uv):
            raise VisionError(f"{where}: a delete takes no position")
        items.append(Correction(int(marker), action, None if frame is None else int(frame), t_s,
                                xy[0] if has_mm else None, xy[1] if has_mm else None,
                                uv[0] if has_px else None, uv[1] if has_px else None,
                                (row.get("note") or "").strip(), n))
    return Corrections(items, source, hashlib.sha256(text.encode()).hexdigest(), text)


def load_corrections(path) -> Corrections:
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise VisionError(f"corrections file {p} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise VisionError(f"corrections file {p}: cannot read it ({exc})") from None
    return parse_corrections(text, str(p))


def write_corrections(path, items: list[Correction]) -> None:
    """Write corrections in the file format above (the click tool's output)."""
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["frame", "t_s", "marker", "action", "x_mm", "y_mm", "u_px", "v_px", "note"])
        for c in items:
            w.writerow(["" if v is None else v for v in (c.frame, c.t_s, c.marker, c.action, c.x_mm, c.y_mm,
                                                          c.u_px, c.v_px, c.note)])


@dataclass
class Applied:
    """The corrected markers of one frame and what was changed (the provenance of each change)."""

    points_mm: np.ndarray
    changes: list[dict] = field(default_factory=list)


def apply_corrections(points_mm, corrections: list[Correction],
                      px_to_mm: Callable[[np.ndarray], np.ndarray] | None = None) -> Applied:
    """The frame's markers (N, 2) plane mm, base → tip, with `corrections` applied in order.
    `px_to_mm` maps (K, 2) pixels to plane mm (needed for corrections given in pixels)."""
    pts = [tuple(map(float, p)) for p in np.asarray(points_mm, float).reshape(-1, 2)]
    changes = []
    for c in corrections:
        if c.action != "delete":
            if c.x_mm is not None and c.y_mm is not None:  # the parser takes both or neither
                new = (float(c.x_mm), float(c.y_mm))
            else:
                if px_to_mm is None:
                    raise VisionError(f"correction at {c.where}: a position in pixels needs the camera "
                                      "calibration")
                q = np.asarray(px_to_mm(np.array([[c.u_px, c.v_px]], float)), float).reshape(2)
                new = (float(q[0]), float(q[1]))
        n = len(pts)
        limit = n if c.action == "insert" else n - 1
        if c.marker > limit:
            fix = f"insert at most at index {n}" if c.action == "insert" else f"no marker {c.marker}"
            raise VisionError(f"correction at {c.where} (line {c.line}): the frame has {n} markers "
                              f"(0..{n - 1}); {fix}")
        rec = {"marker": c.marker, "action": c.action, "line": c.line, "note": c.note}
        if c.action == "move":
            rec["from_mm"], rec["to_mm"] = list(pts[c.marker]), list(new)
            pts[c.marker] = new
        elif c.action == "insert":
            rec["to_mm"] = list(new)
            pts.insert(c.marker, new)
        else:
            rec["from_mm"] = list(pts.pop(c.marker))
        if c.u_px is not None:
            rec["clicked_px"] = [c.u_px, c.v_px]
        changes.append(rec)
    return Applied(np.asarray(pts, float).reshape(-1, 2), changes)
