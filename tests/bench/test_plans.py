"""Every experiment's plan against the simulated bench's config: dry run, limits, devices, durations."""

from __future__ import annotations

import re

import numpy as np
import pytest

from bench import experiments
from bench.cli import main
from bench.running.plan import CaptureImage, Home, Move, MoveMany, Prompt
from bench.running.rig_info import rig_info_from_config
from bench.running.runner import run_experiment


@pytest.fixture(scope="module")
def info():
    from drivers.config import load_sim_config

    return rig_info_from_config(load_sim_config(), sim=True)


@pytest.mark.parametrize("name", experiments.names())
@pytest.mark.parametrize("demo", [False, True])
def test_every_plan_passes_preflight(name, demo, tmp_path):
    lines = []
    out = run_experiment(name, sim=True, dry_run=True, demo=demo, out_dir=tmp_path, print_fn=lines.append)
    pf = out.preflight
    assert not pf.missing and not pf.violations
    assert lines[-1].endswith("limits OK") and len(pf.steps) > 5
    assert pf.duration_s > 1.0
    assert not list(tmp_path.iterdir())  # nothing written, nothing opened
    # every plan homes the actuators it moves before moving them
    homed, moved_first = set(), []
    for p in pf.steps:
        if isinstance(p.step, Home):
            homed |= set(p.step.actuators)
        moves = p.step.moves if isinstance(p.step, MoveMany) else [p.step] if isinstance(p.step, Move) else []
        moved_first += [m.actuator for m in moves if m.actuator not in homed]
    assert moved_first == []


def test_demo_parameters_are_shorter(info):
    for name in experiments.names():
        e = experiments.get(name)
        full = experiments.get(name).resolve()
        demo = e.resolve(demo=True)
        from bench.running.preflight import preflight

        t_full = preflight(e.plan(full, info), info).duration_s
        t_demo = preflight(e.plan(demo, info), info).duration_s
        assert t_demo <= t_full + 1e-9, name


def test_plans_use_the_right_fixture_devices(info):
    from bench.running.preflight import preflight

    expect = {
        "friction": {"actuator": {"friction"}, "tension": {"tension"}},
        "spring-calibration": {"actuator": {"spring"}, "loadcell": {"spring_cell"}},
        "cylinder-stiffness": {"actuator": {"cylinder"}, "loadcell": {"cylinder_cell"}},
        "notched-shape": {"actuator": {"notched_drive"}, "tension": {"tension"}, "camera": {"camera"}},
        "shape-vs-length": {"actuator": {"rod_1", "rod_2", "rod_3"}, "camera": {"camera"}, "imu": {"imu"}},
        "hysteresis": {"actuator": {"rod_1", "rod_2", "rod_3"}, "camera": {"camera"}, "imu": set()},
    }
    for name, used in expect.items():
        e = experiments.get(name)
        pf = preflight(e.plan(e.resolve(), info), info)
        for kind, names in used.items():
            assert pf.used[kind] == names, (name, kind)
        assert pf.used["imu"] == used.get("imu", set()), name


def test_gccr_plans_ask_for_typed_operator_actions(info):
    from bench.running.preflight import preflight

    e = experiments.get("hysteresis")
    pf = preflight(e.plan(e.resolve(), info), info)
    actions = [(p.step.action.kind, p.step.action.params()) for p in pf.steps if isinstance(p.step, Prompt)]
    loads = [dict(kw)["load_n"] for a, kw in actions if a == "hang_load"]
    # 0 → 0.5 N → 0 in 0.1 N steps, twice (with and without SAM), plus the unloads between
    assert max(loads) == pytest.approx(0.5) and loads.count(0.5) == 2
    assert [dict(kw)["engaged"] for a, kw in actions if a == "sam"] == [True, False, True]
    imgs = [p.step for p in pf.steps if isinstance(p.step, CaptureImage)]
    assert len(imgs) == 2 * 11 and all({"length_m", "sam", "load_n"} <= set(i.tags) for i in imgs)


def test_cli_dry_run_lists_setpoints(capsys):
    assert main(["run", "shape-vs-length", "--sim", "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "MoveMany rod_1 → 550.000 mm, rod_2 → 550.000 mm, rod_3 → 550.000 mm" in out
    m = re.search(r"(\d+) steps; estimated duration ([\d.]+) s", out)
    assert m and float(m.group(2)) > 27.5  # at least the 550 mm extension at 20 mm/s


def test_cli_limit_violation_before_motion(capsys, tmp_path):
    rc = main(["run", "shape-vs-length", "--sim", "--param", "lengths_m=[0.2, 0.9]", "--out", str(tmp_path)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "Move rod_1 → 700 mm is outside its travel 0…600 mm" in err and "nothing has moved" in err
    assert not list(tmp_path.iterdir())


def test_cli_missing_device_before_motion(capsys, tmp_path):
    from drivers.config import SIM_CONFIG_PATH

    text = SIM_CONFIG_PATH.read_text()
    cut = re.sub(r"\[loadcells\.spring_cell\].*?(?=\n\[)", "", text, flags=re.S)
    cfg = tmp_path / "bench.toml"
    cfg.write_text(cut)
    rc = main(["run", "spring-calibration", "--config", str(cfg), "--out", str(tmp_path / "o")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "needs device(s) the bench config" in err and "load cell 'spring_cell'" in err
    assert not (tmp_path / "o").exists()


def test_load_limit_and_geometry_errors_before_motion(capsys, tmp_path):
    args = ["--sim", "--out", str(tmp_path), "--param"]
    assert main(["run", "cylinder-stiffness", *args, "max_force_n=700"]) == 2
    assert "expected load 700 N on 'cylinder_cell' exceeds its capacity 600 N" in capsys.readouterr().err
    assert main(["run", "friction", *args, "heights_m=[0.1, 0.4]"]) == 2
    assert "do not fit the rig geometry" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def _drive_cylinder_plan(params, info, k_n_per_mm=2000.0, x_contact_mm=3.187):
    """Run the cylinder plan against a linear spring F = k·(x − x_contact): the largest force of
    its loading branch and of the whole run."""
    from bench.running.plan import Capture, CaptureResult
    from bench.running.preflight import iterate

    exp = experiments.get("cylinder-stiffness")
    state = {"x": 0.0, "f_max": 0.0, "f_all": 0.0}

    def respond(step):
        if isinstance(step, Move):
            state["x"] = step.position_mm
        if isinstance(step, Capture):
            n = step.samples()
            f = k_n_per_mm * max(state["x"] - x_contact_mm, 0.0)
            state["f_all"] = max(state["f_all"], f)
            if step.tags.get("branch") == "loading":
                state["f_max"] = max(state["f_max"], f)
            return CaptureResult(np.zeros(n), {"loadcell.cylinder_cell": np.full(n, f),
                                               "actuator.cylinder.position_mm": np.full(n, state["x"])})
        return None

    for _ in iterate(exp.plan(params, info), respond):
        pass
    return state["f_max"], state["f_all"]


@pytest.mark.parametrize("k,x_contact", [(400.0, 3.187), (1990.0, 3.187), (1990.0, 3.01), (1000.0, 2.5)])
def test_cylinder_force_limit_is_checked_before_each_step(info, k, x_contact):
    """No step, of the contact search or of the loading branch, exceeds max_force_n (the search's
    0.2 mm steps reached 333.7 N of 300 N, the loading checked only after each step as much);
    the loading still gets close to the limit. k up to the fixture's 2 N/µm (the chain's bound)."""
    e = experiments.get("cylinder-stiffness")
    p = e.resolve()
    f_loading, f_all = _drive_cylinder_plan(p, info, k_n_per_mm=k, x_contact_mm=x_contact)
    assert f_all <= p["max_force_n"] and f_loading <= p["max_force_n"]
    assert f_loading >= p["max_force_n"] - 1.1 * k * p["step_um"] / 1000.0 - 1e-9


def test_preflight_knows_the_drive_force_capacity(capsys, tmp_path):
    """590 N is within the load cell's 600 N but beyond the drive's 400 N ([actuators.cylinder]
    max_force_n): refused before anything moves."""
    rc = main(["run", "cylinder-stiffness", "--sim", "--dry-run", "--param", "max_force_n=590"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "expects 590 N of drive force; the drive stalls above 400 N" in err
    assert "[actuators.cylinder] max_force_n" in err


def test_a_stall_is_reported_as_a_stall():
    """A drive that stalls (the simulated motor loses steps above stall_force_n) short of its
    target is a 'stall' fault saying so; a long stalled move's FOLLOWING_ERROR says stall too."""
    from bench.running.engine import Engine
    from common.errors import SafetyFault
    from drivers.sim.bench import open_sim_rig
    from tests.sim.conftest import LinearSpringPlant, small_config

    def run(target):
        rig = open_sim_rig(small_config({"actuators": {"a1": {"stall_force_n": 5.0}}}), seed=0)
        try:
            rig.sim.mount(LinearSpringPlant())    # 0.5 N/mm beyond 10 mm: 5 N at 20 mm
            eng = Engine(rig, progress=False, interactive=False)

            def plan():
                yield Home(("a1",))
                yield Move("a1", 19.9, 10.0)
                yield Move("a1", target, 1.0)

            with pytest.raises(SafetyFault) as ei:
                eng.run(plan(), name="stall")
            return ei.value
        finally:
            rig.close()

    short = run(20.3)
    assert short.kind == "stall" and short.device == "a1"
    assert "stalled at 20.0" in str(short) and "short of its target 20.300 mm" in str(short)
    long = run(40.0)
    assert "FOLLOWING_ERROR" in str(long) and "a stall" in str(long)


@pytest.mark.timeout(60)
@pytest.mark.parametrize("name,param,words", [
    ("friction", "rate_hz=1e9", "rate_hz: must be in (0, 10000] Hz"),                  # hung for > 10 min
    ("friction", "speed_mm_s=0", "speed_mm_s: must be in (0, 300] mm/s"),              # a traceback
    ("friction", "heights_m=[nan]", "heights_m[0]: must be a finite number"),
    ("hysteresis", "load_steps=0", "load_steps: must be in [1, 100000]"),
    ("cylinder-stiffness", "contact_n=400", "need 0 < contact_n < max_force_n"),
])
def test_parameters_outside_their_physical_range_are_refused(capsys, name, param, words):
    assert main(["run", name, "--sim", "--dry-run", "--param", param]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err


def test_a_capture_too_large_to_hold_is_a_violation(info):
    from bench.running.plan import Capture
    from bench.running.preflight import preflight

    def plan():
        yield Capture(("loadcell.spring_cell",), 10_000.0, 5000.0)

    pf = preflight(plan(), info)
    assert pf.violations == ["step 0: Capture of 10000 s at 5000 Hz takes more than 10,000,000 samples; "
                             "lower rate_hz or the duration"]
