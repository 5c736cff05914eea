"""On hardware the operator's steps go to the config's [operator] channel when there is one (the
served bench answers them: tests/sitl); a homing waits for the drive to take the HOME."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fakerig import FakeRig  # noqa: E402

from bench.record import Recorder, open_log  # noqa: E402
from bench.running.actions import HangWeight  # noqa: E402
from bench.running.engine import Engine  # noqa: E402
from bench.running.events import record_rig  # noqa: E402
from bench.running.plan import Home, Mount, Prompt  # noqa: E402
from common.errors import ConfigError, SafetyFault  # noqa: E402
from drivers.config import parse_config  # noqa: E402
from drivers.operator import OperatorChannel, OperatorError  # noqa: E402


class FakeChannel(OperatorChannel):
    """The channel's client with its requests recorded instead of sent."""

    def __init__(self, fail: bool = False):
        super().__init__(parse_config({"operator": {"channel": "127.0.0.1:9"}}).operator)
        self.calls: list[tuple] = []
        self.fail = fail

    def _request(self, message):
        if self.fail:
            raise OperatorError("operator channel 127.0.0.1:9: cannot reach it")
        self.calls.append(tuple(message.values()))


def _plan():
    yield Mount("spring")
    yield Prompt(HangWeight(0.5))
    yield Prompt("check the cable")


def test_a_scripted_hardware_run_has_its_operator_steps_done_by_the_channel(tmp_path):
    rig = FakeRig(sim=False)
    rig.operator = FakeChannel()
    with Recorder(tmp_path / "op.mcap", flush_thread=False) as rec:
        record_rig(rig, rec)
        Engine(rig, progress=False, interactive=False).run(_plan())
    hang = "hang the 0.5 kg weight on the cable"
    assert rig.operator.calls == [("mount", "spring"),
                                  ("operator", "hang_weight", {"mass_kg": 0.5}, hang),
                                  ("operator", None, {}, "check the cable")]
    log = open_log(tmp_path / "op.mcap")
    events = [m.data for m in log.messages("/events")]
    log.close()
    prompts = [e for e in events if e.get("kind") == "prompt"]
    assert [p["message"] for p in prompts] == ["mount the 'spring' fixture", hang, "check the cable"]
    assert all(p["automated"] and p["channel"] == "127.0.0.1:9" for p in prompts)


def test_on_a_terminal_the_step_is_asked_then_done_by_the_channel(monkeypatch):
    rig = FakeRig(sim=False)
    rig.operator = FakeChannel()
    asked = []
    monkeypatch.setattr("builtins.input", lambda text: asked.append(text) or "")
    Engine(rig, progress=False, interactive=True).run(_plan())
    assert len(asked) == 3 and "then done by the operator channel 127.0.0.1:9" in asked[1]
    assert [c[0] for c in rig.operator.calls] == ["mount", "operator", "operator"]


def test_without_a_channel_or_a_terminal_the_step_is_refused_and_a_failing_channel_stops_the_run():
    with pytest.raises(ConfigError, match=r"\[operator\] channel"):
        Engine(FakeRig(sim=False), progress=False, interactive=False).run(_plan())
    rig = FakeRig(sim=False)
    rig.operator = FakeChannel(fail=True)
    with pytest.raises(SafetyFault, match="cannot reach it") as exc:
        Engine(rig, progress=False, interactive=False).run(_plan())
    assert exc.value.kind == "operator"
    assert rig.stops  # motion stopped first


def test_homing_waits_for_the_drive_to_take_the_home():
    """A drive homed by an earlier run still says homed until it takes the HOME (which clears it): the
    homing must not end on that old status."""
    rig = FakeRig(sim=False)
    rig.operator = FakeChannel()
    act = rig.actuators["spring"]
    act.state.homed = True                     # from an earlier run
    original = act.home

    def slow_home():                           # the drive takes the command 0.2 s later
        def take(r):
            if r.clock.now() >= t_taken:
                act.state.homed = False
                original()
                rig.on_wait = None
        t_taken = rig.clock.now() + 0.2
        act.commands.append(("home", {}))
        rig.on_wait = take

    act.home = slow_home
    done = []

    def plan():
        yield Home(("spring",))
        done.append((act.state.homed, act.state.position_mm))

    Engine(rig, progress=False, interactive=False).run(plan())
    assert done == [(True, 0.0)]               # homed at the switch, not the old "homed" at 37 mm
