"""Marker detection with sub-pixel centres: saturated colour dots or ArUco markers.

Colour dots:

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

from common.errors import ConfigError
from vision.boards import aruco_dictionary

SOFT = 0.1  # soft threshold of the centroid weights, fraction of the peak score
_HUE_RE = re.compile(r"^hue:([0-9.]+)-([0-9.]+)$")


@dataclass(frozen=True)
class MarkerSpec:
    """What a marker looks like.  Parse ``"red"``, ``"hue:H1-H2"`` (degrees 0-360; H1 > H2
    wraps through 0, e.g. ``hue:340-20``) or ``"aruco:DICT"`` with :meth:`parse`."""

    kind: str = "red"  # "red" | "hue" | "aruco"
    hue_deg: tuple[float, float] | None = None
    dictionary: str | None = None
    threshold: float = 40.0  # colour score (DN) a dot must exceed
    min_radius_px: float = 2.5
    max_radius_px: float = 40.0
    size_tolerance: float = 0.35  # relative radius deviation from the median dot
    max_aspect: float = 1.6  # sqrt(lambda1 / lambda2) of the weighted second moments
    min_center_ratio: float = 0.6  # score at the centre / peak score (rings have a hole)
    decimation: int | None = None  # candidate search step (px); None: ~1.2 x min_radius_px

    def __post_init__(self) -> None:
        if self.kind == "hue" and self.hue_deg is None:
            raise ConfigError("MarkerSpec(kind='hue') needs hue_deg=(H1, H2) degrees")
        if self.kind == "aruco" and self.dictionary is None:
            raise ConfigError("MarkerSpec(kind='aruco') needs dictionary (e.g. 'DICT_4X4_50')")

    @property
    def hue_window(self) -> tuple[float, float]:
        """(H1, H2) degrees of a ``hue`` spec."""
        assert self.hue_deg is not None  # __post_init__
        return self.hue_deg

    @property
    def aruco_name(self) -> str:
        """The ArUco dictionary name of an ``aruco`` spec."""
        assert self.dictionary is not None  # __post_init__
        return self.dictionary

    @property
    def step(self) -> int:
        """Candidate-search decimation: a dot of radius >= min_radius_px always contains a
        sample within step/sqrt(2) px of its centre (the covering radius of the grid)."""
        if self.decimation is not None:
            return max(1, int(self.decimation))
        return max(1, min(4, int(1.2 * self.min_radius_px)))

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
            return f"hue:{self.hue_window[0]:g}-{self.hue_window[1]:g}"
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
        return _hue_score(bgr, spec.hue_window)
    b = bgr[..., 0].astype(np.int16)
    g = bgr[..., 1].astype(np.int16)
    r = bgr[..., 2].astype(np.int16)
    return (r - np.maximum(b, g)).astype(np.float32)


def _score_mask_small(small: np.ndarray, spec: MarkerSpec) -> np.ndarray:
    if spec.kind == "hue":
        return (_hue_score(small, spec.hue_window) > spec.threshold * 0.5).astype(np.uint8)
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
    shift: np.ndarray  # (M,) movement in the last pass (px): convergence


def _roi_score(image: np.ndarray, ys: np.ndarray, xs: np.ndarray, spec: MarkerSpec,
               clipped: bool) -> np.ndarray:
    """(M, k, k) float32 colour score of the ROIs (rows ``ys`` (M, k), columns ``xs`` (M, k))."""
    m, k = ys.shape
    if clipped:  # some ROI leaves the image: gather with clipped indices (edge replicated)
        roi = image[ys[:, :, None], xs[:, None, :]]
    else:  # slicing copies are much faster than an advanced-indexing gather
        roi = np.empty((m, k, k, 3), dtype=image.dtype)
        for i, (y0, x0) in enumerate(zip(ys[:, 0].tolist(), xs[:, 0].tolist())):
            roi[i] = image[y0:y0 + k, x0:x0 + k]
    if spec.kind == "hue":
        return _hue_score(roi, spec.hue_window)
    mosaic = roi.reshape(m * k, k, 3)
    b, g, r = cv2.split(mosaic)
    return cv2.subtract(r.astype(np.float32), cv2.max(b, g).astype(np.float32)).reshape(m, k, k)


def refine(image: np.ndarray, guesses: np.ndarray, radius_guess: np.ndarray | float, spec: MarkerSpec,
           half: int | None = None, passes: int = 2) -> Refined:
    """Background-subtracted, score-weighted centroids of the dots near ``guesses`` (M, 2).

    Each ROI (2*half+1 px square, all the same size so the work is a few numpy/OpenCV
    operations on an (M, k, k) stack) has its background (median of the ROI border)
    subtracted and a soft threshold (10 % of the peak) applied; the centre is the centroid of
    the remaining weights inside a square window of half-width 1.35 r + 2 around the current
    estimate, re-centred ``passes`` times.  The
    equivalent radius is sqrt(m00 / (pi * peak)) (blur-invariant), the aspect ratio comes
    from the weighted second moments, and ``center_ratio`` is the 3x3 mean score at the
    centre over the peak (low for rings)."""
    g = np.asarray(guesses, dtype=np.float64).reshape(-1, 2)
    m = len(g)
    rg = np.broadcast_to(np.asarray(radius_guess, dtype=np.float64), (m,)).astype(np.float32)
    if m == 0:
        z = np.zeros(0)
        return Refined(np.zeros((0, 2)), z, z, z, z, np.zeros(0, bool), z)
    hh, ww = image.shape[:2]
    if half is None:
        half = int(np.ceil(1.35 * float(rg.max()) + 4))
    k = 2 * half + 1
    ci = np.rint(g).astype(np.int64)
    ar = np.arange(-half, half + 1)
    ys = ci[:, 1:2] + ar[None, :]
    xs = ci[:, 0:1] + ar[None, :]
    at_border = (ys[:, 0] < 0) | (ys[:, -1] >= hh) | (xs[:, 0] < 0) | (xs[:, -1] >= ww)
    clipped = bool(at_border.any())
    if clipped:
        ys = np.clip(ys, 0, hh - 1)
        xs = np.clip(xs, 0, ww - 1)
    sc = _roi_score(image, ys, xs, spec, clipped)
    border = np.concatenate([sc[:, 0, :], sc[:, -1, :], sc[:, 1:-1, 0], sc[:, 1:-1, -1]], axis=1)
    nb = border.shape[1] // 2
    bg = np.partition(border, nb, axis=1)[:, nb]  # median of the ROI border
    a = sc - bg[:, None, None]
    c = ar.astype(np.float32)
    c2 = c * c
    cx = (g[:, 0] - ci[:, 0]).astype(np.float32)
    cy = (g[:, 1] - ci[:, 1]).astype(np.float32)
    # peak score near the guess; soft threshold: only weights above SOFT x peak count (this
    # removes residual structured background such as the robot body under a dot, and noise)
    r0 = min(half, int(np.ceil(float(rg.max()))) + 1)
    peak = a[:, half - r0:half + r0 + 1, half - r0:half + r0 + 1].reshape(m, -1).max(axis=1)
    w = a - (SOFT * peak)[:, None, None]
    np.maximum(w, 0.0, out=w)
    hw = (1.35 * rg + 2.0)[:, None]
    shift = np.zeros(m, dtype=np.float32)
    for _ in range(max(1, passes)):
        # square window |x - cx| <= hw, |y - cy| <= hw, applied separably: W @ [mx, mx x, mx x^2]
        mx = (np.abs(c[None, :] - cx[:, None]) <= hw).astype(np.float32)
        my = (np.abs(c[None, :] - cy[:, None]) <= hw).astype(np.float32)
        wx = np.matmul(w, np.stack([mx, mx * c, mx * c2], axis=2))  # (M, k, 3), rows = y
        m00 = (my * wx[..., 0]).sum(axis=1) + 1e-12
        ncx = (my * wx[..., 1]).sum(axis=1) / m00
        ncy = (my * c * wx[..., 0]).sum(axis=1) / m00
        shift = np.hypot(ncx - cx, ncy - cy)
        cx, cy = ncx, ncy
    mxx = (my * wx[..., 2]).sum(axis=1) / m00 - cx * cx
    myy = (my * c2 * wx[..., 0]).sum(axis=1) / m00 - cy * cy
    mxy = (my * c * wx[..., 1]).sum(axis=1) / m00 - cx * cy
    tr = mxx + myy
    disc = np.sqrt(np.maximum((mxx - myy) ** 2 / 4 + mxy ** 2, 0.0))
    l1, l2 = tr / 2 + disc, np.maximum(tr / 2 - disc, 1e-9)
    aspect = np.sqrt(l1 / l2)
    radius = np.sqrt(m00 / (np.pi * (1.0 - SOFT) * np.maximum(peak, 1e-9)))
    ix = np.minimum(np.maximum(np.rint(cx).astype(np.int64) + half, 1), k - 2)
    iy = np.minimum(np.maximum(np.rint(cy).astype(np.int64) + half, 1), k - 2)
    o = np.array([-1, 0, 1])
    block = a[np.arange(m)[:, None, None], (iy[:, None] + o)[:, :, None], (ix[:, None] + o)[:, None, :]]
    ratio = block.reshape(m, 9).sum(axis=1) / (9.0 * np.maximum(peak, 1e-9))
    centers = np.stack([ci[:, 0] + cx.astype(np.float64), ci[:, 1] + cy.astype(np.float64)], axis=1)
    return Refined(centers, radius.astype(np.float64), peak.astype(np.float64), aspect, ratio, at_border,
                   shift.astype(np.float64))


_REASONS = ("low contrast", "touches the image border", "ring (hollow centre)", "elongated", "too small",
            "too large", "too small for a marker", "too large for a marker")


def gate_codes(ref: Refined, spec: MarkerSpec, relative: bool = True) -> np.ndarray:
    """Rejection code per refined blob: -1 accepted, else an index into ``_REASONS``
    (the first failing test, in that order).  Vectorised."""
    conds = [ref.contrast < spec.threshold, ref.at_border, ref.center_ratio < spec.min_center_ratio,
             ref.aspect > spec.max_aspect, ref.radius < spec.min_radius_px, ref.radius > spec.max_radius_px]
    code = np.select(conds, list(range(len(conds))), default=-1)
    if relative:
        ok = code < 0
        if ok.sum() >= 3:
            rel = ref.radius / float(np.median(ref.radius[ok])) - 1.0
            code = np.where(ok & (rel < -spec.size_tolerance), 6, code)
            code = np.where(ok & (rel > spec.size_tolerance), 7, code)
    return code


def gate(ref: Refined, spec: MarkerSpec, relative: bool = True) -> list[str | None]:
    """Reason for rejecting each refined blob (None = accepted)."""
    return [None if c < 0 else _REASONS[c] for c in gate_codes(ref, spec, relative).tolist()]


# ---- detection ---------------------------------------------------------------------------
def check_image(image) -> np.ndarray:
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ConfigError("expected an (H, W, 3) uint8 BGR image")
    return image


def _detect_aruco(image: np.ndarray, spec: MarkerSpec) -> Detections:
    p = cv2.aruco.DetectorParameters()
    p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    det = cv2.aruco.ArucoDetector(aruco_dictionary(spec.aruco_name), p)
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


def _components(image: np.ndarray, spec: MarkerSpec):
    """(stats (N, 5), centres (N, 2) full-resolution px, (sx, sy)) of the candidate blobs: the
    connected components of the colour mask at the detection step's resolution."""
    f = spec.step
    hh, ww = image.shape[:2]
    if f > 1:
        dw, dh = ww // f, hh // f
        small = cv2.resize(image, (dw, dh), interpolation=cv2.INTER_NEAREST_EXACT)
        sx, sy = ww / dw, hh / dh  # small pixel i samples full pixel floor((i + 0.5) * s)
    else:
        small, sx, sy = image, 1.0, 1.0
    bw = _score_mask_small(small, spec)
    n, _, stats, cents = cv2.connectedComponentsWithStatsWithAlgorithm(bw, 8, cv2.CV_32S, cv2.CCL_GRANA)
    return stats[1:], (cents[1:] + 0.5) * (sx, sy) - 0.5, (sx, sy)


def candidate_centres(image: np.ndarray, spec: MarkerSpec | str | None = None) -> np.ndarray:
    """(N, 2) coarse centres (px) of every candidate blob of the colour mask — accepted or not by
    `find_markers`; the cheap census of a tracker (ArUco: the detected markers' centres)."""
    spec = MarkerSpec.parse(spec)
    check_image(image)
    if spec.kind == "aruco":
        return _detect_aruco(image, spec).centers_px
    return _components(image, spec)[1]


def find_markers(image: np.ndarray, spec: MarkerSpec | str | None = None) -> Detections:
    """Detect markers in a BGR image; returns accepted centres and rejected blobs."""
    spec = MarkerSpec.parse(spec)
    check_image(image)
    if spec.kind == "aruco":
        return _detect_aruco(image, spec)
    st, centres, (sx, sy) = _components(image, spec)
    f = spec.step
    if len(st) == 0:
        return Detections(np.zeros((0, 2)), np.zeros(0), np.zeros(0), None, [])
    area = st[:, cv2.CC_STAT_AREA].astype(np.float64) * (sx * sy)
    r_est = np.sqrt(area / np.pi)
    bw_, bh_ = st[:, cv2.CC_STAT_WIDTH] * sx, st[:, cv2.CC_STAT_HEIGHT] * sy
    ext = np.maximum(bw_, bh_) / np.maximum(np.minimum(bw_, bh_), 1.0)
    too_large = r_est > 2.0 * spec.max_radius_px
    elongated = ~too_large & (ext > 3.0) & (np.maximum(bw_, bh_) > 2 * f)
    rejected: list[Rejected] = []
    for i in np.where(too_large | elongated)[0]:
        rejected.append(Rejected((float(centres[i, 0]), float(centres[i, 1])), float(r_est[i]),
                                 "too large" if too_large[i] else "elongated"))
    keep = np.where(~(too_large | elongated))[0]
    rg = np.maximum(r_est[keep], 0.25 * (bw_[keep] + bh_[keep]))
    ref = refine(image, centres[keep], np.maximum(rg, spec.min_radius_px), spec)
    codes = gate_codes(ref, spec)
    ok = codes < 0
    idx = np.where(ok)[0]
    if len(idx) > 1:  # one dot split into several low-resolution pieces: keep one centre
        d = np.linalg.norm(ref.centers[idx, None] - ref.centers[None, idx], axis=2)
        close = np.triu(d < np.maximum(ref.radius[idx, None], ref.radius[None, idx]), 1)
        for a, b in zip(*np.where(close)):
            if ok[idx[a]] and ok[idx[b]]:
                ok[idx[b]] = False
    for j in np.flatnonzero(codes >= 0).tolist():
        rejected.append(Rejected((float(ref.centers[j, 0]), float(ref.centers[j, 1])),
                                 float(ref.radius[j]), _REASONS[codes[j]]))
    return Detections(ref.centers[ok], ref.radius[ok], ref.contrast[ok], None, rejected)


def detect_markers(image: np.ndarray, spec: MarkerSpec | str | None = None) -> np.ndarray:
    """(N, 2) float array of sub-pixel marker centres (pixels, unordered)."""
    return find_markers(image, spec).centers_px
