"""Every run can be stopped, safely: SIGINT and SIGTERM, with and without a terminal, in the engine
and through real signals to `bench run` / `bench demo` subprocesses (bounded timeouts)."""

from __future__ import annotations

import os
import pty
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fakerig import FakeRig  # noqa: E402

from bench.record import open_log  # noqa: E402
from bench.running.engine import Engine  # noqa: E402
from bench.running.plan import Capture, Checkpoint, Home, Move, Prompt, Wait  # noqa: E402
from common.errors import RunAborted, RunTerminated  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


# --------------------------------------------------------------------------- in-process
def _past_12_mm(rig):
    s = rig.actuators["spring"].state
    return s.homed and s.position_mm > 12.0


def _fire_when(rig, pred, action):
    fired = []

    def hook(r):
        if not fired and pred(r):
            fired.append(r.clock.now())
            action()

    rig.on_wait = hook
    return fired


def test_pause_waits_for_an_unwaited_move_not_for_the_next_checkpoint():
    """Pause before the next step: a slide started without waiting (friction's loading pull) ends
    first, but a checkpoint far ahead is not waited for."""
    rig = FakeRig()
    seen = []
    eng = Engine(rig, progress=False, pause_handler=lambda e: seen.append(e.step_index) or "resume")

    def plan():
        yield Home(("spring",))
        yield Move("spring", 30.0, 10.0, wait=False)                      # 1
        yield Capture(("loadcell.spring_cell",), 2.0, 50.0, label="loading")     # 2: SIGINT here
        yield Move("spring", 30.0, 10.0)                                  # 3: the slide's end
        yield Capture(("loadcell.spring_cell",), 0.5, 50.0, label="balance")     # 4: pause before this
        yield Wait(100.0)
        yield Checkpoint("far")

    fired = _fire_when(rig, _past_12_mm, eng.handle_sigint)
    eng.run(plan(), name="p")
    assert fired and seen == [4]
    paused = next(e for e in eng.events if e["kind"] == "paused")
    assert paused["before"].startswith("Capture") and paused["step"] == 4


def test_sigint_without_a_terminal_aborts_instead_of_pausing_forever():
    rig = FakeRig()
    eng = Engine(rig, progress=False, interactive=False, park={"spring": 0.0})

    def plan():
        yield Home(("spring",))
        yield Move("spring", 30.0, 10.0)
        yield Wait(50.0)

    _fire_when(rig, _past_12_mm, eng.handle_sigint)
    with pytest.raises(RunAborted) as ei:
        eng.run(plan(), name="p")
    assert ei.value.exit_code == 130 and "abort" in rig.stops
    assert [e["kind"] for e in eng.events][-1] == "run_aborted"


def test_a_second_ctrl_c_leaves_the_pause_prompt_at_once(monkeypatch):
    """At the interactive pause prompt, the second SIGINT raises out of input() (no Enter needed)."""
    rig = FakeRig()
    eng = Engine(rig, progress=False, interactive=True, park={"spring": 0.0})
    prompts = []

    def fake_input(text):  # the second Ctrl-C arrives while input() blocks
        prompts.append(text)
        eng.handle_sigint()
        raise AssertionError("input() was not left by the second Ctrl-C")

    monkeypatch.setattr("builtins.input", fake_input)

    def plan():
        yield Home(("spring",))
        yield Move("spring", 30.0, 10.0)
        yield Wait(5.0)

    _fire_when(rig, _past_12_mm, eng.handle_sigint)
    with pytest.raises(RunAborted, match="Ctrl-C at the prompt"):
        eng.run(plan(), name="p")
    assert prompts and prompts[0].startswith("paused")
    assert rig.actuators["spring"].state.position_mm == pytest.approx(0.0)   # parked


def test_sigterm_aborts_without_park_and_exits_143(monkeypatch):
    rig = FakeRig()
    eng = Engine(rig, progress=False, interactive=True, park={"spring": 0.0})
    monkeypatch.setattr("builtins.input", lambda text: eng.handle_sigterm() or "")

    def plan():
        yield Home(("spring",))
        yield Move("spring", 30.0, 10.0)
        yield Prompt("hang the weight")     # SIGTERM while the operator prompt waits

    rig.sim = None
    with pytest.raises(RunTerminated) as ei:
        eng.run(plan(), name="p")
    assert ei.value.exit_code == 143 and "abort" in rig.stops
    assert rig.actuators["spring"].state.position_mm == pytest.approx(30.0, abs=0.1)  # not parked


# --------------------------------------------------------------------------- real signals
def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT)
    return env


def _start(args, **kw):
    return subprocess.Popen([sys.executable, "-m", "bench.cli", *args], cwd=ROOT, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


class _Lines:
    """Collect a pipe's lines in a thread (so the child never blocks on a full pipe)."""

    def __init__(self, stream):
        self.lines: list[str] = []
        self._t = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._t.start()

    def _read(self, stream):
        for line in stream:
            self.lines.append(line)

    def wait_for(self, text, timeout_s):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if any(text in ln for ln in self.lines):
                return True
            time.sleep(0.05)
        return False

    @property
    def text(self):
        return "".join(self.lines)


def _wait_recording(path: Path, proc, timeout_s=60.0, size=30_000):
    """Until the run's log grows (the engine is running), or fail."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if path.exists() and path.stat().st_size > size:
            return
        if proc.poll() is not None:
            pytest.fail(f"bench exited early ({proc.returncode})")
        time.sleep(0.05)
    pytest.fail(f"{path} did not grow within {timeout_s} s")


def _finish(proc, timeout_s):
    try:
        return proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        pytest.fail(f"bench did not exit within {timeout_s} s of the signal")


def _aborted_log(path: Path):
    """The log of an aborted run: complete, ends with run_aborted after the STOP was confirmed, the
    last state of every actuator after the abort's STOP says at rest."""
    log = open_log(path)
    assert log.complete, log.problem
    kinds = [m.data["kind"] for m in log.messages("/events")]
    assert kinds[-1] == "run_aborted" and "run_end" not in kinds
    stops = [m.data for m in log.messages("/commands") if m.data["command"] == "STOP"]
    abort = [s for s in stops if s.get("reason") == "abort"]
    assert abort
    final = [m.data for m in log.messages("/events")
             if m.data["kind"] in ("stop_confirmed", "stop_escalated")]
    assert final and final[-1]["confirmed"] is True
    last: dict[str, dict] = {}
    for m in log.messages():
        if m.topic.startswith("/actuators/") and m.topic.endswith("/state"):
            last[m.topic] = m.data
    assert last and all(not s["moving"] for s in last.values()), last
    assert all(s["t_s"] > abort[0]["t_s"] for s in last.values())
    return kinds


RUN = ["run", "spring-calibration", "--sim"]


def _catalogued(cat: Path) -> dict[str, dict]:
    """log path → catalogue record."""
    from bench.campaigns.catalog import Catalog

    with Catalog(cat) as c:
        return {r["log_path"]: r for r in c.query()}


def test_sigterm_stops_closes_the_log_and_exits_143(tmp_path):
    out, cat = tmp_path / "o", tmp_path / "cat.sqlite"
    proc = _start([*RUN, "--out", str(out), "--catalog", str(cat)], stdin=subprocess.DEVNULL)
    err = _Lines(proc.stderr)
    _wait_recording(out / "spring-calibration.mcap", proc)
    proc.send_signal(signal.SIGTERM)
    assert _finish(proc, 30) == 143, err.text[-2000:]
    assert "SIGTERM" in err.text
    _aborted_log(out / "spring-calibration.mcap")
    (run,) = _catalogued(cat).values()            # the aborted run is catalogued, with its outcome
    assert run["log_path"] == str((out / "spring-calibration.mcap").resolve())
    assert run["outcome"] == "aborted" and "SIGTERM" in run["outcome_detail"] and run["verdict"] is None


def test_more_sigterms_during_the_shutdown_still_exit_143_with_the_log_closed(tmp_path):
    """SIGTERM, then one every 5 ms until the process is gone: the clean-up (STOP confirmed, log
    closed) goes on and the exit is 143 — never death by the signal (status -15)."""
    proc = _start([*RUN, "--out", str(tmp_path)], stdin=subprocess.DEVNULL)
    err = _Lines(proc.stderr)
    _wait_recording(tmp_path / "spring-calibration.mcap", proc)
    proc.send_signal(signal.SIGTERM)
    end = time.monotonic() + 30
    while proc.poll() is None and time.monotonic() < end:
        time.sleep(0.005)
        try:
            proc.send_signal(signal.SIGTERM)
        except ProcessLookupError:
            break
    assert _finish(proc, 5) == 143, err.text[-2000:]
    kinds = _aborted_log(tmp_path / "spring-calibration.mcap")
    assert "stop_confirmed" in kinds or "stop_escalated" in kinds


def test_sigint_without_a_terminal_aborts_cleanly(tmp_path):
    proc = _start([*RUN, "--out", str(tmp_path)], stdin=subprocess.DEVNULL)
    err = _Lines(proc.stderr)
    _wait_recording(tmp_path / "spring-calibration.mcap", proc)
    proc.send_signal(signal.SIGINT)
    assert _finish(proc, 30) == 130, err.text[-2000:]
    assert "without a terminal" in err.text
    _aborted_log(tmp_path / "spring-calibration.mcap")


def test_second_ctrl_c_at_the_pause_prompt_aborts_at_once(tmp_path):
    """On a terminal: Ctrl-C pauses (prompt waits for Enter), the second Ctrl-C parks, closes the
    log and exits 130 without Enter."""
    master, slave = pty.openpty()
    try:
        proc = _start([*RUN, "--out", str(tmp_path)], stdin=slave)
        err = _Lines(proc.stderr)
        _wait_recording(tmp_path / "spring-calibration.mcap", proc)
        proc.send_signal(signal.SIGINT)
        assert err.wait_for("motion stopped", 30), err.text[-2000:]
        time.sleep(0.3)                         # in input() now, waiting for Enter
        assert proc.poll() is None
        proc.send_signal(signal.SIGINT)
        assert _finish(proc, 30) == 130, err.text[-2000:]
    finally:
        os.close(master)
        os.close(slave)
    kinds = _aborted_log(tmp_path / "spring-calibration.mcap")
    assert "paused" in kinds and "resumed" not in kinds


def _processes_mentioning(text: str) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if text in (d / "cmdline").read_bytes().decode(errors="replace"):
                    out.append(int(d.name))
            except OSError:
                pass
    return out


def test_ctrl_c_during_the_demo_stops_every_worker(tmp_path):
    out, cat = tmp_path / "demo", tmp_path / "cat.sqlite"
    proc = _start(["demo", "--out", str(out), "--jobs", "2", "--catalog", str(cat)], stdin=subprocess.DEVNULL)
    err = _Lines(proc.stderr)
    end = time.monotonic() + 120
    while time.monotonic() < end and not any(p.stat().st_size > 30_000 for p in out.glob("*.mcap")):
        assert proc.poll() is None, err.text[-2000:]
        time.sleep(0.1)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)             # to the parent only (as `kill -INT`)
    assert _finish(proc, 45) == 130, err.text[-2000:]
    assert time.monotonic() - t0 < 45
    # every worker stopped on the SIGINT: none started another experiment or had to be terminated
    assert "SIGTERM" not in err.text and "Traceback" not in err.text, err.text[-2000:]
    time.sleep(0.5)
    assert _processes_mentioning(str(out)) == []      # no worker runs on
    logs = list(out.glob("*.mcap"))
    assert logs
    for p in logs:                                    # finished or aborted: every log readable
        assert open_log(p).complete
    runs = _catalogued(cat)                           # and catalogued with its outcome
    assert set(runs) == {str(p.resolve()) for p in logs}, (runs, logs)
    assert {r["outcome"] for r in runs.values()} <= {"complete", "aborted"}
    assert any(r["outcome"] == "aborted" for r in runs.values())
    assert not (out / "report.md").exists()


def test_ctrl_c_during_a_sweep_stops_every_worker_and_catalogues_every_log(tmp_path):
    """The local pool of `bench sweep`: the running points abort (logs closed, catalogued as aborted),
    no worker starts the point queued to it after the Ctrl-C, none has to be terminated."""
    out, cat = tmp_path / "sw", tmp_path / "cat.sqlite"
    proc = _start(["sweep", "friction", "--sim", "--param", "cycles=1:4:4", "--jobs", "2", "--no-progress",
                   "--out", str(out), "--catalog", str(cat)], stdin=subprocess.DEVNULL)
    err = _Lines(proc.stderr)
    end = time.monotonic() + 120
    while time.monotonic() < end and not any(p.stat().st_size > 30_000 for p in out.rglob("*.mcap")):
        assert proc.poll() is None, err.text[-2000:]
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    assert _finish(proc, 45) == 130, err.text[-2000:]
    assert "SIGTERM" not in err.text and "Traceback" not in err.text, err.text[-2000:]
    time.sleep(0.5)
    assert _processes_mentioning(str(out)) == []
    logs = sorted(out.rglob("*.mcap"))
    assert logs and all(open_log(p).complete for p in logs)
    runs = _catalogued(cat)
    assert set(runs) == {str(p.resolve()) for p in logs}, (runs, logs)
    assert any(r["outcome"] == "aborted" for r in runs.values())


# --------------------------------------------------------------------------- the log's opening and closing
def test_a_signal_while_the_log_opens_or_closes_waits_for_it_to_be_whole():
    from bench.termination import signals_deferred

    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        done = []
        with pytest.raises(KeyboardInterrupt):
            with signals_deferred():
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.01)   # the handler would run here (a real wait for the kernel's delivery)
                done.append("closed")
        assert done == ["closed"]
    finally:
        signal.signal(signal.SIGINT, old)


def test_ctrl_c_during_the_recorders_close_leaves_a_complete_log(tmp_path):
    """A second Ctrl-C that lands while the run closes its log (a demo worker's race: the log was left
    incomplete): the close finishes, then the interrupt goes on."""
    from bench.record import Recorder
    from bench.running.runner import run_experiment

    class Interrupted(Recorder):
        def close(self):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.01)
            super().close()

    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            run_experiment("spring-calibration", rig=FakeRig(), out_dir=tmp_path, progress=False,
                           overrides={"points": 3, "settle_s": 0.1, "capture_s": 0.1},
                           recorder_factory=lambda p, md, at: Interrupted(p, metadata=md, attachments=at))
    finally:
        signal.signal(signal.SIGINT, old)
    log = open_log(tmp_path / "spring-calibration.mcap")
    assert log.complete


def test_ctrl_c_after_the_log_opens_and_before_the_engine_starts_is_an_aborted_run(tmp_path, monkeypatch):
    """The window between the recorder's start and the engine's run_start event (a demo worker's race:
    its log said "unfinished", as if the process had died): the log records the abort."""
    import bench.running.runner as runner
    from bench.record.outcome import run_outcome

    def interrupted(*a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "Engine", interrupted)
    with pytest.raises(KeyboardInterrupt):
        runner.run_experiment("spring-calibration", rig=FakeRig(), out_dir=tmp_path, progress=False,
                              overrides={"points": 3, "settle_s": 0.1, "capture_s": 0.1})
    log = open_log(tmp_path / "spring-calibration.mcap")
    assert log.complete
    outcome = run_outcome(log)
    assert (outcome.word, outcome.detail) == ("aborted", "by the operator after 0 step(s)")
