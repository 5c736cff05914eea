"""Simulated camera: a pinhole camera with OpenCV lens distortion looking obliquely at the
bending plane, rendering marker dots, distractor blobs, a robot body and calibration boards.

Every image is rendered by *inverse mapping*: each pixel is split into S x S sub-samples,
each sub-sample is back-projected (``cv2.undistortPoints`` iterated to convergence, then a
ray / plane intersection) onto the plane of the shape, and the shape's indicator function
is averaged.  Coverage is therefore exact up to the sub-sampling (area anti-aliasing)
*including* lens distortion and perspective, and it is deterministic.

Ground truth.  :meth:`SimCameraModel.project` gives the analytic projection (with
distortion) of a 3-D centre -- the truth the vision tests use.  The area centroid of an
imaged disc is *not* exactly that projection (perspective / distortion eccentricity,
the parallax of a point off the plane); :meth:`SimCameraModel.disc_centroid_px` computes the exact
area centroid of the imaged disc (shoelace centroid of the projected boundary), so tests
can account for the difference: below 0.01 px for dots of a few pixels, up to ~0.04 px for
10 px dots seen 15 degrees off-axis with distortion.  A centroid estimator measures the
area centroid; ``vision.measure`` removes the offset with the calibration
(``vision.plane.correct_eccentricity``) and the tests compare with the analytic projection.

Plane points are ``(x_mm, y_mm, h_mm)``: plane-frame coordinates (board frame: origin at
the first inner corner, x along the first row, y along the columns) and ``h_mm`` the
height *toward the camera* (markers on the robot's surface sit at h = robot radius).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import cast

import cv2
import numpy as np

from drivers.camera import encode_image
from vision.boards import BoardSpec

_CRIT = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 60, 1e-10)

MARKER_RED_BGR = (35.0, 35.0, 205.0)
BACKGROUND_BGR = (150.0, 152.0, 148.0)
BODY_BGR = (105.0, 108.0, 110.0)


def rotation(tilt_x_deg: float = 0.0, tilt_y_deg: float = 0.0, roll_deg: float = 0.0) -> np.ndarray:
    """Board->camera rotation Rz(roll) @ Ry(tilt_y) @ Rx(tilt_x)."""
    ax, ay, az = (math.radians(a) for a in (tilt_x_deg, tilt_y_deg, roll_deg))
    rx = np.array([[1, 0, 0], [0, math.cos(ax), -math.sin(ax)], [0, math.sin(ax), math.cos(ax)]])
    ry = np.array([[math.cos(ay), 0, math.sin(ay)], [0, 1, 0], [-math.sin(ay), 0, math.cos(ay)]])
    rz = np.array([[math.cos(az), -math.sin(az), 0], [math.sin(az), math.cos(az), 0], [0, 0, 1]])
    return rz @ ry @ rx


def look_at_pose(distance_mm: float, target_mm: Sequence[float] = (0.0, 0.0), tilt_x_deg: float = 0.0,
                 tilt_y_deg: float = 0.0, roll_deg: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(rvec, tvec_mm) of the plane frame in the camera frame such that the plane point
    ``target_mm`` lies on the optical axis at ``distance_mm``, the plane tilted by the angles."""
    r = rotation(tilt_x_deg, tilt_y_deg, roll_deg)
    target = np.array([target_mm[0], target_mm[1], 0.0])
    t = np.array([0.0, 0.0, float(distance_mm)]) - r @ target
    rvec, _ = cv2.Rodrigues(r)
    return rvec.ravel(), t


@dataclass(frozen=True)
class SimCameraModel:
    """Intrinsics, distortion (k1, k2, p1, p2, k3), image size and the plane pose
    (plane frame -> camera frame: X_cam = R(rvec) X_plane + tvec_mm)."""

    width: int = 800
    height: int = 600
    fx: float = 900.0
    fy: float | None = None  # default fx
    cx: float | None = None
    cy: float | None = None
    dist: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    rvec: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tvec_mm: tuple[float, float, float] = (0.0, 0.0, 500.0)
    _cache: dict = field(default_factory=dict, compare=False, repr=False, hash=False)

    def __post_init__(self):
        if self.fy is None:
            object.__setattr__(self, "fy", self.fx)
        if self.cx is None:
            object.__setattr__(self, "cx", (self.width - 1) / 2.0)
        if self.cy is None:
            object.__setattr__(self, "cy", (self.height - 1) / 2.0)
        object.__setattr__(self, "dist", tuple(float(d) for d in self.dist))
        object.__setattr__(self, "rvec", tuple(float(d) for d in np.ravel(self.rvec)))
        object.__setattr__(self, "tvec_mm", tuple(float(d) for d in np.ravel(self.tvec_mm)))
        if len(self.dist) != 5 or len(self.rvec) != 3 or len(self.tvec_mm) != 3:
            raise ValueError("SimCameraModel: dist needs 5 values (k1,k2,p1,p2,k3), rvec and tvec_mm 3")

    @classmethod
    def from_dict(cls, d: dict) -> SimCameraModel:
        """From a config section.  Keys: ``width``, ``height`` (or ``image_size = [w, h]``),
        ``fx``, ``fy`` (default fx), ``cx``, ``cy`` (default image centre), ``dist`` =
        [k1, k2, p1, p2, k3] (or the keys k1..k3, p1, p2), and the plane pose either as
        ``rvec`` + ``tvec_mm`` or as ``distance_mm`` [+ ``target_mm``, ``tilt_x_deg``,
        ``tilt_y_deg``, ``roll_deg``]."""
        d = dict(d)
        w, h = d.get("image_size", (d.get("width", 800), d.get("height", 600)))
        fx = float(d.get("fx", 900.0))
        dist = d.get("dist")
        if dist is None:
            dist = [float(d.get(k, 0.0)) for k in ("k1", "k2", "p1", "p2", "k3")]
        if "rvec" in d or "tvec_mm" in d:
            rvec, tvec = d.get("rvec", (0, 0, 0)), d.get("tvec_mm", (0, 0, 500))
        else:
            rvec, tvec = look_at_pose(float(d.get("distance_mm", 500.0)), d.get("target_mm", (0.0, 0.0)),
                                      float(d.get("tilt_x_deg", 0.0)), float(d.get("tilt_y_deg", 0.0)),
                                      float(d.get("roll_deg", 0.0)))
        return cls(int(w), int(h), fx, float(d.get("fy", fx)), d.get("cx"), d.get("cy"), tuple(dist),
                   tuple(np.ravel(rvec)), tuple(np.ravel(tvec)))

    def with_pose(self, rvec, tvec_mm) -> SimCameraModel:
        return replace(self, rvec=tuple(np.ravel(rvec)), tvec_mm=tuple(np.ravel(tvec_mm)), _cache={})

    # ---- geometry -----------------------------------------------------------------------
    @property
    def camera_matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], dtype=np.float64)

    @property
    def dist_coeffs(self) -> np.ndarray:
        return np.array(self.dist, dtype=np.float64)

    @property
    def image_size(self) -> tuple[int, int]:
        return (self.width, self.height)

    @property
    def R(self) -> np.ndarray:
        return cv2.Rodrigues(np.array(self.rvec, dtype=np.float64))[0]

    @property
    def toward_camera(self) -> float:
        """+1 or -1: the sign of the plane-frame z axis pointing toward the camera."""
        n = self.R[:, 2]
        return 1.0 if float(n @ -np.array(self.tvec_mm)) > 0 else -1.0

    def plane_to_3d(self, points_mm) -> np.ndarray:
        """(N,2|3) (x, y[, h toward camera]) -> (N,3) plane-frame coordinates."""
        p = np.atleast_2d(np.asarray(points_mm, dtype=np.float64))
        out = np.zeros((len(p), 3))
        out[:, :2] = p[:, :2]
        if p.shape[1] > 2:
            out[:, 2] = p[:, 2] * self.toward_camera
        return out

    def project(self, points_mm) -> np.ndarray:
        """Analytic projection (pinhole + distortion) of plane points (x, y[, h]) -> (N,2) px."""
        obj = self.plane_to_3d(points_mm)
        if len(obj) == 0:
            return np.zeros((0, 2))
        px, _ = cv2.projectPoints(obj, np.array(self.rvec), np.array(self.tvec_mm), self.camera_matrix,
                                  self.dist_coeffs)
        return px.reshape(-1, 2)

    def disc_centroid_px(self, centers_mm, radius_mm: float, n: int = 2048) -> np.ndarray:
        """Exact area centroid (px) of the imaged discs: shoelace centroid of the projected
        boundary (differs from :meth:`project` by the perspective/distortion eccentricity)."""
        c = np.atleast_2d(np.asarray(centers_mm, dtype=np.float64))
        a = np.linspace(0, 2 * np.pi, n, endpoint=False)
        out = []
        for row in c:
            h = row[2] if len(row) > 2 else 0.0
            ring = np.stack([row[0] + radius_mm * np.cos(a), row[1] + radius_mm * np.sin(a),
                             np.full(n, h)], axis=1)
            p = self.project(ring)
            x, y = p[:, 0], p[:, 1]
            xs, ys = np.roll(x, -1), np.roll(y, -1)
            cross = x * ys - xs * y
            area = cross.sum() / 2
            out.append([((x + xs) * cross).sum() / (6 * area), ((y + ys) * cross).sum() / (6 * area)])
        return np.array(out).reshape(-1, 2)

    def calibration(self):
        """The exact :class:`vision.Calibration` of this camera (truth, for simulation)."""
        from vision.calibration import Calibration

        return Calibration(self.image_size, self.camera_matrix, self.dist_coeffs, np.array(self.rvec),
                           np.array(self.tvec_mm), 0.0, [], 0.0, "sim-truth", [], None)

    def mm_per_px(self) -> float:
        """Approximate plane scale at the image centre (mm per pixel)."""
        return float(np.linalg.norm(self.tvec_mm)) / self.fx

    # ---- inverse mapping ---------------------------------------------------------------
    def _normalized(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        pts = np.stack([u.ravel(), v.ravel()], axis=1).astype(np.float64).reshape(-1, 1, 2)
        if not any(self.dist):
            k = self.camera_matrix
            return np.stack([(pts[:, 0, 0] - k[0, 2]) / k[0, 0], (pts[:, 0, 1] - k[1, 2]) / k[1, 1]], axis=1)
        return cv2.undistortPoints(pts, self.camera_matrix, self.dist_coeffs, None, None, None,
                                   _CRIT).reshape(-1, 2)

    def _plane_hits(self, rays: np.ndarray, h_mm: float = 0.0) -> np.ndarray:
        """Plane-frame (x, y) of normalized rays (N,2) hitting the plane at height h."""
        r = self.R
        t = np.array(self.tvec_mm)
        n = r[:, 2]
        z_plane = h_mm * self.toward_camera
        denom = rays[:, 0] * n[0] + rays[:, 1] * n[1] + n[2]
        lam = (n @ t + z_plane) / denom
        # p = R^T (lam d - t)
        x = lam * (r[0, 0] * rays[:, 0] + r[1, 0] * rays[:, 1] + r[2, 0]) - r[:, 0] @ t
        y = lam * (r[0, 1] * rays[:, 0] + r[1, 1] * rays[:, 1] + r[2, 1]) - r[:, 1] @ t
        return np.stack([x, y], axis=1)

    def _subsample_grid(self, x0: int, y0: int, x1: int, y1: int, s: int):
        """Stratified, jittered sub-samples (deterministic): a regular grid would quantise the
        position of near-axis-aligned edges to 1/s px; jitter makes that error average out."""
        off = (np.arange(s) + 0.5) / s - 0.5
        us = (np.arange(x0, x1)[:, None] + off[None, :]).ravel()
        vs = (np.arange(y0, y1)[:, None] + off[None, :]).ravel()
        uu, vv = np.meshgrid(us, vs)
        rng = np.random.default_rng([x0, y0, x1, y1, s])
        uu = uu + rng.uniform(-0.5, 0.5, uu.shape) / s
        vv = vv + rng.uniform(-0.5, 0.5, vv.shape) / s
        return uu, vv

    def _full_rays(self, s: int) -> np.ndarray:
        key = ("full", s)
        if key not in self._cache:
            uu, vv = self._subsample_grid(0, 0, self.width, self.height, s)
            self._cache[key] = self._normalized(uu, vv).astype(np.float64)
        return self._cache[key]


# ---- shapes ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Shape:
    """A flat shape in a plane parallel to the bending plane, at height ``h_mm``.

    kind: "disc" (radius_mm), "ring" (radius_mm, inner_mm), "stick" (length_mm, width_mm,
    angle_deg), "aruco" (``marker_id`` of ``dictionary``, side length_mm incl. the black
    border, angle_deg; drawn black/white with a one-cell white quiet zone).  ``color_bgr``
    is the colour of the other kinds."""

    kind: str
    center_mm: tuple[float, float]
    radius_mm: float = 2.0
    inner_mm: float = 0.0
    length_mm: float = 0.0
    width_mm: float = 0.0
    angle_deg: float = 0.0
    h_mm: float = 0.0
    color_bgr: tuple[float, float, float] = MARKER_RED_BGR
    marker_id: int = 0
    dictionary: str = "DICT_4X4_50"

    def extent_mm(self) -> float:
        if self.kind == "aruco":
            return 0.5 * math.sqrt(2.0) * self.length_mm * 1.5
        if self.kind == "stick":
            return 0.5 * math.hypot(self.length_mm, self.width_mm)
        return self.radius_mm

    def inside(self, xy: np.ndarray) -> np.ndarray:
        dx = xy[:, 0] - self.center_mm[0]
        dy = xy[:, 1] - self.center_mm[1]
        if self.kind == "disc":
            return dx * dx + dy * dy <= self.radius_mm ** 2
        if self.kind == "ring":
            d2 = dx * dx + dy * dy
            return (d2 <= self.radius_mm ** 2) & (d2 >= self.inner_mm ** 2)
        if self.kind == "stick":
            a = math.radians(self.angle_deg)
            along = dx * math.cos(a) + dy * math.sin(a)
            across = -dx * math.sin(a) + dy * math.cos(a)
            return (np.abs(along) <= self.length_mm / 2) & (np.abs(across) <= self.width_mm / 2)
        raise ValueError(f"unknown shape kind {self.kind!r}")


def _shape_box(model: SimCameraModel, shape: Shape, pad: int = 0) -> tuple[int, int, int, int] | None:
    """Pixel box (x0, y0, x1, y1) a shape covers (plus `pad` px), None when outside the image."""
    ext = shape.extent_mm()
    a = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    ring = np.stack([shape.center_mm[0] + ext * np.cos(a), shape.center_mm[1] + ext * np.sin(a),
                     np.full(a.size, shape.h_mm)], axis=1)
    px = model.project(ring)
    x0 = max(int(np.floor(px[:, 0].min())) - 2 - pad, 0)
    y0 = max(int(np.floor(px[:, 1].min())) - 2 - pad, 0)
    x1 = min(int(np.ceil(px[:, 0].max())) + 3 + pad, model.width)
    y1 = min(int(np.ceil(px[:, 1].max())) + 3 + pad, model.height)
    if x1 <= x0 or y1 <= y0:
        return None
    return x0, y0, x1, y1


def _paint_shape(img: np.ndarray, model: SimCameraModel, shape: Shape, s: int,
                 normalized: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None) -> None:
    box = _shape_box(model, shape)
    if box is None:
        return
    x0, y0, x1, y1 = box
    uu, vv = model._subsample_grid(x0, y0, x1, y1, s)
    xy = model._plane_hits((normalized or model._normalized)(uu, vv), shape.h_mm)
    roi = img[y0:y1, x0:x1]
    if shape.kind == "aruco":
        _paint_aruco(roi, shape, xy, (y1 - y0, x1 - x0), s)
        return
    hit = shape.inside(xy)
    cov = hit.reshape(y1 - y0, s, x1 - x0, s).mean(axis=(1, 3))[..., None]
    roi *= (1.0 - cov).astype(np.float32)
    roi += (cov * np.asarray(shape.color_bgr, dtype=np.float64)).astype(np.float32)


def _paint_aruco(roi: np.ndarray, shape: Shape, xy: np.ndarray, hw: tuple[int, int], s: int,
                 white: float = 235.0, black: float = 25.0) -> None:
    from vision.boards import aruco_dictionary

    d = aruco_dictionary(shape.dictionary)
    n = d.markerSize + 2
    bits = cv2.aruco.generateImageMarker(d, int(shape.marker_id), n, borderBits=1) > 127
    a = math.radians(shape.angle_deg)
    dx = xy[:, 0] - shape.center_mm[0]
    dy = xy[:, 1] - shape.center_mm[1]
    u = dx * math.cos(a) + dy * math.sin(a)
    v = -dx * math.sin(a) + dy * math.cos(a)
    half = shape.length_mm / 2
    cell = shape.length_mm / n
    zone = (np.abs(u) <= half + cell) & (np.abs(v) <= half + cell)
    i = np.floor((u + half) / cell).astype(np.int64)
    j = np.floor((v + half) / cell).astype(np.int64)
    inner = zone & (i >= 0) & (i < n) & (j >= 0) & (j < n)
    val = np.where(zone, white, 0.0)
    val[inner] = np.where(bits[j[inner], i[inner]], white, black)
    h, w = hw
    cov = zone.reshape(h, s, w, s).mean(axis=(1, 3))[..., None]
    col = val.reshape(h, s, w, s).mean(axis=(1, 3))[..., None]
    roi *= (1.0 - cov).astype(np.float32)
    roi += col.astype(np.float32)


def markers_as_shapes(points_mm, radius_mm: float, color_bgr=MARKER_RED_BGR) -> list[Shape]:
    p = np.atleast_2d(np.asarray(points_mm, dtype=np.float64))
    return [Shape("disc", (float(r[0]), float(r[1])), radius_mm=radius_mm,
                  h_mm=float(r[2]) if len(r) > 2 else 0.0, color_bgr=tuple(color_bgr)) for r in p]


def random_distractors(points_mm, radius_mm: float, seed: int = 0, *, area_mm=None,
                       kinds: Iterable[str] = ("stick", "ring", "glint", "big", "small"),
                       clearance_mm: float | None = None) -> list[Shape]:
    """One distractor of each kind, placed at random away from the markers: an elongated red
    piece, a red washer (ring), a specular glint (tiny, bright, unsaturated), a red dot 2.5x too
    large and one 0.35x too small.  ``area_mm`` = (x0, y0, x1, y1) where to place them."""
    rng = np.random.default_rng(seed)
    p = np.atleast_2d(np.asarray(points_mm, dtype=np.float64))
    if area_mm is None:
        area_mm = (p[:, 0].min() - 30, p[:, 1].min() - 30, p[:, 0].max() + 30, p[:, 1].max() + 30)
    clear = clearance_mm if clearance_mm is not None else 6 * radius_mm
    h = float(np.mean(p[:, 2])) if p.shape[1] > 2 else 0.0
    out: list[Shape] = []
    placed = [q[:2] for q in p]
    for kind in kinds:
        for _ in range(1000):
            c = rng.uniform(area_mm[:2], area_mm[2:])
            if all(np.hypot(*(c - q)) > clear for q in placed):
                break
        placed.append(c)
        c = (float(c[0]), float(c[1]))
        if kind == "stick":
            out.append(Shape("stick", c, length_mm=6 * radius_mm, width_mm=1.2 * radius_mm,
                             angle_deg=float(rng.uniform(0, 180)), h_mm=h))
        elif kind == "ring":
            out.append(Shape("ring", c, radius_mm=1.3 * radius_mm, inner_mm=0.7 * radius_mm, h_mm=h))
        elif kind == "glint":
            out.append(Shape("disc", c, radius_mm=0.3 * radius_mm, h_mm=h, color_bgr=(245.0, 245.0, 255.0)))
        elif kind == "big":
            out.append(Shape("disc", c, radius_mm=2.5 * radius_mm, h_mm=h))
        elif kind == "small":
            out.append(Shape("disc", c, radius_mm=0.35 * radius_mm, h_mm=h))
        else:
            raise ValueError(f"unknown distractor kind {kind!r}")
    return out


# ---- rendering ---------------------------------------------------------------------------
def _finish(img: np.ndarray, blur_sigma_px: float, noise_sigma: float, seed: int) -> np.ndarray:
    img = np.asarray(img, dtype=np.float32)
    if blur_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_sigma_px, borderType=cv2.BORDER_REPLICATE)
    if noise_sigma > 0:
        rng = np.random.default_rng(seed)
        noise = rng.standard_normal(img.shape, dtype=np.float32)
        noise *= np.float32(noise_sigma)
        img = img + noise
    np.rint(img, out=img)
    np.clip(img, 0, 255, out=img)
    return img.astype(np.uint8)


def _background(model: SimCameraModel, color_bgr, gradient: float) -> np.ndarray:
    img = np.empty((model.height, model.width, 3), dtype=np.float32)
    img[:] = np.asarray(color_bgr, dtype=np.float32)
    if gradient:
        ramp = (np.arange(model.width, dtype=np.float32) - model.width / 2) * np.float32(gradient)
        img += ramp[None, :, None]
    return img


def _paint_body(img: np.ndarray, model: SimCameraModel, centerline_mm, body_radius_mm: float, color) -> None:
    """A grey band of half-width body_radius_mm along the centreline (at h=0), anti-aliased."""
    c = np.atleast_2d(np.asarray(centerline_mm, dtype=np.float64))
    if len(c) < 2 or body_radius_mm <= 0:
        return
    # densify the centreline so the band follows distortion
    seg = [c[0, :2]]
    for a, b in zip(c[:-1, :2], c[1:, :2]):
        n = max(2, int(np.hypot(*(b - a)) / 2.0))
        seg.extend(a + (b - a) * t for t in np.linspace(0, 1, n)[1:])
    px = model.project(np.asarray(seg))
    width = 2 * body_radius_mm / model.mm_per_px()
    pad = int(np.ceil(width)) + 2
    x0 = max(int(np.floor(px[:, 0].min())) - pad, 0)
    y0 = max(int(np.floor(px[:, 1].min())) - pad, 0)
    x1 = min(int(np.ceil(px[:, 0].max())) + pad, model.width)
    y1 = min(int(np.ceil(px[:, 1].max())) + pad, model.height)
    if x1 <= x0 or y1 <= y0:
        return
    layer = np.zeros((y1 - y0, x1 - x0), dtype=np.uint8)
    shift = 4
    pts = np.rint((px - (x0, y0)) * (1 << shift)).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(layer, [pts], False, 255, max(1, int(round(width))), cv2.LINE_AA, shift)
    a = (layer.astype(np.float32) * np.float32(1.0 / 255.0))[..., None]
    roi = img[y0:y1, x0:x1]
    roi *= 1.0 - a
    roi += a * np.asarray(color, dtype=np.float32)


def render_markers(model: SimCameraModel, points_mm, radius_mm: float, *, color_bgr=MARKER_RED_BGR,
                   background_bgr=BACKGROUND_BGR, gradient: float = 0.0, distractors: Sequence[Shape] = (),
                   body_centerline_mm=None, body_radius_mm: float = 0.0, body_bgr=BODY_BGR,
                   blur_sigma_px: float = 0.0, noise_sigma: float = 0.0, seed: int = 0,
                   supersample: int = 8) -> np.ndarray:
    """Render marker dots (physical ``radius_mm``) at plane points (N, 2|3) = (x, y[, h toward
    camera]) in mm; returns an (H, W, 3) uint8 BGR image.  Order: background (optional
    horizontal illumination ``gradient`` in DN/px), robot body band, distractors, dots, then
    Gaussian blur, Gaussian noise (``noise_sigma`` DN, seeded) and 8-bit quantisation."""
    img = _background(model, background_bgr, gradient)
    if body_centerline_mm is not None:
        _paint_body(img, model, body_centerline_mm, body_radius_mm, body_bgr)
    for sh in distractors:
        _paint_shape(img, model, sh, supersample)
    for sh in markers_as_shapes(points_mm, radius_mm, color_bgr):
        _paint_shape(img, model, sh, supersample)
    return _finish(img, blur_sigma_px, noise_sigma, seed)


class MarkerStream:
    """Frames of moving marker dots at a video rate (the served bench's camera stream).

    The same picture as `render_markers` — dots painted with supersampled coverage, Gaussian blur,
    Gaussian noise of ``noise_sigma`` DN, 8-bit — drawn only where it changes: the background is
    one constant image, each dot is painted and blurred in its own box (which holds the blur's
    whole support), and the noise of a frame is a window, at a seeded random offset, of one of two
    noise fields drawn once. A frame then costs milliseconds, not the full-image noise draw and blur
    of `render_markers`; only the frame-to-frame independence of the noise is traded (each frame's
    noise is a fresh window of a larger field). No robot body band."""

    def __init__(self, model: SimCameraModel, radius_mm: float, *, color_bgr=MARKER_RED_BGR,
                 background_bgr=BACKGROUND_BGR, blur_sigma_px: float = 0.8, noise_sigma: float = 2.0,
                 seed: int = 0, supersample: int = 4, fields: int = 2, margin_px: int = 64):
        self.model, self.radius_mm, self.color_bgr = model, float(radius_mm), color_bgr
        self.blur_sigma_px, self.noise_sigma, self.supersample = blur_sigma_px, noise_sigma, supersample
        self.seed, self.margin = int(seed), int(margin_px)
        h, w = model.height, model.width
        self._background_f = np.empty((h, w, 3), dtype=np.float32)
        self._background_f[:] = np.asarray(background_bgr, dtype=np.float32)
        self._background = np.rint(self._background_f).astype(np.uint8)
        rng = np.random.default_rng([self.seed, 0x5EED])
        m = self.margin
        self._noise: list[tuple[np.ndarray, np.ndarray]] = []  # (positive part, negative part), uint8
        for _ in range(max(1, fields)):
            n = np.rint(rng.standard_normal((h + m, w + m, 3), dtype=np.float32) * np.float32(noise_sigma))
            self._noise.append((np.clip(n, 0, 255).astype(np.uint8), np.clip(-n, 0, 255).astype(np.uint8)))
        self._pad = int(math.ceil(4.0 * blur_sigma_px)) + 1 if blur_sigma_px > 0 else 0
        # the undistorted ray on a grid of every RAY_STEP-th pixel, computed once; sub-pixel samples
        # interpolate it (`cv2.remap`, bilinear: the map is smooth, the error far below the jitter)
        k = self.RAY_STEP
        gu = np.arange(-k, w + 2 * k, k, dtype=np.float64)
        gv = np.arange(-k, h + 2 * k, k, dtype=np.float64)
        u, v = np.meshgrid(gu, gv)
        rays = model._normalized(u, v).reshape(len(gv), len(gu), 2)
        self._ray_x = np.ascontiguousarray(rays[..., 0], dtype=np.float32)
        self._ray_y = np.ascontiguousarray(rays[..., 1], dtype=np.float32)

    #: pixel spacing of the precomputed ray grid
    RAY_STEP = 4

    def _normalized(self, uu: np.ndarray, vv: np.ndarray) -> np.ndarray:
        k = float(self.RAY_STEP)
        mu, mv = (uu.astype(np.float32) + k) / k, (vv.astype(np.float32) + k) / k
        x = cv2.remap(self._ray_x, mu, mv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        y = cv2.remap(self._ray_y, mu, mv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return np.stack([x.ravel(), y.ravel()], axis=1).astype(np.float64)

    def render(self, points_mm, index: int) -> np.ndarray:
        """The frame `index` of the dots at plane points (N, 2|3) mm: (H, W, 3) uint8 BGR."""
        img = self._background.copy()
        for (x0, y0, x1, y1), shapes in self._groups(markers_as_shapes(points_mm, self.radius_mm,
                                                                       self.color_bgr)):
            roi = self._background_f[y0:y1, x0:x1].copy()
            for sh in shapes:
                _paint_shape(cast(np.ndarray, _RoiImage(roi, x0, y0)), self.model, sh, self.supersample,
                             self._normalized)
            if self.blur_sigma_px > 0:
                roi = np.asarray(cv2.GaussianBlur(roi, (0, 0), self.blur_sigma_px,
                                                  borderType=cv2.BORDER_REPLICATE), dtype=np.float32)
            np.rint(roi, out=roi)
            np.clip(roi, 0, 255, out=roi)
            img[y0:y1, x0:x1] = roi.astype(np.uint8)
        if self.noise_sigma > 0:
            rng = np.random.default_rng([self.seed, 0xCA, int(index)])
            k = int(rng.integers(len(self._noise)))
            dy, dx = (int(v) for v in rng.integers(0, self.margin + 1, 2))
            h, w = img.shape[:2]
            up, down = self._noise[k]
            img = np.asarray(cv2.subtract(cv2.add(img, up[dy:dy + h, dx:dx + w]), down[dy:dy + h, dx:dx + w]),
                             dtype=np.uint8)
        return img

    def _groups(self, shapes) -> list[tuple[tuple[int, int, int, int], list[Shape]]]:
        """Boxes (with the blur's support) of the shapes in view, overlapping ones merged."""
        groups: list[tuple[tuple[int, int, int, int], list[Shape]]] = []
        for sh in shapes:
            box = _shape_box(self.model, sh, self._pad)
            if box is None:
                continue
            members = [sh]
            merged = True
            while merged:
                merged = False
                for i, (b, ms) in enumerate(groups):
                    if b[0] < box[2] and box[0] < b[2] and b[1] < box[3] and box[1] < b[3]:
                        box = (min(b[0], box[0]), min(b[1], box[1]), max(b[2], box[2]), max(b[3], box[3]))
                        members += ms
                        del groups[i]
                        merged = True
                        break
            groups.append((box, members))
        return groups


class _RoiImage:
    """A crop of an image that `_paint_shape` indexes with full-image pixel coordinates."""

    def __init__(self, roi: np.ndarray, x0: int, y0: int):
        self.roi, self.x0, self.y0 = roi, x0, y0

    def __getitem__(self, key):
        ys, xs = key
        return self.roi[ys.start - self.y0:ys.stop - self.y0, xs.start - self.x0:xs.stop - self.x0]


def render_shapes(model: SimCameraModel, shapes: Sequence[Shape], **kw) -> np.ndarray:
    return render_markers(model, np.zeros((0, 3)), 1.0, distractors=shapes, **kw)


def render_board(model: SimCameraModel, board, pose=None, *, supersample: int = 3,
                 margin_squares: float = 1.0, white: float = 235.0, black: float = 25.0,
                 background: float = 110.0,
                 blur_sigma_px: float = 0.0, noise_sigma: float = 0.0, seed: int = 0,
                 texture_px_per_mm: float = 12.0) -> np.ndarray:
    """Render a checkerboard or ChArUco board (``BoardSpec`` or its string) lying in the plane
    frame, seen from ``pose`` = (rvec, tvec_mm) (default: the model's plane pose).  A white
    margin of ``margin_squares`` squares surrounds the squares.  Returns (H, W, 3) uint8 BGR."""
    spec = BoardSpec.parse(board) if isinstance(board, str) else board
    m = model if pose is None else model.with_pose(*pose)
    rays = model._full_rays(supersample)
    xy = m._plane_hits(rays, 0.0)
    s = spec.square_mm
    x0, y0, x1, y1 = spec.extent_mm()
    mg = margin_squares * s
    val = np.full(len(xy), background, dtype=np.float64)
    in_margin = (xy[:, 0] >= x0 - mg) & (xy[:, 0] < x1 + mg) & (xy[:, 1] >= y0 - mg) & (xy[:, 1] < y1 + mg)
    val[in_margin] = white
    in_sq = (xy[:, 0] >= x0) & (xy[:, 0] < x1) & (xy[:, 1] >= y0) & (xy[:, 1] < y1)
    if spec.kind == "checkerboard":
        i = np.floor(xy[in_sq, 0] / s).astype(np.int64)
        j = np.floor(xy[in_sq, 1] / s).astype(np.int64)
        val[in_sq] = np.where((i + j) % 2 == 0, black, white)
    else:
        cb = spec.charuco_board()
        sx, sy = spec.cols + 1, spec.rows + 1
        tw, th = int(round(sx * s * texture_px_per_mm)), int(round(sy * s * texture_px_per_mm))
        key = ("tex", str(spec), tw, th)
        if key not in model._cache:
            model._cache[key] = cb.generateImage((tw, th), marginSize=0, borderBits=1)
        tex = model._cache[key]
        ix = np.clip(np.floor((xy[in_sq, 0] + s) * tw / (sx * s)).astype(np.int64), 0, tw - 1)
        iy = np.clip(np.floor((xy[in_sq, 1] + s) * th / (sy * s)).astype(np.int64), 0, th - 1)
        t = tex[iy, ix].astype(np.float64) / 255.0
        val[in_sq] = black + (white - black) * t
    k = supersample
    grey = val.reshape(model.height, k, model.width, k).mean(axis=(1, 3))
    img = np.repeat(grey[..., None], 3, axis=2)
    return _finish(img, blur_sigma_px, noise_sigma, seed)


def calibration_poses(model: SimCameraModel, board, n: int, *, seed: int = 0, max_tilt_deg: float = 35.0,
                      distance_mm: float | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` varied board poses (rvec, tvec_mm) with the whole board (plus margin) in view:
    tilts up to ``max_tilt_deg`` about both axes, spread across the field of view."""
    spec = BoardSpec.parse(board) if isinstance(board, str) else board
    rng = np.random.default_rng(seed)
    d0 = distance_mm if distance_mm is not None else float(np.linalg.norm(model.tvec_mm))
    x0, y0, x1, y1 = spec.extent_mm()
    mg = spec.square_mm
    corners = np.array([[x0 - mg, y0 - mg], [x1 + mg, y0 - mg], [x1 + mg, y1 + mg], [x0 - mg, y1 + mg]])
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    poses: list[tuple[np.ndarray, np.ndarray]] = []
    for k in range(20000):
        if len(poses) == n:
            break
        tx, ty = rng.uniform(-max_tilt_deg, max_tilt_deg, 2)
        if len(poses) < n and k % 2 == 0 and abs(tx) + abs(ty) < max_tilt_deg * 0.6:
            continue
        roll = rng.uniform(-15, 15)
        d = d0 * rng.uniform(0.9, 1.15)
        rvec, tvec = look_at_pose(d, tuple(centre), tx, ty, roll)
        # shift the board across the field
        tvec = tvec + np.array([rng.uniform(-0.25, 0.25) * d * model.width / model.fx / 2,
                                rng.uniform(-0.25, 0.25) * d * model.height / model.fy / 2,  # type: ignore[operator]  # fy: set in __post_init__
                                0.0])
        px = model.with_pose(rvec, tvec).project(corners)
        if (px[:, 0].min() > 2 and px[:, 1].min() > 2 and px[:, 0].max() < model.width - 3
                and px[:, 1].max() < model.height - 3):
            poses.append((rvec, tvec))
    if len(poses) < n:
        raise ValueError("calibration_poses: the board does not fit in the image at this distance")
    return poses


def encode_jpeg(image: np.ndarray, quality: int = 95, subsampling_444: bool = True) -> bytes:
    """JPEG bytes of a BGR image (for the sim camera's ``Frame.encoded``; `drivers.camera.encode_image`)."""
    return encode_image(image, "jpeg", quality, subsampling_444=subsampling_444)


def jpeg_roundtrip(image: np.ndarray, quality: int = 95, subsampling_444: bool = True) -> np.ndarray:
    data = np.frombuffer(encode_jpeg(image, quality, subsampling_444), np.uint8)
    out = cv2.imdecode(data, cv2.IMREAD_COLOR)
    assert out is not None  # our own JPEG bytes always decode
    return out


def robot_to_plane_mm(points_robot_m, base_mm: Sequence[float], base_axis_plane: Sequence[float],
                      up_plane: Sequence[float]) -> np.ndarray:
    """Robot-frame points (N,3) in m (x along the base axis, y up, z toward the camera) ->
    plane points (N,3) = (x_mm, y_mm, h_mm toward camera), per the bench config's
    ``[camera] base_mm, base_axis_plane, up_plane`` (docs/contracts.md)."""
    p = np.atleast_2d(np.asarray(points_robot_m, dtype=np.float64)) * 1000.0
    ex = np.asarray(base_axis_plane, dtype=np.float64)
    ey = np.asarray(up_plane, dtype=np.float64)
    ex = ex / np.linalg.norm(ex)
    ey = ey / np.linalg.norm(ey)
    xy = np.asarray(base_mm, dtype=np.float64)[None, :] + p[:, :1] * ex[None, :] + p[:, 1:2] * ey[None, :]
    return np.concatenate([xy, p[:, 2:3]], axis=1)
