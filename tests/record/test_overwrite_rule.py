"""One overwrite rule for every command that writes where the user says (bench/record/outputs.py
`refuse_existing`): an existing output is refused (exit 2, one line, the old file untouched) unless
--force, which replaces it. And one output check: a read-only file system, /proc or /sys is a one-line
error (exit 2) before anything is printed, written or run — never a traceback."""

from __future__ import annotations

import errno
import os
import tempfile
from pathlib import Path

import can
import pytest

import bench.campaigns.sweep
import bench.running.runner
from bench.cli import main as cli
from bench.record import Recorder


@pytest.fixture(scope="module")
def small_log(tmp_path_factory):
    p = tmp_path_factory.mktemp("log") / "small.mcap"
    with Recorder(p, flush_thread=False, metadata={"experiment": {"name": "spring-calibration"}}) as rec:
        rec.write("/tension", {"t_s": 1.0, "force_n": 1.0}, 1.0)
        rec.write_can(can.Message(timestamp=1.0, arbitration_id=1, data=b"\x01"), "can0", "rx")
    return p


@pytest.fixture(scope="module")
def asc(small_log, tmp_path_factory):
    p = tmp_path_factory.mktemp("asc") / "frames.asc"
    assert cli(["export", str(small_log), "--can", str(p)]) == 0
    return p


def writers(small_log, asc, cal, out: Path) -> dict[str, tuple[list[str], Path]]:
    """command → (argv writing `target`, target); each writes one file of the user's choosing."""
    return {
        "dbc": (["dbc", "--sim", "-o", str(out / "n.dbc")], out / "n.dbc"),
        "layout": (["layout", "-o", str(out / "l.json")], out / "l.json"),
        "export --can": (["export", str(small_log), "--can", str(out / "f.asc")], out / "f.asc"),
        "import": (["import", str(asc), "-o", str(out / "i.mcap")], out / "i.mcap"),
        "recover": (["recover", str(small_log), "-o", str(out / "r.mcap")], out / "r.mcap"),
        "vision calibrate -o": (["vision", "calibrate", "--import", str(cal), "-o", str(out / "c.json")],
                                out / "c.json"),
        "vision calibrate --export": (["vision", "calibrate", "--import", str(cal), "--export", "opencv",
                                       str(out / "c.yaml")], out / "c.yaml"),
    }


@pytest.fixture(scope="module")
def cal(tmp_path_factory):
    """A bench calibration file, to import."""
    import numpy as np

    from vision.calibration import Calibration

    p = tmp_path_factory.mktemp("cal") / "cal.json"
    Calibration((640, 480), np.array([[600.0, 0, 320], [0, 600, 240], [0, 0, 1]]), np.zeros(5), np.zeros(3),
                np.array([0.0, 0.0, 600.0]), rms_px=0.2, board="checkerboard:9x6:25").save(p)
    return p


def test_every_writer_refuses_an_existing_output_without_force(small_log, asc, cal, tmp_path, capsys):
    for what, (argv, target) in writers(small_log, asc, cal, tmp_path).items():
        target.write_bytes(b"precious")
        rc = cli(argv)
        err = capsys.readouterr().err
        assert rc == 2, (what, err)
        assert "exists; add --force to replace it" in err and err.count("\n") == 1, (what, err)
        assert target.read_bytes() == b"precious", what
        rc = cli([*argv, "--force"])
        err = capsys.readouterr().err
        assert rc == 0, (what, err)
        assert target.read_bytes() != b"precious", what


def test_export_csv_dir_and_runs_export_follow_the_rule(small_log, tmp_path, capsys):
    csv_dir = tmp_path / "csv"
    assert cli(["export", str(small_log), "--csv", str(csv_dir)]) == 0
    assert cli(["export", str(small_log), "--csv", str(csv_dir)]) == 2          # not empty
    assert "--force" in capsys.readouterr().err
    assert cli(["export", str(small_log), "--csv", str(csv_dir), "--force"]) == 0
    cat = tmp_path / "cat.sqlite"
    assert cli(["runs", "index", str(tmp_path / "none.mcap"), "--catalog", str(cat)]) == 2   # makes it
    f = tmp_path / "runs.csv"
    f.write_text("precious")
    assert cli(["runs", "export", "--csv", str(f), "--catalog", str(cat)]) == 2
    assert f.read_text() == "precious"
    assert cli(["runs", "export", "--csv", str(f), "--catalog", str(cat), "--force"]) == 0


def test_replay_and_fit_refuse_to_overwrite_their_scores(tmp_path, capsys):
    run = tmp_path / "run"
    assert cli(["run", "spring-calibration", "--sim", "--demo-params", "--param", "points=3", "--param",
                "settle_s=0.05", "--param", "capture_s=0.1", "--out", str(run), "--no-progress"]) == 0
    log = str(run / "spring-calibration.mcap")
    for argv in (["replay", log, "--out", str(tmp_path / "rp"), "--jobs", "1"],
                 ["fit", log, "--model", "spring", "--params", "ks", "--out", str(tmp_path / "fit")]):
        assert cli(argv) == 0
        capsys.readouterr()
        assert cli(argv) == 2, argv
        err = capsys.readouterr().err
        assert "exists; add --force" in err and err.count("\n") == 1, err
        assert cli([*argv, "--force"]) == 0


@pytest.fixture
def read_only(tmp_path, monkeypatch):
    """A directory that behaves as a read-only mount: access() says no, creating anything is EROFS."""
    ro = tmp_path / "ro"
    ro.mkdir()
    (ro / "old").mkdir()
    real_access, real_mkdir, real_mkstemp, real_open = os.access, os.mkdir, tempfile.mkstemp, os.open

    def inside(p) -> bool:
        try:
            return Path(p).absolute().is_relative_to(ro)
        except (TypeError, ValueError):
            return False

    def erofs(p):
        raise OSError(errno.EROFS, "Read-only file system", str(p))

    monkeypatch.setattr(os, "access", lambda p, mode, **k: False if inside(p) and mode & os.W_OK
                        else real_access(p, mode, **k))
    monkeypatch.setattr(os, "mkdir", lambda p, *a, **k: erofs(p) if inside(p) else real_mkdir(p, *a, **k))
    monkeypatch.setattr(tempfile, "mkstemp", lambda *a, **k: erofs(k.get("dir")) if inside(k.get("dir", "/"))
                        else real_mkstemp(*a, **k))
    monkeypatch.setattr(os, "open", lambda p, flags, *a, **k: erofs(p) if inside(p) and flags & (
        os.O_WRONLY | os.O_RDWR | os.O_CREAT) else real_open(p, flags, *a, **k))
    return ro


def _unwritable_cases(small_log, bad: Path) -> dict[str, list[str]]:
    return {
        "layout -o": ["layout", "-o", str(bad / "layout.json")],
        "runs export --csv": ["runs", "export", "--csv", str(bad / "runs.csv")],
        "sweep --out": ["sweep", "spring-calibration", "--sim", "--out", str(bad / "sweep"),
                        "--param", "points=3:4:2"],
        "run --out": ["run", "spring-calibration", "--sim", "--out", str(bad / "run")],
        "demo --out": ["demo", "--out", str(bad / "demo")],
        "dbc -o": ["dbc", "--sim", "-o", str(bad / "n.dbc")],
        "export --can": ["export", str(small_log), "--can", str(bad / "f.asc")],
        "export --csv": ["export", str(small_log), "--csv", str(bad / "csv")],
        "recover -o": ["recover", str(small_log), "-o", str(bad / "r.mcap")],
        "replay --out": ["replay", str(small_log), "--out", str(bad / "replay")],
    }


def _never(monkeypatch):
    monkeypatch.setattr(bench.running.runner, "run_experiment",
                        lambda *a, **k: pytest.fail("the run started"))
    monkeypatch.setattr(bench.campaigns.sweep, "run_sweep", lambda *a, **k: pytest.fail("the sweep started"))


@pytest.mark.parametrize("where", ["read-only", "/proc", "/sys"])
def test_unwritable_outputs_are_one_line_errors_before_any_work(where, small_log, read_only, tmp_path,
                                                                monkeypatch, capsys):
    _never(monkeypatch)
    bad = {"read-only": read_only / "old", "/proc": Path("/proc/x"), "/sys": Path("/sys/x")}[where]
    for what, argv in _unwritable_cases(small_log, bad).items():
        rc = cli(argv)
        cap = capsys.readouterr()
        assert rc == 2, (what, where, cap.err)
        assert cap.out == "", (what, where, cap.out)              # nothing said before the error
        assert cap.err.count("\n") == 1 and "Traceback" not in cap.err, (what, where, cap.err)
        assert str(bad) in cap.err, (what, where, cap.err)
