"""The camera backend of the simulated bench: the mounted plant rendered through the sim camera."""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np

from common.errors import ConfigError
from drivers.camera import Frame
from drivers.config import CameraConfig
from drivers.sim import camera as simcam

if TYPE_CHECKING:
    from drivers.sim.bench import SimBench


class SimCamera:
    """The camera backend in simulation: renders the mounted plant's markers (and robot body)
    through the renderer `drivers/sim/camera.py` when grabbed.

    Plant markers (robot frame, m) are mapped to the plane frame with the config's
    ``[camera] base_mm, base_axis_plane, up_plane``; optics come from
    ``[sim.camera]`` (`SimCameraModel.from_dict`: fx, dist, distance_mm,
    target_mm, tilt_x_deg, ...), plus ``marker_radius_mm``, ``body_radius_mm``,
    ``blur_sigma_px``, ``noise_sigma``, ``supersample``. Image noise is seeded from
    (bench seed, frame index): the same seed gives the same frames byte for byte.
    """

    def __init__(self, bench: SimBench, cam_cfg: CameraConfig):
        self._simcam = simcam
        self.bench = bench
        self.config = cam_cfg
        o = bench.spec.camera   # [sim.camera], checked (drivers/sim/options.py SimCameraOptions)
        self.marker_radius_mm = o.marker_radius_mm
        self.body_radius_mm = o.body_radius_mm
        self.blur_sigma_px = o.blur_sigma_px
        self.noise_sigma = o.noise_sigma
        self.supersample = o.supersample
        opts = o.model_dict()
        opts["width"] = cam_cfg.width or 1280
        opts["height"] = cam_cfg.height or 720
        if o.target_mm is None and o.rvec is None:
            # look at the middle of a 0.75 m robot hanging from the base
            ex, ey = np.asarray(cam_cfg.base_axis_plane), np.asarray(cam_cfg.up_plane)
            opts["target_mm"] = list(np.asarray(cam_cfg.base_mm) + 375.0 * ex - 150.0 * ey)
        try:
            self.model = simcam.SimCameraModel.from_dict(opts)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"[camera] / [sim.camera]: cannot build the simulated camera: {exc}") from None
        self.encoding = cam_cfg.encoding
        self.quality = cam_cfg.jpeg_quality
        self.frames = 0

    def plane_points_mm(self) -> np.ndarray:
        """The mounted plant's marker centres in the plane frame (N, 3) = (x, y, h toward camera) mm."""
        plant = self.bench.plant
        pts = plant.markers_robot_m() if plant is not None else np.zeros((0, 3))
        c = self.config
        return self._simcam.robot_to_plane_mm(np.reshape(pts, (-1, 3)), c.base_mm, c.base_axis_plane,
                                              c.up_plane)

    def snapshot(self) -> tuple[np.ndarray, np.ndarray | None, int]:
        """What a frame shows, taken from the plant now: (marker centres in the plane frame, robot body
        centreline in the plane frame or None, frame index). Cheap; `render_snapshot` draws it (a
        served camera renders on a thread of its own while the plant moves on)."""
        c = self.config
        plant = self.bench.plant
        body = None
        if plant is not None and self.body_radius_mm > 0:
            cl = np.asarray(plant.centerline_robot_m(), dtype=float).reshape(-1, 2)
            if len(cl) >= 2:
                cl3 = np.concatenate([cl, np.zeros((len(cl), 1))], axis=1)
                body = self._simcam.robot_to_plane_mm(cl3, c.base_mm, c.base_axis_plane, c.up_plane)[:, :2]
        index = self.frames
        self.frames += 1
        return self.plane_points_mm(), body, index

    def render_snapshot(self, snap: tuple[np.ndarray, np.ndarray | None, int]) -> np.ndarray:
        """The image of a `snapshot` (noise seeded from the bench seed and the frame index)."""
        points, body, index = snap
        seed = [self.bench.seed, 0xCA, index]
        return self._simcam.render_markers(
            self.model, points, self.marker_radius_mm, body_centerline_mm=body,
            body_radius_mm=self.body_radius_mm, blur_sigma_px=self.blur_sigma_px,
            noise_sigma=self.noise_sigma, seed=int(np.random.SeedSequence(seed).generate_state(1)[0]),
            supersample=self.supersample)

    def render(self) -> np.ndarray:
        """The current plant state's image (one frame: advances the frame index)."""
        return self.render_snapshot(self.snapshot())

    def encode(self, img: np.ndarray) -> tuple[bytes | None, str | None]:
        """(encoded bytes, format) per ``[camera] encoding``."""
        if self.encoding == "jpeg":
            return self._simcam.encode_jpeg(img, self.quality), "jpeg"
        if self.encoding == "png":
            ok, buf = cv2.imencode(".png", img)
            return buf.tobytes(), "png"
        return None, None

    def read(self, t_s: float | None = None):
        """A Frame (drivers/camera.py) of the current plant state, stamped with the bench clock
        (the `drivers.camera.CameraBackend` protocol)."""
        t = self.bench.clock.now() if t_s is None else t_s
        img = self.render()
        data, fmt = self.encode(img)
        return Frame(t, img, data, fmt)

    def close(self) -> None:
        pass
