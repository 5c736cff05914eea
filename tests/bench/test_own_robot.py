"""Issue 18, "Your own robot": the bench config's [robot] description is what the models, the
experiments' parameters and predictions, and the simulated plant read (examples/own-robot: a
0.5 m GCCR); the papers' prototypes stay the default."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench import experiments
from bench.backends.compose import open_bench
from bench.running.runner import run_experiment
from common.errors import ConfigError
from drivers.config import load_config, load_sim_config, parse_config

ROOT = Path(__file__).resolve().parents[2]
OWN = ROOT / "examples" / "own-robot" / "bench.sim.toml"


def _with_robot(robot: dict):
    raw = dict(load_sim_config().raw)
    raw["robot"] = robot
    return parse_config(raw, source="lab.toml")


def test_a_bad_description_is_an_error_of_the_config():
    with pytest.raises(ConfigError, match=r"lab\.toml: \[robot\.gccr\].*ei_nm3.*ei_nm2"):
        _with_robot({"gccr": {"ei_nm3": 0.3}})          # unknown key, with a did-you-mean
    with pytest.raises(ConfigError, match=r"\[robot\.gccr\].*ei_nm2.*> 0"):
        _with_robot({"gccr": {"ei_nm2": -1.0}})
    with pytest.raises(ConfigError, match=r"\[robot\.gccr\].*length_max_m.*length_min_m"):
        _with_robot({"gccr": {"length_max_m": 0.1}})     # a check across keys
    with pytest.raises(ConfigError, match=r"\[robot\].*gcrr.*gccr"):
        _with_robot({"gcrr": {"mu": 0.1}})
    with pytest.raises(ConfigError, match=r"\[robot\.notched\].*n_joints"):
        _with_robot({"notched": {"n_joints": 0}})


def test_the_description_sets_the_parameters_and_the_plant():
    cfg = load_config(OWN)
    robot = cfg.robot_tables()
    assert robot["gccr"]["length_max_m"] == 0.5
    assert robot["notched"] == load_sim_config().robot_tables()["notched"]   # what it leaves out
    svl = experiments.get("shape-vs-length").resolve(robot=robot)
    assert svl.l0_m == 0.15 and svl.marker_offset_mm == pytest.approx(35.0)
    assert svl.guided_end_mass_kg == 0.005
    assert svl.lengths_m[0] == 0.15 and svl.lengths_m[-1] == 0.5 and len(svl.lengths_m) == 5
    hyst = experiments.get("hysteresis").resolve(robot=robot)
    assert hyst.length_m == 0.5 and hyst.paper_checks is False   # not the paper's robot: no paper checks
    # the prototype is the default, and the command line still wins over the description
    assert experiments.get("hysteresis").resolve().length_m == 0.75
    assert experiments.get("hysteresis").resolve(["length_m=0.4"], robot=robot).length_m == 0.4

    rig = open_bench(cfg, mode="sim", seed=3)
    try:
        rig.sim.mount("gccr")
        t = rig.sim.bench.plant.t
        assert (t.ei_nm2, t.l0_m, t.rod_radius_m, t.spring_k_n_per_m, t.marker_spacing_m, t.tip_mass_kg) == \
            (0.1767, 0.15, 0.035, 60.0, 0.04, 0.005)
        rig.sim.mount("spring")
        assert rig.sim.bench.plant.t.k_nominal_n_per_m == 60.0
    finally:
        rig.close()


def test_sim_plants_override_the_description():
    cfg = _with_robot({"gccr": {"ei_nm2": 0.3}}).variant(
        "plant", lambda raw: raw["sim"].setdefault("plants", {}).update({"gccr": {"ei_nm2": 0.35,
                                                                                 "spring_k_n_per_m": 50.0}}))
    rig = open_bench(cfg, mode="sim", seed=1)
    try:
        rig.sim.mount("gccr")
        t = rig.sim.bench.plant.t
        assert t.ei_nm2 == 0.35 and t.spring_k_n_per_m == 50.0 and t.mu == 0.128
    finally:
        rig.close()


def test_own_robot_is_scored_against_its_own_model(tmp_path):
    """A 0.5 m GCCR: the log records its description, the plant is that robot, and the verdicts
    are against the model of that robot; scored against the prototype's model the same log fails.
    (SAM disengaged, the exact elastica: the shape is EI's and Ξ's, not the SAM friction's.)"""
    out = run_experiment("shape-vs-length", config=str(OWN), sim=True, seed=2, demo=True, progress=False,
                         out_dir=tmp_path, print_fn=lambda *a: None,
                         overrides=["lengths_m=[0.15, 0.5]", "imu=false", "sam=false", "model=exact",
                                    "exact_with_guided_end=true"])
    s = out.scores
    assert s.verdict == "pass", [(m.name, m.value, m.verdict) for m in s.measurements]
    assert [m.name for m in s.measurements if m.paper is not None] == []   # nothing of the paper's to compare
    import bench.record

    log = bench.record.open_log(out.log_path)
    try:
        md = log.metadata
        assert md["model_params"]["gccr"]["ei_nm2"] == 0.1767
        assert md["truth"]["plant"]["ei_nm2"] == 0.1767 and md["truth"]["plant"]["l0_m"] == 0.15
        proto = load_sim_config().robot_tables()["gccr"]
        wrong = experiments.get("shape-vs-length").score(log, {"gccr": proto})
    finally:
        log.close()
    assert s.get("EE_L@0.50m").value < 0.5 and wrong.get("EE_L@0.50m").verdict == "fail"


def test_the_docs_robot_table_is_a_working_description():
    """docs/api.md "Your own robot": its [robot] example is a valid description, each key landing."""
    import re
    import tomllib

    text = (ROOT / "docs" / "api.md").read_text(encoding="utf-8")
    part = text[text.index("## Your own robot"):]
    robot = tomllib.loads(re.search(r"```toml\n(.*?)```", part, re.S).group(1))["robot"]
    tables = _with_robot(robot).robot_tables()
    assert tables["gccr"]["length_max_m"] == 0.5 and tables["notched"]["n_joints"] == 9
    assert tables["arm"]["small_cylinder"]["nut_stiffness_n_per_um"] == 1800.0
    assert tables["arm"]["small_cylinder"]["rod_stiffness_n_per_um"] == 1416.0   # left out: the prototype's


def test_a_gccr_given_by_its_rods_and_a_rod_count_the_plant_cannot_simulate():
    t = _with_robot({"gccr": {"rod_i_m4": 1.0e-12}}).robot_tables()["gccr"]
    assert t["ei_nm2"] == pytest.approx(3 * 7.5e10 * 1.0e-12)     # E and I → EI (000 eq 7)
    t = _with_robot({"gccr": {"rod_i_m4": 1.0e-12, "ei_nm2": 0.3}}).robot_tables()["gccr"]
    assert t["ei_nm2"] == 0.3                                      # EI given: a calibrated value wins
    with pytest.raises(ConfigError, match="n_rods = 4.*three rods"):   # the sim bench mounts the GCCR
        open_bench(_with_robot({"gccr": {"n_rods": 4}}), mode="sim", seed=1)


def test_a_sweep_on_the_labs_own_robot(tmp_path):
    """bench sweep --config: every point on the simulated bench of that config, scored against its
    robot (the spring of this GCCR is 60 N/m, the prototype's 43.8)."""
    import json

    from bench.cli import main

    out = tmp_path / "sweep"
    assert main(["sweep", "spring-calibration", "--sim", "--config", str(OWN), "--demo-params",
                 "--param", "points=4:6:2", "--out", str(out), "--catalog", str(tmp_path / "c.sqlite"),
                 "--jobs", "1", "--no-progress"]) == 0
    scores = sorted(out.rglob("spring-calibration.scores.json"))
    assert len(scores) == 2
    for p in scores:
        m = {x["name"]: x for x in json.loads(p.read_text(encoding="utf-8"))["measurements"]}
        assert m["k_s"]["value"] == pytest.approx(60.0, rel=0.05) and m["k_s_vs_model"]["verdict"] == "pass"


def test_the_cylinder_rig_and_the_notched_segments_of_the_description():
    cfg = _with_robot({"arm": {"fixture_stiffness_n_per_um": 3.0,
                               "small_cylinder": {"nut_stiffness_n_per_um": 1800.0}},
                       "notched": {"n_joints": 9, "beam_thickness_m": 0.0012}})
    robot = cfg.robot_tables()
    assert experiments.get("cylinder-stiffness").resolve(robot=robot).fixture_stiffness_n_per_um == 3.0
    assert experiments.get("notched-shape").resolve(robot=robot).marker_offset_mm == pytest.approx(5.5)
    rig = open_bench(cfg, mode="sim", seed=1)
    try:
        rig.sim.mount("cylinder")
        t = rig.sim.bench.plant.t
        assert (t.contact_stiffness_n_per_um, t.k_nut_n_per_um, t.k_rod_n_per_um) == (3.0, 1800.0, 1416.0)
        rig.sim.mount("notched")
        t = rig.sim.bench.plant.t
        assert (t.n_joints, t.beam_thickness_m, t.beam_length_m) == (9, 0.0012, 0.006)
    finally:
        rig.close()


def test_bench_experiments_shows_the_values_of_a_configs_robot(capsys):
    from bench.cli import main

    assert main(["experiments", "shape-vs-length", "--config", str(OWN)]) == 0
    out = capsys.readouterr().out
    assert "robot: 0.15 (gccr.length_min_m)" in out
    assert "robot: [0.15, 0.245455, 0.309091, 0.404545, 0.5]" in out   # Table 3's fractions of 0.15–0.50 m
    assert main(["experiments", "shape-vs-length"]) == 0
    assert "robot: 0.2 (gccr.length_min_m)" in capsys.readouterr().out
