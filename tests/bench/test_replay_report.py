"""`bench replay DIR` (parallel processes, summary table), `bench report`, and `bench fit` on
logs made with the fake rig."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fakerig import FakeRig  # noqa: E402

from bench.cli import main  # noqa: E402
from bench.running.runner import run_experiment  # noqa: E402

SHORT = {"points": 5, "settle_s": 0.1, "capture_s": 0.1}


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("logs")
    run_experiment("spring-calibration", rig=FakeRig(spring_k_n_per_m=43.0), out_dir=d, overrides=SHORT,
                   progress=False)
    other = tmp_path_factory.mktemp("other")
    run_experiment("spring-calibration", rig=FakeRig(spring_k_n_per_m=60.0), out_dir=other, overrides=SHORT,
                   progress=False)
    (other / "spring-calibration.mcap").rename(d / "spring-calibration-stiff.mcap")
    return d


def test_replay_directory_in_parallel_writes_a_summary(logs, tmp_path, capsys):
    out = tmp_path / "replay"
    assert main(["replay", str(logs), "--out", str(out), "--jobs", "2"]) == 1  # a fail: exit 1
    text = capsys.readouterr().out
    assert "| spring-calibration | **pass**" in text and "| spring-calibration-stiff | **fail**" in text
    a = json.loads((out / "spring-calibration.scores.json").read_text())
    b = json.loads((out / "spring-calibration-stiff.scores.json").read_text())
    assert a["measurements"][0]["value"] == pytest.approx(43.0)
    assert b["measurements"][0]["value"] == pytest.approx(60.0)
    assert (out / "summary.md").read_text().startswith("| experiment |")
    # the replay of the first log equals its live scores
    live = json.loads((logs / "spring-calibration.scores.json").read_text())
    live.pop("generated_at")
    a.pop("generated_at")
    assert a == live


def test_replay_with_params_file_rescores(logs, tmp_path, capsys):
    pf = tmp_path / "p.toml"
    pf.write_text("[gccr]\nspring_k_n_m = 60.0\n")   # one spelling: the old one names today's
    assert main(["replay", str(logs / "spring-calibration-stiff.mcap"), "--params", str(pf),
                 "--out", str(tmp_path / "r")]) == 2
    assert "[gccr] unknown key 'spring_k_n_m' (did you mean 'spring_k_n_per_m'?)" in capsys.readouterr().err
    pf.write_text("[gccr]\nspring_k_n_per_m = 60.0\n")
    assert main(["replay", str(logs / "spring-calibration-stiff.mcap"), "--params", str(pf),
                 "--out", str(tmp_path / "r")]) == 0
    s = json.loads((tmp_path / "r" / "spring-calibration-stiff.scores.json").read_text())
    assert s["verdict"] == "pass"
    bad = tmp_path / "bad.toml"
    bad.write_text("spring_k_n_per_m = 60.0\n")
    assert main(["replay", str(logs), "--params", str(bad)]) == 2
    assert "expected tables" in capsys.readouterr().err


def test_replay_user_errors(tmp_path, capsys):
    assert main(["replay", str(tmp_path / "nope.mcap")]) == 2
    assert "no such log" in capsys.readouterr().err
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file at all")
    assert main(["replay", str(tmp_path / "junk.mcap"), "--out", str(tmp_path / "o")]) == 2
    assert "junk.mcap" in capsys.readouterr().err


def test_report_writes_markdown_and_plots(logs, tmp_path):
    out = tmp_path / "rep"
    assert main(["replay", str(logs), "--out", str(out)]) == 1  # the stiff log fails: exit 1, as `bench run`
    assert main(["report", str(out)]) == 0
    md = (out / "report.md").read_text()
    # the fake rig records a plant truth that is not the simulated spring calibrated to the paper:
    # no paper comparison for it
    assert "## Paper vs this run" in md and "Rows: 0 (none)" in md
    # a log without a plant truth (a real bench's) is compared with the paper: the value ± 2u, the paper ±
    # its print rounding
    from tests.bench.test_operator_channel import FakeChannel

    real = tmp_path / "real"
    rig = FakeRig(spring_k_n_per_m=43.0, sim=False)
    rig.operator = FakeChannel()   # the [operator] channel mounts the fixture
    run_experiment("spring-calibration", rig=rig, out_dir=real, overrides=SHORT, progress=False)
    assert main(["report", str(real)]) == 0
    real_md = (real / "report.md").read_text()
    assert "| spring-calibration | k_s | 43.8 ± 0.05 | 43 ± " in real_md
    assert "Table 3" not in md  # only for shape-vs-length
    assert "![spring-calibration](spring-calibration.png)" in md
    assert "![spring-calibration](spring-calibration-stiff.png)" in md
    assert (out / "spring-calibration.png").stat().st_size > 1000
    assert (out / "spring-calibration-stiff.png").exists()


def test_report_needs_scores(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    assert "no *.scores.json" in capsys.readouterr().err


def test_fit_command_recovers_truth_and_writes_a_params_file(logs, tmp_path, capsys):
    log = logs / "spring-calibration-stiff.mcap"
    assert main(["fit", str(log), "--model", "spring", "--params", "ks", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "truth 60" in out and "re-scored with the fitted set: pass" in out
    toml = (tmp_path / "spring-calibration.fit.toml").read_text()
    assert "[gccr]" in toml and "spring_k_n_per_m = 60" in toml
    res = json.loads((tmp_path / "spring-calibration.fit.json").read_text())
    assert res["params"]["ks"]["value"] == pytest.approx(60.0, rel=1e-6)
    # the fitted set re-scores the log through replay too
    assert main(["replay", str(log), "--params", str(tmp_path / "spring-calibration.fit.toml"),
                 "--out", str(tmp_path / "r")]) == 0


def test_fit_user_errors(logs, capsys):
    log = str(logs / "spring-calibration.mcap")
    assert main(["fit", log, "--model", "spring", "--params", "nope"]) == 2
    assert "no parameter(s) nope" in capsys.readouterr().err
    assert main(["fit", log, "--model", "gccr", "--params", "ei"]) == 2
    assert "has no data for model 'gccr'" in capsys.readouterr().err
