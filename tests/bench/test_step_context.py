"""A third-party step type through the public StepContext (docs/contracts.md "Steps"), and the
built-in handlers using nothing but that context."""

from __future__ import annotations

import ast
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fakerig import FakeRig  # noqa: E402

from bench.record import Recorder, open_log  # noqa: E402
from bench.running.engine import Engine  # noqa: E402
from bench.running.events import record_rig  # noqa: E402
from bench.running.plan import Home, Mark, Move, Step  # noqa: E402
from bench.running.preflight import preflight  # noqa: E402
from bench.running.rig_info import rig_info  # noqa: E402
from bench.running.steps import STEP_HANDLERS, StepContext, register_step  # noqa: E402
from common.errors import RunAborted, SafetyFault  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class Sweep(Step):
    """A lab's own step: move `actuator` to `to_mm` without waiting, sample its load cell until the
    move has ended, and send the peak force back into the plan."""

    actuator: str
    to_mm: float
    sensor: str

    def describe(self) -> str:
        return f"Sweep {self.actuator} → {self.to_mm:g} mm reading {self.sensor}"

    def check(self, ctx) -> float:
        ctx.need_sensor(self.sensor)
        return ctx.check_move(Move(self.actuator, self.to_mm))

    def placeholder(self) -> float:
        return 0.0


def run_sweep(ctx: StepContext, step: Sweep) -> float:
    act = ctx.rig.actuators[step.actuator]
    read = ctx.reader(f"loadcell.{step.sensor}")
    act.move_to(step.to_mm, act.max_speed_mm_s)
    ctx.motion_in_flight = True
    peak = [read()]

    def done() -> bool:
        peak.append(read())
        return not act.state.moving and abs(act.state.position_mm - step.to_mm) < 1e-6

    if not ctx.wait_until(done, 30.0):
        raise SafetyFault("device", f"{step.actuator} did not reach {step.to_mm} mm", device=step.actuator,
                          t_s=ctx.now())
    ctx.motion_in_flight = False
    ctx.write("/sweep", {"actuator": step.actuator, "peak_n": max(peak), "samples": len(peak)})
    ctx.event("swept", text=f"peak {max(peak):.3f} N", peak_n=max(peak), at_step=ctx.step_index)
    return max(peak)


@pytest.fixture
def registered():
    register_step(Sweep)(run_sweep)
    try:
        yield
    finally:
        del STEP_HANDLERS[Sweep]


def _plan():
    yield Home(("spring",))
    peak = yield Sweep("spring", 60.0, "spring_cell")
    yield Mark("result", peak_n=peak)


def test_a_third_party_step_runs_through_the_public_context(registered, tmp_path):
    rig = FakeRig(spring_k_n_per_m=50.0, preload_n=0.0)
    info = rig_info(rig)
    pf = preflight(_plan(), info)
    assert [p.describe() for p in pf.steps][1] == "Sweep spring → 60 mm reading spring_cell"
    assert pf.steps[1].duration_s == pytest.approx(60.0 / 10.0)   # from the step's own check
    rec = Recorder(tmp_path / "sweep.mcap", flush_thread=False)
    record_rig(rig, rec)
    eng = Engine(rig, progress=False, interactive=False, info=info)
    eng.run(_plan(), name="sweep", checked=pf)
    rec.close()
    expected = 50.0 * 60.0 / 1000.0   # the fake spring: k (N/m) × extension from 0 mm
    (result,) = [e for e in eng.events if e["kind"] == "result"]
    assert result["peak_n"] == pytest.approx(expected, rel=1e-6)
    (swept,) = [e for e in eng.events if e["kind"] == "swept"]
    assert swept["step"] == 1 and swept["at_step"] == 1
    log = open_log(tmp_path / "sweep.mcap")
    (msg,) = list(log.messages(["/sweep"]))
    assert msg.data["peak_n"] == pytest.approx(expected, rel=1e-6) and msg.data["samples"] > 10
    assert [m.data["kind"] for m in log.messages(["/events"])][-1] == "run_end"


def test_a_third_party_step_is_stopped_by_an_abort(registered):
    """ctx.wait_until checks: an abort requested while the step waits ends the run there."""
    rig = FakeRig()
    eng = Engine(rig, progress=False, interactive=False)
    calls = []

    def abort_soon():
        calls.append(rig.clock.now())
        if len(calls) == 5:
            eng.request_abort()
        return False

    eng.register_step(Sweep, lambda ctx, step: ctx.wait_until(abort_soon, 30.0))
    t0 = rig.clock.now()
    with pytest.raises(RunAborted):
        eng.run(_plan(), name="x")
    assert len(calls) == 5 and rig.clock.now() - t0 < 10.0   # homing, then 5 polls: not the 30 s
    assert [e["kind"] for e in eng.events][-1] == "run_aborted"


def test_a_step_type_is_registered_only_as_a_step():
    with pytest.raises(TypeError, match="not a bench.running.plan.Step subclass"):
        register_step(int)  # type: ignore[arg-type]


def test_the_built_in_handlers_use_only_the_public_context():
    """Every attribute a built-in handler reads of its `ctx` is public API of StepContext (no
    reaching into the engine)."""
    public = {n for n in dir(StepContext) if not n.startswith("_")} | {"motion_in_flight"}
    used: dict[str, set[str]] = {}
    for path in sorted((ROOT / "bench" / "running" / "steps").glob("*.py")):
        if path.name in ("__init__.py", "context.py"):
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) \
                    and node.value.id == "ctx":
                used.setdefault(node.attr, set()).add(path.name)
            assert not (isinstance(node, ast.Name) and node.id in ("engine", "Engine")), path.name
    assert used, "no handler module read its context"
    assert set(used) <= public, {k: v for k, v in used.items() if k not in public}
    assert {"rig", "wait", "wait_until", "check", "event", "write", "reader"} <= set(used)
