"""The served bench (`bench sim serve`) and the ordinary hardware path, as two processes.

`bench sim serve --config C` in one process, `bench run NAME --config C` (no --sim) in another:
python-can's udp_multicast between them, MAVLink over UDP, the camera as MJPEG over HTTP, the
operator steps through the control channel. A third member of the bus (`WireListener`) sees what
was on the wire. Short runs (reduced parameters), every process ended by its fixture.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bench.record import open_log

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "live"))
from sitl_helpers import TIMEOUT_S, Served, WireListener, bench_cmd, sitl_config  # noqa: E402
from stock_readers import assert_stock_reads  # noqa: E402

pytestmark = pytest.mark.timeout(600)  # real time: a run takes as long as it takes on the bench

SPRING = ["--param", "points=3", "--param", "extension_max_mm=20", "--param", "speed_mm_s=10",
          "--param", "settle_s=0.2", "--param", "capture_s=0.2"]


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    cfg = sitl_config(tmp_path_factory.mktemp("sitl"))
    s = Served(cfg)
    yield s
    code = s.stop()
    assert code == 143, "\n".join(s.lines[-20:])   # SIGTERM: closed cleanly, the CLI's exit code
    assert any(line.startswith("served can0:") for line in s.lines), s.lines[-5:]


def _frames(log, topic):
    out = []
    for m in log.messages(topic):
        for fr in m.data["frames"]:
            out.append((fr["t_s"], fr["id"], fr["data"]))
    return out


@pytest.fixture(scope="module")
def spring_run(served, tmp_path_factory):
    """spring-calibration on the hardware path against the served bench, a third member of the bus
    listening: (the run, the frames on the wire, its output directory, its wall-clock span)."""
    out = tmp_path_factory.mktemp("spring-hw")
    wire = WireListener(served.config)
    t0 = time.time()
    try:
        run = bench_cmd("run", "spring-calibration", "--config", str(served.config), "--out", str(out),
                        "--no-progress", *SPRING)
    finally:
        t1 = time.time()
        wire.close()
    return run, wire.frames, out, (t0, t1)


def test_spring_calibration_runs_on_the_hardware_path_against_the_served_bench(served, spring_run):
    run, wire_frames, out, (t0, t1) = spring_run
    assert run.returncode == 0, run.stdout + run.stderr
    assert "spring-calibration: pass" in run.stdout
    log = open_log(out / "spring-calibration.mcap")
    try:
        assert log.metadata["identity"]["sim"] is False            # the hardware path, not --sim
        rx = _frames(log, "/can/can0/rx")
        tx = _frames(log, "/can/can0/tx")
        events = [m.data for m in log.messages("/events")]
    finally:
        log.close()
    # the operator's steps were done by the served bench through the control channel
    assert any(e.get("kind") == "mount" and e.get("automated") for e in events)
    # frames as received on the wire: every recorded frame is one the listener saw, stamped with its
    # arrival (the receive thread's kernel timestamp, within ms of the listener's), never re-timed
    seen: dict = {}
    for m in wire_frames:
        seen.setdefault((m.arbitration_id, bytes(m.data).hex()), []).append(m.timestamp)
    assert len(rx) > 1000 and all(t0 - 1 < t < t1 + 1 for t, _, _ in rx)
    off = []
    for t, fid, data in rx:
        stamps = seen.get((fid, data))
        assert stamps, f"recorded frame 0x{fid:03X} {data} was never on the wire"
        off.append(min(abs(t - s) for s in stamps))
    off.sort()
    assert off[len(off) // 2] < 0.005 and off[int(0.99 * len(off))] < 0.05, off[-5:]
    # the host's own frames are on the wire too, and never came back to it as received frames
    assert {fid for _, fid, _ in tx} >= {0x77F, 0x208} and not {fid for _, fid, _ in rx} & {0x77F, 0x208}
    status = served.request("status")
    assert status["fixture"] == "spring" and status["buses"]["can0"]["received"] > 0
    # a log from the wire opens in the stock MCAP stack (the TypeScript reader Foxglove/Lichtblick use)
    assert_stock_reads(out / "spring-calibration.mcap")


def test_the_verdict_is_the_simulations_within_noise(spring_run, tmp_path):
    """Same experiment, same parameters: on the hardware path against the served bench and on the
    in-process simulated bench (--sim): same verdicts, k_s equal within their uncertainties."""
    run, _, out, _ = spring_run
    assert run.returncode == 0, run.stderr
    sim = bench_cmd("run", "spring-calibration", "--sim", "--out", str(tmp_path / "sim"), "--no-progress",
                    *SPRING)
    assert sim.returncode == 0, sim.stderr
    a = json.loads((out / "spring-calibration.scores.json").read_text())
    b = json.loads((tmp_path / "sim" / "spring-calibration.scores.json").read_text())
    va = {m["name"]: m for m in a["measurements"]}
    vb = {m["name"]: m for m in b["measurements"]}
    assert {n: m["verdict"] for n, m in va.items() if n in vb} == {n: m["verdict"] for n, m in vb.items()
                                                                  if n in va}
    k_a, k_b = va["k_s"]["value"], vb["k_s"]["value"]
    se = (va["k_s_stderr"]["value"] ** 2 + vb["k_s_stderr"]["value"] ** 2) ** 0.5
    assert abs(k_a - k_b) <= 4 * se + 0.01 * k_b, (k_a, k_b, se)


def test_a_camera_experiment_measures_markers_in_the_streamed_images(served, tmp_path):
    """shape-vs-length on the hardware path: the frames come from `cv2.VideoCapture` on the served
    MJPEG stream, the markers are measured from them with the calibration the served bench left in
    [camera] calibration, the tip IMU talks MAVLink over UDP."""
    run = bench_cmd("run", "shape-vs-length", "--config", str(served.config), "--out", str(tmp_path),
                    "--no-progress", "--demo-params", "--param", "lengths_m=[0.20, 0.35]")
    assert run.returncode == 0, run.stdout + run.stderr
    log = open_log(tmp_path / "shape-vs-length.mcap")
    try:
        images = list(log.messages("/camera/image"))
        markers = [m.data for m in log.messages("/markers")]
        attitude = list(log.messages("/imu/attitude"))
    finally:
        log.close()
    assert len(images) >= 2 and len(markers) >= 2 and len(attitude) > 20
    assert all(len(m["plane_mm"]) >= 4 and m["rejected"] == 0 for m in markers)
    status = served.request("status")
    assert status["camera"]["sent"] >= len(images) and status["imu_datagrams"] > 0
    scores = json.loads((tmp_path / "shape-vs-length.scores.json").read_text())
    assert scores["verdict"] in ("pass", "marginal"), [
        (m["name"], m["value"], m["verdict"]) for m in scores["measurements"] if m["verdict"] == "fail"]


def test_faults_at_run_time_and_a_stalled_host(served, tmp_path):
    """One scripted host on the hardware path (tests/sitl/host_child.py) and faults injected into the
    served bench while it moves: an overload, a lost STOP (then the escalation stops the drive), a
    silent node, the host SIGSTOPped longer than the heartbeat timeout — the drive's own watchdog
    stops it within its watchdog time, and the log says so when the host resumes — and a cut link."""
    log_path = tmp_path / "faults.mcap"
    script = Path(__file__).with_name("host_child.py")
    child = subprocess.Popen([sys.executable, str(script), str(served.config), str(log_path)],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def say(line: str, expect: str, timeout_s: float = 30.0) -> str:
        assert child.stdin is not None and child.stdout is not None
        if line:
            child.stdin.write(line + "\n")
            child.stdin.flush()
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            out = child.stdout.readline()
            if not out:
                break
            if out.startswith(expect) or out.startswith("FAULT") or out.startswith("NOFAULT"):
                return out.strip()
        try:
            child.wait(10)
        except subprocess.TimeoutExpired:
            pass
        err = child.stderr.read() if child.poll() is not None and child.stderr else ""
        pytest.fail(f"host child: no {expect!r} (exit {child.poll()}, stderr: {err[-3000:]})")

    def fault(kind: str, **options) -> None:
        served.request("fault", kind=kind, **options)

    try:
        say("", "READY", 60)
        # an overload on the spring's load cell mid-move: the host trips and stops the drive
        say("move 30 5", "MOVING")
        fault("overload", device="spring_cell", duration_s=0.3, force_n=70.0)
        assert say("wait_fault 5", "FAULT").startswith("FAULT overload loadcell:spring_cell")
        say("clear", "CLEARED")
        # a lost STOP: the next STOP never arrives; the host escalates (STOP again) and the drive stops
        say("move 40 10", "MOVING")
        fault("lost_stop", device="spring", count=1)
        fault("overload", device="spring_cell", duration_s=0.3, force_n=70.0)
        out = say("wait_fault 5", "FAULT")
        assert out.startswith("FAULT overload loadcell:spring_cell"), out
        rest = say("wait_rest 5", "REST").split()
        assert float(rest[1]) < 39.0                                 # stopped on the way, not at the target
        say("clear", "CLEARED")
        # a silent node: its heartbeat stops (armed with the command line, `bench sim fault`)
        r = bench_cmd("sim", "fault", "silent", "--device", "tension", "--duration-s", str(TIMEOUT_S + 1),
                      "--config", str(served.config), timeout_s=120)
        assert r.returncode == 0 and json.loads(r.stdout)["kind"] == "silent", r.stderr
        assert "heartbeat tension" in say(f"wait_fault {TIMEOUT_S + 3}", "FAULT")
        time.sleep(1.0)
        say("clear", "CLEARED")
        # the host stalls mid-move (SIGSTOP) longer than the heartbeat timeout and the drives' watchdog
        # (host_timeout_s), both TIMEOUT_S here
        since = len(served.request("events"))
        say("move 90 5", "MOVING")
        child.send_signal(signal.SIGSTOP)
        t_stop = time.time()
        time.sleep(TIMEOUT_S + 1.5)
        child.send_signal(signal.SIGCONT)
        out = say("wait_fault 30 spring", "FAULT", 60)
        assert out.startswith("FAULT host host"), out              # the first fault: the host stalled
        assert "device spring" in out                              # then the drive's COMMAND_TIMEOUT
        time.sleep(0.5)
        say("clear", "CLEARED")
        # the cable pulled: every node falls silent at once. Last: the stop confirmation hears nothing
        # from the drives, escalates to the host heartbeat off, and that stays off until the rig is
        # reopened (docs/faults.md "After a trip")
        fault("link_cut", duration_s=TIMEOUT_S + 1)
        out = say(f"wait_fault {TIMEOUT_S + 3}", "FAULT")
        # the silence is noticed (a heartbeat or status loss among the faults; under load a device's
        # own fault report sent just before the cut may be listed first)
        faults = [part.strip() for part in out.removeprefix("FAULT").split("|")]
        assert any(f.startswith(("heartbeat", "status")) for f in faults), out
        child.communicate("quit\n", timeout=60)
    finally:
        if child.poll() is None:
            try:
                child.communicate("quit\n", timeout=20)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait(5)
    assert child.returncode == 0, child.stderr.read() if child.stderr else ""
    # the drive's own account (the served bench): its watchdog fired within its timeout of the last
    # host heartbeat, while the host was stopped, and it ramped down to rest
    ev = [e for e in served.request("events", since=since) if e["device"] == "spring"]
    wd = next(e for e in ev if e["kind"] == "watchdog")
    assert t_stop - 1.0 < wd["host_seen_s"] < t_stop + 1.0   # the served clock follows the wall clock
    assert wd["host_timeout_s"] <= wd["silent_for_s"] < wd["host_timeout_s"] + 0.1
    rest = next(e for e in ev if e["kind"] == "at_rest" and e["t_s"] >= wd["t_s"])
    assert rest["t_s"] - wd["t_s"] < 0.2                          # 5 mm/s at 100 mm/s²: 0.05 s
    # and the host's log, written when it resumed, says so: the stall, the drive's fault, and the
    # drive's status frames of the stall (received late, stamped when they arrived)
    log = open_log(log_path)
    try:
        faults = [m.data for m in log.messages("/faults")]
        rx = [(t, d) for t, fid, d in _frames(log, "/can/can0/rx") if fid == 0x288]
        hb = [t for t, fid, _ in _frames(log, "/can/can0/tx") if fid == 0x77F]
    finally:
        log.close()
    # the lost STOP: the safety layer saw the drive still moving after its braking time and sent it again
    assert any(f["kind"] == "stop" and f["device"] == "stop:restop" for f in faults), faults
    stall = next(f for f in faults if f["kind"] == "host")
    assert "did not run for" in stall["message"]
    assert any(f["device"] == "spring" and "COMMAND_TIMEOUT" in f["message"] for f in faults)
    last_beat = max(t for t in hb if t < t_stop + 0.1)
    during = [t for t, _ in rx if last_beat < t < last_beat + TIMEOUT_S + 1]
    assert during and min(during) < last_beat + 0.5                 # frames of the stall, in the log
