"""Calibration from rendered board views and plane coordinates end to end."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from vision_testlib import BOARD, match, robot_points

from common.errors import ConfigError
from drivers.sim.camera import calibration_poses, render_board, render_markers
from vision import BoardSpec, Calibration, VisionError, calibrate, find_markers, measure, pixels_to_plane
from vision.plane import correct_eccentricity


def _fov_mm(sim_cam) -> float:
    """Width of the field of view on the plane (mm), through the image centre row."""
    ends = pixels_to_plane([[0.0, sim_cam.cy], [sim_cam.width - 1.0, sim_cam.cy]], sim_cam.calibration())
    return float(np.linalg.norm(ends[1] - ends[0]))


def test_intrinsics_recovered(calibration, sim_cam):
    k = calibration.camera_matrix
    assert abs(k[0, 0] / sim_cam.fx - 1) < 0.003 and abs(k[1, 1] / sim_cam.fy - 1) < 0.003
    assert abs(k[0, 2] - sim_cam.cx) < 2.0 and abs(k[1, 2] - sim_cam.cy) < 2.0
    assert abs(calibration.dist_coeffs[0] - sim_cam.dist[0]) < 0.01
    assert calibration.rms_px < 0.1
    assert len(calibration.per_view_rms_px) == 7 and max(calibration.per_view_rms_px) < 0.15
    assert calibration.image_size == (sim_cam.width, sim_cam.height)
    assert calibration.plane_rms_px < 0.1


def test_plane_coordinates_end_to_end(calibration, sim_cam):
    """Calibrated from rendered views, measured on rendered markers 6 mm in front of the
    plane over the board area: RMS error < 0.01 % of the field of view."""
    rng = np.random.default_rng(21)
    pts = np.c_[rng.uniform(-10, 190, 60), rng.uniform(-10, 130, 60), np.full(60, 6.0)]
    keep = [0]
    for i in range(1, len(pts)):
        if np.min(np.linalg.norm(pts[keep, :2] - pts[i, :2], axis=1)) > 14:
            keep.append(i)
    pts = pts[keep]
    img = render_markers(sim_cam, pts, 2.0, blur_sigma_px=0.7, noise_sigma=1.0, seed=4)
    det = find_markers(img)
    px = correct_eccentricity(det.centers_px, det.radii_px, calibration, 6.0)
    mm = pixels_to_plane(px, calibration, 6.0)
    e, missed, false = match(mm, pts[:, :2], 2.0)
    assert (missed, false) == (0, 0)
    fov = _fov_mm(sim_cam)
    rms = float(np.sqrt(np.mean(e ** 2)))
    assert rms < 1e-4 * fov, (rms, fov)
    # negative control: ignoring the offset toward the camera is far outside the tolerance
    e0, _, _ = match(pixels_to_plane(px, calibration, 0.0), pts[:, :2], 5.0)
    assert np.sqrt(np.mean(e0 ** 2)) > 20 * 1e-4 * fov


def test_measure_orders_from_base(calibration, sim_cam):
    pts = robot_points(n=9, kappa=0.008, base=(5.0, 10.0))
    img = render_markers(sim_cam, pts, 2.0, body_centerline_mm=pts, body_radius_mm=6.0, blur_sigma_px=0.7,
                         noise_sigma=1.0, seed=2)
    m = measure(img, calibration, "red", plane_offset_mm=6.0)
    err = np.linalg.norm(m.points_mm - pts[:, :2], axis=1)  # same order as the truth
    assert err.max() < 0.1
    # the base given at the tip reverses the order
    m2 = measure(img, calibration, "red", plane_offset_mm=6.0, base_mm=tuple(pts[-1, :2]))
    assert np.linalg.norm(m2.points_mm - pts[::-1, :2], axis=1).max() < 0.1
    j = m.to_json("x.png")
    assert set(j) == {"file", "markers", "rejected"}
    assert set(j["markers"][0]) == {"x_mm", "y_mm", "u_px", "v_px"}


def test_charuco_end_to_end(sim_cam):
    board = "charuco:8x5:18:13:DICT_5X5_100"
    poses = calibration_poses(sim_cam, board, 6, seed=5, max_tilt_deg=35.0)
    views = [render_board(sim_cam, board, p, blur_sigma_px=0.7, noise_sigma=1.0, seed=i)
             for i, p in enumerate(poses)]
    plane = render_board(sim_cam, board, None, blur_sigma_px=0.7, noise_sigma=1.0, seed=50)
    cal = calibrate(views, board, plane_image=plane)
    assert cal.rms_px < 0.2
    pts = np.array([[x, y, 4.0] for x in np.linspace(0, 140, 6) for y in np.linspace(0, 75, 4)])
    img = render_markers(sim_cam, pts, 1.8, blur_sigma_px=0.7, noise_sigma=1.0, seed=8)
    det = find_markers(img)
    mm = pixels_to_plane(correct_eccentricity(det.centers_px, det.radii_px, cal, 4.0), cal, 4.0)
    e, missed, false = match(mm, pts[:, :2], 2.0)
    assert (missed, false) == (0, 0)
    assert np.sqrt(np.mean(e ** 2)) < 1e-4 * _fov_mm(sim_cam)


def test_too_few_views(board_images):
    views, _ = board_images
    with pytest.raises(VisionError, match="at least 3"):
        calibrate(views[:2], BOARD)


def test_degenerate_views(board_images):
    views, plane = board_images
    with pytest.raises(VisionError, match="degenerate"):
        calibrate([plane, plane, plane, plane], BOARD)


def test_board_not_found(board_images):
    views, _ = board_images
    blank = np.full_like(views[0], 128)
    with pytest.raises(VisionError, match="no checkerboard:9x6:20 board found in view-3"):
        calibrate([("view-1", views[0]), ("view-2", views[1]), ("view-3", blank)], BOARD)
    with pytest.raises(VisionError, match="no checkerboard:7x5:20 board"):
        calibrate(views[:3], "checkerboard:7x5:20")


def test_mixed_sizes(board_images):
    views, _ = board_images
    with pytest.raises(VisionError, match="same camera"):
        calibrate([views[0], views[1], views[2][:400]], BOARD)


def test_save_load_and_size_check(calibration, tmp_path, sim_cam):
    p = tmp_path / "cal.json"
    calibration.save(p)
    back = Calibration.load(p)
    assert back.image_size == calibration.image_size
    np.testing.assert_allclose(back.camera_matrix, calibration.camera_matrix)
    np.testing.assert_allclose(back.plane_tvec_mm, calibration.plane_tvec_mm)
    assert json.loads(p.read_text())["per_view_rms_px"] == calibration.per_view_rms_px
    wrong = np.zeros((sim_cam.height // 2, sim_cam.width // 2, 3), np.uint8)
    with pytest.raises(VisionError, match="calibration is for 640x480"):
        measure(wrong, back)
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(VisionError, match="not readable JSON"):
        Calibration.load(tmp_path / "bad.json")
    (tmp_path / "other.json").write_text('{"format": "something else"}')
    with pytest.raises(VisionError, match="not a valid vision calibration"):
        Calibration.load(tmp_path / "other.json")
    with pytest.raises(VisionError, match="not found"):
        Calibration.load(tmp_path / "missing.json")


def test_no_markers_is_an_error(calibration, sim_cam):
    img = render_markers(sim_cam, np.zeros((0, 3)), 2.0, noise_sigma=1.0)
    with pytest.raises(VisionError, match="no red markers found"):
        measure(img, calibration)


def test_board_spec_parsing():
    b = BoardSpec.parse("charuco:6x4:30:22:DICT_5X5_100")
    assert (b.cols, b.rows, b.square_mm, b.marker_mm) == (6, 4, 30.0, 22.0)
    assert str(b) == "charuco:6x4:30:22:DICT_5X5_100"
    assert BoardSpec.parse("checkerboard:9x6:25").object_points()[1, 0] == 25.0
    for bad in ("checkerboard:9x6", "charuco:6x4:30", "charuco:6x4:30:40:DICT_5X5_100",
                "charuco:6x4:30:20:DICT_NOPE", "grid:9x6:25", "checkerboard:1x6:25"):
        with pytest.raises(ConfigError):
            BoardSpec.parse(bad)


# --- OpenCV / ROS calibration files; a bad view does not abort --------------

@pytest.mark.parametrize("fmt", ["opencv", "ros"])
def test_export_import_round_trip(calibration, tmp_path, fmt):
    import cv2

    from vision.calibration_io import export_calibration, import_calibration

    path = tmp_path / f"cam.{fmt}.yaml"
    export_calibration(calibration, path, fmt)
    back, has_plane = import_calibration(path)
    assert has_plane and back.image_size == calibration.image_size
    np.testing.assert_allclose(back.camera_matrix, calibration.camera_matrix, rtol=1e-12)
    np.testing.assert_allclose(back.dist_coeffs, calibration.dist_coeffs, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(back.plane_rvec, calibration.plane_rvec, rtol=1e-12)
    np.testing.assert_allclose(back.plane_tvec_mm, calibration.plane_tvec_mm, rtol=1e-12)
    # the files are what other tools read: OpenCV's matrix nodes, ROS camera_info {rows, cols, data}
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    if fmt == "opencv":
        np.testing.assert_allclose(fs.getNode("camera_matrix").mat(), calibration.camera_matrix)
        assert fs.getNode("distortion_coefficients").mat().size == 5
    else:
        assert fs.getNode("distortion_model").string() == "plumb_bob"
        assert int(fs.getNode("projection_matrix").getNode("cols").real()) == 4
        assert fs.getNode("camera_matrix").getNode("data").size() == 9
    fs.release()


def test_the_ros_export_is_plain_camera_info_for_any_yaml_loader(calibration, tmp_path):
    """PyYAML (what Python ROS tooling uses) reads the ROS file with safe_load: camera_info keys only,
    plain numbers and lists; the bench's plane is in NAME.bench-plane.yaml beside it, plain too, and
    the import puts the two back together."""
    import yaml

    from vision.calibration_io import export_calibration, import_calibration, ros_plane_path

    path = tmp_path / "camera_info.yaml"
    export_calibration(calibration, path, "ros")
    info = yaml.safe_load(path.read_text())
    assert set(info) == {"image_width", "image_height", "camera_name", "camera_matrix", "distortion_model",
                         "distortion_coefficients", "rectification_matrix", "projection_matrix"}
    assert (info["image_width"], info["image_height"]) == tuple(calibration.image_size)
    k = np.asarray(info["camera_matrix"]["data"], float).reshape(3, 3)
    np.testing.assert_allclose(k, calibration.camera_matrix, rtol=1e-15)
    assert np.asarray(info["projection_matrix"]["data"]).shape == (12,)
    assert info["distortion_coefficients"]["cols"] == len(info["distortion_coefficients"]["data"]) == 5
    plane = yaml.safe_load(ros_plane_path(path).read_text())
    np.testing.assert_allclose(plane["bench_plane_tvec_mm"], calibration.plane_tvec_mm, rtol=1e-15)
    back, has_plane = import_calibration(path)
    assert has_plane
    np.testing.assert_allclose(back.plane_rvec, calibration.plane_rvec, rtol=1e-15)
    ros_plane_path(path).unlink()     # without its plane file: the camera alone, as another tool's file
    assert import_calibration(path)[1] is False


def test_every_number_of_the_ros_export_loads_as_a_number(calibration, tmp_path):
    """PyYAML's YAML 1.1 resolver reads 1e-05 (no '.') as the string '1e-05': a distortion
    coefficient or a plane value that Python prints so must still load as a float."""
    import dataclasses

    import yaml

    from vision.calibration_io import export_calibration, import_calibration, ros_plane_path

    cal = dataclasses.replace(calibration, dist_coeffs=np.array([-0.25, 1e-05, -3e-06, 2e-07, 1e+16]),
                              plane_tvec_mm=np.array([1e-05, -2.0, 400.0]))
    path = tmp_path / "camera_info.yaml"
    export_calibration(cal, path, "ros")
    d = yaml.safe_load(path.read_text())["distortion_coefficients"]["data"]
    assert all(isinstance(v, float) for v in d) and d == list(cal.dist_coeffs), d
    t = yaml.safe_load(ros_plane_path(path).read_text())["bench_plane_tvec_mm"]
    assert all(isinstance(v, float) for v in t) and t == list(cal.plane_tvec_mm), t
    back, _ = import_calibration(path)
    np.testing.assert_array_equal(back.dist_coeffs, cal.dist_coeffs)


def test_import_of_a_foreign_ros_file_needs_the_plane(tmp_path, board_files, calibration):
    from bench.cli import main

    k = calibration.camera_matrix
    d = calibration.dist_coeffs
    ros = tmp_path / "camera_info.yaml"
    ros.write_text(
        "image_width: 640\nimage_height: 480\ncamera_name: usb_cam\n"
        f"camera_matrix:\n  rows: 3\n  cols: 3\n  data: [{', '.join(repr(float(v)) for v in k.ravel())}]\n"
        "distortion_model: plumb_bob\n"
        f"distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [{', '.join(repr(float(v)) for v in d)}]\n")
    out = tmp_path / "cal.json"
    assert main(["vision", "calibrate", "--import", str(ros), "-o", str(out)]) == 2  # no plane: say so
    _, plane = board_files
    assert main(["vision", "calibrate", "--import", str(ros), "--plane", plane, "--board", str(BOARD),
                 "-o", str(out)]) == 0
    back = Calibration.load(out)
    np.testing.assert_allclose(back.plane_tvec_mm, calibration.plane_tvec_mm, rtol=1e-6)
    # and back out as OpenCV YAML, from the bench JSON
    assert main(["vision", "calibrate", "--import", str(out), "--export", "opencv",
                 str(tmp_path / "cv.yaml")]) == 0
    assert (tmp_path / "cv.yaml").read_text().startswith("%YAML")


def test_an_unreadable_image_or_a_view_without_board_is_skipped_and_named(board_files, tmp_path):
    views, plane = board_files
    bad = tmp_path / "notes.txt"
    bad.write_text("not an image")
    blank = tmp_path / "blank.png"
    import cv2

    cv2.imwrite(str(blank), np.full((480, 640, 3), 128, np.uint8))
    with pytest.raises(VisionError) as e:  # by default: every bad file named at once, before the work
        calibrate([str(bad), *views[:4], str(blank)], BOARD, plane_image=plane)
    assert "notes.txt" in str(e.value) and "blank.png" in str(e.value) and "--skip-bad-views" in str(e.value)
    seen = []
    cal = calibrate([str(bad), *views[:4], str(blank)], BOARD, plane_image=plane, warn=seen.append,
                    skip_bad=True)
    assert len(cal.views) == 4
    assert any("notes.txt" in w for w in seen) and any("blank.png" in w for w in seen)


def test_two_inputs_one_not_an_image_names_it(board_files, tmp_path):
    views, _ = board_files
    bad = tmp_path / "x.txt"
    bad.write_text("nope")
    with pytest.raises(VisionError) as e:
        calibrate([views[0], str(bad)], BOARD)
    msg = str(e.value)
    assert "got 1 usable of 2" in msg and "x.txt" in msg and "got 2" not in msg


def test_calibrate_cli_warns_on_stderr_and_goes_on(board_files, tmp_path, capsys):
    from bench.cli import main

    views, plane = board_files
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"\x89PNG garbage")
    out = tmp_path / "c.json"
    assert main(["vision", "calibrate", "--skip-bad-views", "--board", str(BOARD), "--plane", plane,
                 "-o", str(out), "--export", "ros", str(tmp_path / "c.yaml"), str(bad), *views]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "broken.png" in err
    assert (tmp_path / "c.json").is_file() and (tmp_path / "c.yaml").is_file()


# --- the chain is ordered whole; the base point only picks its start -----------------

def test_order_keeps_every_marker_when_the_base_is_far_from_the_origin():
    from vision.order import order_from_base

    # a 16-dot robot whose base is 190 mm from the board origin, curving back past the origin:
    # the dot nearest the origin is in the middle of the chain
    pts = robot_points(n=16, kappa=0.012, length=300.0, base=(-190.0, 0.0))[:, :2]
    near_origin = int(np.argmin(np.linalg.norm(pts, axis=1)))
    assert 0 < near_origin < 15
    chain, off = order_from_base(pts)
    assert len(chain) == 16 and len(off) == 0
    assert sorted(chain.tolist()) == list(range(16))
    assert chain.tolist() in (list(range(16)), list(range(15, -1, -1)))
    # with the real base point the chain starts at the base, whatever the base point is
    assert order_from_base(pts, base_mm=pts[0] + (-5.0, 3.0))[0].tolist() == list(range(16))
    assert order_from_base(pts, base_mm=pts[-1])[0].tolist() == list(range(15, -1, -1))
    # a base point inside the chain never makes a marker disappear
    for b in (pts[7], pts[8] + (2.0, -2.0), (1e4, 1e4)):
        chain, off = order_from_base(pts, base_mm=b)
        assert len(chain) == 16 and len(off) == 0


def test_order_leaves_a_stray_blob_off_even_when_it_is_nearest_the_base():
    from vision.order import order_from_base

    pts = robot_points(n=10, kappa=0.004, length=180.0, base=(80.0, 40.0))[:, :2]
    stray = np.array([[0.5, 0.5]])  # at the base point (the origin), far from the robot
    chain, off = order_from_base(np.vstack([stray, pts]))
    assert chain.tolist() == list(range(1, 11)) and off.tolist() == [0]


def test_measure_without_base_finds_every_dot_of_a_robot_away_from_the_origin(calibration, sim_cam):
    # the arc's middle passes nearest the plane origin: the old ordering rejected the dots before it
    pts = robot_points(n=9, kappa=0.02, length=150.0, base=(-40.0, -30.0))
    pts = pts[np.all((pts[:, :2] > -60) & (pts[:, :2] < 200), axis=1)]
    img = render_markers(sim_cam, pts, 2.0, body_centerline_mm=pts, body_radius_mm=6.0, blur_sigma_px=0.7,
                         noise_sigma=1.0, seed=2)
    m = measure(img, calibration, "red", plane_offset_mm=6.0)
    e, missed, false = match(m.points_mm, pts[:, :2], 1.0)
    assert (missed, false) == (0, 0)


# --- no progress bars into redirected stderr, no library noise ------------------------

@pytest.fixture
def measure_inputs(calibration, sim_cam, tmp_path):
    import cv2

    cal = tmp_path / "cal.json"
    calibration.save(cal)
    pts = robot_points(n=9, kappa=0.008, base=(5.0, 10.0))
    img = render_markers(sim_cam, pts, 2.0, body_centerline_mm=pts, body_radius_mm=6.0, blur_sigma_px=0.7,
                         noise_sigma=1.0, seed=2)
    paths = []
    for i in range(5):
        p = tmp_path / f"robot{i}.png"
        cv2.imwrite(str(p), img)
        paths.append(str(p))
    return str(cal), paths


def test_vision_measure_writes_no_progress_bar_into_redirected_stderr(measure_inputs, capsys):
    from bench.cli import main

    cal, paths = measure_inputs
    assert main(["vision", "measure", "--calibration", cal, "--plane-offset-mm", "6", "--json", *paths]) == 0
    err = capsys.readouterr().err
    assert "\r" not in err and "vision measure" not in err and "file/s" not in err, err


def test_vision_measure_keeps_opencv_and_ffmpeg_noise_out_of_stderr(measure_inputs, tmp_path):
    import subprocess
    import sys

    cal, paths = measure_inputs
    bad_video = tmp_path / "broken.mp4"
    bad_video.write_bytes(b"\x00\x00\x00\x18ftypmp42 not really a video")
    for bad in (str(bad_video), str(tmp_path / "missing.png")):
        argv = [sys.executable, "-m", "bench.cli", "vision", "measure", "--calibration", cal, bad]
        r = subprocess.run(argv, capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, r.stderr
        assert "moov atom" not in r.stderr and "[ WARN" not in r.stderr and "Traceback" not in r.stderr
        assert Path(bad).name in r.stderr  # the bench's own message names the file
