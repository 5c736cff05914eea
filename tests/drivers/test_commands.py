"""`bench devices`, `bench jog`, `bench tare` on the simulated bench (and a bare virtual bus)."""

from __future__ import annotations

import json
import re

import pytest

from bench.cli import main


def test_devices_sim_table(capsys):
    assert main(["devices", "--sim", "--listen-s", "0.3"]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert lines[0].split()[:6] == ["NAME", "KIND", "BUS", "NODE", "STATE", "VALUE"]
    for name in ("rod_1", "rod_2", "rod_3", "load", "notched_drive", "friction", "cylinder", "spring", "tip",
                 "tension", "imu"):
        assert any(line.split()[0] == name for line in lines[1:]), name
    assert "OPERATIONAL" in out
    assert "bus can0: rx" in out


def test_devices_sim_json(capsys):
    assert main(["devices", "--sim", "--listen-s", "0.3", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    rows = {(r["kind"], r["name"]): r for r in doc["devices"]}
    assert rows[("loadcell", "tip")]["node"] == 17
    assert rows[("actuator", "rod_1")]["heartbeat"] == "OPERATIONAL"
    assert doc["buses"]["can0"]["protocol_errors"] == 0
    assert doc["faults"] == []


def test_devices_on_a_silent_bus(tmp_path, capsys, fw):
    cfg = tmp_path / "bench.toml"
    cfg.write_text(f'[buses.can0]\ninterface = "virtual"\nchannel = "{fw.unique_channel()}"\n'
                   "[actuators.x]\nnode = 9\ntravel_mm = [0, 10]\nmax_speed_mm_s = 1\nmax_accel_mm_s2 = 10\n")
    assert main(["devices", "--config", str(cfg), "--listen-s", "0.1"]) == 4   # not 0: no answer
    out = capsys.readouterr().out
    assert "no status" in out and "never" in out


def test_jog_velocity_and_to(capsys):
    assert main(["jog", "cylinder", "--sim", "--velocity-mm-s", "1.5", "--duration-s", "1"]) == 0
    out = capsys.readouterr().out
    assert "cylinder:" in out and "after jogging at 1.5 mm/s for 1 s" in out
    assert main(["jog", "cylinder", "--sim", "--home", "--to", "3", "--speed-mm-s", "2"]) == 0
    out = capsys.readouterr().out
    assert "cylinder: homed" in out and "cylinder: at 3.000 mm" in out


@pytest.mark.parametrize("argv, msg", [
    (["jog", "rod_1", "--sim", "--to", "700"], "outside the soft travel limits [0, 600] mm"),
    (["jog", "rod_1", "--sim", "--velocity-mm-s", "99", "--duration-s", "1"], "exceeds max_speed_mm_s = 20"),
    (["jog", "rod_1", "--sim", "--velocity-mm-s", "1"], "--velocity-mm-s needs --duration-s"),
    (["jog", "nope", "--sim", "--to", "1"], "no actuator 'nope'; configured: rod_1"),
    (["jog", "rod_1", "--to", "1"], "no bench given: --config FILE for hardware or --sim"),
    (["tare", "nope", "--sim"], "no force sensor 'nope'"),
    (["jog", "rod_1", "--sim", "--home", "--to", "5", "--timeout-s", "0.1"],
     "homing did not finish within 0.1 s"),
    (["devices", "--config", "/nonexistent.toml"], "not found"),
    (["devices", "--config", "drivers/bench.sim.toml", "--seed", "3"],
     "--seed only applies to the simulated bench (--sim)"),
    (["devices", "--sim", "--config", "/nonexistent.toml"], "not found"),
    (["devices", "--replay", "/nonexistent.mcap"], "no such log"),
])
def test_user_errors_are_clear(capsys, argv, msg):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err


def _tare_figures(out: str) -> tuple[float, float, float]:
    m = re.match(r"(\w+): tare ([-+.\d]+) N \(reading before ([-+.\d]+) N, after ([-+.\d]+) N\)", out)
    assert m, out
    return float(m.group(2)), float(m.group(3)), float(m.group(4))


def test_tare(capsys):
    # the notched fixture hangs its drive cable on the tension sensor (≈ 0.5 N): the tare takes it away
    assert main(["tare", "tension", "--sim", "--fixture", "notched", "--samples", "100"]) == 0
    out = capsys.readouterr().out
    tare, before, after = _tare_figures(out)
    assert before > 0.3
    assert tare == pytest.approx(before, abs=0.03)
    assert abs(after) < 0.03
    m = re.search(r"set offset_n = ([-+.\de]+) in \[tension\]", out)  # the config has offset_n = 0
    assert m and float(m.group(1)) == pytest.approx(-tare, rel=1e-4)
    assert main(["tare", "tension", "--sim", "--fixture", "notched", "--samples", "100", "--device"]) == 0
    out = capsys.readouterr().out
    assert abs(_tare_figures(out)[2]) < 0.03 and "offset_n" not in out
    assert main(["tare", "tip", "--sim", "--samples", "50"]) == 0
    assert capsys.readouterr().out.startswith("tip: tare ")


def test_jog_never_leaves_the_soft_limits_of_the_sim_firmware(capsys):
    # the emulated lead screw ramps at max_accel_mm_s2 (100 mm/s²): STOP must come early enough
    assert main(["jog", "spring", "--sim", "--home", "--velocity-mm-s", "10", "--duration-s", "12"]) == 0
    out = capsys.readouterr().out
    m = re.search(r"spring: ([-\d.]+) mm after jogging", out)
    assert m, out
    assert 99.0 <= float(m.group(1)) <= 100.0
    assert "(stopped at the soft travel limits [0, 100] mm)" in out
    assert main(["jog", "spring", "--sim", "--velocity-mm-s", "1", "--duration-s", "0.5"]) == 0
    assert "soft travel limits" not in capsys.readouterr().out


def test_devices_with_no_devices_says_so(tmp_path, capsys, fw):
    cfg = tmp_path / "bench.toml"
    cfg.write_text(f'[buses.can0]\ninterface = "virtual"\nchannel = "{fw.unique_channel()}"\n')
    assert main(["devices", "--config", str(cfg), "--listen-s", "0.1"]) == 0
    assert "no devices configured" in capsys.readouterr().out


def test_help_for_every_command(capsys):
    for cmd in ("devices", "jog", "tare"):
        with pytest.raises(SystemExit) as ei:
            main([cmd, "--help"])
        assert ei.value.code == 0
        out = capsys.readouterr().out
        assert "--sim" in out and "--config FILE" in out and "--sim-config" not in out
        assert ("--replay LOG" in out) == (cmd == "devices")
