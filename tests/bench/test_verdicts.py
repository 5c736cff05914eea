"""Verdicts say what they compared: bases, paper agreement, plant truth out of the verdict,
contradictory limits refused; fits that the data do not identify; --params values checked."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fakerig import FakeRig  # noqa: E402

from bench.analysis.lsq import diagnose, solve  # noqa: E402
from bench.analysis.report import write_report  # noqa: E402
from bench.analysis.score import BASES, Limit, Scores  # noqa: E402
from bench.cli import main  # noqa: E402
from bench.experiments._descriptor import Problem  # noqa: E402
from bench.running.runner import run_experiment  # noqa: E402


@pytest.mark.parametrize("make", [
    lambda: Limit.at_most(25, 10),          # marginal band inside the pass band: never marginal
    lambda: Limit.at_least(0.9, 0.99),
    lambda: Limit(lo=2.0, hi=1.0),          # empty pass band
    lambda: Limit(hi=1.0, marginal_lo=0.5),  # a marginal lo without a pass lo
    lambda: Limit(hi=float("nan")),
])
def test_contradictory_limits_are_refused(make):
    with pytest.raises(ValueError, match="Limit"):
        make()


def test_consistent_limits_still_work():
    assert Limit.at_most(6.0, 8.0).verdict(7.0) == "marginal"
    assert Limit.within(43.8, 2.19, 4.38).verdict(40.0) == "marginal"


def test_verdict_never_rests_on_plant_truth():
    s = Scores("x")
    s.add("vs_model", 1.0, "%", Limit.at_most(2.0), basis="model")
    s.add("vs_truth", 50.0, "%", Limit.at_most(2.0), basis="truth")
    assert s.verdict == "pass" and s.verdict_of("truth") == "fail" and s.verdict_of("paper") is None
    s2 = Scores("y")
    s2.add("vs_truth", 1.0, "%", Limit.at_most(2.0), basis="truth")
    s2.add("sign", -1.0, "", Limit.at_least(0.0), basis="sanity")
    assert s2.verdict == "fail"  # the truth check passing does not rescue it
    with pytest.raises(ValueError, match="basis"):
        s.add("bad", 1.0, "", Limit.at_most(2.0), basis="simulator")
    with pytest.raises(ValueError, match="without a limit"):
        s.add("lonely", 1.0, "", basis="model")


def test_paper_agreement_is_not_the_limit_verdict(tmp_path):
    s = Scores("sam-effect")
    s.add("CD_e", 0.025, "mm", Limit.at_least(0.0), basis="sanity", paper=69.0, u_run=0.3)
    s.add("enhancement", 50.7, "%", Limit.at_least(0.0), basis="paper", paper=79.6, u_run=5.0)
    s.add("k_r", 3.4, "N/m", paper=1.77, paper_consistent=False, paper_note="the abstract says otherwise")
    s.add("close", 80.0, "%", paper=79.6, u_run=0.5)
    s.add("bare", 80.0, "%", paper=79.6)
    s.add("tuned", 69.0, "mm", paper=69.0, u_run=0.3, by_construction="the plant is tuned to it")
    s.add("misprint", 2.75, "%", paper=2.80, u_run=0.01, paper_half_width=0.07, paper_note="printed 2.71 %")
    d = s.as_dict("2026-01-01T00:00:00Z")
    by = {m["name"]: m for m in d["measurements"]}
    assert by["CD_e"]["verdict"] == "pass" and by["CD_e"]["paper_agreement"] == "differs"
    assert by["enhancement"]["paper_agreement"] == "differs"          # 28.9 > 2 × 5.0
    assert by["k_r"]["paper_agreement"] == "paper inconsistent"
    # "agrees": the intervals overlap (|80.0 − 79.6| ≤ 2 × 0.5), not a fixed band
    assert by["close"]["paper_agreement"] == "agrees" and by["CD_e"]["basis"] == "sanity"
    assert by["bare"]["paper_agreement"] == "no uncertainty"           # no uncertainty, no comparison
    assert by["tuned"]["paper_agreement"] == "by construction" and by["tuned"]["by_construction"]
    assert by["misprint"]["paper_agreement"] == "agrees"              # within the paper's print rounding
    assert by["close"]["uncertainty"]["interval"] == [79.0, 81.0]
    # a misprint note is not an inconsistency
    assert "paper_consistent" not in by["misprint"] and by["misprint"]["paper_note"] == "printed 2.71 %"
    s.write(tmp_path)
    text = write_report(tmp_path).read_text()
    row = next(line for line in text.splitlines() if line.startswith("| sam-effect | CD_e |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[3] == "0.025 ± 0.6" and cells[5] == "-100.0 %" and cells[6] == "differs"
    assert "sanity check" in cells[8]
    assert "**paper inconsistent**: the abstract says otherwise" in text
    assert "by construction: the plant is tuned to it" in text
    assert "Fits:" not in text or "| fit | quantity | value |" in text


def test_fits_are_a_table_not_json(tmp_path):
    s = Scores("spring-calibration")
    s.add("k_s", 43.9, "N/m", Limit.within(43.8, 2.0, 4.0), basis="paper")
    s.fits = {"spring": {"spring_k_n_per_m": {"value": 43.9, "stderr": 0.03}}}
    s.write(tmp_path)
    text = write_report(tmp_path).read_text()
    assert "| spring | spring_k_n_per_m.stderr | 0.03 |" in text and '{"spring"' not in text


def _problem(residuals, x0):
    return Problem(residuals, np.asarray(x0, float), np.ones(len(x0)), [None] * len(x0))


def test_fit_diagnostics_flag_unidentified_parameters():
    t = np.linspace(0.0, 1.0, 30)
    y = 2.0 * t + 0.5
    # identified: slope and intercept of a line
    sol = solve(_problem(lambda x: x[0] * t + x[1] - y + 0.01 * np.sin(40 * t), [1.0, 0.0]), [-10, -10],
                [10, 10])
    assert diagnose(["a", "b"], sol, [-10, -10], [10, 10])[0] == []
    # flat: the residuals do not depend on b
    sol = solve(_problem(lambda x: x[0] * t - y, [1.0, 1.0]), [-10, -10], [10, 10])
    probs, _ = diagnose(["a", "b"], sol, [-10, -10], [10, 10])
    assert any("flat in b" in p for p in probs)
    # correlated: only a + b matters (plus a tiny separating term)
    sol = solve(_problem(lambda x: (x[0] + x[1]) * t + 1e-4 * x[0] * t ** 2 - y, [1.0, 0.5]), [-10, -10],
                [10, 10])
    probs, corr = diagnose(["a", "b"], sol, [-10, -10], [10, 10])
    assert any("correlated" in p for p in probs) and abs(corr[0][1]) > 0.95
    # at a bound: the data want a = 2 but the bound is 1
    sol = solve(_problem(lambda x: x[0] * t + 0.5 - y, [0.5]), [0.0], [1.0])
    probs, _ = diagnose(["a"], sol, [0.0], [1.0])
    assert any("at its bound" in p for p in probs)


@pytest.fixture(scope="module")
def spring_log(tmp_path_factory):
    d = tmp_path_factory.mktemp("spring")
    out = run_experiment("spring-calibration", rig=FakeRig(spring_k_n_per_m=43.0), out_dir=d,
                         overrides={"points": 5, "settle_s": 0.1, "capture_s": 0.1}, progress=False)
    return out.log_path


@pytest.mark.parametrize("text, message", [
    ("[gccr]\nei_nm2 = -1.0\n", "[gccr] ei_nm2: must be > 0"),
    ('[gccr]\nei_nm2 = "abc"\n', "ei_nm2: expected a number, got 'abc'"),
    ("[gcr]\nei_nm2 = 0.3\n", "unknown table(s) [gcr]"),
    ("[gccr]\nnot_a_key = 1.0\n", "unknown key 'not_a_key'"),
])
def test_replay_params_values_are_checked(spring_log, tmp_path, capsys, text, message):
    f = tmp_path / "p.toml"
    f.write_text(text)
    assert main(["replay", str(spring_log), "--params", str(f), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and not (tmp_path / "r").exists()


def test_scores_declare_bases(spring_log):
    d = json.loads((Path(spring_log).parent / "spring-calibration.scores.json").read_text())
    for m in d["measurements"]:
        assert (m["limit"] is None) == (m["basis"] is None) and (m["basis"] is None or m["basis"] in BASES)
