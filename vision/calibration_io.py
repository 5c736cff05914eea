"""Camera calibration files of other tools: OpenCV FileStorage YAML and ROS camera_info YAML.

* OpenCV (the layout of OpenCV's calibration sample), written and read with `cv2.FileStorage`:
  ``image_width``, ``image_height``, ``camera_matrix`` and ``distortion_coefficients``
  (``!!opencv-matrix``), ``avg_reprojection_error``, and the bench's measurement plane as extra
  keys (``bench_plane_rvec``, ``bench_plane_tvec_mm``, ``bench_plane_rms_px``, ``bench_board``)
  that OpenCV programs ignore;
* ROS ``camera_info`` (the layout camera_calibration_parsers writes and Python ROS tooling loads
  with ``yaml.safe_load``): plain YAML 1.1, no directive and no tags, only the camera_info keys
  (``image_width``, ``image_height``, ``camera_name``, ``camera_matrix`` / ``distortion_coefficients``
  / ``rectification_matrix`` / ``projection_matrix`` as ``{rows, cols, data}``,
  ``distortion_model: plumb_bob``). The plane has no place in camera_info: it goes to a file of its
  own next to it, ``NAME.bench_plane.yaml`` (plain lists, `plane_path`), which the import reads when
  it is there.

Every file is written to a temporary name and renamed. A file without the plane (made by another
tool) imports with ``plane=None``: set the plane from a view of the board
(`vision.calibration.set_plane`) before measuring.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import yaml

from common.errors import VisionError
from common.files import atomic_write
from vision.calibration import Calibration

FORMATS = ("opencv", "ros")


def _write(path: Path, fill) -> None:
    with atomic_write(path) as tmp:  # a finished file or none (the temporary name ends in .yaml)
        fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_FORMAT_YAML)
        if not fs.isOpened():
            raise VisionError(f"{path}: cannot write")
        fill(fs)
        fs.release()


def _plane(fs, cal: Calibration) -> None:
    fs.write("bench_plane_rvec", np.asarray(cal.plane_rvec, float).reshape(3, 1))
    fs.write("bench_plane_tvec_mm", np.asarray(cal.plane_tvec_mm, float).reshape(3, 1))
    fs.write("bench_plane_rms_px", float(cal.plane_rms_px))
    fs.write("bench_board", cal.board)


def plane_path(path) -> Path:
    """Where the measurement plane of the ROS camera_info file `path` goes: ``NAME.bench_plane.yaml``."""
    path = Path(path)
    return path.with_name(f"{path.stem}.bench_plane.yaml")


def _ros_matrix(rows: int, cols: int, data) -> dict:
    return {"rows": rows, "cols": cols, "data": [float(v) for v in np.asarray(data, float).ravel()]}


def _write_yaml(path: Path, data: dict, comment: str = "") -> None:
    """Plain YAML with PyYAML's safe dumper (what ROS Python tooling reads back with safe_load;
    floats always carry a '.', so 1e-05 does not come back as a string)."""
    text = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=1000)
    with atomic_write(path) as tmp:  # a finished file or none
        Path(tmp).write_text(comment + text, encoding="utf-8")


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
    elif fmt == "ros":
        p = np.hstack([k, np.zeros((3, 1))])
        _write_yaml(Path(path), {
            "image_width": w, "image_height": h, "camera_name": str(camera_name),
            "camera_matrix": _ros_matrix(3, 3, k),
            "distortion_model": "plumb_bob",
            "distortion_coefficients": _ros_matrix(1, len(d), d),
            "rectification_matrix": _ros_matrix(3, 3, np.eye(3)),
            "projection_matrix": _ros_matrix(3, 4, p)})
        _write_yaml(plane_path(path), {
            "bench_plane_rvec": [float(v) for v in np.asarray(cal.plane_rvec, float).ravel()],
            "bench_plane_tvec_mm": [float(v) for v in np.asarray(cal.plane_tvec_mm, float).ravel()],
            "bench_plane_rms_px": float(cal.plane_rms_px),
            "bench_board": str(cal.board)},
            comment=f"# the bench's measurement plane of the camera in {Path(path).name} (continuum-bench)\n")
        return
    else:
        raise VisionError(f"export format {fmt!r}: choose one of {', '.join(FORMATS)}")
    _write(Path(path), fill)


def _matrix(fs, name: str, path) -> np.ndarray | None:
    node = fs.getNode(name)
    if node.empty() or node.isNone():
        return None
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
        rvec, tvec = _matrix(fs, "bench_plane_rvec", path), _matrix(fs, "bench_plane_tvec_mm", path)
        has_plane = rvec is not None and tvec is not None and rvec.size == 3 and tvec.size == 3
        err = fs.getNode("avg_reprojection_error")
        prms = fs.getNode("bench_plane_rms_px")
        board = fs.getNode("bench_board")
        plane_rms = prms.real() if not prms.empty() else float("nan")
        rms = err.real() if not err.empty() else float("nan")
        board_name = board.string() if not board.empty() and board.isString() else ""
    finally:
        fs.release()
    if not has_plane and plane_path(path).is_file():  # a ROS camera_info file and its plane
        rvec, tvec, plane_rms, board_name = _read_plane(plane_path(path))
        has_plane = True
    cal = Calibration((int(w), int(h)), k, d,
                      np.asarray(rvec, float).ravel() if has_plane else np.full(3, np.nan),
                      np.asarray(tvec, float).ravel() if has_plane else np.full(3, np.nan),
                      rms_px=rms,
                      plane_rms_px=plane_rms, board=board_name, views=[f"imported from {path.name}"])
    return cal, has_plane


def _read_plane(path: Path) -> tuple[np.ndarray, np.ndarray, float, str]:
    """The plane file written next to a ROS camera_info file (`plane_path`)."""
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
        rvec = np.asarray(data["bench_plane_rvec"], float).ravel()
        tvec = np.asarray(data["bench_plane_tvec_mm"], float).ravel()
        rms = float(data.get("bench_plane_rms_px", float("nan")))
        board = str(data.get("bench_board", ""))
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError, AttributeError) as exc:
        raise VisionError(f"{path}: not a bench plane file (bench_plane_rvec, bench_plane_tvec_mm: "
                          f"3 numbers each): {exc}") from None
    if rvec.size != 3 or tvec.size != 3 or not (np.isfinite(rvec).all() and np.isfinite(tvec).all()):
        raise VisionError(f"{path}: bench_plane_rvec and bench_plane_tvec_mm must be 3 finite numbers each")
    return rvec, tvec, rms, board


def calibration_summary(cal: Calibration) -> str:
    """One line: size, focal lengths, principal point (for the command's output)."""
    k = np.asarray(cal.camera_matrix, float)
    return json.dumps({"image_size": list(cal.image_size), "fx": k[0, 0], "fy": k[1, 1], "cx": k[0, 2],
                       "cy": k[1, 2]})
