"""Pixels <-> plane millimetres through the calibrated camera and plane pose.

Points are undistorted (``cv2.undistortPoints`` iterated to convergence), back-projected
as rays and intersected with the plane *parallel* to the calibrated plane at
``offset_mm`` toward the camera (markers on the robot's surface: offset = robot radius;
parallax X*d/(Z-d)).  The result is in the plane frame
(origin first inner corner, x along the first row, y along the columns, mm).  No single
scale factor and no homography approximation is involved.
"""

from __future__ import annotations

import cv2
import numpy as np

_CRIT = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 60, 1e-10)


def _pose(cal):
    r = cv2.Rodrigues(np.asarray(cal.plane_rvec, dtype=np.float64).reshape(3, 1))[0]
    t = np.asarray(cal.plane_tvec_mm, dtype=np.float64).reshape(3)
    return r, t


def toward_camera_sign(r: np.ndarray, t: np.ndarray) -> float:
    """+1/-1: the sign of the plane-frame z axis that points toward the camera centre."""
    return 1.0 if float(r[:, 2] @ -t) > 0 else -1.0


def undistort_normalized(points_px, camera_matrix, dist_coeffs) -> np.ndarray:
    p = np.asarray(points_px, dtype=np.float64).reshape(-1, 1, 2)
    if len(p) == 0:
        return np.zeros((0, 2))
    return cv2.undistortPoints(p, np.asarray(camera_matrix, np.float64), np.asarray(dist_coeffs, np.float64),
                               None, None, None, _CRIT).reshape(-1, 2)


def pixels_to_plane(points_px, cal, offset_mm: float = 0.0) -> np.ndarray:
    """(N, 2) pixel centres -> (N, 2) plane coordinates (mm) on the plane at ``offset_mm``
    toward the camera."""
    rays = undistort_normalized(points_px, cal.camera_matrix, cal.dist_coeffs)
    if len(rays) == 0:
        return np.zeros((0, 2))
    r, t = _pose(cal)
    n = r[:, 2]
    z = offset_mm * toward_camera_sign(r, t)
    d = np.concatenate([rays, np.ones((len(rays), 1))], axis=1)
    denom = d @ n
    if np.any(np.abs(denom) < 1e-9):
        raise ValueError("a ray is parallel to the measurement plane")
    lam = (n @ t + z) / denom
    p = (lam[:, None] * d - t[None, :]) @ r  # R^T (X - t), row form
    return p[:, :2]


def plane_to_pixels(points_mm, cal, offset_mm: float = 0.0) -> np.ndarray:
    """(N, 2) plane coordinates (mm) at ``offset_mm`` toward the camera -> (N, 2) pixels."""
    p = np.atleast_2d(np.asarray(points_mm, dtype=np.float64))
    if p.size == 0:
        return np.zeros((0, 2))
    r, t = _pose(cal)
    obj = np.zeros((len(p), 3))
    obj[:, :2] = p[:, :2]
    obj[:, 2] = offset_mm * toward_camera_sign(r, t)
    px, _ = cv2.projectPoints(obj, np.asarray(cal.plane_rvec, np.float64), t, cal.camera_matrix,
                              cal.dist_coeffs)
    return px.reshape(-1, 2)


def px_per_mm(cal, offset_mm: float = 0.0) -> float:
    """Local image scale (px per mm) at the image centre on the offset plane."""
    w, h = cal.image_size
    c = pixels_to_plane([[w / 2, h / 2], [w / 2 + 10, h / 2], [w / 2, h / 2 + 10]], cal, offset_mm)
    return 20.0 / (np.linalg.norm(c[1] - c[0]) + np.linalg.norm(c[2] - c[0]))


def disc_centroid_offset_px(centers_mm, radius_mm, cal, offset_mm: float = 0.0, n: int = 96) -> np.ndarray:
    """(N, 2) area centroid of the imaged disc minus the projection of its centre (px).

    The image of a circle under perspective and lens distortion is not centred on the
    image of the circle's centre (the perspective eccentricity of a projected circle); a centroid
    estimator measures the area centroid.  Computed exactly from the projected boundary
    (shoelace centroid of an ``n``-gon)."""
    c = np.asarray(centers_mm, dtype=np.float64).reshape(-1, 2)
    r = np.broadcast_to(np.asarray(radius_mm, dtype=np.float64), (len(c),))
    if len(c) == 0:
        return np.zeros((0, 2))
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    ring = np.stack([c[:, None, 0] + r[:, None] * np.cos(a), c[:, None, 1] + r[:, None] * np.sin(a)], axis=2)
    p = plane_to_pixels(ring.reshape(-1, 2), cal, offset_mm).reshape(len(c), n, 2)
    x, y = p[..., 0], p[..., 1]
    xs, ys = np.roll(x, -1, axis=1), np.roll(y, -1, axis=1)
    cross = x * ys - xs * y
    area = cross.sum(axis=1) / 2
    cen = np.stack([((x + xs) * cross).sum(1), ((y + ys) * cross).sum(1)], axis=1) / (6 * area[:, None])
    return cen - plane_to_pixels(c, cal, offset_mm)


def correct_eccentricity(points_px, radii_px, cal, offset_mm: float = 0.0) -> np.ndarray:
    """Pixel centroids of dots -> pixel projections of their centres (eccentricity removed).

    The physical radius of each dot is estimated from its image radius and the local scale."""
    px = np.asarray(points_px, dtype=np.float64).reshape(-1, 2)
    if len(px) == 0:
        return px
    r = np.asarray(radii_px, dtype=np.float64).reshape(-1)
    mm = pixels_to_plane(px, cal, offset_mm)
    ex = pixels_to_plane(px + np.stack([r, np.zeros_like(r)], axis=1), cal, offset_mm)
    ey = pixels_to_plane(px + np.stack([np.zeros_like(r), r], axis=1), cal, offset_mm)
    r_mm = 0.5 * (np.linalg.norm(ex - mm, axis=1) + np.linalg.norm(ey - mm, axis=1))
    return px - disc_centroid_offset_px(mm, r_mm, cal, offset_mm)


def _frame_axes(frame) -> tuple[np.ndarray, np.ndarray]:
    """(base (2,), M (2, 2) = [ex ey] unit columns) of a robot camera frame (docs/contracts.md)."""
    base = np.asarray(frame["base_mm"], dtype=np.float64).reshape(2)
    ex = np.asarray(frame["base_axis_plane"], dtype=np.float64).reshape(2)
    ey = np.asarray(frame["up_plane"], dtype=np.float64).reshape(2)
    return base, np.stack([ex / np.linalg.norm(ex), ey / np.linalg.norm(ey)], axis=1)


def plane_to_robot_mm(plane_mm, frame) -> np.ndarray:
    """Plane-frame points (N, 2) mm → the robot frame (x along the base axis, y up), mm.

    `frame`: ``base_mm`` (the robot base in plane mm), ``base_axis_plane`` and ``up_plane``
    (the robot's x and y directions in the plane frame; they need not be orthogonal). An empty
    frame leaves the points as they are."""
    p = np.asarray(plane_mm, dtype=np.float64).reshape(-1, 2)
    if not frame:
        return p.copy()
    base, m = _frame_axes(frame)
    return np.linalg.solve(m, (p - base).T).T  # d = x ex + y ey


def robot_to_plane_mm(robot_mm, frame) -> np.ndarray:
    """The inverse of `plane_to_robot_mm`: robot-frame points (N, 2) mm → plane mm."""
    p = np.asarray(robot_mm, dtype=np.float64).reshape(-1, 2)
    if not frame:
        return p.copy()
    base, m = _frame_axes(frame)
    return base + p @ m.T
