"""Camera calibration of the simulated bench, done the way an operator does it.

`sim_calibration(rig)` renders checkerboard views through the simulated
camera (`drivers.sim.camera.render_board`, poses from `calibration_poses`),
calibrates the intrinsics with `vision.calibrate`, and sets the measurement
plane from one view of the board lying in the bending plane. The sim camera
looks at the robot, not at the plane frame's origin, so the plane board is
laid at a known in-plane offset o inside the view; the plane frame is then
moved back by o (a translation within the plane: X_origin = X_board − o), as
an operator would after placing the board away from the origin.

Calibrations are cached by camera model and board (``$BENCH_CACHE`` or
``~/.cache/continuum-bench``), so a campaign calibrates once.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

BOARD_COLS, BOARD_ROWS = 9, 6
N_VIEWS = 8


def board_for(model) -> str:
    """A 9x6 checkerboard whose squares make it about 45 % of the field of view wide."""
    d = float(np.linalg.norm(model.tvec_mm))
    field_mm = model.width / model.fx * d
    square = max(2.0, round(0.45 * field_mm / (BOARD_COLS + 3), 0))
    return f"checkerboard:{BOARD_COLS}x{BOARD_ROWS}:{square:g}"


def cache_dir() -> Path:
    """$BENCH_CACHE, else ~/.cache/continuum-bench, else a directory under the system temp dir."""
    for d in (os.environ.get("BENCH_CACHE"), Path.home() / ".cache" / "continuum-bench",
              Path(tempfile.gettempdir()) / "continuum-bench-cache"):
        if not d:
            continue
        d = Path(d)
        try:
            d.mkdir(parents=True, exist_ok=True)
            if os.access(d, os.W_OK):
                return d
        except OSError:
            continue
    raise OSError("no writable cache directory for the simulated camera calibration (set BENCH_CACHE)")


def _key(model, board: str, offset) -> str:
    d = {"w": model.width, "h": model.height, "fx": model.fx, "fy": model.fy, "cx": model.cx, "cy": model.cy,
         "dist": list(model.dist), "rvec": list(model.rvec), "tvec": list(model.tvec_mm), "board": board,
         "offset": list(map(float, offset)), "n": N_VIEWS, "v": 1, "code": _code_digest()}
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def _code_digest() -> str:
    """Digest of the code that produces a calibration (renderer, calibration, this module).

    Part of the cache key, so a cache written by an older version of that code
    is never reused: the same seed must give the same scores on every machine.
    """
    import drivers.sim.camera
    import vision.boards
    import vision.calibration

    h = hashlib.sha256()
    for mod in (drivers.sim.camera, vision.boards, vision.calibration, sys.modules[__name__]):
        h.update(Path(str(mod.__file__)).read_bytes())
    return h.hexdigest()[:16]


def plane_board_offset_mm(simcam, board: str) -> np.ndarray:
    """Where the plane board is laid (its origin in the plane frame): centred on the view's target."""
    from vision.boards import BoardSpec

    spec = BoardSpec.parse(board)
    x0, y0, x1, y1 = spec.extent_mm()
    # the plane point on the optical axis
    R, t = simcam.model.R, np.asarray(simcam.model.tvec_mm, float)
    # X_cam = R X + t; on the axis X_cam ∝ (0, 0, 1): solve for X = (x, y, 0)
    a = np.array([[R[0, 0], R[0, 1]], [R[1, 0], R[1, 1]]])
    xy = np.linalg.solve(a, -t[:2])
    return np.round(xy - np.array([(x0 + x1) / 2, (y0 + y1) / 2]), 1)


def compute(simcam, board: str | None = None, seed: int = 3):
    import vision
    from drivers.sim.camera import calibration_poses, render_board

    m = simcam.model
    board = board or board_for(m)
    off = plane_board_offset_mm(simcam, board)
    poses = calibration_poses(m, board, N_VIEWS, seed=seed, max_tilt_deg=35.0)
    views = [render_board(m, board, p, blur_sigma_px=0.7, noise_sigma=1.0, seed=i, supersample=2)
             for i, p in enumerate(poses)]
    R = m.R
    t_board = np.asarray(m.tvec_mm, float) + R @ np.array([off[0], off[1], 0.0])
    plane = render_board(m, board, (np.asarray(m.rvec), t_board), blur_sigma_px=0.7, noise_sigma=1.0,
                         seed=50, supersample=2)
    cal = vision.calibrate(views, board, plane_image=plane)
    # move the plane frame from the board's origin to the plane frame's origin (X_board = X − o)
    Rc = _rot(cal.plane_rvec)
    cal.plane_tvec_mm = np.asarray(cal.plane_tvec_mm, float) - Rc @ np.array([off[0], off[1], 0.0])
    cal.plane_image = f"<sim board at plane offset {off[0]:g}, {off[1]:g} mm>"
    return cal


def _rot(rvec) -> np.ndarray:
    import cv2

    return cv2.Rodrigues(np.asarray(rvec, float).reshape(3, 1))[0]


def sim_calibration(rig):
    """The calibration of `rig`'s simulated camera (computed once, then cached)."""
    return camera_calibration(rig.sim.camera)


def camera_calibration(simcam):
    """The calibration of a simulated camera (`drivers.sim.sim_camera.SimCamera`; computed once per
    camera model, then cached)."""
    import vision

    board = board_for(simcam.model)
    off = plane_board_offset_mm(simcam, board)
    path = cache_dir() / f"sim-calibration-{_key(simcam.model, board, off)}.json"
    if path.exists():
        try:
            return vision.Calibration.load(path)
        except Exception:
            path.unlink(missing_ok=True)
    cal = compute(simcam, board)
    cal.save(path)  # atomic: a concurrent run reads the old file or the new one
    return cal
