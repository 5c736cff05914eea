"""Tracking markers with identity across video frames.

Every frame is *re-detected* (no template, hence no drift of a first click): the
background-subtracted weighted centroid is recomputed in a region of interest around each
track's constant-velocity prediction.  When a track fails there (no dot, wrong size, moved
beyond the gate, two tracks on one dot), the whole frame is detected again and detections
are assigned to tracks with ``scipy.optimize.linear_sum_assignment`` on the distance to the
predictions, gated at ``gate_px`` (default 0.45 x the marker spacing).  A marker without an
assigned detection is reported *missing* (NaN), never invented; its track keeps its last
position and resumes when the marker reappears within the gate.

With a calibration, reported pixel centres have the disc eccentricity removed and are
mapped to plane mm (as :func:`vision.measure` does); tracking itself runs on the raw
centroids.

Identities are assigned on the first frame by ordering the markers from the base
(:func:`vision.order.order_from_base`, in plane mm with a calibration, else in pixels).
With ``new_tracks=True`` every frame is detected in full and a marker that appears later
(a robot extended between the capture steps of a log) gets the next identity (flag
``new:IDS``; several new ones numbered by their distance from marker 0); by default an
appearing blob is not a marker (``unassigned_blobs:N``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from common.errors import VisionError
from vision.calibration import Calibration
from vision.markers import MarkerSpec, find_markers, refine
from vision.order import order_from_base
from vision.plane import correct_eccentricity, pixels_to_plane


@dataclass
class TrackFrame:
    index: int
    t_s: float
    points_px: np.ndarray  # (K, 2) in identity order; NaN rows = missing
    points_mm: np.ndarray | None  # (K, 2) or None without a calibration
    missing: np.ndarray  # (K,) bool
    rejected: int = 0  # candidate blobs rejected (full-frame detections only)
    unassigned: int = 0  # accepted detections not assigned to a track
    full_detection: bool = False
    flags: list[str] = field(default_factory=list)

    def to_json(self, file: str) -> dict:
        markers = []
        for i in range(len(self.missing)):
            if self.missing[i]:
                markers.append({"id": i, "x_mm": None, "y_mm": None, "u_px": None, "v_px": None,
                                "missing": True})
            else:
                mm = self.points_mm[i] if self.points_mm is not None else (np.nan, np.nan)
                markers.append({"id": i, "x_mm": _num(mm[0]), "y_mm": _num(mm[1]),
                                "u_px": float(self.points_px[i, 0]), "v_px": float(self.points_px[i, 1]),
                                "missing": False})
        return {"file": file, "frame": self.index, "t_s": float(self.t_s), "markers": markers,
                "rejected": int(self.rejected), "flags": list(self.flags)}


def _num(x):
    return None if not np.isfinite(x) else float(x)


class Tracker:
    """Track markers across frames; call :meth:`update` once per frame."""

    def __init__(self, spec: MarkerSpec | str | None = "red", calibration: Calibration | None = None, *,
                 plane_offset_mm: float = 0.0, base_mm=None, base_px=None, gate_px: float | None = None,
                 roi_half: int | None = None, eccentricity: bool = True, new_tracks: bool = False):
        self.spec = MarkerSpec.parse(spec)
        self.new_tracks = new_tracks
        self.eccentricity = eccentricity
        self.cal = calibration
        self.offset = plane_offset_mm
        self.base_mm = base_mm
        self.base_px = base_px
        self.gate_px = gate_px
        self.roi_half = roi_half
        self.pos: np.ndarray | None = None  # (K, 2) last known positions
        self.vel: np.ndarray | None = None  # (K, 2) px/frame
        self.seen: np.ndarray | None = None  # (K,) bool: seen in the previous frame
        self.radius: np.ndarray | None = None
        self.missed: np.ndarray | None = None  # (K,) consecutive frames missing
        self.index = -1

    @property
    def n_markers(self) -> int:
        return 0 if self.pos is None else len(self.pos)

    def _init(self, image: np.ndarray) -> TrackFrame:
        det = find_markers(image, self.spec)
        if len(det) == 0:
            raise VisionError(f"no {self.spec} markers found in the first frame; cannot start tracking")
        if self.cal is not None:
            mm = pixels_to_plane(det.centers_px, self.cal, self.offset)
            chain, off = order_from_base(mm, self.base_mm)
        else:
            chain, off = order_from_base(det.centers_px, self.base_px)
        self.pos = det.centers_px[chain].copy()
        self.radius = det.radii_px[chain].copy()
        self.vel = np.zeros_like(self.pos)
        self.seen = np.ones(len(chain), bool)
        self.missed = np.zeros(len(chain), np.int64)
        if self.gate_px is None:
            if len(chain) >= 2:
                dd = np.linalg.norm(self.pos[:, None] - self.pos[None], axis=2)
                np.fill_diagonal(dd, np.inf)
                self.gate_px = 0.45 * float(np.median(dd.min(axis=1)))
            else:
                self.gate_px = 4.0 * float(self.radius[0])
        if self.roi_half is None:
            rmax = float(self.radius.max())
            self.roi_half = int(np.ceil(1.35 * rmax + 3.5))
        fr = self._frame(self.pos.copy(), np.zeros(len(chain), bool), len(det.rejected), len(off), True)
        return fr

    def _frame(self, pts, missing, rejected, unassigned, full, new_ids=()) -> TrackFrame:
        pts = pts.copy()
        pts[missing] = np.nan
        mm = None
        if self.cal is not None:
            mm = np.full_like(pts, np.nan)
            ok = ~missing
            if ok.any():
                if self.eccentricity and self.spec.kind != "aruco":
                    pts[ok] = correct_eccentricity(pts[ok], self.radius[ok], self.cal, self.offset)
                mm[ok] = pixels_to_plane(pts[ok], self.cal, self.offset)
        flags = []
        if missing.any():
            flags.append("missing:" + ",".join(str(i) for i in np.where(missing)[0]))
        if full:
            flags.append("full_detection")
        if len(new_ids):
            flags.append("new:" + ",".join(str(int(i)) for i in new_ids))
        if unassigned:
            flags.append(f"unassigned_blobs:{unassigned}")
        return TrackFrame(self.index, 0.0, pts, mm, missing.copy(), rejected, unassigned, full, flags)

    def update(self, image: np.ndarray, t_s: float | None = None) -> TrackFrame:
        self.index += 1
        if self.cal is not None:
            self.cal.check_image(image, f"frame {self.index}")
        if self.pos is None:
            fr = self._init(image)
        elif self.new_tracks:
            fr = self._full(image, self.pos + np.where(self.seen[:, None], self.vel, 0.0))
        else:
            fr = self._track(image)
        fr.t_s = float(self.index if t_s is None else t_s)
        return fr

    def _track(self, image: np.ndarray) -> TrackFrame:
        if not self.seen.all():  # a marker was missing: search the whole frame for it
            return self._full(image, self.pos + np.where(self.seen[:, None], self.vel, 0.0))
        pred = self.pos + self.vel
        ref = refine(image, pred, self.radius, self.spec, self.roi_half, passes=1)
        d = ref.centers - pred
        moved = np.hypot(d[:, 0], d[:, 1])
        again = moved > 0.5
        if again.any():  # re-centre the window on the dots the prediction missed by > 0.5 px
            r2 = refine(image, ref.centers[again], self.radius[again], self.spec, self.roi_half, passes=3)
            for name in ("centers", "radius", "contrast", "aspect", "center_ratio", "at_border", "shift"):
                getattr(ref, name)[again] = getattr(r2, name)
            d = ref.centers - pred
            moved = np.hypot(d[:, 0], d[:, 1])
        sp = self.spec
        ok = ((ref.contrast >= sp.threshold) & ~ref.at_border & (ref.center_ratio >= sp.min_center_ratio)
              & (ref.aspect <= sp.max_aspect) & (moved <= self.gate_px)
              & (np.abs(ref.radius / self.radius - 1.0) <= sp.size_tolerance)
              & (~again | (ref.shift < 0.05)))
        if ok.all():
            if len(ok) > 1:
                dd = np.linalg.norm(ref.centers[:, None] - ref.centers[None], axis=2)
                np.fill_diagonal(dd, np.inf)
                if dd.min() < self.radius.min():  # two tracks collapsed on one dot
                    return self._full(image, pred)
            none = np.zeros(len(ok), bool)
            self.vel = ref.centers - self.pos
            self.pos = ref.centers.copy()
            self.radius = 0.9 * self.radius + 0.1 * ref.radius  # follows slow changes of scale
            return self._frame(ref.centers, none, 0, 0, False)
        return self._full(image, pred)

    def _full(self, image: np.ndarray, pred: np.ndarray) -> TrackFrame:
        """Full-frame detection + gated Hungarian assignment to the predictions."""
        det = find_markers(image, self.spec)
        k = len(pred)
        pts = np.full((k, 2), np.nan)
        missing = np.ones(k, bool)
        unassigned = len(det)
        used = np.zeros(len(det), bool)
        if len(det):
            cost = np.linalg.norm(pred[:, None, :] - det.centers_px[None, :, :], axis=2)
            # a marker hidden for n frames may have moved: its gate grows up to 2x
            gate = (self.gate_px * np.minimum(1.0 + 0.25 * self.missed, 2.0))[:, None]
            big = 1e6
            rows, cols = linear_sum_assignment(np.where(cost <= gate, cost, big))
            for r, c in zip(rows, cols):
                if cost[r, c] <= gate[r, 0]:
                    pts[r] = det.centers_px[c]
                    self.radius[r] = 0.9 * self.radius[r] + 0.1 * det.radii_px[c]
                    missing[r] = False
                    used[c] = True
                    unassigned -= 1
        self._commit(pts, missing)
        new_ids = ()
        if self.new_tracks and unassigned:
            new = np.flatnonzero(~used)
            new = new[np.argsort(np.linalg.norm(det.centers_px[new] - self.pos[0], axis=1), kind="stable")]
            new_ids = np.arange(k, k + len(new))
            npx = det.centers_px[new]
            self.pos = np.vstack([self.pos, npx])
            self.vel = np.vstack([self.vel, np.zeros_like(npx)])
            self.seen = np.concatenate([self.seen, np.ones(len(new), bool)])
            self.radius = np.concatenate([self.radius, det.radii_px[new]])
            self.missed = np.concatenate([self.missed, np.zeros(len(new), np.int64)])
            pts = np.vstack([pts, npx])
            missing = np.concatenate([missing, np.zeros(len(new), bool)])
            unassigned -= len(new)
        return self._frame(pts, missing, len(det.rejected), unassigned, True, new_ids)

    def _commit(self, pts: np.ndarray, missing: np.ndarray) -> None:
        self.missed = np.where(missing, self.missed + 1, 0)
        ok = ~missing
        newv = np.zeros_like(self.vel)
        both = ok & self.seen
        newv[both] = pts[both] - self.pos[both]
        self.vel = np.where(both[:, None], newv, 0.0)
        self.pos[ok] = pts[ok]
        self.seen = ok.copy()
