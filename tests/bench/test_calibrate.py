"""Calibrate, then score (bench/analysis/calibrate.py): the demo's fitted parameter set comes from its fits
only, every log is re-scored with it into fitted/, the live scores stay, the summary shows both
verdicts. Short parameter sets on the simulated bench, same code path as `bench demo`."""

from __future__ import annotations

import copy
import json

import pytest

from bench.analysis.calibrate import (
    close_loop,
    explanation,
    fitted_param_set,
    fitted_toml,
    override_of,
    summary_text,
    verdicts_table,
)
from bench.analysis.replaying import analyse_log, load_override
from bench.analysis.report import write_report
from bench.campaigns.campaign import run_fits
from bench.running.runner import run_experiment

SHORT = {
    "spring-calibration": {"points": 4, "settle_s": 0.1, "capture_s": 0.1},
    "shape-vs-length": {"lengths_m": [0.3, 0.5], "settle_s": 0.2, "frames": 1, "sam": False},
    "sam-effect": {"length_m": 0.5, "settle_s": 0.2, "frames": 1},
}


def _fit(exp, key, value, stderr, *, initial=1.0, truth=None, success=True):
    p = {"key": key, "value": value, "stderr": stderr, "initial": initial}
    if truth is not None:
        p.update(truth=truth, error=value - truth, error_pct=(value - truth) / truth * 100)
    return {"experiment": exp, "model": "m", "success": success, "params": {key.split(".")[1]: p}}


def test_rule_smallest_stderr_from_fits_only(tmp_path):
    fits = [_fit("hysteresis", "gccr.ei_nm2", 0.303, 2e-4, initial=0.4565, truth=0.3),
            _fit("sam-effect", "gccr.ei_nm2", 0.2998, 4e-5, initial=0.4565, truth=0.3),
            _fit("stiffness", "gccr.ei_nm2", 0.25, 1e-6, success=False),  # failed fit: ignored
            _fit("shape-vs-length", "gccr.ei_nm2", 0.1, float("nan")),  # no uncertainty: ignored
            {"experiment": "notched-shape", "model": "notched", "error": "boom"},
            _fit("friction", "notched.mu", 0.152, 5e-5, initial=0.15),
            _fit("cylinder-stiffness", "cylinder.stiffness_n_per_um", 1.99, 1e-4)]
    f = fitted_param_set(fits)
    ei = f["sets"]["gccr"]["ei_nm2"]
    assert (ei["value"], ei["experiment"], ei["nominal"]) == (0.2998, "sam-effect", 0.4565)
    assert [c[0] for c in ei["candidates"]] == ["hysteresis", "sam-effect"]
    assert override_of(f) == {"gccr": {"ei_nm2": 0.2998}, "notched": {"mu": 0.152}, "arm": {}}
    assert [c["key"] for c in f["not_applied"]] == ["cylinder.stiffness_n_per_um"]
    # the plant truth plays no part: other truths (or none) give the same set
    blind = copy.deepcopy(fits)
    for x in blind:
        for p in x.get("params", {}).values():
            for k in ("truth", "error", "error_pct"):
                p.pop(k, None)
    assert fitted_param_set(blind) == f
    # the TOML is a valid --params file with exactly these values
    p = tmp_path / "f.toml"
    p.write_text(fitted_toml(f))
    assert load_override(p) == override_of(f)
    assert "cylinder.stiffness_n_per_um = 1.99" in p.read_text()


def test_close_loop_rescores_every_log_with_the_fitted_set(tmp_path):
    d = tmp_path / "demo"
    results = []
    for name, over in SHORT.items():
        o = run_experiment(name, sim=True, seed=7, out_dir=d, overrides=over, progress=False,
                           sim_preset="miscalibrated")  # the default plant is the paper's
        results.append({"name": name, "scores": o.scores.as_dict()})
    live = {r["name"]: (d / f"{r['name']}.scores.json").read_bytes() for r in results}
    fits = run_fits(d, results)
    loop = close_loop(d, results, fits, jobs=2)
    # the live scores are untouched
    assert {n: (d / f"{n}.scores.json").read_bytes() for n in live} == live
    # the fitted set: EI from the sam-effect fit, k_s from the spring calibration — the fits' values
    by = {f["experiment"]: f for f in fits}
    over = load_override(d / "fitted-params.toml")
    ei_fit = by["sam-effect"]["params"]["ei"]
    ks_fit = by["spring-calibration"]["params"]["ks"]
    assert over["gccr"] == {"ei_nm2": ei_fit["value"], "spring_k_n_per_m": ks_fit["value"]}
    assert over["gccr"]["ei_nm2"] != ei_fit["truth"]  # a fit, not the plant's number
    assert abs(over["gccr"]["ei_nm2"] / ei_fit["truth"] - 1) < 0.05  # … and a good one
    assert abs(over["gccr"]["ei_nm2"] / ei_fit["initial"] - 1) > 0.2  # far from the nominal 0.4565
    # every log re-scored into fitted/, with the values of the file
    fitted = {}
    for n in live:
        p = d / "fitted" / f"{n}.scores.json"
        fitted[n] = json.loads(p.read_text())
        again = json.loads(analyse_log(d / f"{n}.mcap", over)[1].to_json())
        assert {k: v for k, v in fitted[n].items() if k != "generated_at"} == \
            {k: v for k, v in again.items() if k != "generated_at"}
    assert json.loads((d / "fitted" / "scores.json").read_text()) == fitted
    ms = {m["name"]: m for m in fitted["spring-calibration"]["measurements"]}
    ks = over["gccr"]["spring_k_n_per_m"]
    assert ms["k_s_vs_model"]["value"] == pytest.approx(abs(ms["k_s"]["value"] - ks) / ks * 100, abs=1e-9)
    # a model with the calibrated (softer) EI predicts the measured shapes better
    nom = {m["name"]: m["value"] for m in results[1]["scores"]["measurements"]}
    fit = {m["name"]: m["value"] for m in fitted["shape-vs-length"]["measurements"]}
    assert fit["AE_L_max"] < nom["AE_L_max"]
    # the summary: both verdicts per experiment, headline figures, the explanation
    text = summary_text(results, loop)
    assert "| experiment | nominal params | fitted params |" in text
    for r in results:
        n = r["name"]
        row = next(x for x in text.splitlines() if x.startswith(f"| {n} |"))
        assert f"| **{r['scores']['verdict']}** | **{fitted[n]['verdict']}** |" in row
    assert "AE_L_max=" in text and "gccr.ei_nm2" in text and "sam-effect fit" in text
    rep = write_report(d, preamble="x", summary=text).read_text()
    assert "## Summary" in rep and "fitted params" in rep
    assert rep.index("fitted params") < rep.index("## Paper")

    # deterministic (in the same test, so the runs above are made once)
    first = (d / "fitted-params.toml").read_text()
    # a second run with the same seed: same logs, so the same fitted set and the same scores
    o = run_experiment("spring-calibration", sim=True, seed=7, out_dir=tmp_path,
                       overrides=SHORT["spring-calibration"], progress=False)
    res2 = [{"name": "spring-calibration", "scores": o.scores.as_dict()}]
    close_loop(tmp_path, res2, run_fits(tmp_path, res2), jobs=1)
    assert load_override(tmp_path / "fitted-params.toml")["gccr"]["spring_k_n_per_m"] == \
        load_override(d / "fitted-params.toml")["gccr"]["spring_k_n_per_m"]
    close_loop(d, results, run_fits(d, results), jobs=1)
    assert (d / "fitted-params.toml").read_text() == first
    for n, s in fitted.items():
        again = json.loads((d / "fitted" / f"{n}.scores.json").read_text())
        s.pop("generated_at"), again.pop("generated_at")
        assert again == s


def test_a_log_that_cannot_be_rescored_is_named_in_the_table():
    m = {"name": "k_s", "value": 43.9, "unit": "N/m", "limit": {"text": "≤ 2 %"}, "verdict": "pass"}
    nominal = [{"name": "spring-calibration",
                "scores": {"experiment": "spring-calibration", "verdict": "pass", "measurements": [m]}}]
    empty = {"sets": {"gccr": {}, "notched": {}, "arm": {}}, "not_applied": []}
    rows = verdicts_table(nominal, [{"log": "/d/spring-calibration.mcap", "error": "RecordingError: torn"}],
                          empty).splitlines()
    assert rows[2].startswith("| spring-calibration | **pass** | not re-scored: RecordingError: torn |")
    assert "k_s=43.9 N/m (pass)" in rows[2]
    assert explanation(nominal, [], empty).startswith("No demo fit estimates")
