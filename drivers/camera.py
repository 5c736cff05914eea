"""The camera: frames from a backend, each stamped by the bench clock.

`Camera.grab() -> Frame(t_s, image, encoded, format)`: image is (H, W, 3) uint8
BGR; encoded holds the JPEG/PNG bytes recorded into the log (``[camera]
encoding``), or None. A backend is anything with ``read(t_s) -> Frame`` and
``close()``: `OpenCVBackend` (cv2.VideoCapture: device index, file or URL), the
simulated camera of `drivers/sim` and the replay camera of `bench/record` are
just other backends. A backend may return its own ``t_s`` (replay) or encoded
bytes (a JPEG-compressing simulator); otherwise the camera stamps and encodes.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol, cast

import cv2
import numpy as np

from common.errors import CameraError, ConfigError
from drivers.clock import Clock
from drivers.config import CameraConfig
from drivers.events import EventHub


class Frame(NamedTuple):
    t_s: float
    image: np.ndarray
    encoded: bytes | None
    format: str | None  # "jpeg" | "png" | None


class CameraBackend(Protocol):
    """A camera source: the frame at (or latest before) bench time `t_s`."""

    def read(self, t_s: float) -> Frame: ...

    def close(self) -> None: ...


class GrabBackend(Protocol):
    """A camera source that stamps its own frames (`Camera` accepts it too)."""

    def grab(self) -> Frame: ...

    def close(self) -> None: ...


def _quiet_open(src: Any) -> cv2.VideoCapture:
    """cv2.VideoCapture(src) without OpenCV's backend-probing warnings on stderr (the failure is
    reported as a ConfigError by the caller)."""
    log = getattr(getattr(cv2, "utils", None), "logging", None)
    if log is None:
        return cv2.VideoCapture(src)
    level = log.getLogLevel()
    log.setLogLevel(log.LOG_LEVEL_ERROR)
    try:
        return cv2.VideoCapture(src)
    finally:
        log.setLogLevel(level)


class OpenCVBackend:
    """cv2.VideoCapture over a device index, a video file or a stream URL."""

    def __init__(self, source: int | str, *, width: int | None = None, height: int | None = None,
                 fps: float | None = None):
        src: Any = source
        if isinstance(source, str) and source.isdigit():
            src = int(source)
        self.source = source
        self.cap = _quiet_open(src)
        if not self.cap.isOpened():
            raise ConfigError(f"[camera] source {source!r}: cv2.VideoCapture cannot open it")
        if width:
            self.cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
        if height:
            self.cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        if fps:
            self.cap.set(cv2.CAP_PROP_FPS, fps)

    def read(self, t_s: float) -> Frame:
        ok, image = self.cap.read()
        if not ok or image is None:
            raise CameraError(f"camera {self.source!r}: no frame (unplugged, stream lost or end of file)")
        if image.ndim == 2:
            image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
        return Frame(t_s, image, None, None)

    def close(self) -> None:
        self.cap.release()


#: ``[camera] source = "genicam:DEVICE"``: a GigE Vision / USB3 Vision camera through Aravis
GENICAM_PREFIX = "genicam:"
class Camera:
    def __init__(self, config: CameraConfig | None, backend: CameraBackend | GrabBackend, clock: Clock,
                 hub: EventHub):
        self.config = config
        self.backend = backend
        self.clock = clock
        self.hub = hub
        self.name = "camera"
        self.encoding = config.encoding if config is not None else "jpeg"
        self.jpeg_quality = config.jpeg_quality if config is not None else 90
        self.frames = 0
        self.last_frame: Frame | None = None
        read = getattr(backend, "read", None)
        if read is None:  # a backend that stamps its own frames: grab() -> Frame
            grab = cast(GrabBackend, backend).grab
            read = lambda t_s: grab()  # noqa: E731
        self._read = read

    def grab(self) -> Frame:
        """Read one frame, stamp it with the bench clock, encode it, emit an "image" event."""
        t = self.clock.now()
        frame = self._read(t)
        if not isinstance(frame, Frame):
            frame = Frame(*frame)
        if frame.t_s is None:
            frame = frame._replace(t_s=t)
        if frame.encoded is None and self.encoding != "none":
            frame = frame._replace(encoded=self.encode(frame.image), format=self.encoding)
        self.frames += 1
        self.last_frame = frame
        if self.hub.subscribers:
            self.hub.emit("image", "/camera/image", frame.t_s, frame)
            info = getattr(self.backend, "frame_info", None)
            meta = info() if callable(info) else None
            if meta:  # what the camera said about the frame: exposure, gain, trigger, its timestamps
                self.hub.emit("state", "/camera/info", frame.t_s, dict(meta, t_s=frame.t_s))
        return frame

    def encode(self, image: np.ndarray) -> bytes:
        if self.encoding == "png":
            ok, buf = cv2.imencode(".png", image)
        else:
            ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
        if not ok:
            raise CameraError(f"camera: cannot encode a frame of shape {image.shape} as {self.encoding}")
        return buf.tobytes()

    def close(self) -> None:
        try:
            self.backend.close()
        except Exception:  # noqa: BLE001 - best effort
            pass
