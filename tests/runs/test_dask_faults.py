"""`--dask ADDRESS` where no Dask scheduler is: a web server, a service that answers garbage (whose
'length' made the client allocate exabytes), one that says nothing — each a one-line error in bounded
time saying what answered (exit 2). A scheduler killed in the middle of a sweep: said so (exit 1),
what finished is catalogued, and the same command resumes."""

from __future__ import annotations

import http.server
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from bench.campaigns import dask_probe
from bench.campaigns.catalog import Catalog
from bench.cli import main
from bench.record import open_log

SWEEP = ["sweep", "spring-calibration", "--sim", "--demo-params", "--param", "points=3", "--param",
         "settle_s=0.05", "--param", "capture_s=0.1", "--no-progress"]


class _Server:
    """A TCP server on a free port answering each connection with `reply(conn)` (in a thread)."""

    def __init__(self, reply):
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.reply = reply
        self.conns: list[socket.socket] = []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(conn)
            try:
                self.reply(conn)
            except OSError:
                pass

    def close(self):
        self.sock.close()
        for c in self.conns:
            c.close()


@pytest.fixture
def web_server():
    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args):
            pass

    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Quiet)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    yield srv.server_address[1]
    srv.shutdown()
    srv.server_close()


@pytest.fixture
def quick(monkeypatch):
    monkeypatch.setattr(dask_probe, "GREETING_S", 0.5)
    monkeypatch.setattr(dask_probe.probe, "__kwdefaults__", {"timeout_s": 0.5})


def _sweep(tmp_path, address) -> tuple[int, str, float]:
    t0 = time.monotonic()
    rc = main([*SWEEP, "--param", "plant.spring_k_n_per_m=40:47:2", "--out", str(tmp_path / "s"), "--catalog",
               str(tmp_path / "c.sqlite"), "--dask", address])
    return rc, "", time.monotonic() - t0


def test_a_web_server_is_named_not_waited_for(web_server, quick, tmp_path, capsys):
    rc, _, took = _sweep(tmp_path, f"tcp://127.0.0.1:{web_server}")
    err = capsys.readouterr().err
    assert rc == 2 and took < 30, (rc, took, err)
    assert "not a Dask scheduler: a web server answered (HTTP/1.0 200 OK)" in err, err
    assert err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.parametrize("reply, says", [
    (lambda c: c.sendall(b"\xff" * 8 + os.urandom(64)), "read as Dask's protocol: a message of"),
    (lambda c: c.sendall(b"SSH-2.0-OpenSSH_9.6\r\n"), "answered 'SSH-2.0-OpenSSH_9.6'"),
    (lambda c: c.sendall(b"\x10\x00\x00\x00\x00\x00\x00\x00" + b"0123456789abcdef"), "not a Dask handshake"),
    (lambda c: c.close(), "closed the connection"),
    (lambda c: None, "sent nothing in 0.5 s"),
])
def test_a_service_answering_garbage_is_named(reply, says, quick, tmp_path, capsys):
    srv = _Server(reply)
    try:
        rc, _, took = _sweep(tmp_path, f"tcp://127.0.0.1:{srv.port}")
    finally:
        srv.close()
    err = capsys.readouterr().err
    assert rc == 2 and took < 30, (rc, took, err)
    assert says in err and "not a Dask scheduler" in err, err
    assert "MemoryError" not in err and "Traceback" not in err and err.count("\n") == 1, err


def _dask_cli(*args) -> subprocess.Popen:
    exe = Path(sys.executable).with_name("dask")
    return subprocess.Popen([str(exe), *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)


@pytest.mark.timeout(300)   # two dask processes start, four short runs (about 20 s on a quiet machine)
def test_a_scheduler_killed_mid_sweep_is_said_and_what_finished_is_catalogued(tmp_path, capsys, monkeypatch):
    pytest.importorskip("distributed")
    sched_file = tmp_path / "scheduler.json"
    sched = _dask_cli("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                      "--scheduler-file", str(sched_file))
    worker = None
    try:
        end = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < end:
            time.sleep(0.1)
        import json

        address = json.loads(sched_file.read_text())["address"]
        worker = _dask_cli("worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard")
        added = []
        real_add = Catalog.add

        def add_then_kill(self, record, **kw):   # the scheduler dies when the first run is catalogued
            real_add(self, record, **kw)
            added.append(record["uid"])
            if len(added) == 1:
                os.killpg(sched.pid, signal.SIGKILL)

        monkeypatch.setattr(Catalog, "add", add_then_kill)
        argv = [*SWEEP, "--param", "plant.spring_k_n_per_m=40:46:4", "--out", str(tmp_path / "s"),
                "--catalog", str(tmp_path / "c.sqlite")]
        rc = main([*argv, "--dask", address])
        err = capsys.readouterr().err
        assert rc == 1, err
        assert f"the Dask scheduler at {address} went away after 1 of 4 task(s)" in err, err
        assert "run the same command again to resume" in err and "FutureCancelledError" not in err
        assert "Traceback" not in err and err.count("\n") == 1, err
        with Catalog(tmp_path / "c.sqlite") as c:
            runs = c.query()
        assert added[0] in {r["uid"] for r in runs}
        logs = {str(p.resolve()) for p in (tmp_path / "s").rglob("spring-calibration.mcap")}
        missing = logs - {r["log_path"] for r in runs}     # every run that left a log is catalogued
        assert not missing, [(p, open_log(p).problem, err) for p in missing]
        monkeypatch.setattr(Catalog, "add", real_add)
        # the same command (on the local pool now) resumes: only what did not complete runs again
        assert main([*argv, "--jobs", "1"]) == 0
        out = capsys.readouterr().out
        n_done = sum(1 for r in runs if r["outcome"] == "complete")
        assert f"{4 - n_done} run(s) done on this process, {n_done} already catalogued" in out, out
    finally:
        for p in (worker, sched):
            if p is not None and p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(10)
