"""The engine, preflight, parameters and scores, against a fake rig (tests/bench/fakerig.py)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fakerig import FakeRig  # noqa: E402

from bench import experiments  # noqa: E402
from bench.analysis.replaying import replay_log  # noqa: E402
from bench.analysis.score import Limit, Scores, combine  # noqa: E402
from bench.record import Recorder, open_log  # noqa: E402
from bench.running.actions import HangLoad  # noqa: E402
from bench.running.engine import Engine  # noqa: E402
from bench.running.events import record_rig  # noqa: E402
from bench.running.plan import Capture, Checkpoint, Home, Mark, Move, Prompt, Wait  # noqa: E402
from bench.running.preflight import preflight  # noqa: E402
from bench.running.rig_info import rig_info  # noqa: E402
from bench.running.runner import run_experiment  # noqa: E402
from common.errors import (  # noqa: E402
    ConfigError,
    LimitError,
    RunAborted,  # noqa: E402
    SafetyFault,
)

SHORT = {"points": 5, "settle_s": 0.1, "capture_s": 0.1}


def _commands(rig):
    return [c for a in rig.actuators.values() for c in a.commands]


def test_spring_calibration_end_to_end_and_replay(tmp_path):
    rig = FakeRig(spring_k_n_per_m=51.3, preload_n=0.4)
    out = run_experiment("spring-calibration", rig=rig, out_dir=tmp_path, overrides=SHORT, progress=False)
    s = out.scores
    assert s.get("k_s").value == pytest.approx(51.3, rel=1e-6)
    # the model says 43.8 N/m: 17 % off → fails the ±5 %/±10 % limit; truth check passes
    assert s.get("k_s_vs_model").verdict == "fail" and s.verdict == "fail"
    assert s.get("k_s_vs_truth").verdict == "pass"
    log = open_log(out.log_path)
    assert log.complete
    md = log.metadata
    assert md["experiment"]["params"]["points"] == 5
    assert md["truth"]["plant"]["spring_k_n_per_m"] == 51.3
    assert "gccr" in md["model_params"] and "software" in md
    kinds = [m.data["kind"] for m in log.messages("/events")]
    assert kinds[0] == "run_start" and kinds[-1] == "run_end"
    assert rig.sim.mounted == ["spring"]
    # replay from the log alone reproduces the live scores exactly (but generated_at)
    live = json.loads(out.scores_path.read_text())
    rep = replay_log(out.log_path, tmp_path / "replay")
    again = json.loads(Path(rep["path"]).read_text())
    live.pop("generated_at")
    again.pop("generated_at")
    assert live == again


def test_replay_with_other_model_params_rescores(tmp_path):
    rig = FakeRig(spring_k_n_per_m=51.3)
    out = run_experiment("spring-calibration", rig=rig, out_dir=tmp_path, overrides=SHORT, progress=False)
    rep = replay_log(out.log_path, tmp_path / "r", {"gccr": {"spring_k_n_per_m": 51.0}})
    assert rep["scores"]["verdict"] == "pass"
    with pytest.raises(ConfigError, match="no key 'nope'"):
        replay_log(out.log_path, tmp_path / "r", {"gccr": {"nope": 1.0}})


def test_dry_run_lists_checks_and_moves_nothing(tmp_path):
    rig = FakeRig()
    lines = []
    out = run_experiment("spring-calibration", rig=rig, out_dir=tmp_path, overrides=SHORT, dry_run=True,
                         print_fn=lines.append)
    text = "\n".join(lines)
    assert "Move spring → 60.000 mm @ 5 mm/s" in text and "limits OK" in text
    pf = out.preflight
    # 5 points × 2 branches, each: move + wait + capture
    assert sum(1 for p in pf.steps if isinstance(p.step, Capture)) == 10
    # homing from 37 mm at 10 mm/s + moves at 5 mm/s + waits + captures
    assert pf.duration_s > 10 * 0.2 + 2 * 55 / 5
    assert _commands(rig) == [] and not list(tmp_path.glob("*.mcap"))


def test_limit_violation_stops_before_motion(tmp_path):
    rig = FakeRig()
    with pytest.raises(LimitError, match=r"outside its travel 0…100 mm"):
        run_experiment("spring-calibration", rig=rig, out_dir=tmp_path,
                       overrides={**SHORT, "extension_max_mm": 150.0}, progress=False)
    with pytest.raises(LimitError, match="speed limit"):
        run_experiment("spring-calibration", rig=rig, out_dir=tmp_path,
                       overrides={**SHORT, "speed_mm_s": 50.0}, progress=False)
    assert _commands(rig) == [] and not list(tmp_path.glob("*.mcap"))


def test_missing_device_stops_before_motion(tmp_path):
    rig = FakeRig()
    del rig.loadcells["spring_cell"]
    with pytest.raises(ConfigError, match="load cell 'spring_cell'"):
        run_experiment("spring-calibration", rig=rig, out_dir=tmp_path, overrides=SHORT, progress=False)
    assert _commands(rig) == []


def test_user_errors_are_clear():
    with pytest.raises(ConfigError, match="unknown experiment 'nope'.*friction"):
        experiments.get("nope")
    exp = experiments.get("spring-calibration")
    with pytest.raises(ConfigError, match="unknown parameter 'pointz'"):
        exp.resolve(["pointz=3"])
    with pytest.raises(ConfigError, match="points: expected an integer"):
        exp.resolve(["points=3.5"])
    with pytest.raises(ConfigError, match="expected a number"):
        exp.resolve(["speed_mm_s=fast"])
    with pytest.raises(ConfigError, match="key=value"):
        exp.resolve(["points"])
    with pytest.raises(ConfigError, match="extension_min_mm < extension_max_mm"):
        exp.resolve(["extension_min_mm=70"])
    with pytest.raises(ConfigError, match="model: must be one of 'paper', 'exact'"):
        experiments.get("shape-vs-length").resolve(["model=fancy"])
    assert experiments.get("shape-vs-length").resolve(["lengths_m=0.2,0.35"])["lengths_m"] == [0.2, 0.35]
    p = exp.resolve(["speed_mm_s=4", "points=6"])
    assert p["speed_mm_s"] == 4.0 and isinstance(p["speed_mm_s"], float) and p["points"] == 6


def test_cli_user_errors_exit_nonzero(capsys):
    from bench.cli import main

    assert main(["run", "no-such-experiment", "--sim"]) == 2
    assert "unknown experiment" in capsys.readouterr().err
    assert main(["run", "spring-calibration", "--param", "points=x", "--sim"]) == 2
    assert "expected an integer" in capsys.readouterr().err


def _plan_with_checkpoints():
    yield Home(("spring",))
    for i in range(4):
        yield Move("spring", 10.0 * (i + 1), 10.0)
        yield Capture(("loadcell.spring_cell",), 0.1, 50.0, label="c", tags={"i": i})
        yield Checkpoint(f"c{i}")
    yield Mark("done")


def _engine(rig, tmp_path, **kw):
    rec = Recorder(tmp_path / "run.mcap", metadata={"experiment": {"name": "x"}}, flush_thread=False)
    record_rig(rig, rec)
    return Engine(rig, progress=False, **kw), rec


def test_sigint_pauses_at_the_next_step_then_resumes(tmp_path):
    rig = FakeRig()
    seen = {}

    def handler(engine):
        seen["moving"] = [a.state.moving for a in rig.actuators.values()]
        seen["step"] = engine.step_index
        return "resume"

    eng, rec = _engine(rig, tmp_path, pause_handler=handler)
    fired = []

    def hook(r):
        s = r.actuators["spring"].state
        if s.homed and s.position_mm > 15 and not fired:
            fired.append(r.clock.now())
            eng.handle_sigint()  # as if Ctrl-C was pressed during the second move

    rig.on_wait = hook
    res = eng.run(_plan_with_checkpoints(), name="x")
    rec.close()
    kinds = [e["kind"] for e in eng.events]
    assert kinds.count("paused") == 1 and kinds.count("resumed") == 1 and kinds[-1] == "run_end"
    # paused before the step after the second move (not at the next checkpoint), motion stopped
    assert seen["moving"] == [False, False]
    paused = next(e for e in eng.events if e["kind"] == "paused")
    assert paused["step"] == seen["step"] == 5 and paused["before"].startswith("Capture loadcell.spring")
    assert "pause" in rig.stops
    assert res.steps_done == 1 + 4 * 3 + 1
    assert open_log(tmp_path / "run.mcap").complete


def test_second_sigint_aborts_safely(tmp_path):
    rig = FakeRig()
    eng, rec = _engine(rig, tmp_path, park={"spring": 0.0})
    calls = []

    def hook(r):
        s = r.actuators["spring"].state
        if s.homed and s.position_mm > 15 and len(calls) < 2:
            calls.append(1)
            eng.handle_sigint()

    rig.on_wait = hook
    with pytest.raises(RunAborted):
        eng.run(_plan_with_checkpoints(), name="x")
    rec.close()
    assert "abort" in rig.stops
    assert rig.actuators["spring"].state.position_mm == pytest.approx(0.0)  # parked
    log = open_log(tmp_path / "run.mcap")
    assert log.complete
    kinds = [m.data["kind"] for m in log.messages("/events")]
    assert kinds[-1] == "run_aborted" and "run_end" not in kinds


def test_rig_fault_stops_records_and_reraises(tmp_path):
    rig = FakeRig()
    rig.fault_at = rig.clock.now() + 3.0
    eng, rec = _engine(rig, tmp_path)
    with pytest.raises(SafetyFault, match=r"faulted at step \d+: load cell spring_cell overload") as exc:
        eng.run(_plan_with_checkpoints(), name="x")
    rec.close()
    assert exc.value.kind == "overload" and exc.value.exit_code == 3
    log = open_log(tmp_path / "run.mcap")
    assert [m.data["kind"] for m in log.messages("/faults")] == ["overload"]
    ev = [m.data for m in log.messages("/events")]
    assert ev[-1]["kind"] == "run_faulted" and ev[-1]["fault_kind"] == "overload"
    assert rig.stops and all(not a.state.moving for a in rig.actuators.values())


def test_faulted_run_is_not_scored(tmp_path):
    rig = FakeRig()
    rig.fault_at = rig.clock.now() + 8.0
    with pytest.raises(SafetyFault):
        run_experiment("spring-calibration", rig=rig, out_dir=tmp_path, overrides=SHORT, progress=False)
    assert (tmp_path / "spring-calibration.mcap").exists()
    assert not (tmp_path / "spring-calibration.scores.json").exists()


def test_prompts_on_hardware_need_an_operator(tmp_path):
    rig = FakeRig(sim=False)

    def plan():
        yield Prompt(HangLoad(0.1))
        yield Wait(0.1)

    eng, rec = _engine(rig, tmp_path, interactive=False)
    with pytest.raises(ConfigError, match="'hang a total of 0.1 N on the robot tip' needs a person"):
        eng.run(plan(), name="x")
    rec.close()
    # in simulation the same prompt is automated
    rig2 = FakeRig()
    eng2, rec2 = _engine(rig2, tmp_path / "b", interactive=False)
    eng2.run(plan(), name="x")
    rec2.close()
    assert rig2.sim.actions == [("hang_load", {"load_n": 0.1})]


def test_capture_returns_samples_to_the_plan(tmp_path):
    rig = FakeRig(spring_k_n_per_m=40.0, preload_n=0.0)
    got = []

    def plan():
        yield Home(("spring",))
        yield Move("spring", 50.0, 10.0)
        r = yield Capture(("loadcell.spring_cell", "actuator.spring.position_mm"), 0.2, 100.0)
        got.append(r)

    eng, rec = _engine(rig, tmp_path)
    eng.run(plan(), name="x")
    rec.close()
    r = got[0]
    assert len(r.t_s) == 20 and np.all(np.diff(r.t_s) > 0)
    assert r.mean("loadcell.spring_cell") == pytest.approx(40.0 * 0.05, abs=1e-9)
    assert r.mean("actuator.spring.position_mm") == pytest.approx(50.0)


def test_preflight_flags_unknown_signal_and_fixture():
    from bench.running.plan import Mount

    rig = FakeRig()
    info = rig_info(rig)

    def plan():
        yield Capture(("loadcell.nope", "bogus"), 0.1)
        yield Mount("trampoline")
        yield Move("rod_1", 10.0, expected_loads_n={"tension": 1.0})

    pf = preflight(plan(), info)
    assert "load cell 'nope'" in pf.missing
    assert any("unknown signal 'bogus'" in v for v in pf.violations)
    assert any("unknown fixture 'trampoline'" in v for v in pf.violations)
    assert pf.steps[-1].duration_s == pytest.approx(abs(10.0 - 37.0) / 20.0)


def test_limits_and_verdicts():
    lim = Limit.at_most(6.0, 8.0)
    assert [lim.verdict(v) for v in (5.9, 6.0, 7.0, 8.5, float("nan"))] == [
        "pass", "pass", "marginal", "fail", "fail"]
    w = Limit.within(43.8, 2.19, 4.38)
    assert w.verdict(43.8) == "pass" and w.verdict(40.0) == "marginal" and w.verdict(39.0) == "fail"
    assert Limit.at_least(0.999, 0.99).verdict(0.995) == "marginal"
    assert combine(["pass", "info", "marginal"]) == "marginal" and combine(["info"]) == "pass"
    s = Scores("x")
    s.add("a", 1.0, "mm", Limit.at_most(2.0))
    s.add("b", float("nan"), "mm")
    d = s.as_dict("2026-01-01T00:00:00Z")
    assert list(d) == ["experiment", "generated_at", "verdict", "measurements", "fits", "truth"]
    assert d["measurements"][1]["value"] is None and d["verdict"] == "pass"
    assert {"name", "value", "unit", "limit", "verdict"} <= set(d["measurements"][0])
    with pytest.raises(ValueError, match="twice"):
        s.add("a", 2.0, "mm")


def test_hardware_plan_with_operator_steps_needs_a_terminal(tmp_path):
    from fakerig import FakeActuator

    rig = FakeRig(sim=False)
    rig.actuators["friction"] = FakeActuator(rig, "friction", (0.0, 100.0), 5.0)
    with pytest.raises(ConfigError, match=r"operator step\(s\) \(e.g. 'hang the 0.2 kg weight"):
        run_experiment("friction", rig=rig, out_dir=tmp_path, interactive=False, progress=False,
                       overrides={"heights_m": [0.09], "cycles": 1})
    assert _commands(rig) == [] and not list(tmp_path.iterdir())


def test_wait_settle_waits_for_a_quiet_signal(tmp_path):
    from bench.running.plan import WaitSettle

    rig = FakeRig(spring_k_n_per_m=40.0, preload_n=0.0)

    def plan():
        yield Home(("spring",))
        yield Move("spring", 80.0, 10.0, wait=False)
        yield WaitSettle("loadcell.spring_cell", tolerance=1e-6, window_s=0.3, timeout_s=20.0)
        yield WaitSettle("actuator.spring.position_mm", tolerance=1e-9, window_s=0.2, timeout_s=0.5)

    eng, rec = _engine(rig, tmp_path)
    t0 = rig.clock.now()
    eng.run(plan(), name="x")
    rec.close()
    ev = [e for e in eng.events if e["kind"] in ("settled", "settle_timeout")]
    assert [e["kind"] for e in ev] == ["settled", "settled"]
    assert ev[0]["value"] == pytest.approx(40.0 * 0.08)  # settled only once the move had ended
    assert rig.clock.now() - t0 >= 80.0 / 10.0


def test_a_full_disk_stops_the_motion_on_the_failure_itself(tmp_path):
    """The recorder's failure (ENOSPC) stops every actuator from its on_error callback in the same
    tick, the run faults with a message that does not claim the STOP is in the log, and the
    recorder's message says how much is kept at least."""
    import io

    from bench.running.plan import Wait
    from drivers.sim.bench import open_sim_rig
    from tests.sim.conftest import LinearSpringPlant, small_config

    rig = open_sim_rig(small_config(), seed=0)
    rig.sim.mount(LinearSpringPlant())
    commands = []
    rig.subscribe(lambda ev: commands.append(ev.payload) if ev.kind == "command" else None)
    rec = Recorder(tmp_path / "full.mcap", flush_thread=False)
    record_rig(rig, rec)   # the recorder and the safety subscriber that acts on its failure
    failed_at = []   # when the disk first refused bytes (the recorder's buffered data hits it late)

    class Full(io.RawIOBase):
        def write(self, b):
            failed_at.append(rig.clock.now())
            raise OSError(28, "No space left on device")

        def tell(self):
            return 0

        def flush(self):
            failed_at.append(rig.clock.now())
            raise OSError(28, "No space left on device")

    def plan():
        yield Home(("a1",))
        yield Move("a1", 90.0, 10.0, wait=False)
        rec._stream.flush()
        rec._stream = Full()
        rec._writer._Writer__stream = rec._stream
        yield Wait(5.0)

    eng = Engine(rig, progress=False, interactive=False)
    try:
        with pytest.raises(SafetyFault) as ei:
            eng.run(plan(), name="full")
        stops = [c for c in commands if c["command"] == "STOP" and c["t_s"] >= failed_at[0]]
        assert stops and stops[0]["t_s"] - failed_at[0] <= 1e-9       # at the failure, not a poll later
        assert "recording failed" in stops[0]["reason"] or "recorder" in stops[0]["reason"]
        msg = str(ei.value)
        assert ei.value.kind == "recorder" and "No space left" in msg
        assert "not in the log" in msg and "the log is kept" not in msg
        assert "at least the" in str(rec.error) and "flushed before the failure" in str(rec.error)
        assert ei.value.t_s == pytest.approx(stops[0]["t_s"])
        drive = rig.sim.bench.fw.actuators["a1"]
        assert drive.v_mm_s == 0.0 and drive.motor_mm < 10.0
    finally:
        rec.close()
        rig.close()


def test_a_new_step_type_describes_checks_and_runs_through_the_registry():
    """The docs/contracts.md "Steps" example: a step type in a test module, registered for one
    engine; the preflight uses its check (duration, violations) and the listing its describe."""
    from dataclasses import dataclass

    from bench.running.plan import Step
    from bench.running.steps import STEP_HANDLERS, register_step

    @dataclass(frozen=True)
    class Dwell(Step):
        duration_s: float

        def describe(self) -> str:
            return f"Dwell {self.duration_s:g} s"

        def check(self, ctx) -> float:
            if not self.duration_s >= 0:
                ctx.violation(f"Dwell of {self.duration_s} s")
            return max(0.0, self.duration_s)

    def run_dwell(engine, step):
        engine.rig.stop_all("dwell")
        engine.wait(step.duration_s)
        return "dwelt"

    def plan():
        yield Home(("spring",))
        got = yield Dwell(1.5)
        yield Mark("after", got=got)

    rig = FakeRig()
    info = rig_info(rig)
    pf = preflight(plan(), info)
    assert [p.describe() for p in pf.steps][1] == "Dwell 1.5 s" and pf.steps[1].duration_s == 1.5
    assert preflight(iter_one(Dwell(-1.0)), info).violations == ["step 0: Dwell of -1.0 s"]
    eng = Engine(rig, progress=False, interactive=False)
    with pytest.raises(ConfigError, match="no engine handler for step type Dwell"):
        eng.run(plan(), name="d", checked=pf)              # refused before anything moves
    assert _commands(rig) == []
    eng = Engine(rig, progress=False, interactive=False)
    eng.register_step(Dwell, run_dwell)                    # this engine only
    t0 = rig.clock.now()
    eng.run(plan(), name="d", checked=preflight(plan(), info))
    assert "dwell" in rig.stops and rig.clock.now() - t0 >= 1.5
    assert [e for e in eng.events if e["kind"] == "after"][0]["got"] == "dwelt"
    assert Dwell not in STEP_HANDLERS
    register_step(Dwell)(run_dwell)                        # every engine from now on
    try:
        assert Engine(rig, progress=False).handler_for(Dwell) is run_dwell
    finally:
        del STEP_HANDLERS[Dwell]


def iter_one(step):
    yield step
