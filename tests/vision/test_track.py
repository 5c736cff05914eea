"""Ordering, tracking with identity and missing markers, centreline, annotations."""

from __future__ import annotations

import inspect

import numpy as np
import pytest
from vision_testlib import robot_points

from drivers.sim.camera import Shape, render_markers
from vision import Centerline, Tracker, annotation_groups, draw_overlay, measure, order_from_base


def test_order_from_base_shuffled_curve():
    pts = robot_points(n=12, kappa=0.015, length=180.0, base=(0.0, 0.0))[:, :2]
    perm = np.random.default_rng(1).permutation(len(pts))
    chain, off = order_from_base(pts[perm])
    assert len(off) == 0
    np.testing.assert_array_equal(perm[chain], np.arange(len(pts)))
    chain, _ = order_from_base(pts[perm], base_mm=pts[-1] + 3.0)
    np.testing.assert_array_equal(perm[chain], np.arange(len(pts))[::-1])


def test_order_drops_far_outlier_and_bridges_one_gap():
    pts = robot_points(n=10, kappa=0.0, length=90.0, base=(0.0, 0.0))[:, :2]
    gap = np.delete(pts, 4, axis=0)  # one missing marker: the chain bridges it
    far = np.vstack([gap, [[300.0, 200.0]]])
    chain, off = order_from_base(far)
    assert list(chain) == list(range(9)) and list(off) == [9]


def _frames(sim_cam, n_frames=30, hide=None, r_mm=2.2):
    """Robot bending slowly; marker ``hide[0]`` covered in frames ``hide[1]``."""
    frames, truth = [], []
    for k in range(n_frames):
        pts = robot_points(n=9, kappa=0.002 + 0.0004 * k, length=160.0, base=(5.0, 15.0))
        vis = np.ones(len(pts), bool)
        if hide is not None and k in hide[1]:
            vis[hide[0]] = False
        frames.append(render_markers(sim_cam, pts[vis], r_mm, body_centerline_mm=pts, body_radius_mm=6.0,
                                     blur_sigma_px=0.7, noise_sigma=1.5, seed=k))
        truth.append(sim_cam.project(pts))
    return frames, np.array(truth)


def test_tracking_keeps_identity_and_reports_missing(sim_cam):
    cal = sim_cam.calibration()
    hidden = (4, set(range(10, 14)))
    frames, truth = _frames(sim_cam, hide=hidden)
    tr = Tracker("red", cal, plane_offset_mm=6.0)
    out = [tr.update(f, t_s=0.1 * k) for k, f in enumerate(frames)]
    for k, fr in enumerate(out):
        assert fr.t_s == pytest.approx(0.1 * k)
        expect_missing = k in hidden[1]
        assert bool(fr.missing[4]) == expect_missing
        assert fr.missing.sum() == int(expect_missing)
        ok = ~fr.missing
        err = np.linalg.norm(fr.points_px[ok] - truth[k][ok], axis=1)
        assert err.max() < 0.15, (k, err)  # identity kept: every track on its own marker
        if expect_missing:
            assert np.all(np.isnan(fr.points_px[4])) and np.all(np.isnan(fr.points_mm[4]))
            assert any(f.startswith("missing:4") for f in fr.flags)
        j = fr.to_json("v.avi")
        assert j["frame"] == k and len(j["markers"]) == 9
        assert j["markers"][4]["missing"] == expect_missing
    assert not out[14].missing.any()  # the marker is picked up again when it reappears
    assert sum(fr.full_detection for fr in out[1:]) <= 6  # ROI tracking is the normal path


def test_tracking_ignores_a_distractor_appearing(sim_cam):
    frames, truth = _frames(sim_cam, n_frames=6)
    tr = Tracker("red")
    tr.update(frames[0])
    pts = robot_points(n=9, kappa=0.002 + 0.0004 * 1, length=160.0, base=(5.0, 15.0))
    extra = [Shape("disc", (60.0, 90.0), radius_mm=2.2, h_mm=6.0)]
    img = render_markers(sim_cam, pts, 2.2, distractors=extra, noise_sigma=1.5, seed=3)
    fr = tr.update(img)
    assert not fr.missing.any()
    assert np.linalg.norm(fr.points_px - truth[1], axis=1).max() < 0.15


def test_centerline_interpolates_an_arc():
    r = 100.0
    th = np.linspace(0, 1.2, 9)
    pts = np.c_[r * np.sin(th), r * (1 - np.cos(th))]
    c = Centerline(pts)
    assert c.length_mm == pytest.approx(r * 1.2, rel=2e-3)  # chord length of a fine polygon
    s = np.linspace(0, c.length_mm, 50)
    p = c(s)
    assert np.abs(np.hypot(p[:, 0], p[:, 1] - r) - r).max() < 0.02
    np.testing.assert_allclose(c.tangent_angle(0.0), 0.0, atol=2e-3)
    np.testing.assert_allclose(c.tangent_angle(c.length_mm), 1.2, atol=5e-3)
    with pytest.raises(ValueError):
        Centerline(pts[:1])


def test_annotation_groups_match_the_recorder(sim_cam):
    from bench.record.recorder import Recorder

    params = set(inspect.signature(Recorder.write_annotations).parameters)
    pts = robot_points(n=6)
    dis = [Shape("stick", (100.0, 100.0), length_mm=15.0, width_mm=3.0)]
    img = render_markers(sim_cam, pts, 2.2, distractors=dis, noise_sigma=1.0)
    m = measure(img, sim_cam.calibration(), plane_offset_mm=6.0)
    groups = annotation_groups(m)
    assert len(groups) == 2
    for g in groups:
        assert set(g) <= params
    assert groups[0]["labels"] == [str(i) for i in range(6)]
    assert groups[1]["labels"] == ["elongated"]
    over = draw_overlay(img, groups)
    assert over.shape == img.shape and (over != img).any()


def test_track_frames_generator(sim_cam):
    from vision import track_frames

    frames, truth = _frames(sim_cam, n_frames=4)
    out = list(track_frames(((0.5 * k, f) for k, f in enumerate(frames)), sim_cam.calibration(),
                            plane_offset_mm=6.0))
    assert [fr.t_s for fr in out] == [0.0, 0.5, 1.0, 1.5]
    pts = robot_points(n=9, kappa=0.002 + 0.0004 * 3, length=160.0, base=(5.0, 15.0))
    assert np.linalg.norm(out[-1].points_mm - pts[:, :2], axis=1).max() < 0.1
