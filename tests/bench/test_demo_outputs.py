"""`bench demo --out DIR` applies `bench run`'s rule: a DIR holding a demo is refused (exit 2, before
anything is printed or run) unless --force, and with --force the old demo is replaced only when the
new one completes. Every run of the demo that left a log — part 1, part 2, the finished runs of an
interrupted demo — is catalogued with its outcome. The campaign runs short experiments (as
tests/bench/test_demo_report.py) through the real `bench demo` command."""

from __future__ import annotations

import time

import pytest

import bench.campaigns.campaign
from bench.campaigns.catalog import Catalog
from bench.cli import main
from bench.running.runner import run_experiment

pytestmark = pytest.mark.timeout(300)   # each demo runs short experiments, fits and re-scores them

SHORT = {
    "spring-calibration": {"points": 4, "settle_s": 0.1, "capture_s": 0.1},
    "shape-vs-length": {"lengths_m": [0.3, 0.5], "settle_s": 0.2, "frames": 1, "sam": False},
}


def _campaign(interrupt_after: int | None = None):
    def run_campaign(out_dir, seed=1, jobs=2, progress=True, names=None, sim_preset=None, overrides=None,
                     **_):
        out_dir.mkdir(parents=True, exist_ok=True)
        results = []
        for name, over in SHORT.items():
            if names is not None and name not in names:
                continue
            if interrupt_after is not None and len(results) == interrupt_after:
                raise KeyboardInterrupt
            t0 = time.perf_counter()
            o = run_experiment(name, sim=True, seed=seed, out_dir=out_dir, overrides=over, progress=False,
                               sim_preset=sim_preset, identity={"source": "demo"})
            results.append({"name": name, "scores": o.scores.as_dict(), "wall_s": time.perf_counter() - t0,
                            "log": str(o.log_path), "params": o.params, "virtual_s": o.preflight.duration_s})
        return results
    return run_campaign


def demo(monkeypatch, *argv, interrupt_after=None) -> int:
    monkeypatch.setattr(bench.campaigns.campaign, "run_campaign", _campaign(interrupt_after))
    return main(["demo", "--jobs", "1", *[str(a) for a in argv]])


def _logs(d):
    return {p.relative_to(d).as_posix(): p.read_bytes() for p in sorted(d.rglob("*.mcap"))
            if not any(part.startswith(".") for part in p.relative_to(d).parts)}


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    root = tmp_path_factory.mktemp("demo")
    mp = pytest.MonkeyPatch()
    try:
        assert demo(mp, "--out", root / "d", "--catalog", root / "cat.sqlite", "--seed", "3") == 0
    finally:
        mp.undo()
    return root / "d", root / "cat.sqlite"


def test_every_run_of_both_parts_is_catalogued(finished):
    d, cat = finished
    with Catalog(cat) as c:
        runs = c.query()
    by_path = {r["log_path"]: r for r in runs}
    assert set(by_path) == {str(p.resolve()) for p in d.rglob("*.mcap")}
    part2 = by_path[str((d / "miscalibrated" / "shape-vs-length.mcap").resolve())]
    assert part2["outcome"] == "complete" and part2["verdict"] in ("pass", "marginal", "fail")
    assert all(r["outcome"] == "complete" and r["source"] == "demo" for r in runs)
    spring = by_path[str((d / "spring-calibration.mcap").resolve())]
    assert "spring" in spring["fits"]          # the demo's fits land in their runs


def test_a_finished_demo_is_refused_without_force(finished, monkeypatch, capsys):
    d, cat = finished
    before = _logs(d)
    assert demo(monkeypatch, "--out", d, "--catalog", cat) == 2
    cap = capsys.readouterr()
    assert "already holds a demo" in cap.err and "--force" in cap.err
    assert cap.out == ""                       # no model tables before the error
    assert _logs(d) == before


def test_force_replaces_only_when_the_new_demo_completes(finished, tmp_path, monkeypatch, capsys):
    import shutil

    src, _ = finished
    d, cat = tmp_path / "d", tmp_path / "cat.sqlite"
    shutil.copytree(src, d)
    assert main(["runs", "index", str(d), "--catalog", str(cat), "--jobs", "1", "--no-progress"]) == 0
    before = _logs(d)
    with Catalog(cat) as c:
        old_uids = {r["uid"] for r in c.query()}
    # interrupted: the old demo stays whole, the finished run of the new one is catalogued
    assert demo(monkeypatch, "--out", d, "--force", "--catalog", cat, interrupt_after=1) == 130
    err = capsys.readouterr().err
    assert _logs(d) == before and "untouched" in err
    (staging,) = [p for p in tmp_path.iterdir() if p.name.startswith(".d.incomplete")]
    with Catalog(cat) as c:
        new = [r for r in c.query() if r["uid"] not in old_uids]
    assert [(r["experiment"], r["outcome"]) for r in new] == [("spring-calibration", "complete")]
    assert new[0]["log_path"] == str((staging / "spring-calibration.mcap").resolve())
    # completed: the new demo takes DIR's place; the replaced runs stay catalogued, without a log
    assert demo(monkeypatch, "--out", d, "--force", "--catalog", cat, "--seed", "4") == 0
    after = _logs(d)
    assert set(after) == set(before) and all(after[k] != before[k] for k in after)
    assert not any(p.name.startswith(".d.incomplete") and p != staging for p in tmp_path.iterdir())
    with Catalog(cat) as c:
        runs = {r["uid"]: r for r in c.query()}
    assert all(runs[u]["log_path"] is None and runs[u]["integrity"].startswith("deleted: replaced by")
               for u in old_uids)
    live = {r["log_path"] for r in runs.values() if r["log_path"] and r["log_path"].startswith(str(d))}
    assert live == {str(p.resolve()) for p in d.rglob("*.mcap")}


def test_an_unwritable_out_is_an_error_before_any_output(tmp_path, monkeypatch, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert demo(monkeypatch, "--out", f / "demo") == 2
    cap = capsys.readouterr()
    assert cap.out == "" and "is inside the file" in cap.err
