"""The camera through cv2.VideoCapture (a video file) and through a custom backend."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from common.errors import CameraError, ConfigError
from drivers.backend import HardwareBackend
from drivers.camera import Frame, OpenCVBackend
from drivers.clock import VirtualClock
from drivers.config import parse_config
from drivers.rig import Rig


def _video(path, n=5, size=(64, 48)):
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, size)
    assert w.isOpened()
    for i in range(n):
        img = np.zeros((size[1], size[0], 3), np.uint8)
        img[:, : 10 * (i + 1)] = (0, 0, 255)
        w.write(img)
    w.release()


def test_video_file_frames_stamped_by_the_bench_clock(tmp_path):
    path = tmp_path / "run.avi"
    _video(path)
    rig = Rig(parse_config({"camera": {"source": str(path), "encoding": "png"}}, source="<t>"),
              backend=HardwareBackend(VirtualClock()))
    events = []
    rig.subscribe(events.append)
    try:
        frames = []
        for _ in range(5):
            frames.append(rig.camera.grab())
            rig.wait(0.1)
        with pytest.raises(CameraError, match="no frame"):
            rig.camera.grab()
    finally:
        rig.close()
    t = [f.t_s for f in frames]
    assert np.allclose(np.diff(t), 0.1)
    assert frames[0].image.shape == (48, 64, 3) and frames[0].image.dtype == np.uint8
    # the red band widens frame by frame (MJPG is lossy: compare the mean of the red channel)
    red = [f.image[:, :, 2].mean() for f in frames]
    assert all(b > a for a, b in zip(red, red[1:]))
    # PNG encoding is lossless: decodes back to the same image
    assert frames[2].format == "png"
    assert np.array_equal(cv2.imdecode(np.frombuffer(frames[2].encoded, np.uint8), cv2.IMREAD_COLOR),
                          frames[2].image)
    assert [e.topic for e in events] == ["/camera/image"] * 5 and events[0].payload is frames[0]


def test_unopenable_source(capfd):
    with pytest.raises(ConfigError, match="cannot open"):
        OpenCVBackend("/nonexistent/video.avi")
    with pytest.raises(ConfigError, match="source 99: cv2.VideoCapture cannot open"):
        OpenCVBackend(99)  # no such device index
    assert "WARN" not in capfd.readouterr().err  # the ConfigError says it; no OpenCV probing noise


class StampedBackend:
    """Like the replay camera: returns frames with their own time and encoded bytes."""

    def __init__(self):
        self.n = 0

    def read(self, t_s):
        self.n += 1
        return Frame(123.0 + self.n, np.full((4, 4, 3), self.n, np.uint8), b"jpegbytes", "jpeg")

    def close(self):
        pass


class GrabOnlyBackend:
    def grab(self):
        return Frame(None, np.zeros((2, 2, 3), np.uint8), None, None)


def test_backends_can_stamp_and_encode_themselves():
    rig = Rig(parse_config({"camera": {"source": "sim"}}, source="<t>"),
              backend=HardwareBackend(VirtualClock()))
    assert rig.camera is None  # "sim": the simulated bench attaches its camera
    cam = rig.attach_camera(StampedBackend())
    f = cam.grab()
    assert f.t_s == 124.0 and f.encoded == b"jpegbytes" and f.format == "jpeg"
    cam = rig.attach_camera(GrabOnlyBackend())
    f = cam.grab()
    assert f.t_s == rig.clock.now() and f.format == "jpeg"
    assert cv2.imdecode(np.frombuffer(f.encoded, np.uint8), cv2.IMREAD_COLOR).shape == (2, 2, 3)
    rig.close()
