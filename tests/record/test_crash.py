"""Crash safety: SIGKILL mid-run, a stalled log time, a full disk (SIGINT/SIGTERM during a run: the
engine's, tests/bench/test_signals.py)."""

import contextlib
import os
import resource
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bench.cli import main as cli
from bench.record import open_log

CHILD = Path(__file__).with_name("recording_child.py")
ROOT = Path(__file__).resolve().parents[2]


@contextlib.contextmanager
def child(mode, path, **kw):
    """The recording child in `mode`; killed and reaped on the way out if it still runs."""
    proc = subprocess.Popen([sys.executable, str(CHILD), mode, str(path)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT, **kw)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def follow(proc, until, timeout_s=30.0):
    """Read the child's progress lines (select with a timeout, no sleeps) until `until(line)`."""
    deadline = time.monotonic() + timeout_s
    lines = []
    while True:
        left = deadline - time.monotonic()
        assert left > 0, f"child made no progress: {lines[-3:]} {proc.poll()}"
        ready, _, _ = select.select([proc.stdout], [], [], left)
        if not ready:
            continue
        line = proc.stdout.readline()
        assert line, f"child ended early (rc={proc.wait()}): {proc.stderr.read()[-2000:]}"
        lines.append(line.strip())
        if until(line.strip()):
            return lines


def progress(lines):
    last = [ln for ln in lines if ln.startswith("P ")][-1].split()
    return int(last[1]), float(last[2])


def test_sigkill_recovers_everything_older_than_one_second(tmp_path, capsys):
    path = tmp_path / "killed.mcap"
    with child("kill", path) as proc:
        first = {}

        def enough(line):
            if not line.startswith("P "):
                return False
            _, i, t = line.split()
            first.setdefault("t", float(t))
            return float(t) - first["t"] >= 2.5  # 2.5 s of recording, mid-run

        lines = follow(proc, enough)
        i_last, t_last = progress(lines)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL

    log = open_log(path)
    assert not log.complete
    samples = [m.data for m in log.messages("/loadcells/lc0")]
    assert log.problem.startswith(f"truncated: {log.message_count} messages recoverable")
    # every sample older than one second before the last progress report is there, in order
    old = [s for s in samples if s["t_s"] <= t_last - 1.0]
    assert old, "nothing recovered"
    assert [s["i"] for s in samples] == list(range(len(samples)))
    n_old = max(s["i"] for s in old) + 1
    assert len(samples) >= n_old
    # the samples the child had written by t_last - 1 s: all of those with t_s <= t_last - 1.0
    assert samples[-1]["t_s"] >= t_last - 1.0, (samples[-1]["t_s"], t_last)
    assert i_last >= samples[-1]["i"] - 20
    # raw frames of the complete chunks come back too, with the sample they were written with
    frames = list(log.can_frames())
    assert frames and frames[-1].timestamp >= t_last - 1.0
    assert log.metadata["experiment"] == {"name": "crash-test", "mode": "kill"}
    assert log.attachments["notes.txt"] == b"crash test"

    # bench info says so; bench recover makes it complete and indexed
    assert cli(["info", str(path)]) == 1
    out = capsys.readouterr()
    assert f"truncated: {log.message_count} messages recoverable" in out.out
    fixed = tmp_path / "fixed.mcap"
    assert cli(["recover", str(path), "-o", str(fixed)]) == 0
    rec = open_log(fixed)
    assert rec.complete and rec.problem is None
    assert rec.message_count == log.message_count
    assert [m.data for m in rec.messages("/loadcells/lc0")] == samples
    recovered = rec.metadata.pop("recovered")        # what the copy lacks, said for whoever scores it
    assert recovered["source"] == path.name and recovered["problem"].startswith("truncated")
    assert rec.metadata == log.metadata and rec.attachments == log.attachments


def test_stalled_log_time_is_still_flushed_by_wall_time(tmp_path):
    path = tmp_path / "stall.mcap"
    with child("stall", path) as proc:
        follow(proc, lambda ln: ln == "WAITED")
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    log = open_log(path)
    assert not log.complete
    assert [m.data["i"] for m in log.messages("/loadcells/lc0")] == list(range(300))
    assert [int.from_bytes(f.data, "little") for f in log.can_frames()] == list(range(300))


def test_full_disk_sets_error_calls_back_and_keeps_the_data(tmp_path):
    path = tmp_path / "full.mcap"
    limit = 150_000

    def small_files():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    with child("full", path, preexec_fn=small_files) as proc:
        out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err[-2000:]
    error_lines = [ln for ln in out.splitlines() if ln.startswith("ERROR ")]
    assert len(error_lines) == 1, out[-1000:]
    msg = error_lines[0]
    assert "failed" in msg and "kept" in msg and "bench recover" in msg
    assert "DONE writing the log" in out
    assert os.path.getsize(path) <= limit
    log = open_log(path)
    assert not log.complete and log.message_count > 0
    samples = [m.data["i"] for m in log.messages("/loadcells/lc0")]
    assert samples == list(range(len(samples)))


@pytest.mark.parametrize("interval", [0.5])
def test_flush_by_log_time_bounds_the_loss(tmp_path, interval):
    """In-process: with the wall-clock thread off, only log time drives the flushes; an open
    recording (never closed) already holds everything but the last flush interval."""
    from bench.record import Recorder

    path = tmp_path / "open.mcap"
    rec = Recorder(path, flush_interval_s=interval, flush_thread=False)
    t0 = 1767225600.0
    for i in range(3000):  # 3 s at 1 kHz
        rec.write("/tension", {"t_s": t0 + i / 1000, "i": i}, t0 + i / 1000)
    log = open_log(path)  # while the recorder is still open: what a crash now would leave
    got = [m.data["i"] for m in log.messages()]
    assert not log.complete
    assert got == list(range(len(got)))
    assert got[-1] / 1000 >= 3.0 - interval - 0.002
    rec.close()
    assert open_log(path).complete
