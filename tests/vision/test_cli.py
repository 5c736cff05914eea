"""`bench vision calibrate|measure`: exact JSON shape, tables, and bad input handling."""

from __future__ import annotations

import json
import re

import cv2
import numpy as np
import pytest
from vision_testlib import BOARD, robot_points

from bench.cli import main
from drivers.sim.camera import render_markers


@pytest.fixture(scope="module")
def cal_file(calibration, tmp_path_factory):
    p = tmp_path_factory.mktemp("cal") / "cal.json"
    calibration.save(p)
    return str(p)


@pytest.fixture(scope="module")
def marker_image(sim_cam, tmp_path_factory):
    pts = robot_points(n=7, kappa=0.007, base=(5.0, 12.0))
    img = render_markers(sim_cam, pts, 2.2, body_centerline_mm=pts, body_radius_mm=6.0, blur_sigma_px=0.7,
                         noise_sigma=1.0, seed=1)
    p = tmp_path_factory.mktemp("img") / "robot.png"
    cv2.imwrite(str(p), img)
    return str(p), pts


def _run(capsys, argv):
    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_calibrate_writes_file(board_files, tmp_path, capsys, sim_cam):
    views, plane = board_files
    out = tmp_path / "cal.json"
    rc, so, se = _run(capsys, ["vision", "calibrate", "--board", BOARD, "--plane", plane, "-o", str(out),
                               *views])
    assert rc == 0, se
    assert "reprojection RMS" in so and f"wrote {out}" in so
    d = json.loads(out.read_text())
    assert d["image_size"] == [sim_cam.width, sim_cam.height] and len(d["per_view_rms_px"]) == len(views)
    assert d["plane"]["image"] == plane


def test_calibrate_needs_the_plane_view_and_reports_its_tilt(board_files, tmp_path, capsys):
    """Without --plane nothing is guessed (the first view is tilted on purpose): exit 2 before any work;
    with it the printout says which view and how tilted; an existing file is refused unless --force."""
    views, plane = board_files
    out = tmp_path / "cal.json"
    rc, so, se = _run(capsys, ["vision", "calibrate", "--board", BOARD, "-o", str(out), *views])
    assert rc == 2 and "give --plane PLANE_IMAGE" in se and not out.exists() and so == ""
    rc, so, se = _run(capsys, ["vision", "calibrate", "--board", BOARD, "--plane", plane, "-o", str(out),
                               *views])
    assert rc == 0, se
    line = next(ln for ln in so.splitlines() if ln.startswith("plane from"))
    assert plane in line and re.search(r"tilt \d+\.\d°", line), line
    first = out.read_bytes()
    rc, so, se = _run(capsys, ["vision", "calibrate", "--board", BOARD, "--plane", views[0], "-o", str(out),
                               *views])
    assert rc == 2 and "--force" in se and out.read_bytes() == first      # the good one is kept
    rc, so, se = _run(capsys, ["vision", "calibrate", "--board", BOARD, "--plane", views[0], "-o", str(out),
                               "--force", *views])
    assert rc == 0 and out.read_bytes() != first


@pytest.mark.parametrize("case", ["unreadable", "no_board", "too_few", "bad_board", "no_dir"])
def test_calibrate_bad_input_writes_nothing(case, board_files, tmp_path, capsys):
    views, plane = board_files
    out = tmp_path / "cal.json"
    board = BOARD
    imgs = list(views[:4])
    if case == "unreadable":
        bad = tmp_path / "broken.png"
        bad.write_text("not an image")
        imgs.append(str(bad))
        expect = "cannot read image"
    elif case == "no_board":
        blank = tmp_path / "blank.png"
        cv2.imwrite(str(blank), np.full((480, 640, 3), 128, np.uint8))
        imgs.append(str(blank))
        expect = "no checkerboard:9x6:20 board found in"
    elif case == "too_few":
        imgs = imgs[:2]
        expect = "at least 3"
    elif case == "bad_board":
        board = "checkerboard:9x6"
        expect = "bad board"
    else:
        out = tmp_path / "nodir" / "cal.json"
        expect = "does not exist"
    rc, so, se = _run(capsys, ["vision", "calibrate", "--board", board, "--plane", plane, "-o", str(out),
                               *imgs])
    assert rc != 0
    assert expect in se and "Traceback" not in se
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".cal-")] == []


def test_measure_json_exact_shape(cal_file, marker_image, capsys, tmp_path):
    path, pts = marker_image
    ov = tmp_path / "overlay"
    rc, so, se = _run(capsys, ["vision", "measure", "--calibration", cal_file, "--plane-offset-mm", "6",
                               "--overlay", str(ov), "--json", path])
    assert rc == 0, se
    doc = json.loads(so)  # one JSON document, nothing else on stdout
    assert list(doc) == ["images"] and len(doc["images"]) == 1
    entry = doc["images"][0]
    assert set(entry) == {"file", "markers", "rejected"} and entry["file"] == path
    assert isinstance(entry["rejected"], int)
    assert all(set(m) == {"x_mm", "y_mm", "u_px", "v_px"} for m in entry["markers"])
    mm = np.array([[m["x_mm"], m["y_mm"]] for m in entry["markers"]])
    assert mm.shape == (7, 2)
    assert np.linalg.norm(mm - pts[:, :2], axis=1).max() < 0.1  # ordered from the base
    assert sorted(p.name for p in ov.iterdir()) == ["robot.png"]


def test_measure_table_and_base(cal_file, marker_image, capsys):
    path, pts = marker_image
    bx, by = pts[-1, :2]
    rc, so, se = _run(capsys, ["vision", "measure", "--calibration", cal_file, "--plane-offset-mm", "6",
                               "--base-mm", f"{bx},{by}", path])
    assert rc == 0, se
    assert "7 markers" in so and "x_mm" in so
    first = so.splitlines()[2].split()
    assert abs(float(first[1]) - bx) < 0.1 and abs(float(first[2]) - by) < 0.1  # tip first now


@pytest.mark.parametrize("case", ["unreadable", "wrong_size", "no_markers", "bad_cal", "bad_markers",
                                  "bad_base", "second_bad", "bad_video", "video_no_markers"])
def test_measure_bad_input_writes_nothing(case, cal_file, marker_image, tmp_path, capsys):
    path, _ = marker_image
    cal = cal_file
    args = []
    inputs = [path]
    if case == "unreadable":
        bad = tmp_path / "x.jpg"
        bad.write_bytes(b"\xff\xd8 broken")
        inputs = [str(bad)]
        expect = "cannot read image"
    elif case == "wrong_size":
        small = tmp_path / "small.png"
        cv2.imwrite(str(small), cv2.resize(cv2.imread(path), (320, 240)))
        inputs = [str(small)]
        expect = "calibration is for 640x480"
    elif case == "no_markers":
        empty = tmp_path / "empty.png"
        cv2.imwrite(str(empty), np.full((480, 640, 3), 150, np.uint8))
        inputs = [str(empty)]
        expect = "no red markers found"
    elif case == "bad_cal":
        cal = str(tmp_path / "nope.json")
        expect = "not found"
    elif case == "bad_markers":
        args = ["--markers", "purple"]
        expect = "bad marker spec"
    elif case == "bad_base":
        args = ["--base-mm", "3;4"]
        expect = "--base-mm"
    elif case == "second_bad":
        empty = tmp_path / "empty.png"
        cv2.imwrite(str(empty), np.full((480, 640, 3), 150, np.uint8))
        inputs = [path, str(empty)]
        expect = "no red markers found"
    elif case == "bad_video":
        bad = tmp_path / "clip.avi"
        bad.write_bytes(b"RIFF garbage")
        inputs = [path, str(bad)]
        expect = "video"
    else:
        clip = tmp_path / "empty.avi"
        w = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (640, 480))
        for _ in range(3):
            w.write(np.full((480, 640, 3), 150, np.uint8))
        w.release()
        inputs = [path, str(clip)]
        expect = "frame 0: no red markers found in the first frame"
    ov = tmp_path / "overlay"
    rc, so, se = _run(capsys, ["vision", "measure", "--calibration", cal, "--overlay", str(ov), "--json",
                               *args, *inputs])
    assert rc != 0
    assert expect in se and "Traceback" not in se
    assert so == ""
    assert not ov.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".overlay-")] == []


def test_measure_video(cal_file, sim_cam, tmp_path, capsys):
    path = tmp_path / "clip.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (sim_cam.width, sim_cam.height))
    assert w.isOpened()
    truth = []
    for k in range(6):
        pts = robot_points(n=7, kappa=0.004 + 0.0005 * k, base=(5.0, 12.0))
        show = pts if k != 3 else pts[[0, 1, 2, 4, 5, 6]]  # marker 3 hidden in frame 3
        w.write(render_markers(sim_cam, show, 2.4, noise_sigma=1.0, blur_sigma_px=0.7, seed=k))
        truth.append(pts[:, :2])
    w.release()
    ov = tmp_path / "ov"
    rc, so, se = _run(capsys, ["vision", "measure", "--calibration", cal_file, "--plane-offset-mm", "6",
                               "--overlay", str(ov), "--json", str(path)])
    assert rc == 0, se
    frames = json.loads(so)["images"]
    assert [f["frame"] for f in frames] == list(range(6))
    assert [f["t_s"] for f in frames] == pytest.approx([k / 10.0 for k in range(6)])
    for k, f in enumerate(frames):
        assert f["file"] == str(path) and len(f["markers"]) == 7
        for i, m in enumerate(f["markers"]):
            assert m["id"] == i
            if k == 3 and i == 3:
                assert m["missing"] and m["x_mm"] is None
            else:
                assert not m["missing"]
                assert np.hypot(m["x_mm"] - truth[k][i, 0], m["y_mm"] - truth[k][i, 1]) < 0.3
    assert len(list(ov.iterdir())) == 6


def test_help(capsys):
    with pytest.raises(SystemExit) as e:
        main(["vision", "measure", "--help"])
    assert e.value.code == 0
    assert "--plane-offset-mm" in capsys.readouterr().out
