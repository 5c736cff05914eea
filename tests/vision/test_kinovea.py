"""What Kinovea / Vision Master users get from a recorded run: the trajectories CSV (Kinovea's
layout), the annotated video, the measurement tools, manual corrections applied non-destructively
(a derived log), and tracking on a growing robot that neither loses nor drops a blob.

One simulated `shape-vs-length` run (two lengths: the robot grows 0.30 → 0.40 m) recorded with
lossless PNG frames, so that re-measuring the log's images reproduces the engine's live /markers
exactly."""

from __future__ import annotations

import csv
import json
import math

import cv2
import numpy as np
import pytest

from bench.cli import main
from bench.record import open_log
from bench.running.runner import run_experiment
from common.errors import VisionError
from drivers.config import SIM_CONFIG_PATH
from vision.corrections import apply_corrections, parse_corrections
from vision.shape_measures import measure_shape, parse_tools

PARAMS = {"lengths_m": [0.30, 0.40], "settle_s": 0.2, "frames": 2, "sam": False, "imu": False}


@pytest.fixture(scope="module")
def run_log(tmp_path_factory):
    d = tmp_path_factory.mktemp("kinovea")
    cfg = d / "bench.png.toml"
    text = SIM_CONFIG_PATH.read_text(encoding="utf-8")
    assert 'encoding = "jpeg"' in text
    cfg.write_text(text.replace('encoding = "jpeg"', 'encoding = "png"'), encoding="utf-8")
    out = run_experiment("shape-vs-length", sim=True, config=str(cfg), seed=3, out_dir=d / "run",
                         overrides=PARAMS, progress=False)
    return out.log_path


def _live(log_path):
    with open_log(log_path) as log:
        markers = [m.data for m in log.messages("/markers")]
        n_images = log.topics["/camera/image"].count
        measures = [m.data for m in log.messages("/shape/measures")]
        annotations = log.topics["/camera/annotations"].count
    return markers, n_images, measures, annotations


def _rows(path):
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def test_csv_and_video_from_a_recorded_log(run_log, tmp_path, capsys):
    markers, n_images, measures, annotations = _live(run_log)
    assert n_images == len(markers) == 4 and len(measures) == 4 and annotations == 4  # live topics too
    out_csv, out_mp4 = tmp_path / "tracks.csv", tmp_path / "tracks.mp4"
    rc = main(["vision", "measure", "--calibration-from-log", "--csv", str(out_csv), "--video", str(out_mp4),
               "--tools", "0-4,0-2-4", "--json", str(run_log)])
    so, se = capsys.readouterr()
    assert rc == 0, se
    rows = _rows(out_csv)
    assert len(rows) == n_images  # one row per frame
    head = list(rows[0])
    assert head[:3] == ["Time", "Frame", "t_s"] and head[3:7] == ["marker 0/mm/X", "marker 0/mm/Y",
                                                                  "marker 0/px/X", "marker 0/px/Y"]
    assert {"theta0_deg", "tip_x_mm", "curvature_max_1_m", "distance_0-4_mm", "angle_0-2-4_deg"} <= set(head)
    assert float(rows[0]["Time"]) == 0.0 and float(rows[-1]["Time"]) > 0
    for row, live in zip(rows, markers):
        assert float(row["t_s"]) == pytest.approx(live["frame_t_s"], abs=1e-6)
        plane = np.array(live["plane_mm"])
        for i, (x, y) in enumerate(plane):  # every marker the engine measured, exactly
            assert float(row[f"marker {i}/mm/X"]) == pytest.approx(x, abs=1e-9)
            assert float(row[f"marker {i}/mm/Y"]) == pytest.approx(y, abs=1e-9)
        assert row["rejected"] == "0" and row["untracked"] == "0"
    # the measurement tools of the CSV are those the engine recorded live on /shape/measures
    for row, live in zip(rows, measures):
        assert float(row["theta0_deg"]) == pytest.approx(live["theta0_deg"], abs=1e-6)
        assert float(row["tip_x_mm"]) == pytest.approx(live["tip_x_mm"], abs=1e-6)
    cap = cv2.VideoCapture(str(out_mp4))
    assert cap.get(cv2.CAP_PROP_FRAME_COUNT) == n_images
    ok, img = cap.read()
    cap.release()
    assert ok and img.shape[:2] == (720, 1280)
    assert "wrote" in se and json.loads(so)["images"][0]["measures"]["theta0_deg"] is not None


def test_growing_robot_tracks_new_markers_by_default(run_log, capsys):
    markers, *_ = _live(run_log)
    assert len(markers[0]["plane_mm"]) < len(markers[-1]["plane_mm"])  # the robot grew
    rc = main(["vision", "measure", "--calibration-from-log", "--json", str(run_log)])
    so, se = capsys.readouterr()
    assert rc == 0 and "new markers get tracks" in se
    frames = json.loads(so)["images"]
    for f, live in zip(frames, markers):
        got = [m for m in f["markers"] if not m["missing"]]
        assert len(got) == len(live["plane_mm"]) and f["untracked"] == []
    rc = main(["vision", "measure", "--calibration-from-log", "--no-new-tracks", str(run_log)])
    so, _ = capsys.readouterr()
    n0 = len(markers[0]["plane_mm"])
    extra = len(markers[-1]["plane_mm"]) - n0
    assert f"{n0} markers, 0 rejected, {extra} untracked" in so  # reported, not dropped
    assert so.count("untracked blob at") == 2 * extra


def test_a_correction_changes_that_frame_only_and_the_raw_detections_stay(run_log, tmp_path, capsys):
    markers, *_ = _live(run_log)
    x, y = markers[2]["plane_mm"][3]
    corr = tmp_path / "fix.csv"
    corr.write_text(f"frame,marker,action,x_mm,y_mm,note\n2,3,move,{x + 4.0},{y - 3.0},clicked again\n")
    out = tmp_path / "fixed.mcap"
    rc = main(["vision", "correct", str(run_log), "--corrections", str(corr), "-o", str(out),
               "--rescore", str(tmp_path / "scores")])
    so, se = capsys.readouterr()
    assert rc == 0, se
    with open_log(out) as log, open_log(run_log) as src:
        assert log.complete
        for topic, info in src.topics.items():  # everything recorded is still there, unchanged
            assert log.topics[topic].count == info.count, topic
        raw = [m.data for m in log.messages("/markers")]
        fixed = [m.data for m in log.messages("/markers/corrected")]
        assert raw == markers and len(fixed) == len(raw)
        assert log.metadata["corrections"]["corrected_frames"] == [2]
    for k, (r, f) in enumerate(zip(raw, fixed)):
        if k == 2:
            assert f["plane_mm"][3] == pytest.approx([x + 4.0, y - 3.0])
            ch = f["provenance"]["changes"]
            assert ch[0]["from_mm"] == pytest.approx([x, y]) and ch[0]["note"] == "clicked again"
            assert f["robot_mm"][3] != r["robot_mm"][3]
        else:
            assert f["plane_mm"] == r["plane_mm"] and f["robot_mm"] == r["robot_mm"]
        assert f["provenance"]["source_topic"] == "/markers"
    # the analysis re-ran on the corrected track: only the measurements of frame 2's condition changed
    changed = [ln.split(":")[0].strip() for ln in so.splitlines() if "→" in ln]
    assert changed and all("0.40m" in n or n == "AE_L_max" for n in changed), changed
    series = json.loads((tmp_path / "scores" / "fixed.series.json").read_text())
    assert series["corrections"]["corrected_frames"] == [2]


def test_correction_errors_name_the_line(run_log, tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("frame,marker,x_mm,y_mm\n99,0,1,2\n")
    rc = main(["vision", "correct", str(run_log), "--corrections", str(bad), "-o", str(tmp_path / "o.mcap")])
    assert rc != 0 and not (tmp_path / "o.mcap").exists()
    for text, msg in [("frame,marker,x_mm\n1,0,3\n", "either in mm"),
                      ("frame,marker,action\n1,0,jump\n", "jump"), ("frame,mark\n1,0\n", "unknown column"),
                      ("frame,marker,x_mm,y_mm\n1,-2,0,0\n", "line 2")]:
        with pytest.raises(VisionError, match=msg):
            parse_corrections(text, "c.csv")
    c = parse_corrections("frame,marker,action,x_mm,y_mm\n0,1,delete,,\n0,0,insert,5,6\n", "c.csv")
    out = apply_corrections([[0, 0], [1, 1], [2, 2]], c.items)
    assert out.points_mm.tolist() == [[5, 6], [0, 0], [2, 2]] and len(out.changes) == 2


def test_shape_measures_on_an_arc():
    """θ0, curvature, tip, distances and angles of markers on a circle of radius 200 mm (κ = 5 /m)."""
    r, phi = 200.0, math.radians(60)
    a = np.linspace(0.0, phi, 9)
    pts = np.column_stack([r * np.sin(a), r * (1 - np.cos(a))])
    m = measure_shape(pts, parse_tools("0-8,0-4-8"))
    assert m.theta0_deg == pytest.approx(60.0, abs=0.05)
    assert np.allclose(m.curvature_1_m[1:-1], 5.0, rtol=3e-3)
    assert m.tip_mm == pytest.approx(tuple(pts[-1]))
    assert m.distances_mm["0-8"] == pytest.approx(2 * r * math.sin(phi / 2))
    assert m.directions_deg["0-8"] == pytest.approx(30.0)
    assert m.angles_deg["0-4-8"] == pytest.approx(180.0 - 30.0)  # inscribed: 180° − half the arc
    gone = measure_shape(np.vstack([pts[:3], [[np.nan, np.nan]]]), parse_tools("0-3"))
    assert math.isnan(gone.distances_mm["0-3"]) and gone.n_markers == 3
    with pytest.raises(VisionError, match="I-J"):
        parse_tools("0:4")


def test_csv_from_a_video_and_from_images(sim_cam, calibration, tmp_path, capsys):
    """The same products from a video file and from single images (no log): rows in frame order,
    markers at the rendered truth (plane mm)."""
    from vision_testlib import robot_points

    from drivers.sim.camera import render_markers
    from vision.video import VideoWriter

    cal = tmp_path / "cal.json"
    calibration.save(cal)
    truth = [robot_points(n=6, kappa=0.003 + 0.001 * k, base=(5.0, 12.0)) for k in range(4)]
    imgs = [render_markers(sim_cam, t, 2.6, noise_sigma=1.0, blur_sigma_px=0.7, seed=k)
            for k, t in enumerate(truth)]
    video = tmp_path / "clip.mp4"
    with VideoWriter(str(video), 5.0) as w:
        for im in imgs:
            w.write(im)
    paths = []
    for k, im in enumerate(imgs):
        paths.append(str(tmp_path / f"im{k}.png"))
        cv2.imwrite(paths[-1], im)
    for src, name in (([str(video)], "video"), (paths, "images")):
        out = tmp_path / f"{name}.csv"
        rc = main(["vision", "measure", "--calibration", str(cal), "--plane-offset-mm", "6", "--csv",
                   str(out), "--plot", str(tmp_path / f"{name}.png"), *src])
        _, se = capsys.readouterr()
        assert rc == 0, se
        rows = _rows(out)
        assert [int(r["Frame"]) for r in rows] == [0, 1, 2, 3]
        for r, t in zip(rows, truth):
            for i, (x, y, _) in enumerate(t):
                assert abs(float(r[f"marker {i}/mm/X"]) - x) < 0.3
                assert abs(float(r[f"marker {i}/mm/Y"]) - y) < 0.3
        assert (tmp_path / f"{name}.png").stat().st_size > 1000
