"""One image -> markers in plane millimetres, ordered from the base."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from common.errors import VisionError
from vision.calibration import Calibration
from vision.centerline import Centerline
from vision.markers import MarkerSpec, Rejected, check_image, find_markers
from vision.order import order_from_base
from vision.plane import correct_eccentricity, pixels_to_plane


@dataclass
class Measurement:
    points_px: np.ndarray  # (N, 2) ordered from the base
    points_mm: np.ndarray  # (N, 2) plane frame, on the plane at plane_offset_mm
    radii_px: np.ndarray  # (N,)
    rejected: list[Rejected] = field(default_factory=list)
    ids: np.ndarray | None = None  # ArUco ids, in the same order
    plane_offset_mm: float = 0.0

    def __len__(self) -> int:
        return len(self.points_px)

    def markers_json(self) -> list[dict]:
        return [{"x_mm": float(m[0]), "y_mm": float(m[1]), "u_px": float(p[0]), "v_px": float(p[1])}
                for m, p in zip(self.points_mm, self.points_px)]

    def to_json(self, file: str) -> dict:
        """The per-image entry of ``bench vision measure --json``."""
        return {"file": file, "markers": self.markers_json(), "rejected": len(self.rejected)}

    def centerline(self) -> Centerline:
        return Centerline(self.points_mm)


def measure(image: np.ndarray, calibration: Calibration, spec: MarkerSpec | str | None = "red", *,
            plane_offset_mm: float = 0.0, base_mm=None, gate_mm: float | None = None,
            require_markers: bool = True, what: str = "image", eccentricity: bool = True) -> Measurement:
    """Detect markers, map them to plane mm on the plane ``plane_offset_mm`` toward the camera
    and order them from the base (``base_mm``, default the plane origin).  With
    ``eccentricity`` the perspective/distortion offset of each dot's area centroid from the
    image of its centre is removed (``vision.plane.correct_eccentricity``), so ``points_px``
    are projections of the dot centres.  Markers off the
    chain are added to ``rejected``.  Raises :class:`VisionError` on a wrong image size or,
    with ``require_markers``, when no marker is found."""
    check_image(image)
    calibration.check_image(image, what)
    spec = MarkerSpec.parse(spec)
    det = find_markers(image, spec)
    if len(det) == 0:
        if require_markers:
            raise VisionError(f"no {spec} markers found in {what} ({len(det.rejected)} blobs rejected); "
                              "check --markers, the lighting and the exposure")
        return Measurement(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), det.rejected, None,
                           plane_offset_mm)
    mm = pixels_to_plane(det.centers_px, calibration, plane_offset_mm)
    if eccentricity and spec.kind != "aruco":
        # the centroid of an imaged disc is not the image of its centre: remove the offset
        centers = correct_eccentricity(det.centers_px, det.radii_px, calibration, plane_offset_mm)
        det.centers_px = centers
        mm = pixels_to_plane(centers, calibration, plane_offset_mm)
    chain, off = order_from_base(mm, base_mm, gate_mm)
    rejected = list(det.rejected) + [
        Rejected(tuple(det.centers_px[i]), float(det.radii_px[i]), "off the chain") for i in off]
    ids = det.ids[chain] if det.ids is not None else None
    return Measurement(det.centers_px[chain], mm[chain], det.radii_px[chain], rejected, ids, plane_offset_mm)
