"""The GenICam camera backend on Aravis's fake camera (the library's own GenICam device: its
feature tree, software trigger and buffer timestamps), recorded as a bench run records a camera:
frames on /camera/image, what the camera said about each on /camera/info."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from bench.record import Recorder, open_log
from common.errors import ConfigError
from common.events import EventHub
from drivers.camera import Camera
from drivers.clock import VirtualClock
from drivers.config import CameraConfig


def _aravis():
    from drivers.genicam import AravisUnavailable, load_aravis

    try:
        return load_aravis()
    except AravisUnavailable as exc:  # the library is an optional extra: say exactly what is missing
        pytest.skip(str(exc))


def test_fake_genicam_camera_frames_and_metadata_in_the_log(tmp_path):
    _aravis()
    cfg = _camera({"source": "genicam:Fake_1", "width": 320, "height": 240, "exposure_us": 5000.0,
                   "gain_db": 3.0, "trigger": "software"})
    from drivers.genicam import genicam_backend

    backend = genicam_backend(cfg)
    hub = EventHub()
    clock = VirtualClock(start_s=1767225600.0)
    path = tmp_path / "cam.mcap"
    with Recorder(path, flush_thread=False) as rec:
        hub.subscribe(rec.on_event)
        cam = Camera(cfg, backend, clock, hub)
        try:
            frames = []
            for _ in range(3):
                frames.append(cam.grab())
                clock.advance_to(clock.now() + 0.1)
        finally:
            cam.close()
    assert all(f.image.shape == (240, 320, 3) for f in frames)
    assert frames[0].encoded is not None and frames[0].format == "jpeg"
    with open_log(path) as log:
        assert log.topics["/camera/image"].count == 3 and log.topics["/camera/info"].count == 3
        info = [m.data for m in log.messages("/camera/info")]
        img = next(iter(log.messages("/camera/image"))).data
    decoded = cv2.imdecode(np.frombuffer(bytes(img.data), np.uint8), cv2.IMREAD_COLOR)
    assert decoded.shape == (240, 320, 3)
    for d in info:
        assert d["exposure_us"] == pytest.approx(5000.0) and d["gain_db"] == pytest.approx(3.0)
        assert d["trigger"] == "software" and d["trigger_mode"] == "On" and d["trigger_source"] == "Software"
        assert d["device"] == "Fake_1" and d["pixel_format"] == "Mono8"
    ids = [d["frame_id"] for d in info]
    stamps = [d["camera_timestamp_ns"] for d in info]
    assert ids == sorted(set(ids)) and stamps == sorted(stamps) and stamps[0] > 0
    assert [d["t_s"] for d in info] == pytest.approx([1767225600.0, 1767225600.1, 1767225600.2])


def _camera(table: dict) -> CameraConfig:
    """[camera] as a bench config parses it (the schema checks the keys)."""
    from drivers.config import parse_config

    cfg = parse_config({"bench": {"name": "t"}, "camera": table}, source="test")
    assert cfg.camera is not None
    return cfg.camera


def test_genicam_config_errors_are_clear():
    _aravis()
    with pytest.raises(ConfigError, match="exposure"):
        _camera({"source": "genicam:Fake_1", "exposure": 10})  # a misspelt key
    with pytest.raises(ConfigError, match="gain_db"):
        _camera({"source": "genicam:Fake_1", "gain_db": "high"})
    from drivers.genicam import genicam_backend

    with pytest.raises(ConfigError, match="cannot open the camera"):
        genicam_backend(_camera({"source": "genicam:No-Such-Camera-42"}))
