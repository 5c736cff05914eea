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

No blob is dropped silently: every frame's candidate blobs are counted (the colour mask's
components at the detection step, a fraction of a detection); when one lies near no track the
frame is detected in full and every accepted blob that is neither a track's marker nor a new
track is reported (``untracked_px``, counted in ``unassigned``), as are the candidates the
detector rejected (``rejected``). ``census=False`` tracks in the regions of interest only (the
fastest, for live high-rate tracking; a blob elsewhere goes unseen until a full detection).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from common.errors import VisionError
from vision.calibration import Calibration
from vision.markers import MarkerSpec, candidate_centres, find_markers, refine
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
    untracked_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # blobs not tracked, not new

    def to_json(self, file: str) -> dict:
        markers: list[dict[str, Any]] = []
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
                "rejected": int(self.rejected),
                "untracked": [[float(u), float(v)] for u, v in self.untracked_px],
                "flags": list(self.flags)}


def _num(x):
    return None if not np.isfinite(x) else float(x)


class Tracker:
    """Track markers across frames; call :meth:`update` once per frame."""

    def __init__(self, spec: MarkerSpec | str | None = "red", calibration: Calibration | None = None, *,
                 plane_offset_mm: float = 0.0, base_mm=None, base_px=None, gate_px: float | None = None,
                 roi_half: int | None = None, eccentricity: bool = True, new_tracks: bool = False,
                 census: bool = True):
        self.spec = MarkerSpec.parse(spec)
        self.census = census  # False: ROI tracking only (the fastest; blobs elsewhere go unseen)
        self.new_tracks = new_tracks
        self.eccentricity = eccentricity
        self.cal = calibration
        self.offset = plane_offset_mm
        self.base_mm = base_mm
        self.base_px = base_px
        # None: derived from the first frame's markers (spacing, size)
        self._auto_gate, self._auto_roi = gate_px is None, roi_half is None
        self.gate_px: float = 0.0 if gate_px is None else gate_px
        self.roi_half: int = 0 if roi_half is None else roi_half
        # the tracks, empty until the first frame (which finds at least one marker or raises)
        self.pos = np.zeros((0, 2))  # (K, 2) last known positions
        self.vel = np.zeros((0, 2))  # (K, 2) px/frame
        self.seen = np.zeros(0, bool)  # (K,) bool: seen in the previous frame
        self.radius = np.zeros(0)
        self.missed = np.zeros(0, np.int64)  # (K,) consecutive frames missing
        self.index = -1

    @property
    def n_markers(self) -> int:
        return len(self.pos)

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
        if self._auto_gate:
            if len(chain) >= 2:
                dd = np.linalg.norm(self.pos[:, None] - self.pos[None], axis=2)
                np.fill_diagonal(dd, np.inf)
                self.gate_px = 0.45 * float(np.median(dd.min(axis=1)))
            else:
                self.gate_px = 4.0 * float(self.radius[0])
        if self._auto_roi:
            rmax = float(self.radius.max())
            self.roi_half = int(np.ceil(1.35 * rmax + 3.5))
        fr = self._frame(self.pos.copy(), np.zeros(len(chain), bool), len(det.rejected), len(off), True)
        fr.untracked_px = det.centers_px[off].copy()
        return fr

    def _frame(self, pts, missing, rejected, unassigned, full, new_ids=(), radii=None) -> TrackFrame:
        """`radii`: the detections' radii for the eccentricity correction (default the tracks')."""
        pts = pts.copy()
        radii = self.radius if radii is None else radii
        pts[missing] = np.nan
        mm = None
        if self.cal is not None:
            mm = np.full_like(pts, np.nan)
            ok = ~missing
            if ok.any():
                if self.eccentricity and self.spec.kind != "aruco":
                    pts[ok] = correct_eccentricity(pts[ok], radii[ok], self.cal, self.offset)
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
        if not self.n_markers:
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
            rejected, untracked = self._census(image, ref.centers) if self.census else (0, np.zeros((0, 2)))
            fr = self._frame(ref.centers, none, rejected, len(untracked), False)
            fr.untracked_px = untracked
            return fr
        return self._full(image, pred)

    def _census(self, image: np.ndarray, tracked_px: np.ndarray) -> tuple[int, np.ndarray]:
        """Every blob of the frame besides the ROI tracking: the candidate blobs of the colour mask
        (`candidate_centres`, a fraction of a full detection) that lie near no track mean nothing
        new; only when one does is the frame detected in full, and (rejected candidates, (U, 2)
        accepted blobs that are none of the tracked markers) reported."""
        cand = candidate_centres(image, self.spec)
        if len(cand) == 0:
            return 0, np.zeros((0, 2))
        near = np.linalg.norm(cand[:, None, :] - tracked_px[None, :, :], axis=2).min(axis=1)
        if np.all(near <= max(self.gate_px, 2.0 * float(self.radius.max()))):
            return 0, np.zeros((0, 2))
        det = find_markers(image, self.spec)
        if len(det) == 0:
            return len(det.rejected), np.zeros((0, 2))
        cost = np.linalg.norm(tracked_px[:, None, :] - det.centers_px[None, :, :], axis=2)
        rows, cols = linear_sum_assignment(np.where(cost <= self.gate_px, cost, 1e6))
        used = np.zeros(len(det), bool)
        used[[c for r, c in zip(rows, cols) if cost[r, c] <= self.gate_px]] = True
        return len(det.rejected), det.centers_px[~used].copy()

    def _full(self, image: np.ndarray, pred: np.ndarray) -> TrackFrame:
        """Full-frame detection + gated Hungarian assignment to the predictions."""
        det = find_markers(image, self.spec)
        k = len(pred)
        pts = np.full((k, 2), np.nan)
        radii = self.radius.copy()
        missing = np.ones(k, bool)
        unassigned = len(det)
        used = np.zeros(len(det), bool)
        if len(det):
            cost = np.linalg.norm(pred[:, None, :] - det.centers_px[None, :, :], axis=2)
            # a marker hidden for n frames may have moved: its gate grows up to 2x
            gate = (self.gate_px * np.minimum(1.0 + 0.25 * self.missed, 2.0))[:, None]
            pairs: Iterable[tuple[int, int]]
            if self.new_tracks:  # a growing robot: identities follow the chain (see _chain_pairs)
                pairs = _chain_pairs(cost, det.centers_px, pred, self.gate_px)
                gate = np.full_like(gate, np.inf)
            else:
                pairs = zip(*linear_sum_assignment(np.where(cost <= gate, cost, 1e6)))
            for r, c in pairs:
                if cost[r, c] <= gate[r, 0]:
                    pts[r] = det.centers_px[c]
                    radii[r] = det.radii_px[c]
                    self.radius[r] = 0.9 * self.radius[r] + 0.1 * det.radii_px[c]
                    missing[r] = False
                    used[c] = True
                    unassigned -= 1
        self._commit(pts, missing)
        new_ids: tuple[int, ...] | np.ndarray = ()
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
            radii = np.concatenate([radii, det.radii_px[new]])
            missing = np.concatenate([missing, np.zeros(len(new), bool)])
            unassigned -= len(new)
            used[new] = True
        fr = self._frame(pts, missing, len(det.rejected), unassigned, True, new_ids, radii=radii)
        fr.untracked_px = det.centers_px[~used].copy() if len(det) else np.zeros((0, 2))
        return fr

    def _commit(self, pts: np.ndarray, missing: np.ndarray) -> None:
        self.missed = np.where(missing, self.missed + 1, 0)
        ok = ~missing
        newv = np.zeros_like(self.vel)
        both = ok & self.seen
        newv[both] = pts[both] - self.pos[both]
        self.vel = np.where(both[:, None], newv, 0.0)
        self.pos[ok] = pts[ok]
        self.seen = ok.copy()


def _chain_pairs(cost: np.ndarray, det_px: np.ndarray, pred: np.ndarray,
                 gate_px: float) -> list[tuple[int, int]]:
    """(track, detection) pairs of a robot that may grow between frames: the tracks (ids in base
    order) and the detections ordered along the chain from the base (`order_from_base`, from the
    detection nearest track 0) are aligned monotonically (dynamic programming, as a sequence
    alignment): a pair costs its distance, a skipped track (missing) or detection (new or off the
    robot) costs `gate_px`, a pair farther than 4 gates is not allowed. Displacements larger than
    the gate — a grown robot sags more toward the tip — keep their identity as long as the order
    along the robot holds."""
    k = len(pred)
    ref = pred[0] if np.all(np.isfinite(pred[0])) else None
    chain, _off = order_from_base(det_px, ref)
    n = len(chain)
    c = cost[:, chain]
    big = np.inf
    dp = np.full((k + 1, n + 1), big)
    dp[0, :] = np.arange(n + 1) * gate_px
    dp[:, 0] = np.arange(k + 1) * gate_px
    move = np.zeros((k + 1, n + 1), np.int8)  # 1 pair, 2 skip track, 3 skip detection
    for i in range(1, k + 1):
        for j in range(1, n + 1):
            d = c[i - 1, j - 1]
            best, how = dp[i - 1, j] + gate_px, 2
            if dp[i, j - 1] + gate_px < best:
                best, how = dp[i, j - 1] + gate_px, 3
            if d <= 4.0 * gate_px and dp[i - 1, j - 1] + d < best:
                best, how = dp[i - 1, j - 1] + d, 1
            dp[i, j], move[i, j] = best, how
    pairs = []
    i, j = k, n
    while i > 0 and j > 0:
        if move[i, j] == 1:
            pairs.append((i - 1, int(chain[j - 1])))
            i, j = i - 1, j - 1
        elif move[i, j] == 2:
            i -= 1
        else:
            j -= 1
    return pairs[::-1]
