"""Dot detection accuracy and distractor rejection on rendered images with exact truth."""

from __future__ import annotations

import numpy as np
import pytest
from vision_testlib import match, robot_points

from common.errors import ConfigError
from drivers.sim.camera import (
    SimCameraModel,
    jpeg_roundtrip,
    random_distractors,
    render_markers,
    render_shapes,
)
from vision import MarkerSpec, detect_markers, find_markers
from vision.markers import refine

FRONTO = SimCameraModel(width=640, height=480, fx=800.0, tvec_mm=(-100.0, -80.0, 400.0))  # 0.5 mm/px


def _grid(rng, n=20):
    g = np.array([[x, y] for x in np.linspace(25, 175, 5) for y in np.linspace(25, 135, 4)])[:n]
    return np.c_[g + rng.uniform(-3, 3, g.shape), np.zeros(len(g))]


@pytest.mark.parametrize("radius_px", [3.0, 5.0, 8.0, 12.0])
def test_centres_within_003_px_rms_fronto_parallel(radius_px):
    """Fronto-parallel, no distortion: the imaged disc is a circle centred on the projection
    of the 3-D centre, so the analytic projection is the exact truth."""
    rng = np.random.default_rng(int(radius_px))
    errs = []
    for k in range(3):
        pts = _grid(rng)
        img = render_markers(FRONTO, pts, radius_px * 0.5, blur_sigma_px=0.7, noise_sigma=1.0, seed=k)
        e, missed, false = match(detect_markers(img, "red"), FRONTO.project(pts), 1.0)
        assert missed == 0 and false == 0
        errs.append(e)
    rms = float(np.sqrt(np.mean(np.concatenate(errs) ** 2)))
    assert rms < 0.03, rms


def test_centres_oblique_distorted_off_plane(sim_cam):
    """Oblique view, lens distortion, markers 6 mm in front of the plane, 3-10 px radius.

    The imaged disc is not centred on the projection of the 3-D centre (eccentricity, up to
    0.04 px here): the centroid estimator is checked against the exact area centroid of the
    imaged disc, and the centres with the eccentricity removed (as ``vision.measure`` does) against
    the analytic projection of the 3-D centres -- both within 0.03 px RMS."""
    from vision.plane import correct_eccentricity

    rng = np.random.default_rng(7)
    cal = sim_cam.calibration()
    errs, errs_measure, ecc_all = [], [], []
    for r_mm in (1.6, 3.0, 5.0):
        pts = np.c_[rng.uniform(0, 170, 14), rng.uniform(0, 110, 14), np.full(14, 6.0)]
        keep = [0]
        for i in range(1, len(pts)):
            if np.min(np.linalg.norm(pts[keep, :2] - pts[i, :2], axis=1)) > 5 * r_mm:
                keep.append(i)
        pts = pts[keep]
        truth = sim_cam.project(pts)
        area_centroid = sim_cam.disc_centroid_px(pts, r_mm)
        ecc_all.append(np.linalg.norm(area_centroid - truth, axis=1))
        img = render_markers(sim_cam, pts, r_mm, blur_sigma_px=0.7, noise_sigma=1.0, seed=int(r_mm * 10))
        det = find_markers(img)
        e, missed, false = match(det.centers_px, area_centroid, 1.0)
        assert missed == 0 and false == 0
        errs.append(e)
        corrected = correct_eccentricity(det.centers_px, det.radii_px, cal, 6.0)
        e2, missed, false = match(corrected, truth, 1.0)
        assert missed == 0 and false == 0
        errs_measure.append(e2)
    assert np.concatenate(ecc_all).max() > 0.02  # the effect is real here ...
    rms = float(np.sqrt(np.mean(np.concatenate(errs) ** 2)))
    assert rms < 0.03, rms
    rms2 = float(np.sqrt(np.mean(np.concatenate(errs_measure) ** 2)))
    assert rms2 < 0.03, rms2  # ... and removed by the measurement


def test_weighted_centroid_beats_binary_moments():
    """The estimator is not the moments of a thresholded blob: on the same images a binary
    centroid is several times worse."""
    import cv2

    rng = np.random.default_rng(11)
    pts = _grid(rng)
    img = render_markers(FRONTO, pts, 2.0, blur_sigma_px=0.7, noise_sigma=1.0, seed=1)
    truth = FRONTO.project(pts)
    ours, _, _ = match(detect_markers(img), truth, 1.0)
    score = cv2.subtract(img[..., 2], np.maximum(img[..., 0], img[..., 1]))
    _, bw = cv2.threshold(score, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    n, _, _, cents = cv2.connectedComponentsWithStats(bw)
    binary, _, _ = match(cents[1:], truth, 1.0)
    assert np.sqrt(np.mean(ours ** 2)) * 3 < np.sqrt(np.mean(binary ** 2))


def test_jpeg_and_blur_degrade_gracefully(sim_cam):
    pts = robot_points()
    img = render_markers(sim_cam, pts, 2.5, blur_sigma_px=1.2, noise_sigma=2.0, seed=5,
                         body_centerline_mm=pts, body_radius_mm=6.0)
    img = jpeg_roundtrip(img, quality=90)
    e, missed, false = match(detect_markers(img), sim_cam.project(pts), 1.0)
    assert missed == 0 and false == 0
    assert np.sqrt(np.mean(e ** 2)) < 0.06


@pytest.mark.parametrize("seed", range(6))
def test_distractors_zero_false_zero_missed(sim_cam, seed):
    """Elongated red pieces, washers, glints, too-large and too-small dots next to the real
    markers on the robot body, with blur, noise and JPEG."""
    pts = robot_points(n=8, kappa=0.004 + 0.001 * seed)
    r_mm = 2.0 + 0.4 * seed
    dis = random_distractors(pts, r_mm, seed, area_mm=(-20.0, -15.0, 200.0, 130.0))
    img = render_markers(sim_cam, pts, r_mm, distractors=dis, body_centerline_mm=pts, body_radius_mm=6.0,
                         blur_sigma_px=0.8, noise_sigma=1.5, seed=seed)
    img = jpeg_roundtrip(img, 92)
    det = find_markers(img)
    e, missed, false = match(det.centers_px, sim_cam.project(pts), 1.5)
    assert (missed, false) == (0, 0), [(r.reason, r.radius_px) for r in det.rejected]
    assert np.sqrt(np.mean(e ** 2)) < 0.06
    reasons = " ".join(r.reason for r in det.rejected)
    for word in ("elongated", "ring", "large"):
        assert word in reasons


def test_each_distractor_alone_is_rejected(sim_cam):
    pts = robot_points(n=5)
    for sh in random_distractors(pts, 3.0, 1, area_mm=(0.0, 0.0, 170.0, 110.0)):
        img = render_shapes(sim_cam, [sh], blur_sigma_px=0.7, noise_sigma=1.0)
        if sh.kind == "disc" and sh.radius_mm > 3.0:
            continue  # a single large dot alone is a legitimate marker of another size
        assert len(detect_markers(img)) == 0, sh


def test_hue_spec_selects_by_colour(sim_cam):
    pts = robot_points(n=6)
    green = render_markers(sim_cam, pts, 3.0, color_bgr=(40.0, 190.0, 40.0), noise_sigma=1.0)
    assert len(detect_markers(green, "red")) == 0
    found = detect_markers(green, "hue:90-150")
    e, missed, false = match(found, sim_cam.project(pts), 1.0)
    assert (missed, false) == (0, 0) and np.sqrt(np.mean(e ** 2)) < 0.05
    red = render_markers(sim_cam, pts, 3.0, noise_sigma=1.0)
    assert len(detect_markers(red, "hue:340-20")) == len(pts)  # wraps through 0
    assert len(detect_markers(red, "hue:90-150")) == 0


def test_aruco_centres():
    import cv2

    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    img = np.full((300, 400, 3), 255, np.uint8)
    truth = []
    for i, (x, y) in enumerate([(40, 50), (220, 60), (120, 170)]):
        mk = cv2.aruco.generateImageMarker(d, i, 80)
        img[y:y + 80, x:x + 80] = mk[..., None]
        truth.append((x + 39.5, y + 39.5))  # pixel centres: the square spans x..x+80
    det = find_markers(cv2.GaussianBlur(img, (0, 0), 0.8), "aruco:DICT_4X4_50")
    assert list(det.ids) == [0, 1, 2]
    assert np.abs(det.centers_px - np.array(truth)).max() < 0.3


def test_marker_spec_parsing():
    assert MarkerSpec.parse("red").kind == "red"
    assert MarkerSpec.parse("hue:10-40").hue_deg == (10.0, 40.0)
    assert MarkerSpec.parse("aruco:DICT_5X5_100").dictionary == "DICT_5X5_100"
    for bad in ("blue", "hue:10", "hue:400-20", "aruco:NOPE", "hue:10-10"):
        with pytest.raises(ConfigError):
            MarkerSpec.parse(bad)


def test_refine_reports_ring_and_elongation():
    from drivers.sim.camera import Shape

    m = FRONTO
    ring = Shape("ring", (50.0, 50.0), radius_mm=4.0, inner_mm=2.2)
    stick = Shape("stick", (120.0, 60.0), length_mm=14.0, width_mm=3.0, angle_deg=30.0)
    img = render_shapes(m, [ring, stick], blur_sigma_px=0.7)
    ref = refine(img, m.project([[50, 50], [120, 60]]), np.array([8.0, 8.0]), MarkerSpec())
    assert ref.center_ratio[0] < 0.3 and ref.aspect[1] > 2.5


def test_renderer_is_deterministic(sim_cam):
    pts = robot_points()
    a = render_markers(sim_cam, pts, 2.5, noise_sigma=2.0, seed=9, blur_sigma_px=0.5)
    b = render_markers(sim_cam, pts, 2.5, noise_sigma=2.0, seed=9, blur_sigma_px=0.5)
    c = render_markers(sim_cam, pts, 2.5, noise_sigma=2.0, seed=10, blur_sigma_px=0.5)
    assert a.tobytes() == b.tobytes() and a.tobytes() != c.tobytes()


def test_aruco_markers_measured_in_mm(sim_cam):
    """Rendered ArUco markers (oblique, distorted) measured through the calibrated plane:
    the centre is the intersection of the diagonals; identity from the ids."""
    from drivers.sim.camera import Shape
    from vision import measure

    centres = [(10.0, 15.0), (55.0, 30.0), (100.0, 50.0), (145.0, 75.0)]
    shapes = [Shape("aruco", c, length_mm=22.0, angle_deg=10.0 * k, marker_id=k + 3)
              for k, c in enumerate(centres)]
    img = render_shapes(sim_cam, shapes, blur_sigma_px=0.7, noise_sigma=1.0, seed=2)
    m = measure(img, sim_cam.calibration(), "aruco:DICT_4X4_50")
    assert list(m.ids) == [3, 4, 5, 6]  # ordered from the base = the plane origin
    assert np.linalg.norm(m.points_mm - np.array(centres), axis=1).max() < 0.15


def test_illumination_gradient_does_not_bias_centres():
    """A grey illumination ramp (0.4 DN/px across the frame) leaves R - max(G, B) unchanged:
    still within 0.03 px RMS (a grey-level centroid would be biased)."""
    rng = np.random.default_rng(5)
    pts = _grid(rng)
    img = render_markers(FRONTO, pts, 2.5, gradient=0.4, blur_sigma_px=0.7, noise_sigma=1.0, seed=3)
    e, missed, false = match(detect_markers(img), FRONTO.project(pts), 1.0)
    assert (missed, false) == (0, 0) and np.sqrt(np.mean(e ** 2)) < 0.03
