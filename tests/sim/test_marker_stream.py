"""The served camera's renderer (`MarkerStream`) draws the same dots as `render_markers`: the
markers measured from its frames agree with those measured from the full renderer's, its noise has
the configured sigma, and a frame is much cheaper."""

from __future__ import annotations

import time

import numpy as np

import vision
from drivers.sim.bench import open_sim_rig
from drivers.sim.camera import MarkerStream, render_markers


def test_stream_frames_measure_like_the_full_renderer():
    rig = open_sim_rig(None, seed=2, fixture="gccr")
    try:
        cam = rig.sim.camera
        cal = cam.model.calibration()
        pts = cam.plane_points_mm()
        stream = MarkerStream(cam.model, cam.marker_radius_mm, blur_sigma_px=cam.blur_sigma_px,
                              noise_sigma=cam.noise_sigma, seed=2, supersample=cam.supersample)
        full = [render_markers(cam.model, pts, cam.marker_radius_mm, blur_sigma_px=cam.blur_sigma_px,
                               noise_sigma=cam.noise_sigma, seed=k, supersample=cam.supersample)
                for k in range(3)]
        t0 = time.perf_counter()
        fast = [stream.render(pts, k) for k in range(3)]
        t_fast = (time.perf_counter() - t0) / 3
        t0 = time.perf_counter()
        render_markers(cam.model, pts, cam.marker_radius_mm, blur_sigma_px=cam.blur_sigma_px,
                       noise_sigma=cam.noise_sigma, seed=9, supersample=cam.supersample)
        t_full = time.perf_counter() - t0
    finally:
        rig.close()

    def measured(imgs):
        pts = [np.asarray(vision.measure(i, cal, "red", plane_offset_mm=0.0).points_mm) for i in imgs]
        return np.mean(pts, axis=0)

    a, b = measured(full), measured(fast)
    assert a.shape == b.shape and len(a) >= 4
    assert np.abs(a - b).max() < 0.05                       # mm, far below the markers' noise in a run
    # background noise: the configured sigma (DN), different from frame to frame
    bg = fast[0][:50, :50].astype(float)
    assert all(abs(bg[..., c].std() - cam.noise_sigma) < 0.3 for c in range(3))
    assert not np.array_equal(fast[0][:50, :50], fast[1][:50, :50])
    assert t_fast < 0.5 * t_full
