"""`bench view LOG`: a missing or unreadable log is an error before any server starts; a stream nobody
watched says so instead of counting messages "served"."""

from __future__ import annotations

import pytest

import bench.live.server
from bench.cli import main
from bench.record import Recorder


def test_a_missing_log_is_an_error_before_the_server_starts(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(bench.live.server, "LiveServer",
                        lambda *a, **k: pytest.fail("the server started before the log was checked"))
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file")
    for log in (tmp_path / "missing.mcap", bad):
        assert main(["view", str(log), "--live=127.0.0.1:0", "--wait", "0"]) == 2
        cap = capsys.readouterr()
        assert cap.out == "" and cap.err.count("\n") == 1 and str(log) in cap.err, cap.err


def test_a_stream_nobody_watched_says_so(tmp_path, capsys):
    pytest.importorskip("foxglove")
    log = tmp_path / "small.mcap"
    with Recorder(log, flush_thread=False) as rec:
        for i in range(20):
            rec.write("/tension", {"t_s": i * 0.01, "force_n": 1.0}, i * 0.01)
    assert main(["view", str(log), "--live=127.0.0.1:0", "--wait", "0", "--speed", "0"]) == 0
    cap = capsys.readouterr()
    assert "no viewer subscribed" in cap.err and "messages served" not in cap.err, cap.err
    assert "(no viewer subscribed)" in cap.out
