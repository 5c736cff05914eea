"""Camera and measurement-plane calibration from checkerboard or ChArUco views (OpenCV).

* Intrinsics: ``cv2.calibrateCameraExtended`` on all views, OpenCV's 5-coefficient model
  (k1, k2, p1, p2, k3) with k3 fixed at 0 by default (k2/k3
  trade off on normal lenses; ``fix_k3=False`` frees it for wide-angle lenses).
* Plane: the pose of the board in one view (``plane_image``; default the first view),
  ``cv2.solvePnP`` + Levenberg-Marquardt refinement.  The plane frame is the board frame
  with its origin at the first inner corner, x along the first row, y along the columns (mm).
  A checkerboard seen rotated by 180 degrees is ambiguous; its corners are ordered so that
  the first inner corner is the one nearest the image's top-left corner.  Use COLS != ROWS
  (a square pattern is also ambiguous by 90 degrees) or a ChArUco board, which is unique.
* Checks: enough views (``min_views``) and corners, no degenerate set (all views nearly
  parallel, i.e. no tilt: focal length unobservable), reprojection RMS and per-view RMS.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from common.errors import VisionError
from common.files import write_text_atomic
from vision.boards import BoardSpec

FORMAT = "continuum-bench/vision-calibration"
MIN_CHARUCO_CORNERS = 6


@dataclass
class Calibration:
    image_size: tuple[int, int]  # (width, height) px
    camera_matrix: np.ndarray  # (3, 3)
    dist_coeffs: np.ndarray  # (5,) k1, k2, p1, p2, k3
    plane_rvec: np.ndarray  # (3,) plane frame -> camera frame
    plane_tvec_mm: np.ndarray  # (3,)
    rms_px: float = float("nan")
    per_view_rms_px: list[float] = field(default_factory=list)
    plane_rms_px: float = float("nan")
    board: str = ""
    views: list[str] = field(default_factory=list)
    plane_image: str | None = None
    std_intrinsics: dict[str, float] = field(default_factory=dict)  # 1-sigma of fx fy cx cy k1 k2 p1 p2 k3

    def to_dict(self) -> dict:
        return {
            "format": FORMAT,
            "version": 1,
            "image_size": [int(self.image_size[0]), int(self.image_size[1])],
            "camera_matrix": np.asarray(self.camera_matrix, float).tolist(),
            "dist_coeffs": np.asarray(self.dist_coeffs, float).ravel().tolist(),
            "rms_px": float(self.rms_px),
            "per_view_rms_px": [float(x) for x in self.per_view_rms_px],
            "std_intrinsics": {k: float(v) for k, v in self.std_intrinsics.items()},
            "board": self.board,
            "views": list(self.views),
            "plane": {"rvec": np.asarray(self.plane_rvec, float).ravel().tolist(),
                      "tvec_mm": np.asarray(self.plane_tvec_mm, float).ravel().tolist(),
                      "rms_px": float(self.plane_rms_px), "image": self.plane_image},
        }

    @classmethod
    def from_dict(cls, d: dict, where: str = "calibration") -> Calibration:
        try:
            if d.get("format") != FORMAT:
                raise KeyError("format")
            k = np.asarray(d["camera_matrix"], dtype=np.float64)
            dist = np.asarray(d["dist_coeffs"], dtype=np.float64).ravel()
            w, h = (int(v) for v in d["image_size"])
            pl = d["plane"]
            rvec = np.asarray(pl["rvec"], dtype=np.float64).ravel()
            tvec = np.asarray(pl["tvec_mm"], dtype=np.float64).ravel()
            if k.shape != (3, 3) or dist.shape != (5,) or rvec.shape != (3,) or tvec.shape != (3,):
                raise ValueError("shape")
            if not (np.all(np.isfinite(k)) and np.all(np.isfinite(dist)) and w > 0 and h > 0):
                raise ValueError("values")
        except (KeyError, TypeError, ValueError) as exc:
            raise VisionError(f"{where}: not a valid vision calibration file ({exc}); "
                              "create one with `bench vision calibrate`") from None
        return cls((w, h), k, dist, rvec, tvec, float(d.get("rms_px", "nan")),
                   [float(x) for x in d.get("per_view_rms_px", [])], float(pl.get("rms_px", "nan")),
                   str(d.get("board", "")), list(d.get("views", [])), pl.get("image"),
                   {str(k): float(v) for k, v in dict(d.get("std_intrinsics", {})).items()})

    def save(self, path: str | Path) -> None:
        """Write atomically (`common.files.write_text_atomic`): no partial file on failure."""
        write_text_atomic(path, json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        try:
            d = json.loads(Path(path).read_text())
        except FileNotFoundError:
            raise VisionError(f"calibration file {path} not found") from None
        except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise VisionError(f"calibration file {path} is not readable JSON ({exc})") from None
        if not isinstance(d, dict):
            raise VisionError(f"calibration file {path} is not a vision calibration")
        return cls.from_dict(d, str(path))

    def check_image(self, image: np.ndarray, what: str = "image") -> None:
        h, w = image.shape[:2]
        if (w, h) != tuple(self.image_size):
            raise VisionError(f"{what} is {w}x{h} px but the calibration is for "
                              f"{self.image_size[0]}x{self.image_size[1]} px; calibrate this camera "
                              "at this resolution")


def _gray(image: np.ndarray) -> np.ndarray:
    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)


def detect_board(image: np.ndarray, board: BoardSpec | str) -> tuple[np.ndarray, np.ndarray] | None:
    """(object points (N,3) mm in the plane frame, image points (N,2) px) or None."""
    spec = BoardSpec.parse(board) if isinstance(board, str) else board
    gray = _gray(image)
    if spec.kind == "checkerboard":
        pattern = (spec.cols, spec.rows)
        ok, c = cv2.findChessboardCornersSB(gray, pattern,
                                            flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY)
        if not ok:
            ok, c = cv2.findChessboardCorners(
                gray, pattern, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
            if not ok:
                return None
            c = cv2.cornerSubPix(gray, c, (5, 5), (-1, -1),
                                 (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4))
        c = np.asarray(c, dtype=np.float64).reshape(-1, 2)
        if c[0].sum() > c[-1].sum():  # 180-degree ambiguity: first corner nearest top-left
            c = c[::-1].copy()
        return spec.object_points(), c
    cb = spec.charuco_board()
    p = cv2.aruco.DetectorParameters()
    p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    det = cv2.aruco.CharucoDetector(cb, cv2.aruco.CharucoParameters(), p)
    ch_corners, ch_ids, _, _ = det.detectBoard(gray)
    if ch_ids is None or len(ch_ids) < MIN_CHARUCO_CORNERS:
        return None
    obj, img = cb.matchImagePoints(ch_corners, ch_ids)
    obj = np.asarray(obj, dtype=np.float64).reshape(-1, 3)
    obj[:, :2] -= spec.square_mm  # origin at the first inner corner
    img = np.asarray(img, dtype=np.float64).reshape(-1, 2)
    # collinear corners (one row) do not constrain a pose
    if np.linalg.matrix_rank(obj[:, :2] - obj[:, :2].mean(0), tol=1e-6) < 2:
        return None
    return obj, img


def _load(item) -> tuple[str, np.ndarray]:
    if isinstance(item, tuple):
        return item
    if isinstance(item, np.ndarray):
        return "<array>", item
    img = cv2.imread(str(item), cv2.IMREAD_COLOR)
    if img is None:
        raise VisionError(f"cannot read image {item} (missing, unreadable or not an image)")
    return str(item), img


def calibrate(images: Sequence, board: BoardSpec | str, plane_image=None, *, min_views: int = 3,
              fix_k3: bool = True, min_tilt_spread_deg: float = 5.0, skip_bad: bool = False,
              warn: Callable[[str], None] | None = None) -> Calibration:
    """Calibrate the camera from board views and the plane from ``plane_image`` (default:
    the first usable view).  ``images``: paths, arrays or (name, array) tuples.  Every view is
    checked first: unreadable images and views without the board are all named in one
    :class:`VisionError`, or with ``skip_bad`` skipped, each named through ``warn(text)``
    (default ``warnings.warn``).  Also raises for fewer than ``min_views`` usable views, mixed
    sizes and a degenerate set."""
    spec = BoardSpec.parse(board) if isinstance(board, str) else board
    warn = warn or (lambda text: warnings.warn(text, stacklevel=3))
    size: tuple[int, int] | None = None
    objs, imgs, names, pixels, skipped = [], [], [], [], []
    for item in images:
        try:
            name, img = _load(item)
        except VisionError as exc:
            skipped.append(str(exc))
            continue
        h, w = img.shape[:2]
        if size is None:
            size = (w, h)
        elif (w, h) != size:
            raise VisionError(f"{name} is {w}x{h} px but the first view is {size[0]}x{size[1]} px; "
                              "all views must come from the same camera setting")
        found = detect_board(img, spec)
        if found is None:
            need = ("the whole board visible" if spec.kind == "checkerboard"
                    else f"at least {MIN_CHARUCO_CORNERS} ChArUco corners, not all in one row")
            why = (f"no {spec} board found in {name}: check the board spec (COLSxROWS counts inner corners), "
                   f"focus and lighting; need {need}")
            skipped.append(why)
            continue
        objs.append(found[0].astype(np.float32))
        imgs.append(found[1].astype(np.float32))
        names.append(name)
        pixels.append(img)
    few = len(names) < min_views
    need = (f"need at least {min_views} board views, got {len(names)} usable of {len(images)} input(s)"
            if few else "")
    if skipped and not skip_bad:
        raise VisionError("; ".join(skipped) + (f"; and {need}" if few else "") + ". Fix or remove the "
                          "file(s), or skip them (--skip-bad-views) to calibrate from the other views")
    for why in skipped:
        warn(f"skipping view: {why}")
    if few:
        detail = f"; skipped: {'; '.join(skipped)}" if skipped else ""
        raise VisionError(f"{need}{detail}. Take 10-20 views with the board tilted in different "
                          "directions and covering the image")
    flags = cv2.CALIB_FIX_K3 if fix_k3 else 0
    if size is None:
        raise VisionError("no usable board views: nothing to calibrate from")
    try:
        rms, k, dist, rvecs, tvecs, std_int, _, per_view = cv2.calibrateCameraExtended(  # type: ignore[call-overload]  # the stubs want arrays; None asks OpenCV to estimate
            objs, imgs, size, None, None, flags=flags)
    except cv2.error as exc:
        raise VisionError(f"calibration failed: the views are degenerate ({exc.err})") from None
    normals = np.array([cv2.Rodrigues(r)[0][:, 2] for r in rvecs])
    cosang = np.clip(normals @ normals.T, -1, 1)
    spread = float(np.degrees(np.arccos(cosang.min())))
    if spread < min_tilt_spread_deg or not np.all(np.isfinite(k)) or k[0, 0] <= 0:
        raise VisionError(f"degenerate set of views: the board orientations differ by only {spread:.1f} deg; "
                          "tilt the board by 20-40 deg in different directions between views")
    dist = np.asarray(dist, dtype=np.float64).ravel()[:5]
    cal = Calibration(size, np.asarray(k, np.float64), dist, np.zeros(3), np.zeros(3), float(rms),
                      [float(v) for v in np.asarray(per_view).ravel()], board=str(spec), views=names,
                      std_intrinsics=dict(zip(("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"),
                                              (float(v) for v in np.asarray(std_int).ravel()[:9]))))
    if plane_image is None:
        pname, pimg = names[0], pixels[0]
    else:
        pname, pimg = _load(plane_image)
    set_plane(cal, pimg, spec, name=pname)
    return cal


def set_plane(cal: Calibration, image: np.ndarray, board: BoardSpec | str, name: str = "<array>") -> None:
    """Set the measurement plane of ``cal`` from a view of the board lying in the bending plane."""
    spec = BoardSpec.parse(board) if isinstance(board, str) else board
    cal.check_image(image, f"plane image {name}")
    found = detect_board(image, spec)
    if found is None:
        raise VisionError(f"no {spec} board found in the plane image {name}")
    obj, img = found
    ok, rvec, tvec = cv2.solvePnP(obj, img, cal.camera_matrix, cal.dist_coeffs, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise VisionError(f"cannot solve the board pose in the plane image {name}")
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, cal.camera_matrix, cal.dist_coeffs, rvec, tvec,
                                      (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-12))
    proj, _ = cv2.projectPoints(obj, rvec, tvec, cal.camera_matrix, cal.dist_coeffs)
    cal.plane_rms_px = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1))))
    cal.plane_rvec = np.asarray(rvec, np.float64).ravel()
    cal.plane_tvec_mm = np.asarray(tvec, np.float64).ravel()
    cal.plane_image = name
