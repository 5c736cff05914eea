"""`bench demo --config drivers/bench.cia402.sim.toml`: both parts on the config's protocol."""

from __future__ import annotations

import argparse

from bench.commands import demo
from drivers.config import DRIVERS_DIR

CIA402_SIM = str(DRIVERS_DIR / "bench.cia402.sim.toml")


def test_part_2_runs_on_the_config_of_part_1(tmp_path, monkeypatch):
    """Part 2 (the miscalibrated preset) simulates the devices of ``--config``, not bench.sim.toml."""
    import bench.analysis.calibrate as calibrate
    import bench.analysis.demo_report as demo_report
    import bench.campaigns.campaign as campaign

    seen = {}

    def fake_campaign(out, **kw):
        seen.update(kw)
        return [{"name": n, "scores": {}} for n in kw["names"]]

    monkeypatch.setattr(campaign, "run_campaign", fake_campaign)
    monkeypatch.setattr(campaign, "run_fits", lambda out, res: {})
    monkeypatch.setattr(calibrate, "close_loop", lambda *a, **k: {"results": []})
    monkeypatch.setattr(demo_report, "write_demo_info", lambda *a, **k: None)
    monkeypatch.setattr(demo_report, "write_demo_report", lambda *a, **k: None)
    args = argparse.Namespace(calibration_preset="miscalibrated", seed=1, jobs=1, config=CIA402_SIM)
    assert demo._calibration_part(tmp_path, args)
    assert seen["config"] == CIA402_SIM and seen["sim_preset"] == "miscalibrated"

