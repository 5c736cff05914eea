"""What a replay reports can be trusted: a log whose recorded parameters are impossible (a mass below
zero) is an error naming the parameter, not NaN scores and a fail; a verdict's headline says what
made it marginal or fail."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "record"))

from mcap_rewrite import rewrite  # noqa: E402

from bench.analysis.replaying import summary_table, verdict_cause  # noqa: E402
from bench.cli import main  # noqa: E402
from bench.running.runner import run_experiment  # noqa: E402

SHORT = {"lengths_m": [0.3], "settle_s": 0.2, "frames": 1, "sam": False}


def with_params(src, dst, **params):
    """`src` rewritten with its experiment metadata's parameters changed."""
    def edit(exp):
        exp["params"].update(params)
        return exp

    rewrite(src, dst, metadata={"experiment": edit}, attachments=True)


def test_a_log_recording_a_negative_mass_is_an_error_naming_it(tmp_path, capsys):
    o = run_experiment("shape-vs-length", sim=True, seed=3, out_dir=tmp_path / "run", overrides=SHORT,
                       progress=False)
    bad = tmp_path / "bad.mcap"
    with_params(o.log_path, bad, guided_end_mass_kg=-0.007)
    out = tmp_path / "rp"
    assert main(["replay", str(bad), "--out", str(out), "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert "guided_end_mass_kg" in err and "-0.007" in err and "nan" not in err.lower(), err
    assert not out.exists()
    good = tmp_path / "good.mcap"            # the same rewrite with the recorded value: scored
    with_params(o.log_path, good)
    assert main(["replay", str(good), "--out", str(out), "--jobs", "1"]) in (0, 1)


def _sam_scores(ee_nosam: float) -> dict:
    def m(name, value, verdict, hi=None):
        lim = None if hi is None else {"lo": None, "hi": hi, "marginal_lo": None, "marginal_hi": 5.0,
                                       "text": f"≤ {hi:g} % (marginal ≤ 5 %)"}
        return {"name": name, "value": value, "unit": "%" if hi else "mm", "verdict": verdict,
                "limit": lim, "basis": "model" if hi else None}
    ms = [m("CD_p", 81.4, "info"), m("CD_e", 68.8, "pass", 100.0), m("AE_L@0.75m_sam", 0.66, "pass", 3.0),
          m("AE_L@0.75m_nosam", 0.93, "pass", 3.0),
          m("EE_L@0.75m_nosam", ee_nosam, "marginal" if ee_nosam > 3 else "pass", 3.0)]
    verdict = "marginal" if ee_nosam > 3 else "pass"
    return {"experiment": "sam-effect", "verdict": verdict, "measurements": ms}


def test_a_verdict_headline_shows_its_cause():
    s = _sam_scores(3.0146)
    row = summary_table([{"scores": s}]).splitlines()[-1]
    assert "**marginal**" in row and "marginal: EE_L@0.75m_nosam=3.015 % (limit ≤ 3 %)" in row, row
    assert verdict_cause(_sam_scores(2.0)) == ""                   # a pass needs no cause
    from bench.analysis.calibrate import verdicts_table

    table = verdicts_table([{"name": "sam-effect", "scores": s}],
                           [{"name": "sam-effect", "scores": _sam_scores(3.028)}], {"sets": {}})
    assert "marginal: EE_L@0.75m_nosam=3.015 % (limit ≤ 3 %)" in table, table
