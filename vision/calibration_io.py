"""Camera calibration files of other tools: OpenCV FileStorage YAML and ROS camera_info YAML.

Both are written and read with OpenCV's `cv2.FileStorage` (YAML), temporary file + rename:

* OpenCV (the layout of OpenCV's calibration sample): ``image_width``, ``image_height``,
  ``camera_matrix`` and ``distortion_coefficients`` (``!!opencv-matrix``),
  ``avg_reprojection_error``;
* ROS ``camera_info`` (camera_calibration_parsers): ``image_width``, ``image_height``,
  ``camera_name``, ``camera_matrix`` / ``distortion_coefficients`` / ``rectification_matrix`` /
  ``projection_matrix`` as ``{rows, cols, data}``, ``distortion_model: plumb_bob``.

The bench's measurement plane (the board pose in the bending plane) has no place in either
format. The OpenCV file carries it as extra keys (``bench_plane_rvec``, ``bench_plane_tvec_mm``) that
other tools ignore. The ROS file stays plain camera_info — written as text, as
camera_calibration_parsers writes it, so any YAML loader (PyYAML's ``safe_load`` included) reads it
— and the plane goes into a file of its own beside it, ``NAME.bench-plane.yaml`` (plain numbers and
lists; `ros_plane_path`), which the import reads when it is there. A file without a plane (made by
another tool) imports with ``plane=None``: set the plane from a view of the board
(`vision.calibration.set_plane`) before measuring.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from common.errors import VisionError
from common.files import atomic_write, write_text_atomic
from vision.calibration import Calibration

FORMATS = ("opencv", "ros")


def _write(path: Path, fill) -> None:
    with atomic_write(path) as tmp:  # a finished file or none (the temporary name ends in .yaml)
        fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_FORMAT_YAML)
        if not fs.isOpened():
            raise VisionError(f"{path}: cannot write")
        fill(fs)
        fs.release()


def ros_plane_path(path) -> Path:
    """The plane file beside a ROS camera_info export: ``cam.yaml`` → ``cam.bench-plane.yaml``."""
    p = Path(path)
    return p.with_name(f"{p.stem}.bench-plane.yaml")


def _num(v: float) -> str:
    """A float as YAML 1.1 reads it back as a float: PyYAML's resolver wants a '.' in the mantissa
    (``1e-05`` would load as the string '1e-05'), so ``repr``'s ``1e-05`` is written ``1.0e-05``."""
    v = float(v)
    if not np.isfinite(v):
        return ".nan" if np.isnan(v) else (".inf" if v > 0 else "-.inf")
    text = repr(v)
    mantissa, e, exponent = text.partition("e")
    return f"{mantissa}.0e{exponent}" if e and "." not in mantissa else text


def _flow(values) -> str:
    return "[" + ", ".join(_num(v) for v in np.asarray(values, float).ravel()) + "]"


def _ros_text(cal: Calibration, camera_name: str) -> str:
    """camera_info YAML as camera_calibration_parsers writes it: plain maps, numbers and lists."""
    k = np.asarray(cal.camera_matrix, float)
    d = np.asarray(cal.dist_coeffs, float).ravel()
    w, h = (int(v) for v in cal.image_size)
    p = np.hstack([k, np.zeros((3, 1))])

    def matrix(name, rows, cols, data):
        return f"{name}:\n  rows: {rows}\n  cols: {cols}\n  data: {_flow(data)}\n"

    return (f"image_width: {w}\nimage_height: {h}\ncamera_name: {json.dumps(camera_name)}\n"
            + matrix("camera_matrix", 3, 3, k) + "distortion_model: plumb_bob\n"
            + matrix("distortion_coefficients", 1, d.size, d)
            + matrix("rectification_matrix", 3, 3, np.eye(3))
            + matrix("projection_matrix", 3, 4, p))


def _plane_text(cal: Calibration, ros_name: str) -> str:
    return (f"# the continuum-bench measurement plane of the camera_info {ros_name} (the board pose in the "
            "bending plane;\n# `bench vision calibrate --import` reads it with that file)\n"
            f"bench_plane_rvec: {_flow(cal.plane_rvec)}\nbench_plane_tvec_mm: {_flow(cal.plane_tvec_mm)}\n"
            f"bench_plane_rms_px: {_num(cal.plane_rms_px)}\nbench_board: {json.dumps(cal.board)}\n")


def _plane(fs, cal: Calibration) -> None:
    fs.write("bench_plane_rvec", np.asarray(cal.plane_rvec, float).reshape(3, 1))
    fs.write("bench_plane_tvec_mm", np.asarray(cal.plane_tvec_mm, float).reshape(3, 1))
    fs.write("bench_plane_rms_px", float(cal.plane_rms_px))
    fs.write("bench_board", cal.board)


def export_calibration(cal: Calibration, path, fmt: str, camera_name: str = "bench_camera") -> None:
    """Write `cal` as `fmt` ("opencv" | "ros") YAML to `path` (atomically)."""
    k = np.asarray(cal.camera_matrix, float)
    d = np.asarray(cal.dist_coeffs, float).ravel()
    w, h = (int(v) for v in cal.image_size)
    if fmt == "opencv":
        def fill(fs):
            fs.write("image_width", w)
            fs.write("image_height", h)
            fs.write("camera_matrix", k)
            fs.write("distortion_coefficients", d.reshape(1, -1))
            fs.write("avg_reprojection_error", float(cal.rms_px))
            _plane(fs, cal)
    elif fmt == "ros":   # plain camera_info; the plane in a file of its own beside it
        path = Path(path)
        write_text_atomic(ros_plane_path(path), _plane_text(cal, path.name))
        write_text_atomic(path, _ros_text(cal, camera_name))
        return
    else:
        raise VisionError(f"export format {fmt!r}: choose one of {', '.join(FORMATS)}")
    _write(Path(path), fill)


def _matrix(fs, name: str, path) -> np.ndarray | None:
    node = fs.getNode(name)
    if node.empty() or node.isNone():
        return None
    if node.isSeq():  # a plain list
        return np.asarray([node.at(i).real() for i in range(node.size())], float)
    if node.isMap():  # ROS {rows, cols, data}
        rows, cols = int(node.getNode("rows").real()), int(node.getNode("cols").real())
        data = node.getNode("data")
        vals = [data.at(i).real() for i in range(data.size())]
        if rows * cols != len(vals):
            raise VisionError(f"{path}: {name} has {len(vals)} values for {rows}x{cols}")
        return np.asarray(vals, float).reshape(rows, cols)
    m = node.mat()
    if m is None:
        raise VisionError(f"{path}: {name} is not a matrix")
    return np.asarray(m, float)


def import_calibration(path) -> tuple[Calibration, bool]:
    """A calibration from a bench JSON, OpenCV or ROS YAML file; (calibration, has_plane).
    Without a plane (a file from another tool) the plane pose is NaN: set it before measuring."""
    path = Path(path)
    if not path.is_file():
        raise VisionError(f"calibration file {path} not found")
    head = path.read_bytes()[:64].lstrip()
    if head.startswith(b"{"):
        return Calibration.load(path), True
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_FORMAT_YAML)
    except cv2.error as exc:
        raise VisionError(f"{path}: not an OpenCV/ROS calibration YAML ({str(exc).strip().splitlines()[-1]})"
                          ) from None
    if not fs.isOpened():
        raise VisionError(f"{path}: not an OpenCV/ROS calibration YAML")
    try:
        k = _matrix(fs, "camera_matrix", path)
        d = _matrix(fs, "distortion_coefficients", path)
        w, h = fs.getNode("image_width").real(), fs.getNode("image_height").real()
        if k is None or d is None or not (w > 0 and h > 0):
            raise VisionError(f"{path}: needs image_width, image_height, camera_matrix and "
                              "distortion_coefficients")
        model = fs.getNode("distortion_model")
        if not model.empty() and model.isString() and model.string() not in ("plumb_bob", ""):
            raise VisionError(f"{path}: distortion_model {model.string()!r} is not supported (plumb_bob: "
                              "OpenCV's k1 k2 p1 p2 k3)")
        d = d.ravel()
        if k.shape != (3, 3) or d.size not in (4, 5) or not (np.isfinite(k).all() and np.isfinite(d).all()):
            raise VisionError(f"{path}: camera_matrix must be 3x3 and distortion_coefficients 4 or 5 finite "
                              "values")
        d = np.concatenate([d, np.zeros(5 - d.size)])
        plane_fs, src = fs, path
        side = ros_plane_path(path)
        if fs.getNode("bench_plane_rvec").empty() and side.is_file():   # a ROS export's plane file
            plane_fs = cv2.FileStorage(str(side), cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_FORMAT_YAML)
            src = side
        rvec, tvec = _matrix(plane_fs, "bench_plane_rvec", src), _matrix(plane_fs, "bench_plane_tvec_mm", src)
        has_plane = rvec is not None and tvec is not None and rvec.size == 3 and tvec.size == 3
        plane_r = rvec.ravel() if rvec is not None and has_plane else np.full(3, np.nan)
        plane_t = tvec.ravel() if tvec is not None and has_plane else np.full(3, np.nan)
        err = fs.getNode("avg_reprojection_error")
        prms = plane_fs.getNode("bench_plane_rms_px")
        board = plane_fs.getNode("bench_board")
        cal = Calibration((int(w), int(h)), k, d,
                          plane_r, plane_t,
                          rms_px=err.real() if not err.empty() else float("nan"),
                          plane_rms_px=prms.real() if not prms.empty() else float("nan"),
                          board=board.string() if not board.empty() and board.isString() else "",
                          views=[f"imported from {path.name}"])
        if plane_fs is not fs:
            plane_fs.release()
    finally:
        fs.release()
    return cal, has_plane


def calibration_summary(cal: Calibration) -> str:
    """One line: size, focal lengths, principal point (for the command's output)."""
    k = np.asarray(cal.camera_matrix, float)
    return json.dumps({"image_size": list(cal.image_size), "fx": k[0, 0], "fy": k[1, 1], "cx": k[0, 2],
                       "cy": k[1, 2]})
