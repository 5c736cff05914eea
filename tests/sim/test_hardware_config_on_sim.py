"""A hardware bench config dry-runs on the simulated bench: its CAN buses, its IMU (a serial
device) and its camera (a capture device index) are all replaced by the simulation, and the
replacements are reported (rig.sim.notes, `note:` lines of the CLI)."""

from __future__ import annotations

from pathlib import Path

from bench.cli import main
from drivers.config import load_config
from drivers.sim.bench import SIM_IMU_CONNECTION, SimCamera, open_sim_rig

EXAMPLE = Path(__file__).resolve().parents[2] / "drivers" / "bench.example.toml"


def test_example_config_opens_on_the_sim_with_emulated_imu_and_camera():
    cfg = load_config(EXAMPLE)
    assert cfg.imu.connection == "/dev/ttyACM0" and cfg.camera.source == 0   # real hardware
    rig = open_sim_rig(cfg, seed=3, fixture="gccr")
    try:
        assert rig.config.imu.connection == SIM_IMU_CONNECTION
        assert rig.config.camera.source == "sim" and rig.config.camera.calibration is None
        assert rig.config.camera.base_mm == cfg.camera.base_mm              # the pose is kept
        notes = rig.sim.notes
        assert len(notes) == 2
        assert "/dev/ttyACM0" in notes[0] and "MAVLink IMU emulator" in notes[0]
        assert "source 0" in notes[1] and "simulated camera" in notes[1]
        assert "camera-cal.example.json" in notes[1]
        rig.wait(0.5)
        assert rig.imu.attitude is not None                                   # the emulator talks
        assert isinstance(rig.sim.camera, SimCamera)
        assert rig.camera.grab().image.shape == (1080, 1920, 3)                # the config's size
        assert not rig.faults
    finally:
        rig.close()


def test_sim_config_needs_no_substitution():
    rig = open_sim_rig(None, seed=1)
    try:
        assert rig.sim.notes == []
    finally:
        rig.close()


def test_bench_devices_dry_runs_a_hardware_config(capsys):
    assert main(["devices", "--sim", "--config", str(EXAMPLE)]) == 0
    cap = capsys.readouterr()
    assert "note: [imu] connection '/dev/ttyACM0' replaced" in cap.err
    assert "note: [camera] source 0 replaced by the simulated camera" in cap.err
    rows = {line.split()[0]: line for line in cap.out.splitlines() if line.strip()}
    assert {"rod_1", "tip", "tension", "imu", "camera"} <= set(rows)
    assert " ok " in rows["imu"]


def test_run_on_a_hardware_config_records_the_substitution(tmp_path):
    from bench.record import open_log
    from bench.running.runner import run_experiment

    out = run_experiment("stiffness", sim=True, config=str(EXAMPLE), out_dir=tmp_path, demo=True,
                         progress=False, print_fn=lambda *a: None)
    log = open_log(out.log_path)
    notes = log.metadata["run"]["sim_notes"]
    assert len(notes) == 1 and "[camera] source 0 replaced by the simulated camera" in notes[0]  # no IMU used
    events = [m.data for m in log.messages("/events") if m.data.get("kind") == "note"]
    assert [e["text"] for e in events] == [f"simulation: {notes[0]}"]
    cal = log.metadata["calibration"]
    assert not cal or "camera-cal.example.json" not in str(cal)


def test_bench_devices_resets_the_faults_the_drives_latched(tmp_path, capsys):
    """An ESTOP frame latches ESTOP in every drive (as the host's stop escalation does); the next run
    would fault at its start. `bench devices` says so (exit SAFETY_STOP); `--reset-faults` resets each drive
    that reports a latched fault and lists them clear (exit 0)."""
    from bench.exit_codes import SAFETY_STOP
    from drivers.config import DRIVERS_DIR

    cfg = tmp_path / "estop.toml"
    cfg.write_text((DRIVERS_DIR / "bench.sim.toml").read_text()
                   + '\n[[sim.faults]]\nkind = "estop"\nat_s = 0.05\ncount = 1\n')
    assert main(["devices", "--sim", "--config", str(cfg)]) == SAFETY_STOP
    assert "fault ESTOP" in capsys.readouterr().out
    assert main(["devices", "--sim", "--config", str(cfg), "--reset-faults"]) == 0
    cap = capsys.readouterr()
    assert "rod_1: reports fault ESTOP: fault reset" in cap.err
    assert "FAULT" not in cap.out and "ESTOP" not in cap.out
