"""Marker detection with sub-pixel centres: saturated colour dots or ArUco markers.

Colour dots (vision_anchors.md section 3.1 "recommended recipe"):

1. candidates: a colour score (red: R - max(G, B); ``hue:H1-H2``: saturation x value inside
   the hue range) on a 2x-decimated frame, a fixed threshold, ``connectedComponentsWithStats``;
2. refinement on small full-resolution regions of interest, all candidates at once
   (vectorised): the local background (median of the ROI border) is subtracted and the
   centre is the score-weighted centroid inside a circular window around the blob -- a
   background-subtracted grey-weighted centroid, not the moments of a thresholded blob;
3. gates: contrast, radius (half-maximum area) within ``[min_radius_px, max_radius_px]`` and
   within ``size_tolerance`` of the median dot, aspect ratio of the second moments
   (elongated pieces), the score at the centre relative to the peak (rings/washers have a
   hole), blobs touching the image border.  Specular glints are unsaturated (low score)
   and tiny, so they fail the colour threshold or the radius gate.

ArUco: ``cv2.aruco.ArucoDetector`` with sub-pixel corner refinement; the centre is the
intersection of the diagonals (the projective image of the square's centre).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import cv2
import numpy as np

from bench.errors import ConfigError
from vision.boards import aruco_dictionary

_HUE_RE = re.compile(r"^hue:([0-9.]+)-([0-9.]+)$")


@dataclass(frozen=True)
class MarkerSpec:
    """What a marker looks like.  Parse ``"red"``, ``"hue:H1-H2"`` (degrees 0-360; H1 > H2
    wraps through 0, e.g. ``hue:340-20``) or ``"aruco:DICT"`` with :meth:`parse`."""

    kind: str = "red"  # "red" | "hue" | "aruco"
    hue_deg: tuple[float, float] | None = None
    dictionary: str | None = None
    threshold: float = 40.0  # colour score (DN) a dot must exceed
    min_radius_px: float = 2.0
    max_radius_px: float = 40.0
    size_tolerance: float = 0.35  # relative radius deviation from the median dot
    max_aspect: float = 1.6  # sqrt(lambda1 / lambda2) of the weighted second moments
    min_center_ratio: float = 0.6  # score at the centre / peak score (rings have a hole)
    decimation: int = 2

    @classmethod
    def parse(cls, text: str | MarkerSpec | None, **kw) -> MarkerSpec:
        if isinstance(text, MarkerSpec):
            return text
        t = (text or "red").strip()
        if t.lower() == "red":
            return cls("red", **kw)
        m = _HUE_RE.match(t.lower())
        if m:
            h1, h2 = float(m.group(1)), float(m.group(2))
            if not (0 <= h1 <= 360 and 0 <= h2 <= 360) or h1 == h2:
                raise ConfigError(f"bad marker spec {text!r}: hue bounds must be distinct degrees in 0-360")
            return cls("hue", hue_deg=(h1, h2), **kw)
        if t.lower().startswith("aruco:"):
            name = t.split(":", 1)[1]
            aruco_dictionary(name)
            return cls("aruco", dictionary=name, **kw)
        raise ConfigError(f"bad marker spec {text!r}: use red, hue:H1-H2 (degrees) or aruco:DICT "
                          "(e.g. aruco:DICT_4X4_50)")

    def __str__(self) -> str:
        if self.kind == "hue":
            return f"hue:{self.hue_deg[0]:g}-{self.hue_deg[1]:g}"
        if self.kind == "aruco":
            return f"aruco:{self.dictionary}"
        return "red"


@dataclass
class Rejected:
    center_px: tuple[float, float]
    radius_px: float
    reason: str


@dataclass
class Detections:
    """Accepted markers (pixel centres, radius and contrast per marker; ArUco ids) and the
    rejected candidate blobs with the reason."""

    centers_px: np.ndarray  # (N, 2)
    radii_px: np.ndarray  # (N,)
    contrast: np.ndarray  # (N,) peak score above background (DN)
    ids: np.ndarray | None = None  # ArUco ids (N,)
    rejected: list[Rejected] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.centers_px)


# ---- colour score ------------------------------------------------------------------------
def _hue_score(bgr: np.ndarray, hue_deg: tuple[float, float]) -> np.ndarray:
    shp = bgr.shape
    hsv = cv2.cvtColor(np.ascontiguousarray(bgr).reshape(-1, shp[-2], 3), cv2.COLOR_BGR2HSV_FULL)
    h = hsv[..., 0].astype(np.float32) * (360.0 / 256.0)
    h1, h2 = hue_deg
    inside = (h >= h1) & (h <= h2) if h1 < h2 else (h >= h1) | (h <= h2)
    sc = hsv[..., 1].astype(np.float32) * hsv[..., 2].astype(np.float32) * (1.0 / 255.0)
    return np.where(inside, sc, 0.0).reshape(shp[:-1]).astype(np.float32)


def colour_score(bgr: np.ndarray, spec: MarkerSpec) -> np.ndarray:
    """Float32 colour score of a (..., 3) BGR array (red: R - max(G, B), may be negative)."""
    if spec.kind == "hue":
        return _hue_score(bgr, spec.hue_deg)
    b = bgr[..., 0].astype(np.int16)
    g = bgr[..., 1].astype(np.int16)
    r = bgr[..., 2].astype(np.int16)
    return (r - np.maximum(b, g)).astype(np.float32)


def _score_mask_small(small: np.ndarray, spec: MarkerSpec) -> np.ndarray:
    if spec.kind == "hue":
        return (_hue_score(small, spec.hue_deg) > spec.threshold * 0.5).astype(np.uint8)
    b, g, r = cv2.split(small)
    d = cv2.subtract(r, cv2.max(b, g))
    _, bw = cv2.threshold(d, spec.threshold * 0.5, 255, cv2.THRESH_BINARY)
    return bw


# ---- batched sub-pixel refinement --------------------------------------------------------
@dataclass
class Refined:
    centers: np.ndarray  # (M, 2)
    radius: np.ndarray  # (M,) half-maximum radius
    contrast: np.ndarray  # (M,)
    aspect: np.ndarray  # (M,)
    center_ratio: np.ndarray  # (M,)
    at_border: np.ndarray  # (M,) bool


def refine(image: np.ndarray, guesses: np.ndarray, radius_guess: np.ndarray | float, spec: MarkerSpec,
           half: int | None = None) -> Refined:
    """Background-subtracted, score-weighted centroids of the dots near ``guesses`` (M, 2).

    All ROIs share one size (2*half+1), so the work is a few numpy operations on an
    (M, h, w) stack regardless of M."""
    g = np.asarray(guesses, dtype=np.float64).reshape(-1, 2)
    m = len(g)
    rg = np.broadcast_to(np.asarray(radius_guess, dtype=np.float64), (m,))
    if m == 0:
        z = np.zeros(0)
        return Refined(np.zeros((0, 2)), z, z, z, z, np.zeros(0, bool))
    hh, ww = image.shape[:2]
    if half is None:
        half = int(np.ceil(1.5 * rg.max() + 4))
    k = 2 * half + 1
    ci = np.rint(g).astype(np.int64)
    ar = np.arange(-half, half + 1)
    ys = ci[:, 1:2] + ar[None, :]
    xs = ci[:, 0:1] + ar[None, :]
    at_border = (ys.min(1) < 0) | (ys.max(1) >= hh) | (xs.min(1) < 0) | (xs.max(1) >= ww)
    ysc = np.clip(ys, 0, hh - 1)
    xsc = np.clip(xs, 0, ww - 1)
    roi = image[ysc[:, :, None], xsc[:, None, :]]  # (M, k, k, 3)
    sc = colour_score(roi, spec)
    border = np.concatenate([sc[:, 0, :], sc[:, -1, :], sc[:, 1:-1, 0], sc[:, 1:-1, -1]], axis=1)
    bg = np.median(border, axis=1)
    a = sc - bg[:, None, None]
    # pixel coordinates relative to the integer ROI centre
    dx = ar.astype(np.float32)[None, None, :]
    dy = ar.astype(np.float32)[None, :, None]
    # pass 1: window of the coarse radius around the guess
    off = (g - ci).astype(np.float32)
    win_r = (rg + 2.0).astype(np.float32)[:, None, None]
    d2 = (dx - off[:, 0, None, None]) ** 2 + (dy - off[:, 1, None, None]) ** 2
    a1 = np.where(d2 <= win_r ** 2, a, 0.0)
    peak = a1.reshape(m, -1).max(axis=1)
    halfmax = a1 > (0.5 * peak)[:, None, None]
    area = halfmax.reshape(m, -1).sum(axis=1)
    r_half = np.sqrt(area / np.pi)
    w1 = np.where(halfmax, a1, 0.0)
    s1 = w1.reshape(m, -1).sum(axis=1) + 1e-9
    cx1 = (w1 * dx).reshape(m, -1).sum(axis=1) / s1
    cy1 = (w1 * dy).reshape(m, -1).sum(axis=1) / s1
    # pass 2: every positive weight inside a window of r_half + margin around pass 1
    r2 = (r_half + 2.0 + 0.35 * r_half).astype(np.float32)[:, None, None]
    d2 = (dx - cx1[:, None, None]) ** 2 + (dy - cy1[:, None, None]) ** 2
    w = np.where(d2 <= r2 ** 2, np.maximum(a, 0.0), 0.0)
    s = w.reshape(m, -1).sum(axis=1) + 1e-9
    cx = (w * dx).reshape(m, -1).sum(axis=1) / s
    cy = (w * dy).reshape(m, -1).sum(axis=1) / s
    ddx = dx - cx[:, None, None]
    ddy = dy - cy[:, None, None]
    mxx = (w * ddx * ddx).reshape(m, -1).sum(axis=1) / s
    myy = (w * ddy * ddy).reshape(m, -1).sum(axis=1) / s
    mxy = (w * ddx * ddy).reshape(m, -1).sum(axis=1) / s
    tr = mxx + myy
    disc = np.sqrt(np.maximum((mxx - myy) ** 2 / 4 + mxy ** 2, 0.0))
    l1, l2 = tr / 2 + disc, np.maximum(tr / 2 - disc, 1e-9)
    aspect = np.sqrt(l1 / l2)
    # score at the centre (3x3 mean around the centroid) relative to the peak
    ix = np.clip(np.rint(cx).astype(np.int64) + half, 1, k - 2)
    iy = np.clip(np.rint(cy).astype(np.int64) + half, 1, k - 2)
    idx = np.arange(m)
    cval = sum(a[idx, iy + oy, ix + ox] for oy in (-1, 0, 1) for ox in (-1, 0, 1)) / 9.0
    ratio = cval / np.maximum(peak, 1e-9)
    centers = np.stack([ci[:, 0] + cx, ci[:, 1] + cy], axis=1)
    return Refined(centers, r_half, peak, aspect, ratio, at_border)


def gate(ref: Refined, spec: MarkerSpec, relative: bool = True) -> list[str | None]:
    """Reason for rejecting each refined blob (None = accepted)."""
    reasons: list[str | None] = []
    for i in range(len(ref.centers)):
        if ref.contrast[i] < spec.threshold:
            reasons.append("low contrast")
        elif ref.at_border[i]:
            reasons.append("touches the image border")
        elif ref.center_ratio[i] < spec.min_center_ratio:
            reasons.append("ring (hollow centre)")
        elif ref.aspect[i] > spec.max_aspect:
            reasons.append("elongated")
        elif ref.radius[i] < spec.min_radius_px:
            reasons.append("too small")
        elif ref.radius[i] > spec.max_radius_px:
            reasons.append("too large")
        else:
            reasons.append(None)
    if relative:
        ok = [i for i, r in enumerate(reasons) if r is None]
        if len(ok) >= 3:
            med = float(np.median(ref.radius[ok]))
            for i in ok:
                rel = ref.radius[i] / med - 1.0
                if rel > spec.size_tolerance:
                    reasons[i] = "too large for a marker"
                elif rel < -spec.size_tolerance:
                    reasons[i] = "too small for a marker"
    return reasons


# ---- detection ---------------------------------------------------------------------------
def check_image(image) -> np.ndarray:
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ConfigError("expected an (H, W, 3) uint8 BGR image")
    return image


def _detect_aruco(image: np.ndarray, spec: MarkerSpec) -> Detections:
    p = cv2.aruco.DetectorParameters()
    p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    det = cv2.aruco.ArucoDetector(aruco_dictionary(spec.dictionary), p)
    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    corners, ids, rejected = det.detectMarkers(gray)
    ids = np.asarray(ids).reshape(-1).astype(np.int64) if ids is not None else np.zeros(0, np.int64)
    cs, rs = [], []
    for c in corners:
        q = np.asarray(c, dtype=np.float64).reshape(4, 2)
        # intersection of the diagonals q0-q2 and q1-q3
        d1, d2 = q[2] - q[0], q[3] - q[1]
        a = np.array([d1, -d2]).T
        t = np.linalg.solve(a, q[1] - q[0])[0]
        cs.append(q[0] + t * d1)
        rs.append(0.25 * (np.linalg.norm(d1) + np.linalg.norm(d2)))
    order = np.argsort(ids, kind="stable")
    centers = np.asarray(cs, dtype=np.float64).reshape(-1, 2)[order]
    rej = [Rejected(tuple(np.asarray(r, float).reshape(4, 2).mean(0)), 0.0, "not a valid marker")
           for r in rejected]
    return Detections(centers, np.asarray(rs, float)[order], np.full(len(cs), np.nan), ids[order], rej)


def find_markers(image: np.ndarray, spec: MarkerSpec | str | None = None) -> Detections:
    """Detect markers in a BGR image; returns accepted centres and rejected blobs."""
    spec = MarkerSpec.parse(spec)
    check_image(image)
    if spec.kind == "aruco":
        return _detect_aruco(image, spec)
    f = max(1, int(spec.decimation))
    small = image[::f, ::f] if f > 1 else image
    small = np.ascontiguousarray(small)
    bw = _score_mask_small(small, spec)
    n, _, stats, cents = cv2.connectedComponentsWithStats(bw, connectivity=8)
    if n <= 1:
        return Detections(np.zeros((0, 2)), np.zeros(0), np.zeros(0), None, [])
    st = stats[1:]
    area = st[:, cv2.CC_STAT_AREA].astype(np.float64) * f * f
    r_est = np.sqrt(area / np.pi)
    bw_, bh_ = st[:, cv2.CC_STAT_WIDTH] * f, st[:, cv2.CC_STAT_HEIGHT] * f
    centres = cents[1:] * f + (f - 1) / 2.0
    rejected: list[Rejected] = []
    keep = []
    for i in range(len(st)):
        ext = max(bw_[i], bh_[i]) / max(min(bw_[i], bh_[i]), 1)
        c = (float(centres[i, 0]), float(centres[i, 1]))
        if r_est[i] > 2.0 * spec.max_radius_px:
            rejected.append(Rejected(c, float(r_est[i]), "too large"))
        elif ext > 3.0 and max(bw_[i], bh_[i]) > 2 * f:
            rejected.append(Rejected(c, float(r_est[i]), "elongated"))
        elif r_est[i] < 0.4 * spec.min_radius_px:
            rejected.append(Rejected(c, float(r_est[i]), "too small"))
        else:
            keep.append(i)
    keep = np.asarray(keep, dtype=np.int64)
    ref = refine(image, centres[keep], np.maximum(r_est[keep], 0.5 * (bw_[keep] + bh_[keep]) / 2), spec)
    reasons = gate(ref, spec)
    ok = np.array([r is None for r in reasons], dtype=bool)
    for j, r in enumerate(reasons):
        if r is not None:
            rejected.append(Rejected((float(ref.centers[j, 0]), float(ref.centers[j, 1])),
                                     float(ref.radius[j]), r))
    return Detections(ref.centers[ok], ref.radius[ok], ref.contrast[ok], None, rejected)


def detect_markers(image: np.ndarray, spec: MarkerSpec | str | None = None) -> np.ndarray:
    """(N, 2) float array of sub-pixel marker centres (pixels, unordered)."""
    return find_markers(image, spec).centers_px
