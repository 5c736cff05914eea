"""Logs recorded by an older version (tests/record/legacy/README.md) replay with today's code to the
scores they had live: old spellings are read in one place, bench/record/legacy.py."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bench.cli import main

HERE = Path(__file__).resolve().parent / "legacy"


@pytest.mark.parametrize("name", ["spring-calibration", "cylinder-stiffness"])
def test_an_old_log_replays_to_its_live_scores(name, tmp_path, capsys):
    out = tmp_path / "replay"
    assert main(["replay", str(HERE / f"{name}.mcap"), "--out", str(out),
                 "--catalog", str(tmp_path / "cat.sqlite")]) in (0, 1), capsys.readouterr().err
    old = json.loads((HERE / f"{name}.scores.json").read_text(encoding="utf-8"))
    new = json.loads((out / f"{name}.scores.json").read_text(encoding="utf-8"))
    # the same data give the same numbers: every measurement the old version scored, with its value
    # and unit; its verdict too wherever its limit is the same (issue 21 changed some limits)
    got = {m["name"]: m for m in new["measurements"]}
    for m in old["measurements"]:
        assert m["name"] in got, m["name"]
        n = got[m["name"]]
        assert (n["value"], n["unit"]) == (m["value"], m["unit"]), m["name"]
        if n["limit"] == m["limit"]:
            assert n["verdict"] == m["verdict"], m["name"]
    # the truth in today's spelling: the load cell named like the actuator is <name>_cell
    cell = name.split("-")[0]
    assert set(new["truth"]["force_sensors"]) == {f"{cell}_cell"}
    assert new["truth"]["force_sensors"][f"{cell}_cell"] == old["truth"]["force_sensors"][cell]
    if name == "spring-calibration":   # the fit named by the quantity: spring_k_n_per_m, once k_s_n_m
        assert new["fits"]["spring"]["spring_k_n_per_m"] == old["fits"]["spring"]["k_s_n_m"]
        # today's analysis in the spellings before the renames, read natively (README.md)
        before = json.loads((HERE / f"{name}.before-renames.scores.json").read_text(encoding="utf-8"))
        assert new["measurements"] == before["measurements"] and new["verdict"] == before["verdict"]
    else:
        # recorded before the fixture calibration: scored with the fixture's given stiffness, whose
        # uncertainty this short run cannot resolve the cylinder through (issue 21: the check can fail)
        assert {k: v for k, v in new["fits"]["cylinder"].items() if k in old["fits"]["cylinder"]} \
            == old["fits"]["cylinder"]
        assert got["stiffness_cylinder_resolution"]["verdict"] == "fail"
        assert "fixture measured separately" in got["fixture_stiffness"]["doc"]


def test_an_old_spring_log_reads_the_truth_and_model_in_todays_spelling(tmp_path):
    from bench.experiments._common import RunLog
    from bench.record import open_log

    run = RunLog(open_log(HERE / "spring-calibration.mcap"))
    old = json.loads((HERE / "spring-calibration.scores.json").read_text(encoding="utf-8"))
    assert run.truth["plant"]["spring_k_n_per_m"] == old["truth"]["plant"]["k_n_per_m"]
    assert not {"k_n_per_m", "k_s_n_m"} & set(run.truth["plant"])
    gccr = run.model_params_raw["gccr"]
    assert gccr["spring_k_n_per_m"] == 43.8 and gccr["xi_kg_per_m"] == 0.17 and gccr["rod_radius_m"] == 0.05
    assert not {"spring_k_n_m", "linear_density_kg_m", "rod_offset_m"} & set(gccr)
    assert {c for cap in run.captures for c in cap.values} >= {"loadcell.spring_cell"}
