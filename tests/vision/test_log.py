"""`bench vision measure` on bench logs (MCAP): frames of /camera/image tracked as a video.

Logs are written with the real `bench.record.Recorder` (JPEG frames of the simulated camera
with known markers, the calibration as metadata and attachment, as `bench.running.runner` records
them); marker positions are checked against the rendered ground truth in plane mm.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from vision_testlib import robot_points

from bench.analysis.vision_log import LogFrames, iter_log_frames, track_log
from bench.cli import main
from bench.record import Recorder, open_log
from drivers.sim.camera import encode_jpeg, render_markers

T0 = 1767225600.0
N_FRAMES = 6
HIDE = (3, 3)  # marker 3 hidden in frame 3
OFFSET_MM = 6.0


def _truth(k: int) -> np.ndarray:
    return robot_points(n=7, kappa=0.004 + 0.0005 * k, base=(5.0, 12.0))


def _frame(sim_cam, k: int, hide: bool = True) -> bytes:
    pts = _truth(k)
    show = pts if not (hide and k == HIDE[1]) else np.delete(pts, HIDE[0], axis=0)
    img = render_markers(sim_cam, show, 2.4, body_centerline_mm=pts, body_radius_mm=6.0, noise_sigma=1.0,
                         blur_sigma_px=0.7, seed=k)
    return encode_jpeg(img, quality=95)


def _cal_record(calibration) -> tuple[dict, dict]:
    """(metadata, attachments) as bench.running.runner writes them (its _calibration_json/_attachments)."""
    cal_json = json.loads(json.dumps(calibration.to_dict()))
    return ({"calibration": cal_json, "experiment": {"name": "t", "params": {"marker_offset_mm": OFFSET_MM}}},
            {"calibration.json": json.dumps(cal_json, indent=1).encode()})


def _record(path, frames, metadata=None, attachments=None, chunk_size=4 << 20, fmt="jpeg"):
    with Recorder(path, metadata=metadata or {}, attachments=attachments or {}, flush_thread=False,
                  chunk_size=chunk_size) as rec:
        for k, data in enumerate(frames):
            t = T0 + 0.1 * k
            rec.write("/events", {"t_s": t, "kind": "note", "text": f"frame {k}"}, t)
            rec.write_image("/camera/image", t, data, fmt)
    return str(path)


@pytest.fixture(scope="module")
def jpeg_frames(sim_cam):
    return [_frame(sim_cam, k) for k in range(N_FRAMES)]


@pytest.fixture(scope="module")
def log_file(jpeg_frames, calibration, tmp_path_factory):
    md, att = _cal_record(calibration)
    # small chunks: every frame closes a chunk, so a truncated copy keeps the first frames
    return _record(tmp_path_factory.mktemp("log") / "run.mcap", jpeg_frames, md, att, chunk_size=20_000)


@pytest.fixture(scope="module")
def cal_file(calibration, tmp_path_factory):
    p = tmp_path_factory.mktemp("cal") / "cal.json"
    calibration.save(p)
    return str(p)


def _run(capsys, argv):
    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def _check_frames(frames, path, n=N_FRAMES, tol_mm=0.15):
    assert [f["frame"] for f in frames] == list(range(n))
    assert [f["t_s"] for f in frames] == pytest.approx([T0 + 0.1 * k for k in range(n)], abs=1e-6)
    for k, f in enumerate(frames):
        assert f["file"] == path and len(f["markers"]) == 7
        assert set(f) == {"file", "frame", "t_s", "markers", "rejected", "untracked", "flags"}
        truth = _truth(k)[:, :2]
        for i, m in enumerate(f["markers"]):
            assert m["id"] == i  # identity kept: marker i stays marker i
            if (i, k) == HIDE:
                assert m["missing"] and m["x_mm"] is None and m["u_px"] is None
            else:
                assert not m["missing"]
                assert np.hypot(m["x_mm"] - truth[i, 0], m["y_mm"] - truth[i, 1]) < tol_mm, (k, i, m)
        hidden = k == HIDE[1]
        assert ("missing:3" in f["flags"]) == hidden


def test_measure_log_json_and_overlays(log_file, cal_file, tmp_path, capsys):
    ov = tmp_path / "ov"
    rc, so, se = _run(capsys, ["vision", "measure", "--calibration", cal_file, "--plane-offset-mm", "6",
                               "--overlay", str(ov), "--json", log_file])
    assert rc == 0, se
    frames = json.loads(so)["images"]
    _check_frames(frames, log_file)
    assert sorted(p.name for p in ov.iterdir()) == [f"run_f{k:06d}.png" for k in range(N_FRAMES)]
    assert "Traceback" not in se


def test_calibration_from_log_matches_the_file(log_file, cal_file, capsys):
    rc, so, se = _run(capsys, ["vision", "measure", "--calibration-from-log", "--json", log_file])
    assert rc == 0, se
    assert "plane offset 6 mm" in se  # the default offset came from the log's experiment params
    from_log = json.loads(so)["images"]
    _check_frames(from_log, log_file)
    rc, so, _ = _run(capsys, ["vision", "measure", "--calibration", cal_file, "--plane-offset-mm", "6",
                              "--json", log_file])
    assert json.loads(so)["images"] == from_log
    # an explicit --plane-offset-mm overrides the log's default
    rc, so, se = _run(capsys, ["vision", "measure", "--calibration-from-log", "--plane-offset-mm", "0",
                               "--json", log_file])
    assert rc == 0
    off0 = json.loads(so)["images"]
    # a different offset toward the camera gives different (wrong) plane points: the option is used
    assert abs(off0[0]["markers"][6]["x_mm"] - from_log[0]["markers"][6]["x_mm"]) > 0.2


def test_metadata_calibration_when_no_attachment(jpeg_frames, calibration, tmp_path, capsys):
    md, _ = _cal_record(calibration)
    path = _record(tmp_path / "md.mcap", jpeg_frames[:3], md, {})
    rc, so, se = _run(capsys, ["vision", "measure", "--calibration-from-log", "--json", path])
    assert rc == 0, se
    frames = json.loads(so)["images"]
    assert len(frames) == 3
    assert np.hypot(frames[2]["markers"][6]["x_mm"] - _truth(2)[6, 0],
                    frames[2]["markers"][6]["y_mm"] - _truth(2)[6, 1]) < 0.15


def test_python_api(log_file, calibration):
    items = list(iter_log_frames(log_file))
    assert [i for i, _, _ in items] == list(range(N_FRAMES))
    assert items[1][1] == pytest.approx(T0 + 0.1, abs=1e-6)
    assert items[0][2].shape == (480, 640, 3) and items[0][2].dtype == np.uint8
    out = [fr for _, fr, _ in track_log(log_file, plane_offset_mm=OFFSET_MM)]
    assert [bool(fr.missing[3]) for fr in out] == [k == HIDE[1] for k in range(N_FRAMES)]
    assert np.linalg.norm(out[-1].points_mm - _truth(N_FRAMES - 1)[:, :2], axis=1).max() < 0.15
    with LogFrames(log_file) as lf:
        assert lf.count == N_FRAMES and lf.complete and lf.problem is None
        assert lf.calibration().image_size == calibration.image_size


def test_truncated_log_measures_what_is_recoverable(log_file, tmp_path, capsys):
    data = open(log_file, "rb").read()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    n_ok = sum(1 for m in open_log(cut).messages("/camera/image"))
    assert 1 <= n_ok < N_FRAMES
    rc, so, se = _run(capsys, ["vision", "measure", "--calibration-from-log", "--json", str(cut)])
    assert rc == 0, se
    assert "truncated" in se and f"measured {n_ok} of the recoverable frames" in se
    frames = json.loads(so)["images"]
    assert [f["frame"] for f in frames] == list(range(n_ok))
    # nothing recoverable: header only
    head = tmp_path / "head.mcap"
    head.write_bytes(data[:200])
    ov = tmp_path / "ov"
    rc, so, se = _run(capsys, ["vision", "measure", "--calibration-from-log", "--overlay", str(ov), "--json",
                               str(head)])
    assert rc != 0 and so == "" and not ov.exists()
    assert "no camera" in se and "Traceback" not in se


@pytest.mark.parametrize("case", ["not_mcap", "no_camera", "wrong_size", "no_calibration", "image_input",
                                  "undecodable"])
def test_log_bad_input_writes_nothing(case, sim_cam, calibration, cal_file, jpeg_frames, tmp_path, capsys):
    import cv2

    md, att = _cal_record(calibration)
    cal_args = ["--calibration-from-log"]
    if case == "not_mcap":
        path = tmp_path / "notes.mcap"
        path.write_text("this is not a log\n")
        expect = "not an MCAP file"
    elif case == "no_camera":
        path = tmp_path / "nocam.mcap"
        with Recorder(path, metadata=md, attachments=att, flush_thread=False) as rec:
            rec.write("/events", {"t_s": T0, "kind": "note", "text": "x"}, T0)
        expect = "no camera frames (no topic /camera/image"
    elif case == "wrong_size":
        small = [cv2.imencode(".png", cv2.resize(cv2.imdecode(np.frombuffer(f, np.uint8), cv2.IMREAD_COLOR),
                                                 (320, 240)))[1].tobytes() for f in jpeg_frames[:2]]
        path = _record(tmp_path / "small.mcap", small, md, att, fmt="png")
        expect = "is 320x240 px but the calibration is for 640x480 px"
    elif case == "no_calibration":
        path = _record(tmp_path / "nocal.mcap", jpeg_frames[:2], {}, {})
        expect = "no camera calibration recorded"
    elif case == "image_input":
        path = tmp_path / "img.png"
        path.write_bytes(b"")
        expect = "is not a bench log (*.mcap)"
    else:  # every frame's bytes are garbage: nothing measurable
        path = _record(tmp_path / "garbage.mcap", [b"\xff\xd8 not a jpeg"] * 2, md, att)
        expect = "no camera frame could be measured"
    ov = tmp_path / "overlay"
    rc, so, se = _run(capsys, ["vision", "measure", *cal_args, "--overlay", str(ov), "--json", str(path)])
    assert rc != 0
    assert expect in se and "Traceback" not in se
    assert so == ""
    assert not ov.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".overlay-")] == []


def test_one_undecodable_frame_is_skipped_and_said(jpeg_frames, calibration, tmp_path, capsys):
    md, att = _cal_record(calibration)
    frames = list(jpeg_frames)
    frames[4] = b"\xff\xd8 broken"
    path = _record(tmp_path / "one_bad.mcap", frames, md, att)
    rc, so, se = _run(capsys, ["vision", "measure", "--calibration-from-log", "--json", path])
    assert rc == 0, se
    assert "camera frame 4" in se and "skipped" in se
    assert [f["frame"] for f in json.loads(so)["images"]] == [0, 1, 2, 3, 5]


def test_calibration_options_are_exclusive_and_required(log_file, cal_file, capsys):
    with pytest.raises(SystemExit) as e:
        main(["vision", "measure", "--calibration", cal_file, "--calibration-from-log", log_file])
    assert e.value.code != 0
    with pytest.raises(SystemExit) as e:
        main(["vision", "measure", log_file])
    assert e.value.code != 0
    assert "--calibration" in capsys.readouterr().err


def test_new_tracks_for_markers_appearing(sim_cam, calibration, tmp_path, capsys):
    """A robot extended between frames: with --new-tracks the appearing tip marker gets the next
    id; by default it is not a marker (identities stay those of the first frame)."""
    md, att = _cal_record(calibration)
    frames = []
    for k in range(4):
        pts = _truth(k)
        show = pts[:5] if k < 2 else pts[:6]  # marker 5 appears in frame 2
        frames.append(encode_jpeg(render_markers(sim_cam, show, 2.4, noise_sigma=1.0, blur_sigma_px=0.7,
                                                 seed=k)))
    path = _record(tmp_path / "grow.mcap", frames, md, att)
    rc, so, se = _run(capsys, ["vision", "measure", "--calibration-from-log", "--new-tracks", "--json", path])
    assert rc == 0, se
    got = json.loads(so)["images"]
    assert [len(f["markers"]) for f in got] == [5, 5, 6, 6]
    assert "new:5" in got[2]["flags"] and not any(f.startswith("new:") for f in got[3]["flags"])
    for k, f in enumerate(got):
        truth = _truth(k)[:, :2]
        for m in f["markers"]:
            assert not m["missing"]
            assert np.hypot(m["x_mm"] - truth[m["id"], 0], m["y_mm"] - truth[m["id"], 1]) < 0.15
    rc, so, se = _run(capsys, ["vision", "measure", "--calibration-from-log", "--json", path])
    assert [len(f["markers"]) for f in json.loads(so)["images"]] == [5, 5, 5, 5]


def _live_markers(log):
    with open_log(log) as r:
        live = {round(x.data["frame_t_s"], 6): np.array(x.data["plane_mm"]) for x in r.messages("/markers")}
        return live, r.topics["/camera/image"].count


def test_simulated_run_agrees_with_the_engine(tmp_path, capsys):
    """A real `bench run --sim` log re-measured from the log alone agrees with the engine's live
    measurement on /markers (same pipeline; ROI tracking vs full detection)."""
    out = tmp_path / "run"
    run = subprocess.run([sys.executable, "-c", "import sys; from bench.cli import main; sys.exit(main())",
                          "run", "shape-vs-length", "--sim", "--demo-params", "--out", str(out)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode in (0, 1), run.stderr[-2000:]  # 1: a model's score fails, the run is complete
    log = out / "shape-vs-length.mcap"
    assert log.exists(), run.stdout[-2000:]
    live, n_images = _live_markers(log)
    rc, so, se = _run(capsys, ["vision", "measure", "--calibration-from-log", "--no-new-tracks", "--json",
                               str(log)])
    assert rc == 0, se
    frames = json.loads(so)["images"]
    assert len(frames) == n_images == len(live) >= 3
    n0 = len(live[round(frames[0]["t_s"], 6)])
    for f in frames:
        ref = live[round(f["t_s"], 6)]
        # the first frame's markers keep their identities (ordered from the base: the engine's first n0)
        got = np.array([[q["x_mm"], q["y_mm"]] for q in f["markers"]], float)
        assert len(got) == n0 and not any(q["missing"] for q in f["markers"])
        assert np.linalg.norm(got - ref[:n0], axis=1).max() < 0.05, f["frame"]
    # the log says the robot grows (its lengths): by default every marker the engine measured gets a
    # track, and nothing else (every frame: 0 rejected, 0 untracked)
    rc, so, se = _run(capsys, ["vision", "measure", "--calibration-from-log", "--json", str(log)])
    assert rc == 0, se
    assert "new markers get tracks (the robot length changes" in se
    assert all(f["rejected"] == 0 and f["untracked"] == [] for f in json.loads(so)["images"])
    for f in json.loads(so)["images"]:
        ref = live[round(f["t_s"], 6)]
        got = np.array([[q["x_mm"], q["y_mm"]] for q in f["markers"] if not q["missing"]], float)
        assert len(got) == len(ref)
        d = np.linalg.norm(got[:, None] - ref[None], axis=2)
        assert d.min(axis=1).max() < 0.05 and d.min(axis=0).max() < 0.05, f["frame"]


def test_split_recording_is_read_as_one_log(jpeg_frames, calibration, tmp_path, capsys):
    md, att = _cal_record(calibration)
    path = tmp_path / "split.mcap"
    with Recorder(path, metadata=md, attachments=att, flush_thread=False, split_bytes=100_000,
                  chunk_size=20_000) as rec:
        for k, data in enumerate(jpeg_frames):
            rec.write_image("/camera/image", T0 + 0.1 * k, data, "jpeg")
    assert len(rec.paths) >= 2
    rc, so, se = _run(capsys, ["vision", "measure", "--calibration-from-log", "--json", str(path)])
    assert rc == 0, se
    _check_frames(json.loads(so)["images"], str(path))
