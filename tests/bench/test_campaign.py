"""The demo campaign (two experiments, two processes): files, scores.json keyed by name, fits, report."""

from __future__ import annotations

import json

from bench.analysis.demo_report import fits_text
from bench.analysis.replaying import summary_table
from bench.analysis.report import write_report
from bench.campaigns.campaign import run_campaign, run_fits


def test_campaign_subset_in_two_processes(tmp_path):
    names = ["spring-calibration", "cylinder-stiffness"]
    res = run_campaign(tmp_path, seed=3, jobs=2, progress=False, names=names)
    assert [r["name"] for r in res] == names and all("scores" in r for r in res)
    for n in names:
        assert (tmp_path / f"{n}.mcap").exists() and (tmp_path / f"{n}.scores.json").exists()
    combined = json.loads((tmp_path / "scores.json").read_text())
    assert sorted(combined) == sorted(names)
    assert combined["spring-calibration"]["experiment"] == "spring-calibration"
    fits = run_fits(tmp_path, res)
    by = {f["experiment"]: f for f in fits}
    ks = by["spring-calibration"]["params"]["ks"]
    assert abs(ks["error_pct"]) < 1.0
    text = fits_text(fits)
    assert "| spring-calibration | spring | ks (gccr.spring_k_n_per_m) |" in text
    table = summary_table(res)
    assert table.count("\n") == 3 and "k_s=" in table
    rep = write_report(tmp_path, preamble=text)
    md = rep.read_text()
    assert "Fits vs plant truth" in md and "![cylinder-stiffness](cylinder-stiffness.png)" in md
