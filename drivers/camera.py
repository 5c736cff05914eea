"""The camera: frames from a backend, each stamped by the bench clock.

`Camera.grab() -> Frame(t_s, image, encoded, format)`: image is (H, W, 3) uint8
BGR; encoded holds the JPEG/PNG bytes recorded into the log (``[camera]
encoding``), or None. A backend is anything with ``read(t_s) -> Frame`` and
``close()``: `OpenCVBackend` (cv2.VideoCapture: device index, file or URL), the
simulated camera of `drivers/sim` and the replay camera of `bench/record` are
just other backends. A backend may return its own ``t_s`` (replay) or encoded
bytes (a JPEG-compressing simulator); otherwise the camera stamps and encodes.

A live source (a capture device, a stream URL) keeps producing frames whether the bench reads
them or not, and `cv2.VideoCapture` hands them out oldest first from its buffer: a frame read
long after the last one would show the past. `OpenCVBackend` therefore reads a live source on
a thread of its own and `read(t_s)` returns the first frame that arrived at or after `t_s`
(stamped with its arrival time); a video file is read frame by frame as before.
"""

from __future__ import annotations

import re
import threading
import time
from typing import Any, NamedTuple, Protocol, cast

import cv2
import numpy as np

from common.errors import CameraError, ConfigError
from common.events import EventHub
from drivers.clock import Clock
from drivers.config import CameraConfig


def encode_image(image: np.ndarray, fmt: str = "jpeg", quality: int = 90, *,
                 subsampling_444: bool = False) -> bytes:
    """The one image encoder of the bench (camera frames, the recorder, the simulated camera):
    `fmt` "png" (lossless) or "jpeg" at `quality` (1-100; `subsampling_444`: full-resolution
    chroma, no 4:2:0). CameraError when OpenCV cannot encode the image."""
    if fmt == "png":
        ok, buf = cv2.imencode(".png", image)
    else:
        params = [cv2.IMWRITE_JPEG_QUALITY, int(quality)]
        if subsampling_444:
            params += [cv2.IMWRITE_JPEG_SAMPLING_FACTOR, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444]
        ok, buf = cv2.imencode(".jpg", image, params)
    if not ok:
        raise CameraError(f"camera: cannot encode a frame of shape {np.shape(image)} as {fmt}")
    return buf.tobytes()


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


def is_live_source(source: int | str) -> bool:
    """A capture device (index or /dev/video*) or a stream URL, not a video file."""
    if isinstance(source, int) or (isinstance(source, str) and source.isdigit()):
        return True
    return isinstance(source, str) and (source.startswith("/dev/") or
                                        re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*://", source) is not None)


class OpenCVBackend:
    """cv2.VideoCapture over a device index, a video file or a stream URL (`live`: read on a thread,
    see the module docstring; default: for devices and URLs)."""

    def __init__(self, source: int | str, *, width: int | None = None, height: int | None = None,
                 fps: float | None = None, live: bool | None = None, frame_timeout_s: float = 2.0):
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
        self.live = is_live_source(source) if live is None else bool(live)
        self.frame_timeout_s = float(frame_timeout_s)
        #: frames the live reader received, and those nobody read before the next one came
        self.received = 0
        self.skipped = 0
        self._latest: tuple[float, np.ndarray] | None = None
        self._taken = True
        self._error: str | None = None
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if self.live:
            self._thread = threading.Thread(target=self._reader, name=f"camera-{source}", daemon=True)
            self._thread.start()

    def _reader(self) -> None:
        failures = 0
        while not self._stop.is_set():
            ok, image = self.cap.read()
            t = time.time()
            with self._cond:
                if not ok or image is None:
                    failures += 1
                    if failures >= 3:
                        self._error = "no frame (unplugged or stream lost)"
                        self._cond.notify_all()
                        self._stop.wait(0.05)
                    continue
                failures = 0
                self._error = None
                self.received += 1
                if not self._taken:
                    self.skipped += 1
                self._latest, self._taken = (t, image), False
                self._cond.notify_all()

    def read(self, t_s: float) -> Frame:
        if not self.live:
            ok, image = self.cap.read()
            if not ok or image is None:
                raise CameraError(f"camera {self.source!r}: no frame (unplugged, stream lost or end of file)")
            return Frame(t_s, _bgr(image), None, None)
        with self._cond:
            fresh = self._cond.wait_for(lambda: self._latest is not None and self._latest[0] >= t_s,
                                        timeout=self.frame_timeout_s)
            if not fresh:
                why = self._error or f"none arrived within {self.frame_timeout_s:g} s"
                raise CameraError(f"camera {self.source!r}: no new frame ({why})")
            assert self._latest is not None
            t, image = self._latest
            self._taken = True
        return Frame(t, _bgr(image), None, None)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            if self._thread.is_alive():
                return  # still inside cap.read() (a stalled stream): releasing under it is unsafe
        self.cap.release()


def _bgr(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image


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
        return encode_image(image, self.encoding, self.jpeg_quality)

    def close(self) -> None:
        try:
            self.backend.close()
        except Exception:  # noqa: BLE001 - best effort
            pass
