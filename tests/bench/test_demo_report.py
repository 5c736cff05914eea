"""`bench report DIR` on a `bench demo` output writes the demo's report.md again, byte for byte, from
DIR's files alone (bench/analysis/demo_report.py); on a plain run directory it writes the plain report;
corrupt
or missing pieces are a clear error (exit 2). The demo runs with short parameters on the simulated
bench (as tests/bench/test_calibrate.py), through the real `bench demo` command."""

from __future__ import annotations

import json
import shutil
import time

import pytest

import bench.campaigns.campaign
from bench.analysis.report import write_report
from bench.cli import main
from bench.running.runner import run_experiment

SHORT = {
    "spring-calibration": {"points": 4, "settle_s": 0.1, "capture_s": 0.1},
    "shape-vs-length": {"lengths_m": [0.3, 0.5], "settle_s": 0.2, "frames": 1, "sam": False},
    "sam-effect": {"length_m": 0.5, "settle_s": 0.2, "frames": 1},
}
MISSING = "friction"  # listed as not run, as run_campaign lists an experiment that raised


def _short_campaign(out_dir, seed=1, jobs=2, progress=True, names=None, sim_preset=None, overrides=None,
                    **_):
    """run_campaign's results for the SHORT runs (and one experiment that did not run)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    results = []
    for name, over in SHORT.items():
        if names is not None and name not in names:  # as run_campaign: only the experiments asked for
            continue
        t0 = time.perf_counter()
        o = run_experiment(name, sim=True, seed=7, out_dir=out_dir, overrides=over, progress=False)
        results.append({"name": name, "scores": o.scores.as_dict(), "wall_s": time.perf_counter() - t0,
                        "log": str(o.log_path), "params": o.params, "virtual_s": o.preflight.duration_s})
    if names is None:
        results.append({"name": MISSING, "error": "ConfigError: no plant today", "wall_s": 0.25})
    return results


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("demo") / "out"
    mp = pytest.MonkeyPatch()
    mp.setattr(bench.campaigns.campaign, "run_campaign", _short_campaign)
    try:
        rc = main(["demo", "--out", str(d), "--jobs", "2", "--seed", "7"])
    finally:
        mp.undo()
    assert rc == 1  # one experiment did not run: the demo's result says no (bench/exit_codes.py)
    return d


def test_report_regenerates_the_demo_report_exactly(demo_dir, tmp_path, capsys):
    d = tmp_path / "d"
    shutil.copytree(demo_dir, d)
    saved = (d / "report.md").read_text(encoding="utf-8")
    # the demo's own sections are there (what `bench report` used to lose)
    for part in ("# continuum-bench demo report", "### Demo parameters", "Fits vs plant truth",
                 "| experiment | nominal params | fitted params |", "`fitted-params.toml`",
                 "## Paper vs this run", "## sam-effect"):
        assert part in saved, part
    info = json.loads((d / "demo.json").read_text())
    walls = {r["name"]: r["wall_s"] for r in info["runs"]}
    assert walls[MISSING] == 0.25 and all(w > 0 for w in walls.values())
    row = next(x for x in saved.splitlines() if x.startswith(f"| {MISSING} |"))
    assert row.endswith("| — | 0.2 |")  # not run: no virtual time; its wall time as recorded
    (d / "report.md").unlink()
    for png in d.glob("*.png"):
        png.unlink()
    assert main(["report", str(d)]) == 0
    assert (d / "report.md").read_text(encoding="utf-8") == saved
    assert sorted(p.name for p in d.glob("*.png")) == sorted(p.name for p in demo_dir.glob("*.png"))
    # no experiment was run again, no fit made again: the logs and fits are untouched
    for f in ("fits.json", "fitted-params.toml", "sam-effect.mcap", "fitted/sam-effect.scores.json"):
        assert (d / f).read_bytes() == (demo_dir / f).read_bytes(), f
    # the plain report of the same scores would lose the demo's sections
    plain = tmp_path / "plain"
    plain.mkdir()
    for p in demo_dir.glob("*.s*.json"):
        shutil.copy(p, plain)
    assert main(["report", str(plain)]) == 0
    text = (plain / "report.md").read_text(encoding="utf-8")
    assert text == write_report(plain).read_text(encoding="utf-8")
    assert text.startswith("# continuum-bench report\n") and "Demo parameters" not in text
    assert "| experiment | verdict | pass | marginal | fail | info |" in text


def _garble(p):
    p.write_text(p.read_text()[:40])


def _drop_verdict(p):
    s = json.loads(p.read_text())
    del s["measurements"][0]["verdict"]
    p.write_text(json.dumps(s))


def _edit_params(p):
    p.write_text(p.read_text().replace("ei_nm2 = 0.", "ei_nm2 = 9."))


def _no_fits(p):
    s = json.loads(p.read_text())
    s[0].pop("experiment")
    p.write_text(json.dumps(s))


CORRUPT = [
    ("demo.json", "unlink", "demo.json: missing"),
    ("demo.json", _garble, "demo.json: not readable JSON"),
    ("demo.json", lambda p: p.write_text('{"format": 1, "runs": [{"name": "nope", "wall_s": 1}]}'),
     "unknown experiment 'nope'"),
    ("fits.json", "unlink", "fits.json: missing"),
    ("fits.json", _no_fits, "fits.json: expected a list of fits"),
    ("fitted-params.toml", "unlink", "fitted-params.toml: missing"),
    ("fitted-params.toml", _edit_params, "fitted-params.toml: does not hold the set"),
    ("fitted-params.toml", lambda p: p.write_text("[gccr\n"), "not valid TOML"),
    ("fitted/sam-effect.scores.json", "unlink", "fitted/sam-effect.scores.json: missing"),
    ("fitted/spring-calibration.scores.json", _drop_verdict, "measurements[0] needs"),
    ("sam-effect.scores.json", "unlink", "sam-effect.scores.json: missing"),
    ("shape-vs-length.scores.json", _garble, "shape-vs-length.scores.json: not readable JSON"),
    ("shape-vs-length.series.json", _garble, "shape-vs-length.series.json: not readable JSON"),
]


@pytest.mark.parametrize("name,damage,message", CORRUPT, ids=[f"{c[0]}-{i}" for i, c in enumerate(CORRUPT)])
def test_a_broken_demo_directory_is_a_clear_error(demo_dir, tmp_path, capsys, name, damage, message):
    d = tmp_path / "d"
    shutil.copytree(demo_dir, d)
    before = (d / "report.md").read_bytes()
    p = d / name
    p.unlink() if damage == "unlink" else damage(p)
    capsys.readouterr()
    assert main(["report", str(d)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("bench report: error: ") and message in err and "Traceback" not in err
    assert (d / "report.md").read_bytes() == before  # the old report is not replaced by half of one


def test_a_broken_plain_directory_is_a_clear_error(demo_dir, tmp_path, capsys):
    shutil.copy(demo_dir / "spring-calibration.scores.json", tmp_path)
    s = json.loads((tmp_path / "spring-calibration.scores.json").read_text())
    s["measurements"] = "lots"
    (tmp_path / "spring-calibration.scores.json").write_text(json.dumps(s))
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "spring-calibration.scores.json: no 'measurements' (list)" in err and "Traceback" not in err
