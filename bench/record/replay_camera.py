"""`ReplayCamera`: the camera frames of a bench log, as a camera.

* `grab() -> Frame` — without a clock the next recorded frame (None after the last);
  with a clock (the `LogClock` a `ReplayBus` drives, or a `VirtualClock`) the latest
  frame recorded at or before `clock.now()` (the first frame before that).
* `read(t_s) -> Frame` — the `drivers.camera.CameraBackend` protocol: the latest frame
  at or before `t_s`, so `drivers.camera.Camera(config, ReplayCamera(log), clock, hub)`
  replays a log through the normal camera driver.

Frames are `drivers.camera.Frame(t_s, image BGR uint8, encoded bytes, format)` with the
recorded t_s and the recorded JPEG/PNG bytes (decoded with OpenCV).
"""

from __future__ import annotations

import cv2
import numpy as np

from bench.record.reader import LogReader, open_log
from common.errors import RecordingError
from drivers.camera import Frame


class ReplayCamera:
    def __init__(self, log, *, topic: str = "/camera/image", clock=None, start_s: float | None = None):
        self.log = log if isinstance(log, LogReader) else open_log(log)
        self._own = not isinstance(log, LogReader)
        if topic not in self.log.topics:
            raise RecordingError(f"{self.log.path}: no camera topic {topic!r} "
                                 f"(topics: {', '.join(self.log.topics) or 'none'})")
        self.topic = topic
        self.clock = clock
        self._it = self.log.messages(topic, start_s=start_s)
        self._cur = None  # last frame handed out / reached
        self._ahead = None  # next message not yet reached
        self.frames_served = 0

    @staticmethod
    def _frame(m) -> Frame:
        pb = m.data
        data = bytes(pb.data)
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            raise RecordingError(f"camera frame at t={m.t_s:.6f} s: the {pb.format} bytes do not decode")
        return Frame(m.t_s, img, data, pb.format or None)

    def _next_msg(self):
        if self._ahead is not None:
            m, self._ahead = self._ahead, None
            return m
        return next(self._it, None)

    def read(self, t_s: float) -> Frame:
        """The latest frame recorded at or before t_s (the first one if t_s is earlier)."""
        cur = self._cur
        while True:
            m = self._next_msg()
            if m is None:
                break
            if m.t_s > t_s and cur is not None:
                self._ahead = m
                break
            cur = m
            if m.t_s > t_s:
                break
        if cur is None:
            raise RecordingError(f"{self.log.path}: no frames on {self.topic}")
        if cur is not self._cur:
            self._cur = cur
            self._frame_cache = self._frame(cur)
        self.frames_served += 1
        return self._frame_cache

    def grab(self) -> Frame | None:
        if self.clock is not None:
            return self.read(self.clock.now())
        m = self._next_msg()
        if m is None:
            return None
        self._cur = m
        self._frame_cache = self._frame(m)
        self.frames_served += 1
        return self._frame_cache

    def close(self) -> None:
        if self._own:
            self.log.close()
