"""Smaller trust items: messages that say what to do, devices that do not answer, files a real run
would reject, and progress without a terminal."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fakerig import FakeRig  # noqa: E402

from bench.cli import main  # noqa: E402
from bench.running.engine import Engine  # noqa: E402
from bench.running.plan import Capture, Home, Move, Prompt  # noqa: E402
from common.errors import SafetyFault  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]

SILENT = """
[safety]
heartbeat_timeout_s = 5.0
[buses.can0]
interface = "virtual"
channel = "{channel}"
[actuators.a1]
node = 3
travel_mm = [0.0, 100.0]
max_speed_mm_s = 20.0
max_accel_mm_s2 = 100.0
data_timeout_s = 5.0
[loadcells.lc]
node = 17
gain_n_per_count = 1e-4
data_timeout_s = 5.0
"""


def _silent_config(tmp_path, name="silent"):
    """A hardware config on a virtual bus nobody else is on: no device ever answers."""
    p = tmp_path / f"{name}.toml"
    p.write_text(SILENT.format(channel=f"nobody-{name}-{id(tmp_path)}"))
    return p


def test_limit_errors_are_one_line_with_a_count(capsys, tmp_path):
    rc = main(["run", "shape-vs-length", "--sim", "--param", "lengths_m=[0.2, 0.9]", "--out", str(tmp_path)])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "Move rod_1 → 700 mm is outside its travel 0…600 mm" in err
    assert "more violations; `--dry-run` lists the steps)" in err


def test_a_zero_speed_must_be_positive_not_over_the_limit():
    from bench.running.preflight import preflight
    from bench.running.rig_info import ActuatorInfo, RigInfo

    info = RigInfo({"a": ActuatorInfo("a", (0.0, 100.0), 10.0)}, {})
    pf = preflight(_one(Move("a", 5.0, 0.0)), info)
    assert pf.violations == ["step 0: Move a at 0 mm/s: the speed must be > 0 mm/s (at most 10 mm/s)"]


def _one(step):
    yield step


def test_jog_to_without_homing_says_add_home(capsys):
    assert main(["jog", "rod_1", "--sim", "--to", "50"]) == 2
    err = capsys.readouterr().err
    assert "is not homed: add --home (`bench jog rod_1 --home --to 50`)" in err
    assert "home()" not in err


def test_devices_exits_nonzero_when_no_device_answers(tmp_path, capsys):
    cfg = _silent_config(tmp_path)
    assert main(["devices", "--config", str(cfg), "--listen-s", "0.3"]) == 4   # bench/exit_codes.py
    out = capsys.readouterr().out
    assert "PROBLEM: no device answered within 0.3 s" in out


def _missing_calibration(tmp_path):
    """The example config, its calibration file named where there is none."""
    example = ROOT / "drivers" / "bench.example.toml"
    cfg = tmp_path / "lab.toml"
    cfg.write_text(example.read_text().replace('"camera-cal.example.json"', '"camera-cal.json"'))
    return cfg


def test_dry_run_rejects_the_missing_calibration_file_the_real_run_would(capsys, tmp_path):
    cfg = _missing_calibration(tmp_path)
    assert main(["run", "shape-vs-length", "--config", str(cfg), "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert "[camera] calibration" in err and "camera-cal.json" in err and "file not found" in err


def test_every_camera_experiment_dry_runs_on_the_example_config(capsys):
    """The example config names a calibration file that exists (an example, said in the file)."""
    from bench import experiments

    example = ROOT / "drivers" / "bench.example.toml"
    passed = []
    for name in experiments.names():
        rc = main(["run", name, "--config", str(example), "--dry-run"])
        err = capsys.readouterr().err
        assert rc == 0 or "needs device(s) the bench config" in err, (name, err)   # its rig is not the GCCR
        assert "[camera] calibration" not in err, (name, err)
        passed += [name] if rc == 0 else []
    assert {"shape-vs-length", "sam-effect"} <= set(passed), passed   # the camera experiments of its rig


def test_devices_reports_a_missing_calibration_file(tmp_path):
    from drivers.config import camera_calibration_problem, load_config

    problem = camera_calibration_problem(load_config(_missing_calibration(tmp_path)))
    assert problem and "camera-cal.json" in problem and "bench vision calibrate" in problem


def test_a_silent_bus_is_found_before_the_first_operator_prompt(tmp_path, monkeypatch):
    from drivers.config import load_config
    from drivers.rig import open_rig

    def no_prompt(text):
        raise AssertionError(f"the operator was asked {text!r} before the bus was checked")

    monkeypatch.setattr("builtins.input", no_prompt)
    rig = open_rig(load_config(_silent_config(tmp_path, "prompt")))
    try:
        eng = Engine(rig, progress=False, interactive=True)

        def plan():
            yield Prompt("mount the cylinder fixture")
            yield Home(("a1",))

        with pytest.raises(SafetyFault, match=r"no answer within 2 s from actuator 'a1'"):
            eng.run(plan(), name="silent")
    finally:
        rig.close()


def test_progress_lines_without_a_terminal_end_at_100_percent(capsys):
    """stderr is not a terminal here: plain lines, and the last says 100 % although the plan took
    fewer steps than the dry run planned (a data-dependent plan)."""
    from bench.running.preflight import PlannedStep, Preflight

    rig = FakeRig()

    def plan():
        yield Home(("spring",))
        for i in range(4):
            yield Move("spring", 10.0 + i, 10.0)
            r = yield Capture(("loadcell.spring_cell",), 0.1, 50.0)
            if r is not None and i == 1:
                return                      # the data says: done early

    planned = Preflight([PlannedStep(i, Home(("spring",)), 0.0, 0.0) for i in range(20)], 1.0, [], [], [])
    Engine(rig, progress=True, interactive=False).run(plan(), name="dd", checked=planned)
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("bench: dd:")]
    assert lines and lines[-1] == "bench: dd: 5/5 step (100 %)"
    assert "\r" not in "".join(lines)
