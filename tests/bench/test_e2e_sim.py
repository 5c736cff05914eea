"""Every experiment end to end on the simulated bench (shortened parameters, same code path):
plan → engine → MCAP → analysis of the closed log → scores; the replay of the log reproduces
the live scores exactly; fits recover the plant's truth."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bench.analysis.fit import fit_log, rescore
from bench.analysis.replaying import replay_log
from bench.analysis.score import BASES
from bench.record import open_log
from bench.running.runner import run_experiment

SHORT = {
    "spring-calibration": {"points": 4, "settle_s": 0.1, "capture_s": 0.1},
    "cylinder-stiffness": {"settle_s": 0.05, "capture_s": 0.05, "max_force_n": 250.0},
    "friction": {"heights_m": [0.09, 0.18, 0.27], "cycles": 2, "stroke_mm": 2.0, "speed_mm_s": 5.0,
                 "balance_s": 0.1, "settle_s": 0.1},
    "notched-shape": {"forces_n": [3.0, 7.0], "settle_s": 0.2, "capture_s": 0.1, "frames": 1},
    "shape-vs-length": {"lengths_m": [0.3, 0.5], "settle_s": 0.2, "frames": 1, "sam": False},
    "sam-effect": {"length_m": 0.4, "settle_s": 0.2, "frames": 1},
    "stiffness": {"lengths_m": [0.25, 0.35], "settle_s": 0.2, "frames": 1},
    "hysteresis": {"length_m": 0.45, "load_steps": 3, "settle_s": 0.2, "frames": 1},
}


def _run(name, tmp_path):
    out = run_experiment(name, sim=True, seed=7, out_dir=tmp_path, overrides=SHORT[name], progress=False)
    log = open_log(out.log_path)
    assert log.complete and log.metadata["experiment"]["params"] == out.params
    assert log.metadata["truth"]["fixture"] == out.scores.truth["fixture"]
    topics = log.topics
    assert topics["/events"].count > 5 and any(t.startswith("/can/") for t in topics)
    live = json.loads(out.scores_path.read_text())
    assert live["experiment"] == name and live["verdict"] in ("pass", "marginal", "fail")
    assert {"name", "value", "unit", "limit", "verdict"} <= set(live["measurements"][0])
    for m in live["measurements"]:  # every limit says what it compares with
        assert (m["limit"] is None) == (m["basis"] is None), m["name"]
        assert m["basis"] in (None, *BASES), m["name"]
    # the replay is the same analysis on the same messages
    rep = replay_log(out.log_path, tmp_path / "replay")
    again = json.loads(open(rep["path"]).read())
    live.pop("generated_at")
    again.pop("generated_at")
    assert again == live
    return out, {m.name: m for m in out.scores.measurements}


def test_spring_calibration(tmp_path):
    out, m = _run("spring-calibration", tmp_path)
    assert m["k_s_vs_truth"].verdict == "pass" and m["k_s_vs_truth"].value < 1.0
    fit = fit_log(out.log_path, "spring", ["ks"])
    p = fit.params[0]
    assert abs(p.value - p.truth) / p.truth < 0.01 and 0 < p.stderr < 0.05 * p.value


def test_cylinder_stiffness(tmp_path):
    out, m = _run("cylinder-stiffness", tmp_path)
    assert m["stiffness_vs_truth"].verdict == "pass"
    assert m["backlash_error"].verdict == "pass"
    assert m["stiffness_vs_model"].value < 5.0
    fit = fit_log(out.log_path, "cylinder", ["stiffness", "backlash"])
    k, b = fit.params
    assert abs(k.value - k.truth) / k.truth < 0.02 and abs(b.value - b.truth) < 2.0  # µm


def test_friction(tmp_path):
    out, m = _run("friction", tmp_path)
    errs = [v for k, v in m.items() if k.startswith("mu_error@")]
    assert len(errs) == 3 and all(e.verdict == "pass" for e in errs)  # |μ − truth| ≤ 0.01 at each angle
    assert m["mu_slope"].verdict == "pass" and m["f_slope"].verdict == "pass"
    fit = fit_log(out.log_path, "notched", ["mu"])
    assert abs(fit.params[0].value - fit.params[0].truth) < 0.01
    assert rescore(out.log_path, fit).verdict in ("pass", "marginal", "fail")


def test_notched_shape(tmp_path):
    out, m = _run("notched-shape", tmp_path)
    for f in (3, 7):
        assert abs(m[f"F_measured@{f}N"].value - f) <= 0.1 + 1e-9
        assert m[f"rmse_static_pct@{f}N"].verdict in ("pass", "marginal")
    assert m["rmse_static_over_pcc"].verdict == "pass"


def test_shape_vs_length_and_ei_fit(tmp_path):
    out, m = _run("shape-vs-length", tmp_path)
    assert m["AE_d@0.50m"].value > m["AE_d@0.30m"].value > 0  # errors grow with length (Table 3)
    # the MAVLink tip IMU and the camera agree on the tip angle
    assert m["tip_angle_imu_vs_camera@0.50m"].verdict == "pass" and m["tip_angle_imu@0.50m"].value > 1.0
    fit = fit_log(out.log_path, "gccr", ["ei"])
    p = fit.params[0]
    assert p.truth is not None and abs(p.value - p.truth) / p.truth < 0.05  # EI within 5 %
    # re-scored with the fitted EI the exact model would match; the paper model keeps its error
    fitted = rescore(out.log_path, fit)
    assert fitted.get("AE_d@0.50m").value != m["AE_d@0.50m"].value


def test_sam_effect(tmp_path):
    out, m = _run("sam-effect", tmp_path)
    assert m["CD_p"].value > 0 and np.isfinite(m["CD_e"].value)
    assert m["CD_e"].verdict == ("pass" if m["CD_e"].value >= 0 else "fail")  # "the SAM reduces the sag"
    assert m["CD_e_minus_CD_p"].value == pytest.approx(m["CD_e"].value - m["CD_p"].value)


def test_stiffness(tmp_path):
    out, m = _run("stiffness", tmp_path)
    for key in ("sam", "nosam"):
        assert m[f"dX@0.35m_{key}"].value > m[f"dX@0.25m_{key}"].value > 0
        assert m[f"k_r@0.25m_{key}"].value > m[f"k_r@0.35m_{key}"].value > 0


def test_hysteresis(tmp_path):
    out, m = _run("hysteresis", tmp_path)
    # the SAM's clamping adds friction: a wider loop than without it
    assert m["max_hysteresis_sam"].value > m["max_hysteresis_nosam"].value >= 0
    assert m["hysteresis_ratio"].verdict == "pass"
    assert m["k_r_sam"].value > 0 and m["k_r_nosam"].value > 0


@pytest.mark.parametrize("name", ["spring-calibration"])
def test_cli_run_writes_the_pair(name, tmp_path, capsys):
    from bench.cli import main

    args = ["run", name, "--sim", "--out", str(tmp_path), "--no-progress"]
    for k, v in SHORT[name].items():
        args += ["--param", f"{k}={json.dumps(v)}"]
    rc = main(args)
    assert rc in (0, 1)
    assert (tmp_path / f"{name}.mcap").exists() and (tmp_path / f"{name}.scores.json").exists()
    assert name in capsys.readouterr().out
