"""Issue 13, "data is never lost": rerun refusal and --force, a new directory per default run,
output locations checked before the work (run, demo, replay, export, recover, fit, vision
calibrate, vision measure --overlay), atomic writers; and the messages of the log commands."""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path
from types import SimpleNamespace

import pytest

import bench.running.runner
from bench.cli import main as cli
from bench.record import Recorder
from bench.record.outputs import check_output_dir, check_output_file, promote
from common.errors import OutputError
from common.files import atomic_write


class FakeRuns:
    """bench.running.runner.run_experiment stand-in: writes DIR/NAME.mcap, NAME.scores.json (or aborts),
    then moves them to `promote_to` as the runner does."""

    def __init__(self):
        self.calls = []
        self.abort = False
        self.verdict = "pass"

    def __call__(self, name, *, out_dir, dry_run=False, promote_to=None, **kw):
        out = Path(out_dir)
        self.calls.append(out)
        out.mkdir(parents=True, exist_ok=True)
        log = out / f"{name}.mcap"
        log.write_bytes(f"run {len(self.calls)}".encode())
        if self.abort:
            raise KeyboardInterrupt
        scores = out / f"{name}.scores.json"
        scores.write_text(json.dumps({"run": len(self.calls)}))
        verdict = self.verdict
        if promote_to is not None:
            moved = {p.name: p for p in promote(out, Path(promote_to))}
            log, scores = moved[log.name], moved[scores.name]
        return SimpleNamespace(log_path=log, scores_path=scores,
                               scores=SimpleNamespace(verdict=verdict, measurements=[],
                                                      as_dict=lambda: {"experiment": name, "verdict": verdict,
                                                                       "measurements": []}))


@pytest.fixture
def fake_runs(monkeypatch):
    f = FakeRuns()
    monkeypatch.setattr(bench.running.runner, "run_experiment", f)
    return f


def test_rerun_into_the_same_out_is_refused_and_force_replaces_only_when_complete(fake_runs, tmp_path,
                                                                                 capsys):
    out = tmp_path / "o"
    assert cli(["run", "spring-calibration", "--sim", "--out", str(out)]) == 0
    first = (out / "spring-calibration.mcap").read_bytes()
    capsys.readouterr()  # the first run's own output (the fake log is no MCAP: not catalogued)
    assert cli(["run", "spring-calibration", "--sim", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "already holds run 'spring-calibration'" in err and "--force" in err and "another --out" in err
    assert err.count("\n") == 1 and (out / "spring-calibration.mcap").read_bytes() == first
    # --force, but the run is aborted: the finished run stays, the aborted one is kept aside
    fake_runs.abort = True
    assert cli(["run", "spring-calibration", "--sim", "--out", str(out), "--force"]) == 130
    assert (out / "spring-calibration.mcap").read_bytes() == first
    assert json.loads((out / "spring-calibration.scores.json").read_text()) == {"run": 1}
    assert "untouched" in capsys.readouterr().err
    # --force and the run completes: log and scores replaced together, beside each other
    fake_runs.abort = False
    assert cli(["run", "spring-calibration", "--sim", "--out", str(out), "--force"]) == 0
    assert (out / "spring-calibration.mcap").read_bytes() == b"run 3"
    assert json.loads((out / "spring-calibration.scores.json").read_text()) == {"run": 3}
    kept = [p for p in out.iterdir() if p.is_dir()]      # the aborted run: kept, in plain view
    assert [p.name.startswith("spring-calibration-unfinished-") for p in kept] == [True]
    assert (kept[0] / "spring-calibration.mcap").read_bytes() == b"run 2"
    assert sorted(p.name for p in out.iterdir() if p.is_file()) == ["spring-calibration.mcap",
                                                                    "spring-calibration.scores.json"]


def test_every_default_run_gets_its_own_directory(fake_runs, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli(["run", "spring-calibration", "--sim"]) == 0
    assert cli(["run", "spring-calibration", "--sim"]) == 0
    a, b = fake_runs.calls
    assert a != b and a.parent == b.parent == Path("logs")
    assert a.name.endswith("-spring-calibration") and (a / "spring-calibration.mcap").read_bytes() == b"run 1"
    assert (b / "spring-calibration.mcap").read_bytes() == b"run 2"
    fake_runs.verdict = "fail"
    assert cli(["run", "spring-calibration", "--sim"]) == 1
    assert cli(["run", "no-such-experiment", "--sim"]) == 2  # refused before a directory is made
    assert len(list(Path("logs").iterdir())) == 3


def test_failed_default_run_leaves_no_empty_directory(fake_runs, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)

    def fails(name, **kw):
        from common.errors import ConfigError

        raise ConfigError("bad parameter")

    monkeypatch.setattr(bench.running.runner, "run_experiment", fails)
    assert cli(["run", "spring-calibration", "--sim"]) == 2
    assert not Path("logs").exists()


@pytest.fixture
def bad_outputs(tmp_path):
    f = tmp_path / "regular_file"
    f.write_text("x")
    return {"file": f, "inside": f / "sub"}


def test_output_checks_name_the_problem(bad_outputs, tmp_path, monkeypatch):
    with pytest.raises(OutputError, match="is a file"):
        check_output_dir(bad_outputs["file"])
    with pytest.raises(OutputError, match="is inside the file"):
        check_output_dir(bad_outputs["inside"] / "deeper")
    with pytest.raises(OutputError, match="is a directory"):
        check_output_file(tmp_path)
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: False if Path(p) == tmp_path else real(p, mode))
    with pytest.raises(OutputError, match="not writable"):
        check_output_dir(tmp_path / "new", create=False)

    def ro(*a, **k):
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr("tempfile.mkstemp", ro)
    with pytest.raises(OutputError, match="read-only file system"):
        check_output_dir(tmp_path)
    monkeypatch.setattr("tempfile.mkstemp", lambda *a, **k: (_ for _ in ()).throw(PermissionError(
        errno.EACCES, "Permission denied")))
    with pytest.raises(OutputError, match="permission denied"):
        check_output_dir(tmp_path)


@pytest.fixture
def small_log(tmp_path):
    p = tmp_path / "small.mcap"
    import can

    with Recorder(p, flush_thread=False, metadata={"experiment": {"name": "spring-calibration"}}) as rec:
        rec.write("/tension", {"t_s": 1.0, "force_n": 1.0}, 1.0)
        rec.write_can(can.Message(timestamp=1.0, arbitration_id=1, data=b"\x01"), "can0", "rx")
    return p


def test_every_command_checks_its_output_before_the_work(bad_outputs, small_log, tmp_path, capsys,
                                                         monkeypatch):
    monkeypatch.setattr(bench.running.runner, "run_experiment",
                        lambda *a, **k: pytest.fail("the run started"))
    img = tmp_path / "a.png"
    img.write_bytes(b"not really")
    for kind in ("file", "inside"):
        bad = str(bad_outputs[kind])
        cases = {
            "run": ["run", "spring-calibration", "--sim", "--out", bad],
            "demo": ["demo", "--out", bad],
            "replay": ["replay", str(small_log), "--out", bad],
            "export --csv": ["export", str(small_log), "--csv", bad],
            "export --can": ["export", str(small_log), "--can", str(Path(bad) / "x.asc") if kind == "file"
                             else str(Path(bad) / "x.asc")],
            "recover": ["recover", str(small_log), "-o", str(Path(bad) / "r.mcap")],
            "fit": ["fit", str(small_log), "--model", "gccr", "--params", "ei", "--out", bad],
            "vision calibrate": ["vision", "calibrate", "--board", "checkerboard:9x6:25",
                                 "-o", str(Path(bad) / "c.json"), str(img)],
            "vision measure": ["vision", "measure", "--calibration", str(img), "--overlay", bad, str(img)],
        }
        for what, argv in cases.items():
            rc = cli(argv)
            err = capsys.readouterr().err
            assert rc == 2, (what, kind, err)
            assert "Traceback" not in err and err.count("\n") == 1, (what, kind, err)
            assert str(bad_outputs["file"]) in err, (what, kind, err)


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path):
    p = tmp_path / "keep.json"
    p.write_text("old")
    with pytest.raises(RuntimeError), atomic_write(p) as tmp:
        tmp.write_text("half")
        raise RuntimeError("failed half way")
    assert p.read_text() == "old" and [x.name for x in tmp_path.iterdir()] == ["keep.json"]
    with atomic_write(p) as tmp:
        tmp.write_text("new")
    assert p.read_text() == "new" and [x.name for x in tmp_path.iterdir()] == ["keep.json"]


def test_failed_recover_leaves_no_temporary_file(small_log, tmp_path, monkeypatch, capsys):
    import bench.record.recover as rmod

    def broken(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(rmod.Writer, "finish", broken)
    out = tmp_path / "out" / "r.mcap"
    out.parent.mkdir()
    assert cli(["recover", str(small_log), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "no space left" in err and "Traceback" not in err
    assert list(out.parent.iterdir()) == []


def test_messages_are_not_prefixed_twice(small_log, tmp_path, capsys):
    assert cli(["export", str(small_log)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("bench export: error: nothing to do") and "export: export" not in err
    assert cli(["import", str(tmp_path / "nope.asc"), "-o", str(tmp_path / "x.mcap")]) == 2
    assert "import: import" not in capsys.readouterr().err
    assert cli(["fit", str(small_log), "--model", "gccr", "--params", "nope"]) == 2
    err = capsys.readouterr().err
    assert err.count("bench fit") == 1, err
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x89MCAP0\r\n" + b"\0" * 40)
    assert cli(["replay", str(junk), "--out", str(tmp_path / "rp")]) == 2
    err = capsys.readouterr().err
    assert err.count(str(junk)) == 1, err


def test_truncated_log_errors_suggest_recover(small_log, tmp_path, capsys):
    data = small_log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    assert cli(["info", str(cut)]) == 1
    assert "bench recover" in capsys.readouterr().err
    assert cli(["replay", str(cut), "--out", str(tmp_path / "rp")]) == 2
    assert "bench recover" in capsys.readouterr().err
