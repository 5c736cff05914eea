"""`LogFrames.geometry`: the plane offset the engine recorded on /markers, else (older logs) the
experiment's marker_offset_mm."""

from __future__ import annotations

import cv2
import numpy as np

from bench.analysis.vision_log import LogFrames
from bench.record import Recorder

T0 = 1767225600.0


def _log(path, markers_offset):
    md = {"experiment": {"name": "t", "params": {"marker_offset_mm": 6.0}},
          "rig": {"camera_frame": {"base_mm": [5.0, 12.0]}}}
    ok, png = cv2.imencode(".png", np.zeros((8, 8, 3), np.uint8))
    with Recorder(path, metadata=md, flush_thread=False) as rec:
        for k in range(2):
            t = T0 + 0.1 * k
            rec.write_image("/camera/image", t, png.tobytes(), "png")
            payload = {"label": "shape", "tags": {}, "frame_t_s": t, "plane_mm": [[0, 0], [1, 1]],
                       "robot_mm": [[0, 0], [1, 1]], "rejected": 0}
            if markers_offset is not None:
                payload["plane_offset_mm"] = markers_offset
            rec.write("/markers", payload, t)
    return str(path)


def test_recorded_plane_offset_wins_over_the_experiment_parameter(tmp_path):
    with LogFrames(_log(tmp_path / "new.mcap", 4.5)) as f:
        geo = f.geometry()
    assert geo["plane_offset_mm"] == 4.5 and geo["plane_offset_from"] == "/markers plane_offset_mm"
    assert geo["base_mm"] == (5.0, 12.0)


def test_older_log_falls_back_to_marker_offset_mm(tmp_path):
    with LogFrames(_log(tmp_path / "old.mcap", None)) as f:
        geo = f.geometry()
    assert geo["plane_offset_mm"] == 6.0 and geo["plane_offset_from"] == "experiment marker_offset_mm"
