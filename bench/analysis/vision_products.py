"""What `bench vision measure` makes of the frames besides its table: the trajectories CSV, the
annotated video and the measurement tools, with the operator's corrections applied.

`Products` gets every measured frame (`add_track` for a tracked video or log frame,
`add_measurement` for a single image) and writes, on `commit`, the trajectories CSV
(`vision.trajectories`, Kinovea's layout) and the annotated MP4 (`vision.overlay.frame_annotations`:
marker ids, trails, the measured centreline, the model's predicted shape, untracked blobs, a
scale bar and the time). Both are written under temporary names and renamed only on success.
The measurement tools (`vision.shape_measures`) run in the robot frame when the log records
the rig's camera frame, else in the plane frame.
"""

from __future__ import annotations

import os
import tempfile
from collections import deque
from pathlib import Path

import numpy as np

from vision.corrections import Corrections
from vision.overlay import draw_overlay, frame_annotations
from vision.plane import pixels_to_plane, plane_to_pixels, plane_to_robot_mm, robot_to_plane_mm
from vision.shape_measures import Tools, measure_shape
from vision.trajectories import TrajectoryRow, write_trajectories_csv
from vision.video import VideoWriter, playback_fps


def _tmp_beside(target: Path, suffix: str) -> Path:
    fd, name = tempfile.mkstemp(prefix=f".{target.name}-", suffix=suffix, dir=target.parent or Path("."))
    os.close(fd)
    return Path(name)


class Products:
    """The CSV / video / measures of one `bench vision measure` call (several inputs: one table and
    one video, in input order)."""

    def __init__(self, csv_path: str | None = None, video_path: str | None = None, *,
                 tools: Tools | None = None, trail_frames: int = 30, video_fps: float | None = None,
                 corrections: Corrections | None = None, plot_path: str | None = None):
        self.csv_path = Path(csv_path) if csv_path else None
        self.plot_path = Path(plot_path) if plot_path else None
        self.video_path = Path(video_path) if video_path else None
        self.tools = tools or Tools()
        self.trail_frames = trail_frames
        self.video_fps = video_fps
        self.corrections = corrections
        self.rows: list[TrajectoryRow] = []
        self.in_json = False  # the measures go into the --json entries too
        self.used_corrections: set[int] = set()
        self._frames_tmp: Path | None = None  # frames are drawn to a temporary video at a guessed rate
        self._video: VideoWriter | None = None
        self._times: list[float] = []
        self._trails: dict[int, deque] = {}
        self.source: str | None = None
        self.frame: dict = {}  # the robot camera frame of the source (measures in the robot frame), or {}
        self.model_mm: dict[float, np.ndarray] = {}
        self.calibration = None
        self.offset_mm = 0.0

    # -- the source -----------------------------------------------------------------------
    def start_source(self, path: str, calibration, offset_mm: float, *, frame: dict | None = None,
                     model_robot_mm: dict | None = None, times_s=None) -> None:
        """A new input: its calibration, plane offset, camera frame, model shapes {t_s: robot mm} and
        its frame times (the first input's set the video's frame rate unless --video-fps gives it)."""
        if self.video_fps is None and times_s is not None:
            self.video_fps = playback_fps(times_s)
        self.source = path
        self.calibration = calibration
        self.offset_mm = float(offset_mm or 0.0)
        self.frame = dict(frame or {})
        self.model_mm = {round(float(t), 6): robot_to_plane_mm(v, self.frame)
                         for t, v in (model_robot_mm or {}).items()}
        self._trails = {}

    @property
    def active(self) -> bool:
        return self.csv_path is not None or self.video_path is not None or self.plot_path is not None

    # -- frames ---------------------------------------------------------------------------
    def corrected(self, frame_index: int, t_s: float, points_mm: np.ndarray, points_px: np.ndarray):
        """(mm, px, flags): the frame's tracked markers with the corrections for it applied
        (move/insert: the marker is at the given position; delete: it is missing)."""
        if self.corrections is None:
            return points_mm, points_px, []
        cs = self.corrections.for_frame(frame_index, t_s)
        if not cs:
            return points_mm, points_px, []
        mm = np.array(points_mm, float).reshape(-1, 2)
        px = np.array(points_px, float).reshape(-1, 2)
        done = []
        for c in cs:
            self.used_corrections.add(c.line)
            if c.marker >= len(mm):
                grow = c.marker + 1 - len(mm)
                mm = np.vstack([mm, np.full((grow, 2), np.nan)])
                px = np.vstack([px, np.full((grow, 2), np.nan)])
            if c.action == "delete":
                mm[c.marker] = px[c.marker] = np.nan
            elif c.x_mm is not None:
                mm[c.marker] = (c.x_mm, c.y_mm)
                px[c.marker] = plane_to_pixels([[c.x_mm, c.y_mm]], self.calibration, self.offset_mm)[0] \
                    if self.calibration is not None else (np.nan, np.nan)
            else:
                px[c.marker] = (c.u_px, c.v_px)
                mm[c.marker] = pixels_to_plane([[c.u_px, c.v_px]], self.calibration, self.offset_mm)[0] \
                    if self.calibration is not None else (np.nan, np.nan)
            done.append(c.marker)
        return mm, px, ["corrected:" + ",".join(str(i) for i in sorted(set(done)))]

    def measures(self, points_mm) -> dict:
        """The measurement tools on a frame's markers (plane mm, by id) in the analysis frame."""
        if points_mm is None:
            return {}
        pts = np.asarray(points_mm, float).reshape(-1, 2)
        frame_pts = plane_to_robot_mm(pts, self.frame)
        return measure_shape(frame_pts, self.tools).columns()

    def add(self, image, *, frame_index: int, t_s: float, points_mm, points_px, missing, rejected: int,
            untracked_px, flags, last_px=None) -> dict:
        """One frame; returns its measures (for the JSON entry)."""
        m = self.measures(points_mm)
        untracked_px = np.zeros((0, 2)) if untracked_px is None else np.asarray(untracked_px, float)
        self.rows.append(TrajectoryRow(frame_index, float(t_s), None if points_mm is None else
                                       np.asarray(points_mm, float), np.asarray(points_px, float), m,
                                       int(rejected), len(untracked_px), list(flags)))
        if self.video_path is not None:
            self._draw(self.video_path, image, frame_index, t_s, points_mm, points_px, missing, untracked_px,
                       last_px)
        return m

    def _draw(self, video_path: Path, image, frame_index, t_s, points_mm, points_px, missing, untracked_px,
              last_px) -> None:
        from types import SimpleNamespace

        px = np.asarray(points_px, float).reshape(-1, 2)
        for i, p in enumerate(px):
            if np.all(np.isfinite(p)):
                self._trails.setdefault(i, deque(maxlen=self.trail_frames)).append(tuple(p))
        trails = {i: np.asarray(t) for i, t in self._trails.items() if len(t) >= 2}
        missing = np.asarray(missing, bool)
        fr = SimpleNamespace(points_px=px, missing=missing, points_mm=points_mm)
        model = self.model_mm.get(round(float(t_s), 6))
        t0 = self._times[0] if self._times else float(t_s)
        groups = frame_annotations(fr, self.calibration, offset_mm=self.offset_mm, trails=trails,
                                   model_mm=model,
                                   untracked_px=untracked_px,
                                   time_text=f"t {float(t_s) - t0:8.3f} s   frame {frame_index}",
                                   missing_px=None if last_px is None or not missing.any()
                                   else last_px[missing])
        img = draw_overlay(image, groups)
        if self._video is None:
            self._frames_tmp = _tmp_beside(video_path, ".mp4")
            self._video = VideoWriter(str(self._frames_tmp), self.video_fps or 10.0)
        self._video.write(img)
        self._times.append(float(t_s))

    # -- results --------------------------------------------------------------------------
    def unused_corrections(self) -> list:
        if self.corrections is None:
            return []
        return [c for c in self.corrections.items if c.line not in self.used_corrections]

    def commit(self) -> list[str]:
        """Write the CSV and the video; the lines to say on stderr."""
        said = []
        if self.csv_path is not None:
            from common.files import atomic_write

            with atomic_write(self.csv_path) as tmp:
                n = write_trajectories_csv(tmp, self.rows)
            said.append(f"wrote {self.csv_path} ({n} frames)")
        if self.video_path is not None and self._video is not None and self._frames_tmp is not None:
            self._video.close()
            os.replace(self._frames_tmp, self.video_path)
            self._frames_tmp = None
            said.append(f"wrote {self.video_path} ({self._video.frames} frames at {self._video.fps:g} fps)")
        if self.plot_path is not None:
            from common.files import atomic_write

            with atomic_write(self.plot_path) as tmp:
                self._plot(tmp)
            said.append(f"wrote {self.plot_path}")
        return said

    def _plot(self, path: Path) -> None:
        """The measurement tools over the frames: θ0 and the largest curvature, the tip's path, and
        the chosen distances/angles (one panel each), against the frame time."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        t0 = self.rows[0].t_s if self.rows else 0.0
        t = np.array([r.t_s - t0 for r in self.rows])

        def col(name: str) -> np.ndarray:
            return np.array([r.measures.get(name, np.nan) for r in self.rows], float)

        extra = [k for k in (self.rows[0].measures if self.rows else {})
                 if k.startswith(("distance_", "angle_"))]
        fig, axes = plt.subplots(1, 3 if extra else 2, figsize=(12 if extra else 8.5, 3.8))
        a1, a2 = axes[0], axes[1]
        a1.plot(t, col("theta0_deg"), "o-", ms=3, label="θ0 (deg)")
        a1b = a1.twinx()
        a1b.plot(t, col("curvature_max_1_m"), "s:", ms=3, color="C1", label="max |κ| (1/m)")
        a1.set_xlabel("time (s)")
        a1.set_ylabel("θ0, base → tip tangent (deg)")
        a1b.set_ylabel("largest curvature (1/m)", color="C1")
        a1.set_title("bending angle and curvature", fontsize=9)
        sc = a2.scatter(col("tip_x_mm"), col("tip_y_mm"), c=t, s=12, cmap="viridis")
        fig.colorbar(sc, ax=a2, label="time (s)")
        a2.set_xlabel("tip x (mm)")
        a2.set_ylabel("tip y (mm)")
        a2.set_aspect("equal", adjustable="datalim")
        a2.set_title("tip path" + (" (robot frame)" if self.frame else " (plane frame)"), fontsize=9)
        if extra:
            for k in extra:
                axes[2].plot(t, col(k), "o-", ms=3, label=k)
            axes[2].set_xlabel("time (s)")
            axes[2].legend(fontsize=7)
            axes[2].set_title("chosen tools", fontsize=9)
        fig.tight_layout()
        fig.savefig(path, dpi=110, format="png")
        plt.close(fig)

    def abort(self) -> None:
        if self._video is not None:
            self._video.close()
        if self._frames_tmp is not None:
            Path(self._frames_tmp).unlink(missing_ok=True)
            self._frames_tmp = None
