"""A bench config dry-run on the simulated bench (run_experiment(sim=True, config=...)) that lacks a
device the plan needs stops before any device opens or moves, naming the device and the file."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench.running.runner import run_experiment
from common.errors import ConfigError

EXAMPLE = Path(__file__).resolve().parents[2] / "drivers" / "bench.example.toml"


def test_missing_camera_stops_before_motion(tmp_path, monkeypatch):
    text = EXAMPLE.read_text()
    cfg = tmp_path / "no-camera.toml"
    cfg.write_text(text[:text.index("[imu]")])          # no [imu], no [camera]
    opened = []
    import drivers.sim.bench as simbench

    monkeypatch.setattr(simbench, "open_sim_rig", lambda *a, **k: opened.append(a) or pytest.fail("opened"))
    with pytest.raises(ConfigError) as ei:
        run_experiment("stiffness", sim=True, config=str(cfg), out_dir=tmp_path / "logs", progress=False)
    msg = str(ei.value)
    assert "'stiffness'" in msg and "camera" in msg and str(cfg) in msg, msg
    assert not opened and not (tmp_path / "logs").exists()
