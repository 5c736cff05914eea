"""Vision throughput on one core (cv2.setNumThreads(1)).

Frames with 15 red dots rendered by the simulated camera (drivers/sim/camera.py), moving
along a bending robot.  Prints frames/s of

* full-frame detection at 1280x720 (target >= 500 frames/s),
* tracking with regions of interest at 1280x720 (``census=False``; target >= 2,000 frames/s),
* the same with the census of every blob (the default: no blob dropped silently; target >= 500
  frames/s, the detection's),
* full-frame detection at 1920x1080 (target >= 250 frames/s),

each with the ratio to one ``cv2.cvtColor(BGR2GRAY)`` pass over the same frame measured in
the same run (a machine-independent figure).  Rates are per second of CPU time of this
single-threaded process (OpenCV and numpy limited to one thread), best of 5 runs.
Run: ``python benchmarks/vision.py``.
"""

from __future__ import annotations

import os
import sys
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # one core: numpy too
    os.environ.setdefault(_var, "1")

# this file is called vision.py: keep its directory from shadowing the `vision` package
_here = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != _here]

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from drivers.sim.camera import SimCameraModel, render_markers  # noqa: E402
from vision import Tracker, find_markers  # noqa: E402


def _frames(width: int, height: int, n: int = 40, n_dots: int = 15, radius_px: float = 5.0):
    model = SimCameraModel.from_dict(dict(width=width, height=height, fx=0.9 * width, distance_mm=600.0,
                                          target_mm=(200.0, 40.0), tilt_x_deg=6.0, tilt_y_deg=-4.0,
                                          dist=[-0.08, 0.03, 0.0, 0.0, 0.0]))
    r_mm = radius_px * model.mm_per_px()
    frames = []
    for k in range(n):
        kappa = 0.0004 + 0.0003 * k / n  # bending slowly (1/mm): the tip moves ~2 px per frame
        s = np.linspace(0.0, 400.0, n_dots)
        if abs(kappa) < 1e-9:
            x, y = s, np.zeros_like(s)
        else:
            x, y = np.sin(kappa * s) / kappa, (1 - np.cos(kappa * s)) / kappa
        pts = np.stack([x, y + 40.0, np.full(n_dots, 5.0)], axis=1)
        frames.append(render_markers(model, pts, r_mm, body_centerline_mm=pts, body_radius_mm=2 * r_mm,
                                     blur_sigma_px=0.8, noise_sigma=1.5, seed=k, supersample=4))
    return frames


def _rate(fn, frames, repeats: int = 5, min_s: float = 0.25) -> float:
    """Frames per second of CPU time of this (single-threaded) process: the best of
    ``repeats`` runs of >= ``min_s`` each.  CPU time, so that other processes sharing the
    machine do not distort the figure; everything runs on one thread."""
    best = 0.0
    for _ in range(repeats):
        n, t0 = 0, time.process_time()
        while True:
            for f in frames:
                fn(f)
            n += len(frames)
            dt = time.process_time() - t0
            if dt >= min_s:
                break
        best = max(best, n / dt)
    return best


def main() -> None:
    cv2.setNumThreads(1)
    print(f"OpenCV {cv2.__version__}, one thread")
    targets = {"detect 1280x720": 500, "track 1280x720": 2000, "track+census 1280x720": 500,
               "detect 1920x1080": 250}
    for (w, h) in ((1280, 720), (1920, 1080)):
        frames = _frames(w, h)
        n_found = len(find_markers(frames[0], "red"))
        base = _rate(lambda f: cv2.cvtColor(f, cv2.COLOR_BGR2GRAY), frames)
        det = _rate(lambda f: find_markers(f, "red"), frames)
        print(f"{w}x{h}: {n_found} dots found; cvtColor {base:9.0f} frames/s")
        name = f"detect {w}x{h}"
        print(f"  {name:22s} {det:9.0f} frames/s  ratio to cvtColor {det / base:6.3f}  "
              f"target {targets[name]} {'OK' if det >= targets[name] else 'MISSED'}")
        if w == 1280:
            seq = frames + frames[::-1]
            for census, name in ((False, f"track {w}x{h}"), (True, f"track+census {w}x{h}")):
                tr = Tracker("red", census=census)
                tr.update(seq[0])
                fallbacks = []
                trk = _rate(lambda f, tr=tr, fb=fallbacks: fb.append(tr.update(f).full_detection), seq)
                full = sum(fallbacks)
                print(f"  {name:22s} {trk:9.0f} frames/s  ratio to cvtColor {trk / base:6.3f}  "
                      f"target {targets[name]} {'OK' if trk >= targets[name] else 'MISSED'}  "
                      f"({tr.n_markers} tracks, {full} full-frame fallbacks)")


if __name__ == "__main__":
    main()
