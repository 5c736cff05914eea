"""Marker trajectories as a spreadsheet: one row per frame, Kinovea's CSV trajectory layout.

Kinovea's trajectory export (``File → Export → CSV``, `ExporterCSVTrajectory`) writes one row
per time stamp: a ``"Time"`` column (milliseconds) and a pair of columns
``"<name>/<point>/X"``, ``"<name>/<point>/Y"`` per tracked point, every cell quoted, a blank
cell where a track has no position.  `write_trajectories_csv` writes the same layout, so a
spreadsheet or a Kinovea user's import macro reads it unchanged:

* ``"Time"`` — ms since the first frame; ``"Frame"`` — the source's frame index (images: their
  order); ``"t_s"`` — the frame's absolute time (log time or video time, s);
* per marker id i (from the base): ``"marker i/mm/X"``, ``"marker i/mm/Y"`` (calibrated plane,
  mm), ``"marker i/px/X"``, ``"marker i/px/Y"`` (image pixels, origin top-left);
* the measurement tools of the frame (`vision.shape_measures.ShapeMeasures.columns`, units in
  the names: ``"theta0_deg"``, ``"tip_x_mm"``, ..., ``"distance_0-4_mm"``, ``"angle_0-2-4_deg"``);
* ``"rejected"`` (candidate blobs the detector rejected), ``"untracked"`` (accepted blobs neither
  tracked nor new) and ``"flags"`` (quality flags, ``;``-separated).

The decimal separator is ``.`` and the list separator ``,`` whatever the locale (Kinovea
switches to ``;`` with a comma decimal; a spreadsheet asks at import).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

__all__ = ["TrajectoryRow", "trajectory_columns", "write_trajectories_csv"]


@dataclass
class TrajectoryRow:
    """One frame: its markers (K, 2) in mm and px (NaN rows: missing), by marker id 0..K−1."""

    frame: int
    t_s: float
    points_mm: np.ndarray | None
    points_px: np.ndarray
    measures: dict[str, float] = field(default_factory=dict)
    rejected: int = 0
    untracked: int = 0
    flags: Sequence[str] = ()


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float | np.floating):
        return "" if not math.isfinite(v) else repr(float(v))
    return str(v)


def trajectory_columns(n_markers: int, measure_names: Sequence[str] = ()) -> list[str]:
    cols = ["Time", "Frame", "t_s"]
    for i in range(n_markers):
        cols += [f"marker {i}/mm/X", f"marker {i}/mm/Y", f"marker {i}/px/X", f"marker {i}/px/Y"]
    return cols + list(measure_names) + ["rejected", "untracked", "flags"]


def write_trajectories_csv(target, rows: Iterable[TrajectoryRow]) -> int:
    """Write the rows (a path or a text file) in the layout above; returns the number of rows.
    The marker columns cover every id any frame has (a robot that grows gains columns)."""
    rows = list(rows)
    n = max((len(r.points_px) for r in rows), default=0)
    names: list[str] = []
    for r in rows:
        names += [k for k in r.measures if k not in names]
    t0 = rows[0].t_s if rows else 0.0
    buf = io.StringIO()
    w = csv.writer(buf, quoting=csv.QUOTE_ALL, lineterminator="\n")
    w.writerow(trajectory_columns(n, names))
    for r in rows:
        line = [_cell(round((r.t_s - t0) * 1000.0, 3)), str(int(r.frame)), _cell(float(r.t_s))]
        mm = r.points_mm
        for i in range(n):
            have = i < len(r.points_px)
            xy = mm[i] if (mm is not None and have) else (math.nan, math.nan)
            uv = r.points_px[i] if have else (math.nan, math.nan)
            line += [_cell(float(xy[0])), _cell(float(xy[1])), _cell(float(uv[0])), _cell(float(uv[1]))]
        line += [_cell(r.measures.get(k)) for k in names]
        line += [str(int(r.rejected)), str(int(r.untracked)), ";".join(r.flags)]
        w.writerow(line)
    text = buf.getvalue()
    if hasattr(target, "write"):
        target.write(text)
    else:
        with open(target, "w", newline="", encoding="utf-8") as f:
            f.write(text)
    return len(rows)
